"""The ``lobovsky`` check (docs/validation/README.md): dam breaks released by a modelled gate
(Lobovský et al. 2014, H = 0.3 and 0.6 m), compared with the measurements on their own clock (t = 0
at the gate's first motion, no shift): the front, the first-impact peaks against the 100-run band,
the end-wall pressure histories; the front at three spacings."""

from __future__ import annotations

import math

import numpy as np

from ..metrics import metric, plain_log_ticks

#: The release target's RMS relative error for the front before the end wall: a reported line since the
#: front is judged against the measured front's own error on a clock off by the 100 runs' impact-time
#: scatter (docs/method.md, *What the report judges*).
FRONT_TOLERANCE = 0.05
#: The front's relative error is taken over measured points at least this far from the gate (x/H):
#: at the gate x → 0 and a relative error means nothing.
FRONT_FROM = 0.1
X_GATE, END_WALL = 0.6, 1.61
#: The first impact's window after the front reaches the end wall, in t* = t √(g/H): it holds the
#: measured first peak of every sensor (3 mm at 2.45, 30 mm at 2.77; 80 mm rises to 3.4).
IMPACT_WINDOW = 1.0
SENSORS = {3.0: "P1_3mm", 15.0: "P2_15mm", 30.0: "P3_30mm", 80.0: "P4_80mm"}
#: The pressure-noise measure's moving mean (docs/method.md eq. 36) [s], at the experiment's scale.
NOISE_WINDOW = 0.01


def _run(suite, depth: str, l0: float, t_star_end: float):
    """(t*, x/H, probe t*, probes) of ``cases/lobovsky_<depth>_2d.toml`` at l0 (gate 3 l0 thick)."""
    from ...runner import check_stability, make_simulation
    from ..analysis import gate_dambreak_history

    name = f"lobovsky_{depth}_2d"
    H = 0.3 if depth == "h300" else 0.6
    base = suite.case(name)
    top = base.obstacle[0]["max"][1]
    case = suite.case(name, spacing=l0, overrides=[f"obstacle.0.max=[{X_GATE + 3 * l0!r}, {top!r}]"])
    key = (name, l0)
    have = suite.cache.get(key)
    if have is not None and have[0][-1] >= t_star_end - 1e-6:
        return have
    sim = make_simulation(case, suite.device, suite.precision)
    t_end = t_star_end * math.sqrt(H / 9.81)
    hist = gate_dambreak_history(sim, H, X_GATE, t_end, check=lambda st: check_stability(sim, st))
    suite.cache[key] = hist
    return hist


