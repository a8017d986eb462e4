"""The ``hydrostatic`` check (docs/validation/README.md): its runs, metrics with tolerances, figure and note."""

from __future__ import annotations

import numpy as np

from ..metrics import metric


def hydrostatic(suite, dim: int) -> dict:
    from ...plot import _plt
    from ...runner import check_stability
    from ..analysis import hydrostatic_run

    s = suite.settings["hydrostatic"]
    def run(overrides=()):
        case = suite.case(f"hydrostatic_{dim}d", spacing=s[f"spacing_{dim}d"], overrides=overrides)
        return case, hydrostatic_run(case, s["t_end"], s["t_avg"], check=check_stability, device=suite.device,
                                     precision=suite.precision)

    def still_water(r, prefix="", judged=True):
        """Pressure error and largest displacements; ``judged``: with the report's tolerances."""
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
    figs = [suite.figure(fig, f"hydrostatic_{dim}d.png")]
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
                     "for every particle) is the report's. The still-tank cases put P = 0 half a spacing above the "
                     "top layer (method.free_surface = \"mirror\": the surface particles' pressure is solved); "
                     "with the paper's P = 0 on the surface particles (the lines marked so, without a tolerance) "
                     "the top two layers creep into each other and swap: the surface particles lack the "
                     "pressure of half a layer, ρ g l0/2 (docs/method.md)."}
