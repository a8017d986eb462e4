"""The ``ritter`` check (docs/validation/README.md): its runs, metrics with tolerances, figure and note."""

from __future__ import annotations

import math

import numpy as np

from ..metrics import metric


def ritter(suite) -> dict:
    from ...plot import _plt
    from ...probes import Probes
    from ...refdata import load
    from ...runner import check_stability, make_simulation
    from ..analysis import ritter_depth, ritter_position_of_depth, surge_front

    s = suite.settings["ritter"]
    case = suite.case("ritter_2d", spacing=s["spacing"])
    l0, dt = case.l0, case.time["dt"]
    h0 = case.fluid[0]["max"][1]
    g = float(np.linalg.norm(case.physics["gravity"]))
    c0 = math.sqrt(g * h0)
    lo, hi = case.tank["inner_min"][0], case.tank["inner_max"][0]
    L = -lo
    sim = make_simulation(case, suite.device, suite.precision)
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
            "metrics": metrics, "figures": [suite.figure(fig, "ritter.png")],
            "details": {"times": rows, "checkpoints": checkpoints},
            "notes": (f"Comparison window {s['times'][0]:g} s ≤ t ≤ {s['times'][-1]:g} s, i.e. "
                      f"{s['times'][0] * math.sqrt(g / h0):.1f} ≤ t √(g/h0) ≤ {s['times'][-1] * math.sqrt(g / h0):.1f}: "
                      "Ritter's shallow-water solution assumes hydrostatic pressure, which holds only after the "
                      "first vertical collapse of the column (a few √(h0/g)); and it holds while the rarefaction, "
                      f"reflected from the back wall at L / c0 = {L / c0:.2f} s, has not come back. Ritter's front "
                      "2 c0 t is the tip of a layer of vanishing depth; a particle layer is at least one l0 deep, "
                      "so the front is compared with Ritter's position of depth l0, x = t (2 c0 − 3 √(g l0)), "
                      "which tends to 2 c0 t as l0 → 0.")}
