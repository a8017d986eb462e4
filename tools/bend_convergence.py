"""The bend's front against the spacing: arrival times and the centreline profile at 3 s.

    python tools/bend_convergence.py [--spacings 0.058,0.0387] [--variants paper,wall_normal]
                                     [--end-time 4.0] [--runs runs/bend_convergence]
                                     [--md docs/bend/convergence.md] [--reuse-only]

Runs ``cases/bend/h058.toml`` at each spacing (dt scaled with l0, as ``--spacing`` does) and each
variant of the method (``paper``: the case as it is; ``wall_normal``:
``method.divergence = "wall_normal"``, eq. 48, walls that slide), to the end time,
each into its own folder under ``--runs`` (a finished run there is reused, a shorter or interrupted one resumed). Measured from each
run's ``probes.csv``: the front's arrival at the bend wall (probe A1 above 100 Pa) and at the gauge
at x = 4 m (its level above the channel bottom); from ``centreline_profiles.csv`` the free surface
along the centreline at 3 s. Writes ``--md`` (a table and a figure beside it) and its JSON.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
VARIANTS = {"paper": [], "wall_normal": ['method.divergence="wall_normal"']}  # (the corrected divergence's
# rows in docs/bend/convergence.md were measured before it left the product)
ISSUE_SPACINGS = (0.058, 0.0387, 0.029, 0.023)  # the spacings of the convergence study [m]


def first_time(rows, column, above):
    for r in rows:
        v = float(r[column])
        if v == v and v > above:
            return float(r["time"])
    return None


def measure(out: Path, case) -> dict:
    rows = list(csv.DictReader(open(out / "probes.csv")))
    bottom = case.bend["channel_bottom"]
    prof = {}
    path = out / "centreline_profiles.csv"
    if path.exists():
        lines = [r for r in csv.reader(open(path)) if r and not r[0].startswith("#")]
        head = lines[0]
        for k, name in enumerate(head):
            if name.startswith("h_t"):
                prof[name] = [[float(r[0]), float(r[k]) if r[k] not in ("", "nan") else None] for r in lines[1:]]
    s = json.loads((out / "summary.json").read_text())
    return {"A1_arrival_s": first_time(rows, "A1", 100.0), "x4_arrival_s": first_time(rows, "h_x4", bottom),
            "particles": s["particles"]["total"], "wall_time_s": s["wall_time_s"], "threads": s["threads"],
            "steps": s["steps"], "sim_time": s["sim_time"], "profiles": prof, "status": s["status"]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--spacings", default="0.058,0.0387")
    ap.add_argument("--variants", default="paper")
    ap.add_argument("--end-time", type=float, default=4.0)
    ap.add_argument("--runs", default=str(ROOT / "runs" / "bend_convergence"))
    ap.add_argument("--md", default=str(ROOT / "docs" / "bend" / "convergence.md"))
    ap.add_argument("--reuse-only", action="store_true",
                    help="measure the runs already in --runs (whatever their end time), run nothing, skip the missing")
    a = ap.parse_args(argv)
    sys.path.insert(0, str(ROOT / "src"))
    from mpsflow.config import load_case
    from mpsflow.runner import git_commit, machine_info, run_case

    results = []
    for l0 in (float(x) for x in a.spacings.split(",")):
        for variant in a.variants.split(","):
            ov = VARIANTS[variant] + ["bend.profile_times=[3.0]"]
            case = load_case(ROOT / "cases" / "bend" / "h058.toml", overrides=ov, spacing=l0)
            out = Path(a.runs) / f"l0_{l0 * 1000:g}mm_{variant}"
            done = out / "summary.json"
            have = json.loads(done.read_text()) if done.exists() else {}
            if a.reuse_only and not done.exists():
                continue
            if not a.reuse_only and have.get("sim_time", 0.0) < a.end_time - 1e-9:
                print(f"running {out} ...", flush=True)
                if have.get("status") in ("finished", "interrupted"):  # a shorter or stopped run: continue it
                    run_case(None, out, end_time=a.end_time, progress=False, resume=True, log=lambda *x: None)
                else:
                    run_case(case, out, end_time=a.end_time, progress=False, overwrite=True, log=lambda *x: None)
            r = measure(out, case)
            r.update({"l0": l0, "variant": variant, "dt": case.time["dt"], "run": str(out)})
            results.append(r)
            print(json.dumps({k: v for k, v in r.items() if k != "profiles"}), flush=True)
    md = Path(a.md)
    doc = {"command": "python tools/bend_convergence.py " + " ".join(argv if argv is not None else sys.argv[1:]),
           "commit": git_commit(), "machine": machine_info(), "end_time": a.end_time, "results": results}
    md.with_suffix(".json").write_text(json.dumps(doc, indent=1) + "\n")
    figure(results, md.with_name("convergence_profiles.png"))
    md.write_text(markdown(doc))
    return 0


def figure(results, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 3.6))
    for r in results:
        for name, pts in r["profiles"].items():
            s = [p[0] for p in pts]
            h = [float("nan") if p[1] is None else p[1] for p in pts]
            ax.plot(s, h, "-" if r["variant"] == "paper" else "--", lw=1,
                    label=f"l0 = {r['l0'] * 100:g} cm, {r['variant']} ({name})")
    ax.set_xlabel("distance along the centreline s [m] (reservoir back wall → bend → channel end)")
    ax.set_ylabel("free surface z [m]")
    ax.set_title("bend h = 0.58 m: centreline free surface at t = 3 s", fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=80)


CONVERGED_S = 0.1  # the convergence target: the arrival at the bend wall changes by at most this between the two finest


def convergence_lines(results) -> list[str]:
    """Each variant's arrivals from spacing to spacing, and the convergence target's verdict on its two finest."""
    out = []
    for variant in dict.fromkeys(r["variant"] for r in results):
        rows = sorted((r for r in results if r["variant"] == variant), key=lambda r: -r["l0"])
        name = "the paper's scheme" if variant == "paper" else f"`{variant}`"
        for key, what in (("A1_arrival_s", "the bend wall (A1)"), ("x4_arrival_s", "the gauge at x = 4 m")):
            pts = [(r["l0"], r[key]) for r in rows if r[key] is not None]
            if len(pts) < 2:
                continue
            steps = ", ".join(f"{(b - a):+.3f} s from {l0a * 100:g} to {l0b * 100:g} cm"
                              for (l0a, a), (l0b, b) in zip(pts, pts[1:]))
            out.append(f"- Arrival at {what}, {name}: {steps}.")
        a1 = [(r["l0"], r["A1_arrival_s"]) for r in rows if r["A1_arrival_s"] is not None]
        if len(a1) >= 2:
            (l0a, ta), (l0b, tb) = a1[-2], a1[-1]
            verdict = "converged" if abs(tb - ta) <= CONVERGED_S else "not converged"
            out.append(f"- The convergence target for {name} (the arrival at the bend wall changes by ≤ {CONVERGED_S:g} s "
                       f"between the two finest spacings run): {abs(tb - ta):.3f} s between {l0a * 100:g} and "
                       f"{l0b * 100:g} cm: **{verdict}**. At {l0b * 100:g} cm the front reaches the bend wall at "
                       f"{tb:.2f} s, {tb - 3.0:+.2f} s from the paper's reading of about 3 s.")
    return out + ([""] if out else [])


def markdown(doc) -> str:
    m = doc["machine"]
    lines = ["# The bend's front against the spacing (`cases/bend/h058.toml`)", "",
             f"Made by `{doc['command']}` at commit {doc['commit']} on {m['cpu']} ({m['cpus']} cores) "
             "(runs already in the runs folder are reused); dt scaled with l0. Arrival at the bend wall: probe A1 "
             "above 100 Pa; at x = 4 m: the gauge's level above the channel bottom. The paper reads the front "
             "passing the bend at about 3 s (docs/bend/README.md).", "",
             "| l0 | PPE source | particles | dt [s] | run to [s] | A1 arrival [s] | gauge x = 4 m arrival [s] | wall time of its last session [min] (threads) |",
             "|---|---|---|---|---|---|---|---|"]
    for r in doc["results"]:
        f = (lambda v: "—" if v is None else f"{v:.3f}")
        lines.append(f"| {r['l0'] * 100:g} cm | {r['variant']} | {r['particles']:,} | {r['dt']:.3g} | {r['sim_time']:.2f} | "
                     f"{f(r['A1_arrival_s'])} | {f(r['x4_arrival_s'])} | {r['wall_time_s'] / 60:.1f} ({r['threads']}) |")
    lines += ["", "![centreline free surface at 3 s](convergence_profiles.png)", ""]
    lines += convergence_lines(doc["results"])
    have = {round(r["l0"], 4) for r in doc["results"]}
    missing = [l0 for l0 in ISSUE_SPACINGS if round(l0, 4) not in have]
    if missing:
        lines += [f"Not run yet: l0 = {', '.join(f'{l0 * 100:g} cm' for l0 in missing)} (the convergence study asks for "
                  "them; `python tools/bend_convergence.py --spacings ...` continues from the runs above).", ""]
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
