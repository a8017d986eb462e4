"""The ``collapse_onset`` check (docs/validation/README.md): its runs, metrics with tolerances, figure and note."""

from __future__ import annotations

import math

import numpy as np

from ..metrics import metric, plain_log_ticks


def collapse_onset(suite) -> dict:
    from ...plot import _plt
    from ...runner import check_stability
    from ..analysis import column_onset_run

    s = suite.settings["collapse_onset"]
    a = 0.15
    runs = [column_onset_run(suite.case("dambreak_2d", spacing=a / n), s["t"], s["t_later"], check=check_stability,
                             device=suite.device, precision=suite.precision) for n in s["divisions"]]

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
    # the push after the start (docs/method.md, "The push after the start"): this report's scheme, the
    # the report's own settings judged at the target's spacings; the paper's scheme beside them, reported
    own = ("the paper's scheme" if suite.scheme == "paper" and not suite.method else
           "this report's settings (" + ", ".join(([f"method.scheme = {suite.scheme!r}"] if suite.scheme != "paper"
                                                   else []) + list(suite.method)) + ")")
    for n in s["push_divisions"]:
        beside = [] if suite.scheme == "paper" else [("method.scheme = 'paper'", ['method.scheme="paper"'], None)]
        for label, ov, tol in [(own, [], 0.02)] + beside:
            q = column_onset_run(suite.case("dambreak_2d", spacing=a / n, overrides=ov), s["t"], s["t_later"],
                                 check=check_stability, device=suite.device, precision=suite.precision)
            rel = q["mean_later"][0] / q["mean_exact"][0] - 1.0
            if tol is None:
                metrics.append(metric(f"push: mean x-acceleration at {q['t_later'] * 1e3:.0f} ms ÷ its t = 0+ value − 1, "
                                      f"{label}, l0 = a/{n:g}", rel, ""))
            else:
                metrics.append(metric(f"push: |mean x-acceleration at {q['t_later'] * 1e3:.0f} ms ÷ its t = 0+ value − 1|, "
                                      f"{label}, l0 = a/{n:g}", abs(rel), "", tol,
                                      reference="potential flow at t = 0+ (within 2 %)"))
    errs = [r["error"] for r in runs]
    metrics.append(metric("pressure error: observed order of convergence",
                          math.log(errs[-2] / errs[-1]) / math.log(s["divisions"][-1] / s["divisions"][-2]), ""))
    # 3D: the dam-break block spans the tank's width, so its start is the same 2D problem (a = H)
    a3 = 0.45
    runs3 = [column_onset_run(suite.case("dambreak_3d", spacing=a3 / n), s["t_3d"], check=check_stability,
                              device=suite.device, precision=suite.precision) for n in s["divisions_3d"]]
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
            "metrics": metrics, "figures": [suite.figure(fig, "collapse_onset.png")],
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
                     "face (docs/method.md). The 'push' lines measure that at a/30 and a/60 for the report's own "
                     "settings and, reported beside them, for the paper's scheme. The report's own "
                     "scheme is judged against the 2 % push target (docs/method.md, *What the report judges*: the "
                     "push is checked against an exact solution). With an artificial sound (method.sound_speed, "
                     "the default scheme) the t = 0+ lines lose by construction: the pressure fills the column over "
                     "its acoustic time, about 4 H / c, not at once. Every line runs on top of the "
                     "report's own settings."}
