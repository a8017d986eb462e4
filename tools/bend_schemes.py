"""The bend case under the two schemes side by side: the paper's (as the case files name it) and
the default for loads (docs/method.md §7), one coarse run each.

    python tools/bend_schemes.py [--spacing 0.058] [--end-time 8] [--threads 2] [--doc-only]

Runs cases/bend/h058.toml at the coarse spacing to 8 s under method.scheme = "paper" and
"loads", the probes every step, into runs/bend_schemes/<scheme>/ (a finished run is reused), and
writes docs/bend/schemes.png (A1, B1, C1 and the level at the bend wall, both schemes on one
axis each), docs/bend/schemes.csv (every probe's maximum under each scheme) and
docs/bend/schemes.json (the maxima, the noise (36) of A1, B1 and C1 while wet, each run's wall
time and particles).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

RUNS = ROOT / "runs" / "bend_schemes"
DOC = ROOT / "docs" / "bend"
SCHEMES = ("paper", "loads")
SHOWN = ("A1", "B1", "C1")
WINDOW = 0.01  # [s] the noise measure's moving mean


def run(scheme: str, spacing: float, end: float) -> Path:
    from mpsflow.config import load_case
    from mpsflow.runner import run_case

    out = RUNS / scheme
    if (out / "summary.json").exists() and json.loads((out / "summary.json").read_text()).get("status") == "done":
        return out
    case = load_case(ROOT / "cases" / "bend" / "h058.toml", spacing=spacing,
                     overrides=[f'method.scheme="{scheme}"', "time.output_interval=1.0"])
    case.data["time"]["probe_interval"] = case.time["dt"]  # every step: the noise measure needs it
    run_case(case, out, end_time=end, progress=False, overwrite=True, log=lambda *a: None)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--spacing", type=float, default=0.058)
    ap.add_argument("--end-time", type=float, default=8.0)
    ap.add_argument("--threads", type=int)
    ap.add_argument("--doc-only", action="store_true")
    a = ap.parse_args(argv)
    if a.threads:
        import numba

        numba.set_num_threads(a.threads)
    from mpsflow.plot import _plt, _read_csv, pressure_probe_names
    from mpsflow.config import load_case
    from mpsflow.signals import pressure_noise, wet_from

    dirs = {s: (RUNS / s if a.doc_only else run(s, a.spacing, a.end_time)) for s in SCHEMES}
    res = {"command": "python tools/bend_schemes.py " + " ".join(argv or sys.argv[1:]), "runs": {}}
    series = {}
    for s, d in dirs.items():
        head, rows = _read_csv(d / "probes.csv")
        names = pressure_probe_names(load_case(d / "case.toml"))
        summ = json.loads((d / "summary.json").read_text())
        series[s] = (head, rows)
        noise = {}
        for n in SHOWN:
            p = rows[:, head.index(n)]
            t0 = wet_from(rows[:, 0], p, WINDOW)
            noise[n] = None if t0 is None else {"wet_from_s": t0,
                                                "noise": pressure_noise(rows[:, 0], p, WINDOW, t0=t0)["noise"]}
        res["runs"][s] = {"scheme": summ.get("scheme"), "particles": summ["particles"],
                          "wall_time_s": summ["wall_time_s"], "steps": summ["steps"],
                          "maxima_pa": {h: float(np.nanmax(rows[:, k])) for k, h in enumerate(head)
                                        if k > 0 and h in names},
                          "noise_while_wet": noise}
    (DOC / "schemes.json").write_text(json.dumps(res, indent=1) + "\n")
    probes = list(res["runs"]["paper"]["maxima_pa"])
    (DOC / "schemes.csv").write_text("probe," + ",".join(f"max_pa_{s}" for s in SCHEMES) + "\n" + "".join(
        f"{n}," + ",".join(f"{res['runs'][s]['maxima_pa'][n]:.0f}" for s in SCHEMES) + "\n" for n in probes))
    plt = _plt()
    fig, axs = plt.subplots(len(SHOWN), 1, figsize=(9, 7), sharex=True)
    for ax, n in zip(axs, SHOWN):
        for s in SCHEMES:
            head, rows = series[s]
            ax.plot(rows[:, 0], rows[:, head.index(n)], lw=0.6, label=f"{s} (max {res['runs'][s]['maxima_pa'][n]:.0f} Pa)")
        ax.set_ylabel(f"{n} [Pa]")
        ax.legend(fontsize=7, loc="upper left")
    axs[-1].set_xlabel("t [s]")
    fig.suptitle(f"cases/bend/h058.toml at l0 = {a.spacing:g} m, probes every step: the paper's scheme and the "
                 "default 'loads'", fontsize=9)
    fig.tight_layout()
    fig.savefig(DOC / "schemes.png", dpi=110)
    for s in SCHEMES:
        nz = res["runs"][s]["noise_while_wet"]
        print(s, {n: (None if v is None else round(v["noise"], 3)) for n, v in nz.items()},
              f"{res['runs'][s]['wall_time_s']:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
