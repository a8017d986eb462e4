"""``mpsflow validate``: the validation suite (docs/validation/README.md and the bend case, docs/bend/README.md) and its report.

Each check runs its cases, measures, compares with its reference (the data of ``shared/data``
copied into ``mpsflow/refdata``, or a closed-form solution), draws the result against the
reference and its error, and returns a record: metrics (value, tolerance, pass/fail), run time,
settings, figures. ``report.json`` and ``report.html`` (figures beside it, in ``figures/``) are
written from these records alone; no number in the report is typed in.

Checks: ``hydrostatic_2d``, ``hydrostatic_3d``, ``collapse_onset``, ``dambreak_2d``, ``ritter``, ``convergence``,
``bend``. ``--quick`` (the default, ≤ 10 minutes on 2 cores) and ``--full`` differ only in
spacings and in how much of the bend case runs (see ``MODES``).
"""

from __future__ import annotations

import html
import json
import math
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from . import __version__
from .run import git_commit
from .output import atomic_write

#: Settings of the two modes. Spacings of the dam breaks are given as divisions of the column
#: width a (l0 = a / N); the bend depths map to the l0 that makes each depth whole layers.
MODES = {
    "quick": {
        "hydrostatic": {"t_end": 1.0, "t_avg": 0.1, "spacing_2d": 0.01, "spacing_3d": 0.01},
        "collapse_onset": {"divisions": [20, 30, 45], "t": 0.002, "t_later": 0.008,
                           "divisions_3d": [18, 24], "t_3d": 0.0075},
        "dambreak_2d": {"divisions": 30, "T_end": 4.5},
        "ritter": {"spacing": 0.01, "times": [0.5, 0.625, 0.75, 0.875, 1.0]},
        "convergence": {"divisions_2d": [15, 30, 60], "T_end_2d": 3.0,
                        "divisions_3d": [8, 16, 32], "T_end_3d": 1.5},
        "bend": {"depths": {"0.58": 0.058}, "end_time": 4.0, "profile_times": [3.0]},
    },
    "full": {
        "hydrostatic": {"t_end": 1.0, "t_avg": 0.1, "spacing_2d": 0.005, "spacing_3d": 0.0075},
        "collapse_onset": {"divisions": [30, 45, 67.5], "t": 0.002, "t_later": 0.008,
                           "divisions_3d": [24, 36], "t_3d": 0.0075},
        "dambreak_2d": {"divisions": 45, "T_end": 4.5},
        "ritter": {"spacing": 0.005, "times": [0.5, 0.625, 0.75, 0.875, 1.0]},
        "convergence": {"divisions_2d": [20, 40, 80], "T_end_2d": 3.0,
                        "divisions_3d": [12, 24, 48], "T_end_3d": 1.5},
        "bend": {"depths": {"0.58": 0.058, "0.68": 0.68 / 12, "0.78": 0.06}, "end_time": 8.0,
                 "profile_times": [3.0, 5.0, 7.0]},
    },
}
#: Where the wall time of each mode's last committed run is recorded (report.json, wall_time_s).
MODE_TIME = {"quick": "its last run's time: docs/validation/report.json",
             "full": "its last run's time: docs/validation/full/report.json"}

#: The paper's readings of the bend case (docs/bend/README.md), listed beside the measured values.
PAPER_BEND = {
    3.0: "the front passes the bend; the highest level near x = 6.7 m (blocking by the bend)",
    5.0: "two peaks, up- and downstream of the bend; backflow at the channel end and at the bend",
    7.0: "a high-water zone over x = 5.7-7.2 m; two developed low-speed regions",
}


def _cases_dir() -> Path:
    """The shipped case files: ``./cases`` (the repository root), else ``cases/`` of the source tree."""
    for c in (Path.cwd() / "cases", Path(__file__).resolve().parents[2] / "cases"):
        if (c / "dambreak_2d.toml").exists():
            return c
    raise FileNotFoundError("the case files (cases/*.toml) were not found in ./cases: run mpsflow validate from "
                            "the repository root")


def plain_log_ticks(ax, ticks) -> None:
    """Label a log-scaled x axis at ``ticks`` with plain numbers (no 10^k, no minor labels)."""
    from matplotlib.ticker import NullFormatter, ScalarFormatter

    ax.set_xticks(ticks)
    ax.xaxis.set_major_formatter(ScalarFormatter())
    ax.xaxis.set_minor_formatter(NullFormatter())


def metric(name, value, unit="", tolerance=None, compare="<=", reference=""):
    """One measured number, with its tolerance and verdict (``passed`` None: reported only)."""
    value = float(value)
    passed = None
    if tolerance is not None:
        ok = {"<=": value <= tolerance, ">=": value >= tolerance, ">": value > tolerance, "<": value < tolerance}[compare]
        passed = bool(math.isfinite(value) and ok)
    return {"name": name, "value": value, "unit": unit, "tolerance": tolerance, "compare": compare,
            "passed": passed, "reference": reference}


