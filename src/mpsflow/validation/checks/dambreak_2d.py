"""The ``dambreak_2d`` check (docs/validation/README.md): its runs, metrics with tolerances, figure and note."""

from __future__ import annotations

import math

import numpy as np

from ..suite import metric


def dambreak_2d(suite) -> dict:
    from ...plot import _plt
    from ..analysis import (FRONT_RMS_TOLERANCE, koshizuka_oka, martin_moyce, residual_height_reference,
                             rms_relative_error)

    s = suite.settings["dambreak_2d"]
    a = 0.15
    T, Z, H = suite.dambreak("dambreak_2d", a, s["divisions"], s["T_end"])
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
            "metrics": metrics, "figures": [suite.figure(fig, "dambreak_2d.png")],
            "notes": "Front: the farthest fluid particle within 4 l0 of the floor, + l0/2. Column height: "
                     "the level gauge l0/2 from the back wall. The height file's time axis is taken as "
                     "t √(g/a): its front points, in the same file, coincide with the pysph Martin & Moyce "
                     f"set when T = √2 t_nd. Tolerance {FRONT_RMS_TOLERANCE:.0%} (issue 2's target for the front)."}
