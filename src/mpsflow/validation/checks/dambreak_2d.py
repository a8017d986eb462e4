"""The ``dambreak_2d`` check (docs/validation/README.md): its runs, metrics with tolerances, figure and note.

Martin & Moyce's front times are on their own clock (docs/method.md eq. 25): the run is put on it by
the shift ΔT that makes its front pass Z = 1.44 at T = 1.19, and its fronts are judged there; the
residual column (Table 6) is judged unshifted, on the release clock; the other readings are reported.
"""

from __future__ import annotations

import math

import numpy as np

from ..metrics import metric

#: RMS relative error allowed on Martin & Moyce's clock: the front (T ≤ 3) and the residual
#: column against Table 6 (the report's targets).
MM_CLOCK_TOLERANCE = 0.05
INCH = 0.0254


def dambreak_2d(suite) -> dict:
    from ...plot import _plt
    from ..analysis import (FRONT_RMS_TOLERANCE, koshizuka_oka, martin_moyce, martin_moyce_clocks,
                            residual_height_table6, rms_relative_error)

    s = suite.settings["dambreak_2d"]
    a = 0.15
    T, Z, H = suite.dambreak("dambreak_2d", a, s["divisions"], s["T_end"])
    mm = martin_moyce(3.0)
    ko = koshizuka_oka(3.0)
    tau6, h6 = residual_height_table6()
    clocks = martin_moyce_clocks(T, Z, H)
    shift = clocks["shift"]
    Tm = T - shift  # the run on Martin & Moyce's clock
    tau, tau_m = T / math.sqrt(2.0), Tm / math.sqrt(2.0)  # τ = t √(g/a) = T / n, n² = 2
    front, front_m = T <= 3.0 + 1e-9, Tm <= 3.0 + 1e-9

    metrics = [metric("time shift ΔT onto Martin & Moyce's clock (front at Z = 1.44 when T = 1.19; > 0: "
                      "the run is late)", shift, "", reference="Martin & Moyce 1952, Table 2 footnote")]
    for w in (1.125, 2.25):
        metrics.append(metric(f"that shift at the experiment's scale, a = {w:g} in", shift * math.sqrt(w * INCH / 19.62)
                              * 1e3, "ms"))
    for w in mm:
        metrics.append(metric(f"front RMS relative error vs Martin & Moyce a = {w:g} in, on their clock (T ≤ 3)",
                              clocks["front"][w], "", MM_CLOCK_TOLERANCE,
                              reference="martin_moyce_1952_surge_front_pysph.csv"))
    # Table 6 is judged on the release clock (docs/notes/martin_moyce/clocks.md: refined runs want no shift);
    # the fronts stay on Martin & Moyce's clock.
    metrics.append(metric("residual column RMS relative error vs Martin & Moyce Table 6 (n² = 2), unshifted "
                          "(released at t = 0)", clocks["column_unshifted"], "", MM_CLOCK_TOLERANCE,
                          reference="martin_moyce_1952_tables_universe_status.csv (MM2_table6)"))
    for w in mm:
        metrics.append(metric(f"front RMS relative error vs Martin & Moyce a = {w:g} in, unshifted (released at "
                              "t = 0; reported)", clocks["front_unshifted"][w], "",
                              reference="martin_moyce_1952_surge_front_pysph.csv"))
    metrics.append(metric("residual column RMS relative error vs Table 6, on Martin & Moyce's clock (reported)",
                          clocks["column"], "",
                          reference="martin_moyce_1952_tables_universe_status.csv (MM2_table6)"))
    # Which clock each table would want of this run (reported): the shift that fits the front
    # alone against the one that fits the residual column alone. Martin & Moyce's footnote puts the
    # front's; whether Table 6 shares that origin is what the two numbers test (docs/notes/martin_moyce/clocks.md).
    for w in mm:
        d, e = clocks["front_fit"][w]
        metrics += [metric(f"the shift ΔT that fits the front alone to Martin & Moyce a = {w:g} in (T ≤ 3; reported)", d,
                           "", reference="martin_moyce_1952_surge_front_pysph.csv"),
                    metric(f"the front's RMS relative error at that shift, a = {w:g} in (reported)", e, "")]
    d, e = clocks["column_fit"]
    metrics += [metric("the shift ΔT that fits the residual column alone to Table 6 (reported)", d, "",
                       reference="martin_moyce_1952_tables_universe_status.csv (MM2_table6)"),
                metric("the residual column's RMS relative error at that shift (reported)", e, "")]
    metrics.append(metric("front RMS relative error vs Koshizuka & Oka (T ≤ 3, unshifted, as before)",
                          rms_relative_error(T[front], Z[front], *ko), "", FRONT_RMS_TOLERANCE,
                          reference="koshizuka_oka_1996_surge_front_pysph.csv"))
    plt = _plt()
    keep = tau6 <= tau_m[-1]  # Table 6's points within the run, on M&M's clock
    fig, axs = plt.subplots(1, 3, figsize=(13, 3.8))
    axs[0].plot(Tm[front_m], Z[front_m], "k-", lw=1.2, label=f"mpsflow, l0 = a/{s['divisions']}, on M&M's clock")
    axs[0].plot(T[front], Z[front], "k:", lw=1.0, label="mpsflow, unshifted (t = 0 at release)")
    for (w, (t, z)), mk in zip(mm.items(), ("o", "s")):
        axs[0].plot(t, z, mk, mfc="none", label=f"Martin & Moyce a = {w:g} in")
    axs[0].plot(*ko, "^", mfc="none", label="Koshizuka & Oka")
    axs[0].plot([1.19], [1.44], "r+", ms=12, label="M&M's time origin: Z = 1.44 at T = 1.19")
    axs[0].set_xlabel("T = t √(2g/a)")
    axs[0].set_ylabel("Z = x_front / a")
    axs[0].legend(fontsize=6)
    axs[1].plot(tau_m, H, "k-", lw=1.2, label="mpsflow, on M&M's clock")
    axs[1].plot(tau, H, "k:", lw=1.0, label="mpsflow, unshifted")
    axs[1].plot(tau6, h6, "o", mfc="none", label="Martin & Moyce Table 6 (n² = 2)")
    axs[1].set_xlabel("τ = t √(g/a)")
    axs[1].set_ylabel("h(back wall) / 2a")
    axs[1].legend(fontsize=7)
    for (w, (t, z)), mk in zip(mm.items(), ("o", "s")):
        axs[2].plot(t, (np.interp(t, Tm, Z) - z) / z * 100, mk + "-", mfc="none", label=f"front vs M&M {w:g} in")
    axs[2].plot(tau6[keep] * math.sqrt(2), (np.interp(tau6[keep], tau_m, H) - h6[keep]) / h6[keep] * 100,
                "d-", mfc="none", label="column vs Table 6")
    axs[2].axhline(0, color="k", lw=0.6)
    axs[2].set_xlabel("T = t √(2g/a), M&M's clock")
    axs[2].set_ylabel("relative error [%]")
    axs[2].legend(fontsize=7)
    fig.suptitle(f"2D dam break, a = {a} m, height 2a, l0 = a/{s['divisions']}", fontsize=9)
    fig.tight_layout()
    return {"title": "2D dam break on Martin & Moyce's clock: surge front and residual column (Martin & Moyce "
                     "1952, Koshizuka & Oka 1996)",
            "settings": {"case": "cases/dambreak_2d.toml", "a": a, "l0": a / s["divisions"], "T_end": s["T_end"]},
            "metrics": metrics, "figures": [suite.figure(fig, "dambreak_2d.png")],
            "notes": "Martin & Moyce could not record the start of the motion; their times are normalised so that "
                     "the front passes Z = 1.44 at T = 1.19 (their Table 2 footnote). The run is put on that clock "
                     "by the shift ΔT (docs/method.md eq. 25), and the fronts are judged there; the residual column "
                     "(Table 6, the n² = 2 column; the jax-sph height series is the square column and is no longer "
                     "used) is judged unshifted, on the release clock, which refined runs want "
                     "(docs/notes/martin_moyce/clocks.md); the other clock's errors stay as reported lines. Koshizuka & Oka's time origin is "
                     "not documented either; their comparison is unshifted, as before, with its old tolerance. "
                     "Reported beside them, the shift that fits the front alone and the one that fits the residual "
                     "column alone (docs/method.md, Martin & Moyce's clock): where the two differ, one clock cannot "
                     "serve both tables for this run. "
                     "Front: the farthest fluid particle within 4 l0 of the floor, + l0/2. Column height: the "
                     "level gauge l0/2 from the back wall."}
