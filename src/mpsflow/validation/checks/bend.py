"""The ``bend`` check (docs/validation/README.md): its runs, metrics with tolerances, figure and note."""

from __future__ import annotations

import numpy as np

from ..metrics import metric, PAPER_BEND


#: The wall probes whose pressure noise (docs/method.md eq. 36) is judged while they are wet.
NOISE_PROBES = ("A1", "B1", "C1")
NOISE_TOLERANCE = 0.05
NOISE_WINDOW = 0.01  # [s] the noise measure's moving mean


def bend(suite) -> dict:
    from ...plot import _read_csv, plot_maxima_comparison, plot_run, probe_maxima
    from ...runner import run_case
    from ...signals import pressure_noise, wet_from

    s = suite.settings["bend"]
    metrics, figs, details, dirs = [], [], {}, []
    for depth, l0 in s["depths"].items():
        tag = f"h{depth.replace('0.', '0')}"
        case = suite.case(f"bend/{tag}", spacing=l0,
                         overrides=[f"bend.profile_times={list(map(float, s['profile_times']))!r}",
                                    "time.output_interval=0.5"])
        case.data["time"]["probe_interval"] = case.time["dt"]  # every step: the noise measure (36) needs it
        out = suite.out / "runs" / f"bend_{tag}"
        summary = run_case(case, out, end_time=s["end_time"], device=suite.device, precision=suite.precision,
                           progress=False, overwrite=True, log=lambda *a: None)
        dirs.append(out)
        made = plot_run(out, suite.figdir / f"bend_{tag}")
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
        for name in NOISE_PROBES:
            if name not in hp:
                continue
            p = pr[:, hp.index(name)]
            t0 = wet_from(pr[:, 0], p, NOISE_WINDOW)
            if t0 is None:
                metrics.append(metric(f"{depth} m: {name} stays dry to {s['end_time']:g} s (its noise not judged)",
                                      0.0, ""))
                continue
            nz = pressure_noise(pr[:, 0], p, NOISE_WINDOW, t0=t0)
            metrics.append(metric(f"{depth} m: pressure noise at {name} while wet (from {t0:.2f} s; eq. 36, "
                                  f"{NOISE_WINDOW * 1e3:g} ms mean, every step)", nz["noise"], "", NOISE_TOLERANCE,
                                  reference="docs/method.md eq. 36"))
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
        png = suite.figdir / "bend_probe_maxima.png"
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
                     "(shared/data/README.md), so only mass conservation, the pressure noise at A1, B1 "
                     "and C1 while wet (each from the time its 10 ms mean first reaches a tenth of its largest "
                     "value; a probe still dry at the end is not judged) and the growth of the pressure maxima "
                     "with depth carry a tolerance."}