class Suite:
    """Runs the checks of one mode into ``out`` and keeps their records."""

    def __init__(self, out: Path, mode: str = "quick", log=print, device: str = "cpu", precision: str = "float64"):
        self.out, self.mode, self.log = Path(out), mode, log
        self.device, self.precision = device, precision
        self.settings = MODES[mode]
        self.figdir = self.out / "figures"
        self.figdir.mkdir(parents=True, exist_ok=True)
        self.cases = _cases_dir()
        self.records: list[dict] = []
        self.cache: dict = {}  # dam-break histories shared by checks

    # -- helpers -----------------------------------------------------------------------------
    def case(self, name, spacing=None, overrides=()):
        from .config import load_case

        return load_case(self.cases / f"{name}.toml", overrides=list(overrides), spacing=spacing)

    def figure(self, fig, name: str) -> str:
        from .plot import _plt

        path = self.figdir / name
        fig.savefig(path, dpi=80)
        _plt().close(fig)
        return f"figures/{name}"

    def dambreak(self, name: str, a: float, divisions: int, T_end: float, dt_power: int = 1):
        """(T, Z, h/H0) of the dam break ``name`` at l0 = a / divisions, to T = t sqrt(2g/a).
        ``dt_power`` 2: below the case's spacing dt shrinks like l0² (instead of l0)."""
        from .run import check_stability, make_simulation
        from .validation import dambreak_history

        case = self.case(name, spacing=a / divisions)
        if dt_power == 2:
            base = self.case(name)
            if case.l0 < base.l0:
                case = self.case(name, spacing=a / divisions,
                                 overrides=[f"time.dt={base.time['dt'] * (case.l0 / base.l0) ** 2!r}"])
        key = (name, divisions, case.time["dt"])
        have = self.cache.get(key)
        if have is not None and have[0][-1] >= T_end - 1e-9:
            T, Z, H = have
            m = T <= T_end + 1e-9
            return T[m], Z[m], H[m]
        sim = make_simulation(case, self.device, self.precision)
        hist = dambreak_history(sim, a, T_end, check=lambda st: check_stability(sim, st))
        if sim.last.lost_particles:  # the particle count never changes; lost ones are only counted
            self.log(f"  {name} a/{divisions}: {sim.last.lost_particles} particles lost")
        self.cache[key] = hist
        return hist

    # -- checks ------------------------------------------------------------------------------
    def hydrostatic(self, dim: int) -> dict:
        from .plot import _plt
        from .run import check_stability
        from .validation import hydrostatic_run

        s = self.settings["hydrostatic"]
        def run(overrides=()):
            case = self.case(f"hydrostatic_{dim}d", spacing=s[f"spacing_{dim}d"], overrides=overrides)
            return case, hydrostatic_run(case, s["t_end"], s["t_avg"], check=check_stability, device=self.device,
                                         precision=self.precision)

        def still_water(r, prefix="", judged=True):
            """Pressure error and largest displacements; ``judged``: with issue 2's tolerances."""
            p_tol, d_tol = (0.03, 0.5) if judged else (None, None)
            p_ref, d_ref = ("ρ g (H − z)", "still water") if judged else ("", "")
            return [
                metric(prefix + "mean relative pressure error (deeper than 3 l0)", r["error"], "", p_tol,
                       reference=p_ref),
                metric(prefix + "largest fluid displacement", r["displacement"].max(), "l0", d_tol, reference=d_ref),
                metric(prefix + "largest displacement of particles starting deeper than 3 l0",
                       r["displacement"][r["start_depth"] > 3.0].max(), "l0", d_tol, reference=d_ref),
            ]

        case, r = run()
        l0 = case.l0
        plt = _plt()
        fig, axs = plt.subplots(1, 3, figsize=(13, 3.8))
        d = np.linspace(0, r["H"], 50)
        rho_g = case.physics["density"] * float(np.linalg.norm(case.physics["gravity"]))
        axs[0].plot(r["pressure"], r["depth"], ".", ms=2, label="fluid particles (mean over the last %g s)" % s["t_avg"])
        axs[0].plot(rho_g * d, d, "k-", lw=1, label="ρ g (H − z)")
        axs[0].invert_yaxis()
        axs[0].set_xlabel("pressure [Pa]")
        axs[0].set_ylabel("depth H − z [m]")
        axs[0].legend(fontsize=7)
        layer = np.round(r["depth"] / l0).astype(int)
        rel = (r["pressure"] - r["reference"]) / r["reference"]
        ls = np.unique(layer)
        axs[1].plot([rel[layer == k].mean() * 100 for k in ls], ls * l0, "o-", ms=3)
        axs[1].axvline(0, color="k", lw=0.6)
        for tol in (-3, 3):
            axs[1].axvline(tol, color="r", lw=0.6, ls="--")
        axs[1].invert_yaxis()
        axs[1].set_xlabel("relative pressure error, mean per layer [%] (±3 % dashed)")
        axs[1].set_ylabel("depth [m]")
        axs[2].hist(r["displacement"], bins=40)
        axs[2].axvline(0.5, color="r", ls="--", lw=0.8)
        axs[2].set_xlabel("displacement after %g s [l0] (target ≤ 0.5 dashed)" % s["t_end"])
        axs[2].set_ylabel("fluid particles")
        fig.suptitle(f"hydrostatics {dim}D, l0 = {l0:g} m, H = {r['H']:g} m", fontsize=9)
        fig.tight_layout()
        figs = [self.figure(fig, f"hydrostatic_{dim}d.png")]
        metrics = still_water(r) + [
            metric("mean fluid displacement", r["displacement"].mean(), "l0"),
            metric("particles lost", r["lost"], "", 0, reference="mass conservation"),
        ]
        surface = case.data["method"]["free_surface"]
        if surface != "particles":  # the same tank with the paper's P = 0 on the surface particles, for comparison
            _, paper = run(["method.free_surface=particles"])
            metrics += still_water(paper, "the paper's P = 0 on the surface particles: ", judged=False)
        return {"title": f"Hydrostatic pressure, still tank, {dim}D",
                "settings": {"case": f"cases/hydrostatic_{dim}d.toml", "l0": l0, "dt": case.time["dt"],
                             "t_end": s["t_end"], "particles": r["particles"],
                             "fluid_lattice": case.data["case"]["fluid_lattice"], "free_surface": surface},
                "metrics": metrics, "figures": figs,
                "notes": "Pressure of every fluid particle deeper than 3 l0, averaged over the last "
                         f"{s['t_avg']:g} s, against ρ g (H − z) (refdata/hydrostatic_check.csv states the formula). "
                         "H: the top fluid layer plus half a layer spacing. The fluid starts on the close-packed "
                         "lattice (hexagonal / FCC): the square one is an unstable equilibrium of the pressure "
                         "gradient, and started on it the water shears (docs/method.md). The displacement target (≤ 0.5 l0 "
                         "for every particle) is issue 2's. The still-tank cases put P = 0 half a spacing above the "
                         "top layer (method.free_surface = \"mirror\": the surface particles' pressure is solved); "
                         "with the paper's P = 0 on the surface particles (the lines marked so, without a tolerance) "
                         "the top two layers creep into each other and swap: the surface particles lack the "
                         "pressure of half a layer, ρ g l0/2 (docs/method.md)."}

    def collapse_onset(self) -> dict:
        from .plot import _plt
        from .run import check_stability
        from .validation import column_onset_run

        s = self.settings["collapse_onset"]
        a = 0.15
        runs = [column_onset_run(self.case("dambreak_2d", spacing=a / n), s["t"], s["t_later"], check=check_stability,
                                 device=self.device, precision=self.precision) for n in s["divisions"]]

        def mean_error(r, i):
            """Relative error of a run's mean acceleration, along x (i = 0) or up (i = 1)."""
            return abs(r["mean"][i] - r["mean_exact"][i]) / abs(r["mean_exact"][i])

        def judged(prefix, up, n, r):
            """The pressure and the mean accelerations (along x and up) of one run, with tolerances."""
            ref = "potential flow at t = 0+ (series)"
            out = [metric(f"{prefix}pressure RMS error ÷ ρ g H, l0 = a/{n:g}", r["error"], "", 0.01, reference=ref)]
            for i, axis in enumerate(("x", up)):
                out.append(metric(f"{prefix}mean {axis}-acceleration relative error, l0 = a/{n:g}", mean_error(r, i),
                                  "", 0.02, reference=ref))
            return out

        metrics = [m for n, r in zip(s["divisions"], runs) for m in judged("", "y", n, r)]
        for n, r in zip(s["divisions"], runs):
            metrics.append(metric(f"mean x-acceleration at t = {r['t_later'] * 1e3:.0f} ms ÷ its t = 0+ value − 1, "
                                  f"l0 = a/{n:g}", r["mean_later"][0] / r["mean_exact"][0] - 1.0, ""))
        errs = [r["error"] for r in runs]
        metrics.append(metric("pressure error: observed order of convergence",
                              math.log(errs[-2] / errs[-1]) / math.log(s["divisions"][-1] / s["divisions"][-2]), ""))
        # 3D: the dam-break block spans the tank's width, so its start is the same 2D problem (a = H)
        a3 = 0.45
        runs3 = [column_onset_run(self.case("dambreak_3d", spacing=a3 / n), s["t_3d"], check=check_stability,
                                  device=self.device, precision=self.precision) for n in s["divisions_3d"]]
        metrics += [m for n, q in zip(s["divisions_3d"], runs3) for m in judged("3D: ", "z", n, q)]
        r = runs[len(runs) // 2]
        onset, l0, H = r["onset"], r["l0"], r["H"]
        rho_g_H = onset.rho * onset.g * H
        plt = _plt()
        fig, axs = plt.subplots(1, 3, figsize=(13, 3.8))
        xs = np.linspace(0.0, a, 200)
        for frac, c in zip((0.05, 0.25, 0.5), ("C0", "C1", "C2")):
            row = np.abs(r["y"] - frac * H) < 0.5 * l0
            yr = float(np.mean(r["y"][row]))
            axs[0].plot(xs / a, onset.pressure(xs, np.full_like(xs, yr)) / rho_g_H, "-", color=c, lw=1,
                        label=f"exact, y = {yr / H:.2f} H")
            axs[0].plot(r["x"][row] / a, r["pressure"][row] / rho_g_H, "o", ms=3, mfc="none", color=c,
                        label="mpsflow" if frac == 0.05 else None)
        axs[0].set_xlabel("x / a")
        axs[0].set_ylabel("p / (ρ g H)")
        axs[0].legend(fontsize=7)
        ys = np.linspace(0.002, H, 300)
        for depth, c in ((0.5, "C0"), (2.5, "C1"), (6.5, "C2")):
            col = np.abs(r["x"] - (a - depth * l0)) < 0.25 * l0
            xc = a - depth * l0
            axs[1].plot(onset.acceleration(np.full_like(ys, xc), ys)[0], ys / H, "-", color=c, lw=1,
                        label=f"exact, x = a − {depth:g} l0")
            axs[1].plot(r["accel"][0, col], r["y"][col] / H, "o", ms=3, mfc="none", color=c,
                        label="mpsflow" if depth == 0.5 else None)
        axs[1].set_xlim(-1, 30)
        axs[1].set_xlabel("horizontal acceleration [m/s²]")
        axs[1].set_ylabel("y / H")
        axs[1].legend(fontsize=7)
        divs = s["divisions"]
        axs[2].loglog(divs, errs, "o-", label="pressure RMS ÷ ρ g H")
        axs[2].loglog(divs, [mean_error(q, 0) for q in runs], "s-", label="mean a_x")
        axs[2].loglog(divs, [mean_error(q, 1) for q in runs], "^-", label="mean a_y")
        d3 = s["divisions_3d"]
        axs[2].loglog(d3, [q["error"] for q in runs3], "o--", color="C0", mfc="none", label="3D (a = H): pressure")
        axs[2].loglog(d3, [mean_error(q, 0) for q in runs3], "s--", color="C1", mfc="none", label="3D: mean a_x")
        plain_log_ticks(axs[2], sorted(set(divs) | set(d3)))
        axs[2].set_xlabel("a / l0")
        axs[2].set_ylabel("relative error")
        axs[2].legend(fontsize=7)
        fig.suptitle(f"collapse onset, t = {r['t'] * 1e3:.1f} ms, 2D column a = {a} m, H = 2a "
                     f"(figures left and middle: l0 = a/{divs[len(divs) // 2]:g})", fontsize=9)
        fig.tight_layout()
        return {"title": "Collapse onset: the column's pressure and acceleration at t = 0+ against potential flow",
                "settings": {"case": "cases/dambreak_2d.toml", "a": a, "divisions": divs, "t": s["t"],
                             "t_later": s["t_later"], "case_3d": "cases/dambreak_3d.toml", "a_3d": a3,
                             "divisions_3d": d3, "t_3d": s["t_3d"]},
                "metrics": metrics, "figures": [self.figure(fig, "collapse_onset.png")],
                "details": {"mean_acceleration_exact": [float(v) for v in runs[0]["mean_exact"]],
                            "mean_acceleration": {f"a/{n:g}": [float(v) for v in q["mean"]]
                                                  for n, q in zip(divs, runs)},
                            "mean_acceleration_later": {f"a/{n:g}": [float(v) for v in q["mean_later"]]
                                                        for n, q in zip(divs, runs)}},
                "notes": f"The first {s['t'] * 1e3:g} ms of the 2D dam break (the particles have moved g t²/2 = "
                         f"{0.5 * 9.81 * s['t'] ** 2 / (a / max(divs)):.2g} l0 at a/{max(divs):g}): "
                         "the pressure of the PPE (eq. 13, with its wall and free-surface conditions) and the "
                         "acceleration of eq. (14) against the exact t = 0+ solution of the released column "
                         "(p harmonic, p = 0 on the top and the free face, no flux through wall and floor; "
                         "series in docs/method.md). The acceleration is the last step's velocity change ÷ dt. "
                         "The mean acceleration is the wall's push and the floor's support over the column's "
                         "mass. 3D: cases/dambreak_3d.toml, whose block (a = H = 0.45 m) spans the tank's width, so that "
                         f"its start is the same problem, at t = {s['t_3d'] * 1e3:g} ms. This checks the start of the collapse, where the dam break's lead over "
                         "Martin & Moyce begins (dambreak_2d). Reported without a verdict: the mean "
                         f"x-acceleration at t = {s['t_later'] * 1e3:g} ms, when the exact value has hardly changed "
                         "(the fluid has moved a fraction of a spacing) but the simulated one falls, the more the finer l0: the PPE's divergence "
                         "source (ρ/Δt) ∇·V* acts on the discrete divergence's error at the walls and the free "
                         "face (docs/method.md)."}

    def dambreak_2d(self) -> dict:
        from .plot import _plt
        from .validation import (FRONT_RMS_TOLERANCE, koshizuka_oka, martin_moyce, residual_height_reference,
                                 rms_relative_error)

        s = self.settings["dambreak_2d"]
        a = 0.15
        T, Z, H = self.dambreak("dambreak_2d", a, s["divisions"], s["T_end"])
        mm = martin_moyce(3.0)
        ko = koshizuka_oka(3.0)
        t_h, h_ref = residual_height_reference()
        tn = T / math.sqrt(2.0)  # t sqrt(g/a)
        keep = (t_h <= tn[-1]) & (t_h > 0)
        front = T <= 3.0 + 1e-9
        metrics = [metric(f"front RMS relative error vs Martin & Moyce a = {w:g} in (T ≤ 3)",
                          rms_relative_error(T[front], Z[front], t, z), "", FRONT_RMS_TOLERANCE,
                          reference="martin_moyce_1952_surge_front_pysph.csv") for w, (t, z) in mm.items()]
        metrics.append(metric("front RMS relative error vs Koshizuka & Oka (T ≤ 3)",
                              rms_relative_error(T[front], Z[front], *ko), "", FRONT_RMS_TOLERANCE,
                              reference="koshizuka_oka_1996_surge_front_pysph.csv"))
        metrics.append(metric(f"residual column height RMS relative error (t √(g/a) ≤ {t_h[keep].max():g})",
                              rms_relative_error(tn, H, t_h[keep], h_ref[keep]), "", 0.10,
                              reference="martin_moyce_front_and_height_jaxsph.csv (height)"))
        plt = _plt()
        fig, axs = plt.subplots(1, 3, figsize=(13, 3.8))
        axs[0].plot(T[front], Z[front], "k-", lw=1.2, label=f"mpsflow, l0 = a/{s['divisions']}")
        for (w, (t, z)), mk in zip(mm.items(), ("o", "s")):
            axs[0].plot(t, z, mk, mfc="none", label=f"Martin & Moyce a = {w:g} in")
        axs[0].plot(*ko, "^", mfc="none", label="Koshizuka & Oka")
        axs[0].set_xlabel("T = t √(2g/a)")
        axs[0].set_ylabel("Z = x_front / a")
        axs[0].legend(fontsize=7)
        axs[1].plot(tn, H, "k-", lw=1.2, label="mpsflow")
        axs[1].plot(t_h, h_ref, "o", mfc="none", label="Martin & Moyce (jax-sph digitisation)")
        axs[1].set_xlabel("t √(g/a)")
        axs[1].set_ylabel("h(back wall) / 2a")
        axs[1].legend(fontsize=7)
        for (w, (t, z)), mk in zip(mm.items(), ("o", "s")):
            axs[2].plot(t, (np.interp(t, T, Z) - z) / z * 100, mk + "-", mfc="none", label=f"vs M&M {w:g} in")
        axs[2].plot(ko[0], (np.interp(ko[0], T, Z) - ko[1]) / ko[1] * 100, "^-", mfc="none", label="vs K&O")
        axs[2].plot(t_h[keep] * math.sqrt(2), (np.interp(t_h[keep], tn, H) - h_ref[keep]) / h_ref[keep] * 100,
                    "d-", mfc="none", label="height vs M&M")
        axs[2].axhline(0, color="k", lw=0.6)
        axs[2].set_xlabel("T = t √(2g/a)")
        axs[2].set_ylabel("relative error [%]")
        axs[2].legend(fontsize=7)
        fig.suptitle(f"2D dam break, a = {a} m, height 2a, l0 = a/{s['divisions']}", fontsize=9)
        fig.tight_layout()
        return {"title": "2D dam break: surge front and residual column (Martin & Moyce 1952, Koshizuka & Oka 1996)",
                "settings": {"case": "cases/dambreak_2d.toml", "a": a, "l0": a / s["divisions"], "T_end": s["T_end"]},
                "metrics": metrics, "figures": [self.figure(fig, "dambreak_2d.png")],
                "notes": "Front: the farthest fluid particle within 4 l0 of the floor, + l0/2. Column height: "
                         "the level gauge l0/2 from the back wall. The height file's time axis is taken as "
                         "t √(g/a): its front points, in the same file, coincide with the pysph Martin & Moyce "
                         f"set when T = √2 t_nd. Tolerance {FRONT_RMS_TOLERANCE:.0%} (issue 2's target for the front)."}

    def ritter(self) -> dict:
        from .plot import _plt
        from .probes import Probes
        from .refdata import load
        from .run import check_stability, make_simulation
        from .validation import ritter_depth, ritter_position_of_depth, surge_front

        s = self.settings["ritter"]
        case = self.case("ritter_2d", spacing=s["spacing"])
        l0, dt = case.l0, case.time["dt"]
        h0 = case.fluid[0]["max"][1]
        g = float(np.linalg.norm(case.physics["gravity"]))
        c0 = math.sqrt(g * h0)
        lo, hi = case.tank["inner_min"][0], case.tank["inner_max"][0]
        L = -lo
        sim = make_simulation(case, self.device, self.precision)
        probes = Probes(case, sim.params.consts.n0)
        xs = np.arange(lo + 0.5 * l0, hi, 0.5 * l0)
        rows, profiles = [], []
        for t in s["times"]:
            while sim.time < t - 0.5 * dt:
                check_stability(sim, sim.step())
            p = sim.fetch()
            h = probes.levels_at(p, [np.array([x]) for x in xs], [l0] * len(xs), dry=0.0)
            fan = (xs >= -c0 * t) & (xs <= c0 * t)
            front = surge_front(p, 2, 0.0, l0)
            x_l0 = ritter_position_of_depth(l0, t, h0, g)
            rows.append({"t": t, "t_nd": t * math.sqrt(g / h0),
                         "profile_rms_over_h0": float(np.sqrt(np.mean((h[fan] - ritter_depth(xs[fan], t, h0, g)) ** 2)) / h0),
                         "dam_depth": float(np.interp(0.0, xs, h)), "front": front, "ritter_front_h_l0": x_l0,
                         "ritter_front_ideal": 2 * c0 * t})
            profiles.append((t, h))
        data = load("ritter1892_dry_dambreak_checkpoints")
        m = np.isclose(data["h0_m"], h0) & np.isin(np.round(data["t_s"], 6), np.round(s["times"], 6))
        checkpoints = [{"t": float(t), "location": str(loc), "x": float(x), "h_ritter": float(hr),
                        "h_mpsflow": float(np.interp(x, xs, dict(profiles)[float(t)]))}
                       for t, loc, x, hr in zip(data["t_s"][m], data["location"][m], data["x_m"][m], data["h_m"][m])
                       if "front" not in str(loc)]
        prof = np.mean([r["profile_rms_over_h0"] for r in rows])
        dam = np.mean([abs(r["dam_depth"] - 4 * h0 / 9) / (4 * h0 / 9) for r in rows])
        fr = np.mean([abs(r["front"] - r["ritter_front_h_l0"]) / r["ritter_front_h_l0"] for r in rows])
        ideal = np.mean([r["front"] / r["ritter_front_ideal"] for r in rows])
        metrics = [
            metric("depth profile RMS error / h0 over the fan −c0 t ≤ x ≤ c0 t (mean over the window)", prof, "", 0.05,
                   reference="Ritter (1892)"),
            metric("dam-site depth relative error vs 4 h0 / 9 (mean over the window)", dam, "", 0.10,
                   reference="Ritter (1892)"),
            metric("front relative error vs Ritter's x where h = l0 (mean over the window)", fr, "", 0.10,
                   reference="Ritter (1892)"),
            metric("front / ideal front 2 c0 t (mean over the window)", ideal, ""),
        ]
        if checkpoints:
            metrics.append(metric("largest |h − h_Ritter| / h0 at the data file's check points",
                                  max(abs(c["h_mpsflow"] - c["h_ritter"]) for c in checkpoints) / h0, "", 0.10,
                                  reference="ritter1892_dry_dambreak_checkpoints.csv"))
        plt = _plt()
        fig, axs = plt.subplots(1, 3, figsize=(13, 3.8))
        for (t, h), col in zip(profiles, plt.cm.viridis(np.linspace(0, 0.9, len(profiles)))):
            axs[0].plot(xs, h, "-", color=col, lw=1, label=f"t = {t:g} s")
            axs[0].plot(xs, ritter_depth(xs, t, h0, g), "--", color=col, lw=0.8)
            axs[2].plot(xs, (h - ritter_depth(xs, t, h0, g)) / h0 * 100, "-", color=col, lw=0.8, label=f"t = {t:g} s")
        for c in checkpoints:
            axs[0].plot(c["x"], c["h_ritter"], "kx", ms=5)
        axs[0].set_xlabel("x [m] (dam at 0)")
        axs[0].set_ylabel("depth h [m]")
        axs[0].set_title("mpsflow (solid), Ritter (dashed), data check points (x)", fontsize=8)
        axs[0].legend(fontsize=7)
        ts = np.array([r["t"] for r in rows])
        axs[1].plot(ts, [r["front"] for r in rows], "ko-", label="mpsflow front")
        axs[1].plot(ts, [r["ritter_front_h_l0"] for r in rows], "b--", label="Ritter: where h = l0")
        axs[1].plot(ts, [r["ritter_front_ideal"] for r in rows], "r:", label="Ritter: 2 c0 t (h → 0)")
        axs[1].set_xlabel("t [s]")
        axs[1].set_ylabel("front x [m]")
        axs[1].legend(fontsize=7)
        axs[2].axhline(0, color="k", lw=0.6)
        axs[2].set_xlim(-c0 * ts[-1] * 1.3, 2 * c0 * ts[-1])
        axs[2].set_xlabel("x [m]")
        axs[2].set_ylabel("(h − h_Ritter) / h0 [%]")
        fig.suptitle(f"Ritter dry-bed dam break, h0 = {h0:g} m, l0 = {l0:g} m", fontsize=9)
        fig.tight_layout()
        return {"title": "Ritter's dry-bed dam break (1892): depth profile, dam-site depth, front",
                "settings": {"case": "cases/ritter_2d.toml", "l0": l0, "dt": dt, "h0": h0, "reservoir_length": L,
                             "window_s": [s["times"][0], s["times"][-1]]},
                "metrics": metrics, "figures": [self.figure(fig, "ritter.png")],
                "details": {"times": rows, "checkpoints": checkpoints},
                "notes": (f"Comparison window {s['times'][0]:g} s ≤ t ≤ {s['times'][-1]:g} s, i.e. "
                          f"{s['times'][0] * math.sqrt(g / h0):.1f} ≤ t √(g/h0) ≤ {s['times'][-1] * math.sqrt(g / h0):.1f}: "
                          "Ritter's shallow-water solution assumes hydrostatic pressure, which holds only after the "
                          "first vertical collapse of the column (a few √(h0/g)); and it holds while the rarefaction, "
                          f"reflected from the back wall at L / c0 = {L / c0:.2f} s, has not come back. Ritter's front "
                          "2 c0 t is the tip of a layer of vanishing depth; a particle layer is at least one l0 deep, "
                          "so the front is compared with Ritter's position of depth l0, x = t (2 c0 − 3 √(g l0)), "
                          "which tends to 2 c0 t as l0 → 0.")}

    def convergence(self) -> dict:
        from .plot import _plt
        from .run import Unstable
        from .validation import martin_moyce, rms_relative_error, self_convergence

        s = self.settings["convergence"]
        plt = _plt()
        fig, axs = plt.subplots(1, 3, figsize=(13, 3.8))
        metrics, runs = [], {}
        mm = martin_moyce(3.0)
        unstable = []
        for key, name, a, T_end, ax in (("2d", "dambreak_2d", 0.15, s["T_end_2d"], axs[0]),
                                        ("3d", "dambreak_3d", 0.45, s["T_end_3d"], axs[1])):
            divs = s[f"divisions_{key}"]
            K = key.upper()
            try:
                hist = [self.dambreak(name, a, n, T_end, dt_power=2)[:2] for n in divs]
            except Unstable as e:  # this dimension fails; the other is still measured
                unstable.append(f"{K}: {e}")
                metrics.append(metric(f"{K} front: every spacing ran to the end", 0.0, "", 1.0, ">="))
                ax.set_title(f"{K} {name}: a run went unstable (see the notes)", fontsize=8)
                continue
            ratio = divs[1] / divs[0]
            Tg = np.linspace(0.2, T_end, 60)
            # the front is the farthest particle + l0/2: known to about one spacing
            sc = self_convergence(Tg, hist, ratio, resolution=1.0 / divs[0])
            runs[key] = (divs, a, sc)
            for n, (T, Z) in zip(divs, hist):
                m = T <= T_end + 1e-9
                ax.plot(T[m], Z[m], lw=1, label=f"l0 = a/{n:g}")
            if key == "2d":
                for (w, (t, z)), mk in zip(mm.items(), ("o", "s")):
                    ax.plot(t, z, mk, mfc="none", color="k", label=f"Martin & Moyce {w:g} in")
                data_err = [rms_relative_error(T, Z, *mm[1.125]) for T, Z in hist]
                for n, e in zip(divs, data_err):
                    metrics.append(metric(f"2D front RMS relative error vs Martin & Moyce 1.125 in, l0 = a/{n:g}", e, ""))
                metrics.append(metric("2D front: the error vs Martin & Moyce falls with l0 (1 = yes; not judged: "
                                      "the data's time origin is not documented)",
                                      float(data_err[0] > data_err[1] > data_err[2]), ""))
            ax.set_xlabel("T = t √(2g/a)")
            ax.set_ylabel("Z = x_front / a")
            ax.set_title(f"{K} dam break, a = {a} m ({name})", fontsize=8)
            ax.legend(fontsize=7)
            d = sc["differences"]
            lab = [f"a/{n:g}" for n in divs]
            metrics.append(metric(f"{K} front: RMS |Z({lab[0]}) − Z({lab[1]})| ÷ (l0/a at {lab[0]}) "
                                  "(the spacings are far enough apart to show the front's change: ≥ 1)",
                                  d[0] * divs[0], "", 1.0, ">=", reference="the front's resolution"))
            metrics.append(metric(f"{K} front: observed order of convergence", sc["observed_order"], "", 0.0, ">",
                                  reference="log(d01 / d12) / log r"))
            errs = sc["errors"] or [float("nan")] * 3
            for n, e in zip(divs, errs):
                metrics.append(metric(f"{K} front: RMS |Z(a/{n:g}) − Z_Richardson| (÷ a)", e, ""))
            metrics.append(metric(f"{K} front: the error against the Richardson estimate falls with l0 (1 = yes)",
                                  float(sc["errors"] is not None and errs[0] > errs[1] > errs[2]), "", 1.0, ">=",
                                  reference="Richardson estimate from the three runs"))
        for key, (divs, a, sc) in runs.items():
            axs[2].loglog(divs[1:], sc["differences"], "o-", label=f"{key.upper()} front, order {sc['observed_order']:.2f}")
        if runs:
            plain_log_ticks(axs[2], sorted({n for divs, _, _ in runs.values() for n in divs[1:]}))
        axs[2].set_xlabel("a / l0 of the finer spacing of each pair")
        axs[2].set_ylabel("RMS ΔZ between successive spacings")
        if runs:
            axs[2].legend(fontsize=7)
        fig.suptitle("convergence with l0: the dam-break front at three spacings, 2D and 3D", fontsize=9)
        fig.tight_layout()
        return {"title": "Convergence with the particle spacing (2D and 3D dam-break fronts)",
                "settings": {"divisions_2d": s["divisions_2d"], "divisions_3d": s["divisions_3d"],
                             "T_end_2d": s["T_end_2d"], "T_end_3d": s["T_end_3d"], "dt": "the case's dt × (l0 / l0_case)^2 "
                             "where that is smaller than its dt × l0 / l0_case"},
                "metrics": metrics, "figures": [self.figure(fig, "convergence.png")],
                "notes": "No exact solution exists for the collapsing column. Three spacings a factor r = 2 apart; "
                         "d01, d12 are the RMS differences of the front Z(T) between successive spacings (0.2 ≤ T ≤ "
                         "T_end), the observed order p = log(d01 / d12) / log r, and for p > 0 the Richardson "
                         "estimate Z_R = Z_fine + (Z_fine − Z_mid) / (r^p − 1) is the reference each run's error is "
                         "measured against (docs/method.md, \"Convergence with the spacing\"). The check passes when "
                         "that error falls with l0 and the spacings are far enough apart that d01 exceeds the "
                         "front's resolution (one coarse spacing: the front is the farthest particle + l0/2). The "
                         "time step shrinks like l0² below the case's spacing (the paper's symmetric gradient's "
                         "stable step does, docs/method.md). 3D: cases/dambreak_3d.toml (a 0.45 m cube of water "
                         "across the full tank width, height = width). The 2D front's error against the "
                         "experiment is listed per spacing (not judged here: its lead is the dam-break check's)."
                         + "".join(f" UNSTABLE — {u}" for u in unstable)}

    def bend(self) -> dict:
        from .plot import _read_csv, plot_maxima_comparison, plot_run, probe_maxima
        from .run import run_case

        s = self.settings["bend"]
        metrics, figs, details, dirs = [], [], {}, []
        for depth, l0 in s["depths"].items():
            tag = f"h{depth.replace('0.', '0')}"
            case = self.case(f"bend/{tag}", spacing=l0,
                             overrides=[f"bend.profile_times={list(map(float, s['profile_times']))!r}",
                                        "time.output_interval=0.5"])
            out = self.out / "runs" / f"bend_{tag}"
            summary = run_case(case, out, end_time=s["end_time"], device=self.device, precision=self.precision,
                               progress=False, overwrite=True, log=lambda *a: None)
            dirs.append(out)
            made = plot_run(out, self.figdir / f"bend_{tag}")
            figs += [f"figures/bend_{tag}/{p.name}" for p in made if p.suffix == ".png"]
            fluid = summary["particles"]["fluid"]
            b = case.bend
            head, rows = _read_csv(out / "centreline_profiles.csv")
            peaks = {}
            bend_wall = b["reservoir_length"] + b["reach1"] + b["channel_width"]  # s of the wall hit head-on
            for k in range(3, len(head)):
                col = rows[:, k]
                chan = (rows[:, 0] > b["reservoir_length"] + 0.5) & np.isfinite(col)
                near = chan & (rows[:, 0] >= bend_wall - 1.5 - b["channel_width"]) & (rows[:, 0] <= bend_wall + 0.5)
                if chan.any():
                    tp = float(head[k][3:])
                    i = np.argmax(np.where(near, col, -np.inf)) if near.any() else 0
                    wet = np.where(chan & (col > b["channel_bottom"] + 0.5 * case.l0))[0]
                    peaks[tp] = {"highest_at_s": float(rows[i, 0]) if near.any() else float("nan"),
                                 "highest_level": float(col[i]) if near.any() else float("nan"),
                                 "front_s": float(rows[wet[-1], 0]) if len(wet) else float("nan"),
                                 "paper": PAPER_BEND.get(tp, "")}
            hp, pr = _read_csv(out / "probes.csv")
            a1 = pr[:, hp.index("A1")] if "A1" in hp else None
            wet_a = np.where(a1 > 0.5 * case.physics["density"] * 9.81 * case.l0)[0] if a1 is not None else []
            arrival = float(pr[wet_a[0], 0]) if len(wet_a) else float("nan")
            metrics.append(metric(f"{depth} m: fluid particles lost / fluid", summary["lost_particles"] / fluid, "", 0.01,
                                  reference="mass conservation"))
            metrics.append(metric(f"{depth} m: time the front reaches the bend wall (probe A1 wet)", arrival, "s",
                                  reference="paper: the front passes the bend at 3 s"))
            for tp, pk in peaks.items():
                metrics.append(metric(f"{depth} m, t = {tp:g} s: highest level within 1.5 m of the bend (s = "
                                      f"{bend_wall - 1.5 - b['channel_width']:.2f}-{bend_wall + 0.5:.2f} m) is at s",
                                      pk["highest_at_s"], "m", reference="paper: " + pk["paper"]))
                metrics.append(metric(f"{depth} m, t = {tp:g} s: front (last wet station) at s", pk["front_s"], "m"))
            details[depth] = {"l0": case.l0, "particles": summary["particles"], "wall_time_s": summary["wall_time_s"],
                              "us_per_particle_step": summary["us_per_particle_step"],
                              "ppe_iterations_mean": summary["ppe_iterations_mean"], "profiles": peaks,
                              "probe_maxima": probe_maxima(out)}
        if len(dirs) > 1:
            png = self.figdir / "bend_probe_maxima.png"
            details["maxima_table"] = plot_maxima_comparison(dirs, png)
            figs.append("figures/bend_probe_maxima.png")
            depths = list(s["depths"])
            mx = [details[d]["probe_maxima"] for d in depths]
            wet = [n for n in mx[-1] if not n.startswith("h_") and mx[-1][n] > 0]
            rising = [n for n in wet if all(m2[n] >= m1[n] for m1, m2 in zip(mx, mx[1:]))]
            metrics.append(metric("share of wet wall probes whose maximum grows with the depth", len(rising) / max(len(wet), 1),
                                  "", 1.0, compare=">=", reference="paper Fig. 7: higher level, higher pressure"))
        return {"title": "The 90° bend (docs/bend/README.md) at coarse spacing: centreline profiles, front, probe maxima",
                "settings": {"depths_l0": s["depths"], "end_time": s["end_time"], "profile_times": s["profile_times"]},
                "metrics": metrics, "figures": figs, "details": details,
                "notes": "Coarse spacing: compare shapes and times, not decimals. The paper's readings (docs/bend/README.md) "
                         "are listed beside the measured positions; no experimental bend data is public "
                         "(shared/data/README.md), so only mass conservation and the growth of the pressure "
                         "maxima with depth carry a tolerance."}

    CHECKS = ("hydrostatic_2d", "hydrostatic_3d", "collapse_onset", "dambreak_2d", "ritter", "convergence", "bend")

    def check_function(self, name: str):
        """The method that runs check ``name`` (one of CHECKS) and returns its record."""
        return {"hydrostatic_2d": lambda: self.hydrostatic(2), "hydrostatic_3d": lambda: self.hydrostatic(3),
                "collapse_onset": self.collapse_onset, "dambreak_2d": self.dambreak_2d, "ritter": self.ritter,
                "convergence": self.convergence, "bend": self.bend}[name]

    def run_check(self, name: str) -> dict:
        fn = self.check_function(name)
        from .run import Unstable

        t0 = time.perf_counter()
        try:
            rec = fn()
        except Unstable as e:  # the check fails; the suite goes on
            rec = {"title": f"{name}: a run went unstable", "settings": {}, "figures": [],
                   "metrics": [metric("runs finished without going unstable", 0.0, "", 1.0, ">=")],
                   "notes": f"unstable: {e}"}
            self.log(f"  {name}: unstable: {e}")
        rec = {"name": name, **rec, "runtime_s": time.perf_counter() - t0}
        verdicts = [m["passed"] for m in rec["metrics"] if m["passed"] is not None]
        rec["passed"] = all(verdicts) if verdicts else None
        self.records.append(rec)
        return rec


def report_dict(suite: Suite, started: str, wall: float, complete: bool, threads: int) -> dict:
    from .run import machine_info

    recs = suite.records
    return {"mpsflow": __version__, "commit": git_commit(), "mode": suite.mode, "started": started, "wall_time_s": wall,
            "complete": complete, "threads": threads, "device": suite.device, "precision": suite.precision,
            "machine": machine_info(), "settings": suite.settings,
            "passed": sum(r["passed"] is True for r in recs), "failed": sum(r["passed"] is False for r in recs),
            "checks": recs}


def _fmt(v) -> str:
    if v is None:
        return "—"
    if isinstance(v, float):
        if not math.isfinite(v):
            return "n/a"
        return f"{v:.4g}"
    return html.escape(str(v))


def report_html(rep: dict) -> str:
    """The report as one HTML page (figures referenced beside it, under figures/)."""
    e = html.escape
    verdict = {True: '<b class="ok">pass</b>', False: '<b class="bad">FAIL</b>', None: "reported"}
    m = rep["machine"]
    out = [
        "<!DOCTYPE html><html><head><meta charset='utf-8'><title>mpsflow validation report</title><style>",
        "body{font-family:sans-serif;max-width:1250px;margin:auto;padding:1em;color:#222}"
        "table{border-collapse:collapse;margin:.5em 0}td,th{border:1px solid #bbb;padding:3px 7px;font-size:13px}"
        "th{background:#eee}.ok{color:#080}.bad{color:#b00}img{max-width:100%;border:1px solid #ddd;margin:4px 0}"
        "p.note{font-size:13px;color:#444}code{background:#f4f4f4}",
        "</style></head><body>",
        f"<h1>mpsflow validation report ({e(rep['mode'])})</h1>",
        f"<p>mpsflow {e(rep['mpsflow'])} (commit {e(str(rep.get('commit')))}), started {e(rep['started'])}, {rep['wall_time_s']:.0f} s wall time"
        f"{'' if rep['complete'] else ' — <b>incomplete</b>'}; device {e(str(rep.get('device')))} "
        f"({e(str(rep.get('precision')))}), {rep['threads']} threads on {e(str(m['cpu']))} "
        f"({m['cpus']} CPUs), Python {e(m['python'])}, NumPy {e(m['numpy'])}, Numba {e(m['numba'])}, {e(m['platform'])}.</p>",
        f"<p>{rep['passed']} checks passed, {rep['failed']} failed. Every number below comes from the runs of this "
        "report; tolerances are fixed in <code>mpsflow/validate.py</code>.</p>",
        "<table><tr><th>check</th><th>verdict</th><th>run time [s]</th><th>what failed</th></tr>",
    ]
    for r in rep["checks"]:
        failed = "; ".join(f"{mt['name']} = {_fmt(mt['value'])} {mt['unit']} (tolerance {mt['compare']} "
                           f"{_fmt(mt['tolerance'])})" for mt in r["metrics"] if mt["passed"] is False)
        out.append(f"<tr><td><a href='#{e(r['name'])}'>{e(r['title'])}</a></td><td>{verdict[r['passed']]}</td>"
                   f"<td>{r['runtime_s']:.1f}</td><td>{e(failed)}</td></tr>")
    out.append("</table>")
    for r in rep["checks"]:
        out.append(f"<h2 id='{e(r['name'])}'>{e(r['title'])} — {verdict[r['passed']]}</h2>")
        out.append(f"<p class='note'>{e(r['notes'])}</p>")
        out.append("<p class='note'>settings: " + e(json.dumps(r["settings"])) + f"; run time {r['runtime_s']:.1f} s</p>")
        out.append("<table><tr><th>quantity</th><th>value</th><th>tolerance</th><th>verdict</th><th>reference</th></tr>")
        for mt in r["metrics"]:
            tol = "—" if mt["tolerance"] is None else f"{mt['compare']} {_fmt(mt['tolerance'])}"
            out.append(f"<tr><td>{e(mt['name'])}</td><td>{_fmt(mt['value'])} {e(mt['unit'])}</td><td>{e(tol)}</td>"
                       f"<td>{verdict[mt['passed']]}</td><td>{e(mt['reference'])}</td></tr>")
        out.append("</table>")
        det = r.get("details", {})
        if r["name"] == "ritter" and det.get("checkpoints"):
            out.append("<table><tr><th>t [s]</th><th>check point</th><th>x [m]</th><th>h Ritter [m]</th><th>h mpsflow [m]</th></tr>")
            for c in det["checkpoints"]:
                out.append(f"<tr><td>{c['t']:g}</td><td>{e(c['location'])}</td><td>{c['x']:.4g}</td>"
                           f"<td>{c['h_ritter']:.4g}</td><td>{c['h_mpsflow']:.4g}</td></tr>")
            out.append("</table>")
        if r["name"] == "bend" and "maxima_table" in det:
            out.append("<p>Probe maxima [Pa] for the three depths (paper Fig. 7):</p><pre>" + e(det["maxima_table"]) + "</pre>")
        for f in r["figures"]:
            out.append(f"<div><img src='{e(f)}' alt='{e(f)}'></div>")
    out.append("</body></html>")
    return "\n".join(out)


def report_markdown(rep: dict) -> str:
    """The report's numbers as Markdown (``report.md``), for reading on a forge."""
    v = {True: "pass", False: "**FAIL**", None: "reported"}
    m = rep["machine"]
    lines = [f"# mpsflow validation report ({rep['mode']})", "",
             f"mpsflow {rep['mpsflow']} (commit {rep.get('commit')}), {rep['started']}, {rep['wall_time_s']:.0f} s on {rep['threads']} threads "
             f"({m['cpu']}); {rep['passed']} checks passed, {rep['failed']} failed. Generated by "
             f"`mpsflow validate --{rep['mode']}`; figures and the full page: `report.html`.", ""]
    for r in rep["checks"]:
        lines += [f"## {r['title']} — {v[r['passed']]} ({r['runtime_s']:.0f} s)", "",
                  "| quantity | value | tolerance | verdict |", "|---|---|---|---|"]
        for mt in r["metrics"]:
            tol = "" if mt["tolerance"] is None else f"{mt['compare']} {_fmt(mt['tolerance'])}"
            lines.append(f"| {mt['name']} | {_fmt(mt['value'])} {mt['unit']} | {tol} | {v[mt['passed']]} |")
        lines += ["", r["notes"], ""]
        lines += [f"![{f}]({f})" for f in r["figures"] if f.endswith(".png")] + [""]
    return "\n".join(lines)


def run_validate(args) -> int:
    import numba

    from .run import RunError, prepare_out_dir

    from .cli import check_threads
    from .config import CaseError

    mode = "full" if args.full else "quick"
    try:
        check_threads(args.threads)
    except CaseError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if args.threads:
        numba.set_num_threads(int(args.threads))
        from .threads import fix as fix_threads

        fix_threads()
    names = Suite.CHECKS
    if args.only:
        names = tuple(n.strip() for n in args.only.split(",") if n.strip())
        bad = [n for n in names if n not in Suite.CHECKS]
        if bad:
            print(f"error: --only: unknown check(s) {', '.join(bad)}; the checks are {', '.join(Suite.CHECKS)}",
                  file=sys.stderr)
            return 2
    from .backends import make_backend

    try:
        device = make_backend(args.device, args.precision).name  # fails here, before anything is written
    except (RuntimeError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    out = Path(args.out)
    try:
        _cases_dir()  # where it runs is checked before the report folder is touched
    except FileNotFoundError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    try:
        prepare_out_dir(out, args.overwrite, kind="validate")
    except RunError as e:
        print(f"error: {e}", file=sys.stderr)
        return 3
    suite = Suite(out, mode, log=lambda msg: print(msg, file=sys.stderr), device=device, precision=args.precision)
    started = datetime.now(timezone.utc).isoformat(timespec="seconds")
    t0 = time.perf_counter()
    print(f"mpsflow validate --{mode} ({MODE_TIME[mode]}) on {device} ({args.precision}): "
          f"{', '.join(names)} -> {out}", file=sys.stderr)

    def write(complete):
        rep = report_dict(suite, started, time.perf_counter() - t0, complete, numba.get_num_threads())
        atomic_write(out / "report.json", json.dumps(rep, indent=1, default=float) + "\n")
        atomic_write(out / "report.html", report_html(rep))
        atomic_write(out / "report.md", report_markdown(rep))
        return rep

    for name in names:
        print(f"  {name} ...", file=sys.stderr, flush=True)
        rec = suite.run_check(name)
        print(f"  {name}: {'pass' if rec['passed'] else 'FAIL' if rec['passed'] is False else 'reported'} "
              f"({rec['runtime_s']:.0f} s)", file=sys.stderr, flush=True)
        write(False)
    rep = write(True)
    print(f"{rep['passed']} passed, {rep['failed']} failed in {rep['wall_time_s']:.0f} s; report: {out / 'report.html'}")
    for r in rep["checks"]:
        for mt in r["metrics"]:
            mark = {True: "pass", False: "FAIL", None: "    "}[mt["passed"]]
            tol = "" if mt["tolerance"] is None else f" (tol {mt['compare']} {mt['tolerance']:g})"
            print(f"  [{mark}] {r['name']}: {mt['name']} = {_fmt(mt['value'])} {mt['unit']}{tol}")
    return 0 if rep["failed"] == 0 else 1


def add_arguments(ap) -> None:
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--quick", action="store_true", help=f"the quick suite (default; {MODE_TIME['quick']})")
    g.add_argument("--full", action="store_true", help=f"the full suite: finer spacings, the bend at three depths "
                                                       f"to 8 s ({MODE_TIME['full']})")
    ap.add_argument("--out", required=True, help="report folder (new or empty unless --overwrite)")
    ap.add_argument("--only", metavar="NAMES", help="comma-separated subset of: " + ", ".join(Suite.CHECKS))
    ap.add_argument("--threads", type=int, help="CPU threads (default: all cores)")
    ap.add_argument("--device", default="cpu", choices=("cpu", "cuda", "auto"), help="where to compute (default cpu)")
    ap.add_argument("--precision", default="float64", choices=("float64", "float32"),
                    help="floating point precision (float32: CUDA only)")
    ap.add_argument("--overwrite", action="store_true", help="replace an existing report folder")