def lobovsky(suite) -> dict:
    from ...plot import _plt
    from ...signals import pressure_noise
    from ..analysis import (LOBOVSKY_TIMING_SCATTER, first_impact_peak, front_error_from, lobovsky_front,
                            lobovsky_front_shifted_error, lobovsky_peaks, lobovsky_pressure, self_convergence)

    s = suite.settings["lobovsky"]
    rho_g = {"h300": 997.0 * 9.81 * 0.3, "h600": 997.0 * 9.81 * 0.6}
    plt = _plt()
    fig, axs = plt.subplots(2, 3, figsize=(14, 7.5))
    metrics, notes = [], []
    fronts = {}
    for row, (depth, H, t_end) in enumerate((("h300", 0.3, s["t_star_end_h300"]), ("h600", 0.6, s["t_star_end_h600"]))):
        tr, xr = lobovsky_front(H)
        spacings = [H / n for n in s["divisions"]]  # coarse to fine; the last: the depth in 60 l0 (quick)
        ax = axs[row, 0]
        hist = {}
        for l0 in spacings:
            T, X, TP, P = _run(suite, depth, l0, t_end if l0 == spacings[-1] else tr[-1] + 0.05)
            hist[l0] = (T, X, TP, P)
            ax.plot(T, X, lw=1, label=f"mpsflow, l0 = {l0 * 1e3:g} mm (H/{H / l0:.0f})")
        ax.plot(tr, xr, "o", ms=3, mfc="none", color="k", label="Lobovský et al. 2014")
        ax.axhline((END_WALL - X_GATE) / H, color="k", lw=0.5, ls=":")
        ax.set_xlim(0, tr[-1] + 0.3)
        ax.set_xlabel("t* = t √(g/H) (t = 0: the gate's first motion)")
        ax.set_ylabel("(x_front − x_gate) / H")
        ax.set_title(f"H = {H} m: front", fontsize=8)
        ax.legend(fontsize=6)
        errs = [front_error_from(hist[l0][0], hist[l0][1], tr, xr, FRONT_FROM) for l0 in spacings]
        # The front's verdict: no larger than the measured front's own error on a clock off by the 100
        # runs' impact-time scatter (the release near the gate is not resolved at these spacings).
        own = lobovsky_front_shifted_error(H, LOBOVSKY_TIMING_SCATTER, FRONT_FROM)
        for l0, e in zip(spacings, errs):
            last = l0 == spacings[-1]
            metrics.append(metric(f"H = {H} m: front RMS relative error, no shift (x/H ≥ {FRONT_FROM}, before the "
                                  f"end wall), l0 = {l0 * 1e3:g} mm"
                                  + (", within the measured front's own error on a clock off by "
                                     f"{LOBOVSKY_TIMING_SCATTER * 1e3:g} ms" if last else ""),
                                  e, "", own if last else None, reference="lobovsky2014_front_position_H300_H600.csv"))
            if last:
                metrics.append(metric(f"H = {H} m: the same, against the release target {FRONT_TOLERANCE:g} "
                                      "(reported)", e, "", reference="lobovsky2014_front_position_H300_H600.csv"))
        for shift in (0.5 * LOBOVSKY_TIMING_SCATTER, LOBOVSKY_TIMING_SCATTER):
            metrics.append(metric(f"H = {H} m: the same measure on the measured front itself, its clock off by "
                                  f"{shift * 1e3:g} ms (the 100 runs' impact times scatter by "
                                  f"{LOBOVSKY_TIMING_SCATTER * 1e3:g} ms)",
                                  lobovsky_front_shifted_error(H, shift, FRONT_FROM), "",
                                  reference="lobovsky2014_front_position_H300_H600.csv, shifted in time"))
        metrics.append(metric(f"H = {H} m: the front's error falls with l0 (1 = yes)",
                              float(all(a > b for a, b in zip(errs, errs[1:]))), "", 1.0, ">=",
                              reference="three spacings, each half the one before"))
        grid = np.linspace(0.2, tr[-1], 40)
        sc = self_convergence(grid, [hist[l0][:2] for l0 in spacings], spacings[0] / spacings[1])
        metrics.append(metric(f"H = {H} m: the front's observed order of convergence", sc["observed_order"], "",
                              reference="log(d01 / d12) / log r, docs/method.md eq. 18"))
        T, X, TP, P = hist[spacings[-1]]
        fronts[depth] = (T, X)
        t_arrival = float(np.interp((END_WALL - X_GATE) / H - 0.5 * spacings[-1] / H, X, T))
        axp = axs[row, 1]
        peaks = lobovsky_peaks() if depth == "h300" else {}
        for z, name in SENSORS.items():
            p = P[name]
            peak, tp = first_impact_peak(TP, p, t_arrival, IMPACT_WINDOW)
            axp.plot(TP, p / rho_g[depth], lw=0.6, label=f"{z:g} mm")
            if peaks:
                lo, med, hi = peaks[z]
                metrics.append(metric(f"H = {H} m: first-impact peak at {z:g} mm (the 100-run band: {lo:.0f}–{hi:.0f} Pa, "
                                      f"median {med:.0f} Pa)", peak, "Pa", reference="lobovsky2014_peak_pressure_"
                                      "percentiles_H300_warpsph.csv"))
                metrics.append(metric(f"H = {H} m: where the {z:g} mm peak falls in the band (0 = 2.5 %, 1 = 97.5 %; "
                                      "reported until a sensor model exists)", (peak - lo) / (hi - lo), ""))
                t_star_after = t_arrival + IMPACT_WINDOW
                nz = pressure_noise(TP / math.sqrt(9.81 / H), p, NOISE_WINDOW, t0=t_star_after / math.sqrt(9.81 / H))
                metrics.append(metric(f"H = {H} m: pressure noise at {z:g} mm after the first impact (eq. 36, "
                                      f"{NOISE_WINDOW * 1e3:g} ms mean; reported)", nz["noise"], ""))
            else:
                metrics.append(metric(f"H = {H} m: first-impact peak at {z:g} mm (no measurement at this depth; "
                                      "reported)", peak, "Pa"))
        axp.set_xlim(t_arrival - 0.3, min(TP[-1], t_arrival + 4.5))
        axp.set_xlabel("t*")
        axp.set_ylabel("p / (ρ g H)")
        axp.set_title(f"H = {H} m: end-wall pressure, every step (l0 = {spacings[-1] * 1e3:g} mm)", fontsize=8)
        axp.legend(fontsize=6)
        axh = axs[row, 2]
        if depth == "h300":
            for z, (tm, pm) in lobovsky_pressure().items():
                name = SENSORS[z]
                m = tm <= TP[-1]
                rms = float(np.sqrt(np.mean((np.interp(tm[m], TP, P[name] / rho_g[depth]) - pm[m]) ** 2)))
                metrics.append(metric(f"H = {H} m: end-wall pressure at {z:g} mm, RMS of (p_sim − p_measured) / (ρ g H) "
                                      f"over t* ≤ {tm[m].max():.2f} (reported)", rms, "",
                                      reference="lobovsky2014_wall_pressure_H300_pysph.csv"))
                line, = axh.plot(TP, P[name] / rho_g[depth], lw=0.5, alpha=0.7, label=f"mpsflow {z:g} mm")
                axh.plot(tm, pm, "-", lw=1.6, color=line.get_color(), label=f"measured {z:g} mm")
            axh.set_xlim(2.0, TP[-1])
            axh.set_title("H = 0.3 m: end-wall pressure against the digitised histories", fontsize=8)
            axh.set_xlabel("t*")
            axh.set_ylabel("p / (ρ g H)")
            axh.legend(fontsize=6, ncol=2)
        else:
            ls = [l0 * 1e3 for l0 in spacings]
            axh.loglog(ls, errs, "o-", label="front RMS relative error, H = 0.6 m")
            plain_log_ticks(axh, ls)
            axh.set_xlabel("l0 [mm]")
            axh.set_ylabel("RMS relative error")
            axh.set_title("H = 0.6 m: front error against l0", fontsize=8)
            axh.legend(fontsize=6)
        notes.append(f"H = {H} m: the front reaches the end wall at t* = {t_arrival:.2f}.")
    fig.suptitle("Lobovský et al. (2014): dam breaks released by a gate lifted at the measured speed", fontsize=9)
    fig.tight_layout()
    return {"title": "Lobovský et al. (2014): a documented gate, no time shift — fronts, first-impact peaks, "
                     "end-wall pressure",
            "settings": {"cases": ["cases/lobovsky_h300_2d.toml", "cases/lobovsky_h600_2d.toml"],
                         "divisions_of_H": s["divisions"], "gate": "3 l0 thick, lifted at 3.46 / 4.53 m/s from t = 0",
                         "t_star_end": [s["t_star_end_h300"], s["t_star_end_h600"]],
                         "impact_window_t_star": IMPACT_WINDOW},
            "metrics": metrics, "figures": [suite.figure(fig, "lobovsky.png")],
            "notes": " ".join(notes) + " The gate is a slab 3 l0 thick (a wall layer and the layers behind it: the "
                     "water sees a complete wall) with its water face at x = 0.6 m, lifted at the measured median "
                     "speed from t = 0 (docs/method.md §6); nothing is shifted in time. The front's relative error "
                     f"is taken over the measured points with x/H ≥ {FRONT_FROM} (at the gate x → 0). The probes are "
                     "the kernel-weighted mean within 2.1 l0 (the number-density radius), sampled every step, with "
                     "no filter; the first-impact peak is their largest value within "
                     f"{IMPACT_WINDOW:g} t* after the front reaches the end wall. The measured histories are one "
                     "digitised curve each (the source does not say whether one run or the median). What is judged "
                     "(docs/method.md, *What the report judges*): the front, by whether its error falls with l0 "
                     "and, at the finest spacing, is no larger than the measured front's own error on a clock "
                     f"off by {LOBOVSKY_TIMING_SCATTER * 1e3:g} ms (the release target {FRONT_TOLERANCE:g} is "
                     "reported); the first-impact peaks' places in the band and the pressure noise after the "
                     "impact are reported, not judged, until a sensor model exists."}
