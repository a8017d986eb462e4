"""The ``convergence`` check (docs/validation/README.md): its runs, metrics with tolerances, figure and note."""

from __future__ import annotations

import numpy as np

from ..metrics import metric, plain_log_ticks


def convergence(suite) -> dict:
    from ...plot import _plt
    from ...runner import Unstable
    from ..analysis import martin_moyce, martin_moyce_shift, rms_relative_error, self_convergence

    s = suite.settings["convergence"]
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
            hist = [suite.dambreak(name, a, n, T_end, dt_power=2)[:2] for n in divs]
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
            data_err = [rms_relative_error(T - martin_moyce_shift(T, Z), Z, *mm[1.125]) for T, Z in hist]
            for n, e in zip(divs, data_err):
                metrics.append(metric(f"2D front RMS relative error vs Martin & Moyce 1.125 in, on their clock "
                                      f"(docs/method.md eq. 25), l0 = a/{n:g}", e, ""))
            metrics.append(metric("2D front: that error falls with l0 (1 = yes; reported)",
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
            "metrics": metrics, "figures": [suite.figure(fig, "convergence.png")],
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
