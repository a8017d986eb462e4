"""Write the measured numbers into the documents, from the files that measured them.

    python tools/docs_numbers.py          # rewrite the generated blocks
    python tools/docs_numbers.py --check  # exit 1 when a block differs from its sources (a test runs this)

A generated block sits between ``<!-- numbers:NAME -->`` and ``<!-- /numbers:NAME -->``:

* docs/notes/status.md ``status``: every check of the committed validation report
  (``docs/validation/report.json``, from ``mpsflow validate --quick``), its verdict and its judged
  numbers with their tolerances; the speed from ``benchmarks/results/step_cost.json``;
* README.md ``trust``: each check of that report with its verdict, in one table row;
* README.md ``quickstart``: the main job's measured time (``benchmarks/results/quickstart.json``,
  from ``python benchmarks/quickstart_time.py``); ``suite``: the test command's
  (``benchmarks/results/suite_time.json``, from ``python benchmarks/suite_time.py``);
* docs/performance.md ``current``: the benchmarks' current tables, each with its date, commit,
  machine and the command that reproduces it.

No number in these blocks is typed: edit the source (rerun the script that writes it) instead.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
REPORT = ROOT / "docs" / "validation" / "report.json"
PAPER_REPORT = ROOT / "docs" / "validation" / "schemes" / "paper" / "report.json"


def _load(path: Path) -> dict:
    return json.loads(path.read_text())


def _g(v: float, digits: int = 3) -> str:
    return f"{v:.{digits}g}"


def _machine(doc: dict) -> str:
    m = doc.get("machine", {})
    return (f"{m.get('cpu', '?')}, {m.get('cpus', '?')} cores, Python {m.get('python', '?')}, "
            f"Numba {m.get('numba', '?')}")


def _provenance(doc: dict) -> str:
    return f"{doc.get('date', doc.get('started', '?'))}, commit {doc.get('commit') or '?'}, {_machine(doc)}"


def _value_with_unit(m: dict) -> str:
    return _g(m["value"], 3) + (f" {m['unit']}" if m.get("unit") else "")


def _rel(case: str) -> str:
    """A case path as the repository names it (benchmark files may hold the absolute path of the
    checkout they ran in)."""
    parts = Path(case).parts
    if "cases" in parts:
        i = len(parts) - 1 - parts[::-1].index("cases")
        return str(Path(*parts[i:]))
    return case


# ------------------------------------------------------------------------------- README
def readme_status() -> str:
    rep = _load(REPORT)
    out = [f"From the validation report `docs/validation/report.json` (`mpsflow validate --{rep['mode']}`, "
           f"{_provenance(rep)}, {rep['wall_time_s'] / 60:.0f} minutes on {rep['threads']} threads): "
           f"{rep['passed']} checks pass, {rep['failed']} fail. Judged numbers, each with its tolerance (the "
           "report has every number, its reference and the notes):", ""]
    for c in rep["checks"]:
        verdict = {True: "pass", False: "**fail**", None: "reported"}[c["passed"]]
        out.append(f"- **{c['title']}** — {verdict}")
        for m in c["metrics"]:
            if m["passed"] is None:
                continue
            mark = "" if m["passed"] else " ✗"
            out.append(f"  - {m['name']}: {_value_with_unit(m)} ({m['compare']} {_g(m['tolerance'])}){mark}")
    full = ROOT / "docs" / "validation" / "full" / "report.json"
    if full.exists():
        f = _load(full)
        out += ["", f"The last full report (`docs/validation/full/report.json`, `mpsflow validate --full`, "
                f"{_provenance(f)}, {f['wall_time_s'] / 60:.0f} minutes): {f['passed']} checks pass, "
                f"{f['failed']} fail (run at the commit it names, with that commit's checks)."]
    sc = _load(RESULTS / "step_cost.json")
    rows = {r["threads"]: r for r in sc["results"]}
    best = rows[max(rows)]
    out += ["", f"Speed (`benchmarks/results/step_cost.json`, {_provenance(sc)}): "
            f"{_g(best['us_per_particle_step'])} µs per particle-step on {max(rows)} threads"
            + (f", {_g(rows[1]['us_per_particle_step'])} on one" if 1 in rows and max(rows) != 1 else "")
            + f", {best['particles']['total']:,} particles (`{_rel(sc['case'])}`), "
            f"{_g(best['ppe_iterations_mean'])} PPE iterations per step. Tables, with the paper's timings beside "
            "ours: `docs/performance.md`."]
    return "\n".join(out)


def readme_trust() -> str:
    """The README's short table: each check of the committed quick report (the default scheme's) and
    its verdict, beside the paper's scheme's report (``docs/validation/schemes/paper/``)."""
    rep = _load(REPORT)
    other = _load(PAPER_REPORT) if PAPER_REPORT.exists() else None

    def verdict(c):
        if c is None:
            return "—"
        judged = [m for m in c["metrics"] if m["passed"] is not None]
        failed = sum(not m["passed"] for m in judged)
        return {True: "agrees", False: f"does not agree ({failed} of {len(judged)} measures off)",
                None: "reported"}[c["passed"]]

    head = f"| check (`mpsflow validate --{rep['mode']}`, {rep['started'][:10]}) | scheme `{rep.get('scheme') or 'paper'}` |"
    out = [head + (f" scheme `{other.get('scheme') or 'paper'}` ({other['started'][:10]}) |" if other else ""),
           "|---|---|" + ("---|" if other else "")]
    theirs = {c["name"]: c for c in other["checks"]} if other else {}
    for c in rep["checks"]:
        out.append(f"| {c['title']} | {verdict(c)} |" + (f" {verdict(theirs.get(c['name']))} |" if other else ""))
    return "\n".join(out)


def readme_quickstart() -> str:
    q = _load(RESULTS / "quickstart.json")
    return (f"The first command simulates the paper's case — the 0.58 m dam break through the 90° bend — at a "
            f"coarse spacing (l0 = {q['spacing']:g} m, {q['particles']:,} particles, dt scaled to "
            f"{q['dt'] * 1e3:.2g} ms) to t = {q['end_time']:g} s and renders its figures into "
            f"`{q['out']}/figures/`: {q['wall_minutes']:.0f} minutes on {q['machine']['cpus']} cores "
            f"({q['machine']['cpu']}; `python benchmarks/quickstart_time.py`, {q['date']}).")


def readme_suite() -> str:
    q = _load(RESULTS / "suite_time.json")
    return (f"The second command installs in {q['install_seconds']:.0f} s and runs the suite in "
            f"{q['test_seconds'] / 60:.1f} minutes ({q['tally']}) from a clean clone in a fresh venv"
            + (", the first run's kernel compilation included," if q.get("numba_cache", "").startswith("cold") else "")
            + " on "
            f"{q['machine']['cpus']} cores ({q['machine']['cpu']}; `python benchmarks/suite_time.py`, "
            f"{q['date']}, commit {q['commit']}).")


# --------------------------------------------------------------------------- performance
def performance_current() -> str:
    out = []
    sc = _load(RESULTS / "step_cost.json")
    r0 = sc["results"][0]
    out += [f"### Step cost (`{sc.get('command', 'python benchmarks/step_cost.py')}`)", "",
            f"{_provenance(sc)}. `{_rel(sc['case'])}`, {r0['particles']['total']:,} particles, "
            f"{r0['warmup_steps']} warm-up steps then {r0['steps']} timed; medians of the repeats (listed).", "",
            "| threads | s / step | µs / particle-step (repeats) | PPE iterations / step | µs / particle / PPE iteration |",
            "|---|---|---|---|---|"]
    for r in sc["results"]:
        reps = ", ".join(_g(v) for v in r.get("repeats_us_per_particle_step", []))
        out.append(f"| {r['threads']} | {r['seconds_per_step']:.3f} | **{_g(r['us_per_particle_step'])}** ({reps}) | "
                   f"{r['ppe_iterations_mean']:.1f} | {r['us_per_particle_ppe_iteration']:.3f} |")
    last = sc["results"][-1]
    shares = sorted(last["stage_share"].items(), key=lambda kv: -kv[1])
    out += ["", f"Share of each stage ({last['threads']} threads): "
            + ", ".join(f"{k} {v * 100:.1f} %" for k, v in shares) + "."]

    b = _load(RESULTS / "bench_dambreak_3d.json")
    out += ["", f"### Devices (`{b.get('command', 'mpsflow bench')}`)", "", f"{_provenance(b)}.", "", b["markdown"].strip()]

    cr_path = RESULTS / "concurrent_runs.json"
    if cr_path.exists():
        cr = _load(cr_path)
        out += ["", f"### Two runs at once (`{cr.get('command', 'python benchmarks/concurrent_runs.py')}`)", "",
                f"{_provenance(cr)}. `{_rel(cr['case'])}` at l0 = {cr['spacing']:g} m, "
                f"{cr['results'][0]['particles']:,} particles, {cr['steps']} timed steps after {cr['warmup']}; "
                f"a pair's time is {cr['pair_statistic']}.", "",
                "| configuration | environment | threading layer | alone [s / step] | each of two at once [s / step] | two ÷ alone | alone ÷ spin's alone |",
                "|---|---|---|---|---|---|---|"]
        spin = next((r for r in cr["results"] if r["config"] == "spin"), cr["results"][0])
        for r in cr["results"]:
            env = " ".join(f"`{k}={v}`" for k, v in r["environment"].items()) or "—"
            out.append(f"| {r['config']} | {env} | {r['threading_layer']} | {r['single_seconds_per_step']:.3f} | "
                       f"{r['pair_seconds_per_step']:.3f} | {r['pair_over_single']:.2f} | "
                       f"{r['single_seconds_per_step'] / spin['single_seconds_per_step']:.2f} |")

    ab_path = RESULTS / "commit_ab.json"
    if ab_path.exists():
        ab = _load(ab_path)
        out += ["", f"### A change against its base, interleaved (`python benchmarks/commit_ab.py {ab['base']}`)", "",
                f"{_provenance(ab)}. `{_rel(ab['case'])}`, {ab['particles']:,} particles, {ab['threads']} threads, "
                f"{ab['warmup']} warm-up then {ab['steps']} timed steps, {ab['repeat']} repeats, base and head "
                "alternating.", "",
                "| tree | µs / particle-step (repeats) | median | PPE iterations / step |", "|---|---|---|---|"]
        for k, label in (("base", f"base {ab['base']}"), ("head", f"head {ab['commit']}")):
            reps = ", ".join(_g(v) for v in ab["us_per_particle_step"][k])
            out.append(f"| {label} | {reps} | **{_g(ab['median_us'][k])}** | {_g(ab['ppe_iterations_mean'][k][0])} |")
        out += ["", f"Head ÷ base: {ab['ratio_head_over_base']:.3f}."]

    out += _pressure_models()
    out += _probe_cost()
    out += _geometry_and_files()
    gpu = sorted(RESULTS.glob("gpu_*.json"))
    out += ["", "### GPU", ""]
    if gpu:
        for g in gpu:
            d = _load(g)
            out += [f"`{g.relative_to(ROOT)}`: {_provenance(d)}.", "", d.get("markdown", "").strip(), ""]
    else:
        out.append("Not timed yet: no GPU has been lent to a session that could run `benchmarks/gpu_check.sh`.")
    return "\n".join(out).rstrip()


def _pressure_models() -> list[str]:
    """The step cost of the pressure models of docs/method.md §7 against the paper's scheme (each
    run of benchmarks/pressure_models.py, its own table: the variants of one table ran interleaved)."""
    out = []
    for name in ("pressure_models.json", "pressure_models_sound_speed.json", "pressure_models_bulk.json",
                 "pressure_models_nearest.json"):
        if (RESULTS / name).exists():
            out += _pressure_models_table(_load(RESULTS / name))
    return out


def _pressure_models_table(pmj: dict) -> list[str]:
    out = ["", f"### The pressure models' step cost (`{pmj.get('command', 'python benchmarks/pressure_models.py')}`)", "",
           f"{_provenance(pmj)}. `{_rel(pmj['case'])}`, {pmj['particles']:,} particles, {pmj['threads']} threads, "
           f"{pmj['warmup']} warm-up then {pmj['steps']} timed steps, {pmj['repeat']} repeats, the variants in turn.",
           "", "| variant | µs / particle-step (repeats) | median | ÷ paper | PPE iterations / step |", "|---|---|---|---|---|"]
    for v, r in pmj["variants"].items():
        reps = ", ".join(_g(x) for x in r["us_per_particle_step"])
        out.append(f"| {v} | {reps} | **{_g(r['median_us'])}** | {r['ratio_to_paper']:.2f} | "
                   f"{_g(r['median_ppe_iterations'])} |")
    return out


def _probe_cost() -> list[str]:
    """One probe row (every pressure probe and level gauge, computed where the particles are) against one step."""
    path = RESULTS / "probe_cost.json"
    if not path.exists():
        return []
    pc = _load(path)
    return ["", f"### Probes sampled every step (`{pc['command']}`)", "",
            f"{_provenance(pc)}. `{_rel(pc['case'])}` at l0 = {pc['l0']:g} m, {pc['particles']:,} particles, "
            f"{pc['threads']} threads; {pc['pressure_probes']} pressure probes and {pc['level_gauges']} level gauges; "
            f"{pc['warmup']} warm-up steps, then {pc['steps']} steps each followed by one probe row, both timed.", "",
            "| step, median [s] | probe row, median [s] | row ÷ step |", "|---|---|---|",
            f"| {pc['step_s_median']:.4f} | {pc['probe_row_s_median']:.4f} | **{pc['row_over_step']:.3f}** |"]


def _geometry_and_files() -> list[str]:
    """The mesh path's cost, the signed-distance libraries and the particle files' writer."""
    out = []
    mg_path = RESULTS / "mesh_geometry.json"
    if mg_path.exists():
        mg = _load(mg_path)
        out += ["", f"### The bend's geometry from meshes (`{mg['command']}`)", "",
                f"{_provenance(mg)}. l0 = {mg['spacing']:g} m, {mg['threads']} threads, "
                f"{len(mg['results'][0]['seconds'])} builds of each, alternating (case loading and mesh reading included).", "",
                "| path | case | seconds (builds) | median | particles | fluid | wall | dummy |", "|---|---|---|---|---|---|---|---|"]
        for r in mg["results"]:
            c = r["particles"]
            out.append(f"| {r['path']} | `{r['cases_file']}` | {', '.join(f'{v:.1f}' for v in r['seconds'])} | "
                       f"**{r['median_s']:.1f} s** | {c['total']:,} | {c['fluid']:,} | {c['wall']:,} | {c['dummy']:,} |")
    sdf_path = RESULTS / "sdf_libraries.json"
    if sdf_path.exists():
        sd = _load(sdf_path)
        out += ["", f"### Signed distance to a mesh: libigl against trimesh (`{sd['command']}`)", "",
                f"{_provenance(sd)}. Seconds for {sd['results'][0]['points']:,} random points (trimesh: timed on "
                "fewer, scaled).", "",
                "| mesh | triangles | libigl, full | libigl, band ±0.05 (as mpsflow asks) | trimesh | largest difference |",
                "|---|---|---|---|---|---|"]
        for r in sd["results"]:
            tm = "n/a" if r.get("trimesh_s_scaled") is None else f"{r['trimesh_s_scaled']:.0f}"
            diff = "" if r.get("max_difference") is None else f"{r['max_difference']:.1e}"
            out.append(f"| {r['mesh']} | {r['triangles']:,} | {r['libigl_full_s']:.2f} | {r['libigl_band_s']:.2f} | {tm} | {diff} |")
    vw_path = RESULTS / "vtu_writer.json"
    if vw_path.exists():
        vw = _load(vw_path)
        out += ["", f"### Particle files (`{vw['command']}`)", "",
                f"{_provenance(vw)}. A frame of `{vw['case']}` after {vw['steps']} steps, {vw['particles']:,} particles; "
                f"the old writer from commit {vw['base']}. VTK's own reader gives back the points and pressures "
                f"bit for bit: {vw['vtk_reader_matches']}.", "",
                "| writer | MB per frame | seconds per frame (repeats) | median |", "|---|---|---|---|"]
        for r in vw["results"]:
            out.append(f"| {r['writer']} | {r['mb']:.1f} | {', '.join(f'{v:.2f}' for v in r['seconds'])} | **{r['median_s']:.2f}** |")
    fw_path = RESULTS / "frame_writing.json"
    if fw_path.exists():
        fw = _load(fw_path)
        out += ["", f"### What writing frames costs a run (`{fw['command']}`)", "",
                f"{_provenance(fw)}. `{fw['case']}`, {fw['steps']} steps on {fw['threads']} threads, a frame every "
                f"{fw['every']} steps against only the first and last, {fw['repeat']} repeats interleaved; the files of "
                f"the two writing modes are byte-identical: {fw['files_identical']}.", "",
                "| frames written | frames | wall time per run [s] (repeats) | median | per extra frame [s] |",
                "|---|---|---|---|---|"]
        for name, m in fw["modes"].items():
            per = "" if m["per_extra_frame_s"] is None else f"**{m['per_extra_frame_s']:.2f}**"
            out.append(f"| {name} | {m['frames']} | {', '.join(f'{v:.1f}' for v in m['wall_s'])} | {m['median_s']:.1f} | {per} |")
    return out


BLOCKS = {
    ROOT / "README.md": {"trust": readme_trust, "quickstart": readme_quickstart, "suite": readme_suite},
    ROOT / "docs" / "notes" / "status.md": {"status": readme_status},
    ROOT / "docs" / "performance.md": {"current": performance_current},
}


def rewrite(text: str, name: str, body: str, path: Path) -> str:
    pat = re.compile(rf"(<!-- numbers:{name} -->\n)(?:.*?\n)?(<!-- /numbers:{name} -->)", re.S)
    if not pat.search(text):
        raise SystemExit(f"{path}: no block <!-- numbers:{name} --> ... <!-- /numbers:{name} -->")
    return pat.sub(lambda m: m.group(1) + body + "\n" + m.group(2), text)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--check", action="store_true", help="exit 1 when a block differs from its sources")
    a = ap.parse_args(argv)
    stale = []
    for path, blocks in BLOCKS.items():
        text = path.read_text()
        new = text
        for name, render in blocks.items():
            new = rewrite(new, name, render(), path)
        if new != text:
            stale.append(path)
            if not a.check:
                path.write_text(new)
    if a.check and stale:
        print("out of date (run python tools/docs_numbers.py): " + ", ".join(map(str, stale)))
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
