"""The report of a validation run: ``report.json``, ``report.html`` and ``report.md``, written
from the checks' records alone."""

from __future__ import annotations

import html
import json
import math
import re

from .._version import __version__
from ..config import DEFAULT_SCHEME
from ..runner import git_commit
from .suite import Suite

def report_dict(suite: Suite, started: str, wall: float, complete: bool, threads: int) -> dict:
    from ..runner import machine_info

    recs = suite.records
    return {"mpsflow": __version__, "commit": git_commit(), "mode": suite.mode, "started": started, "wall_time_s": wall,
            "complete": complete, "threads": threads, "device": suite.device, "precision": suite.precision,
            "scheme": getattr(suite, "scheme", DEFAULT_SCHEME), "method": list(getattr(suite, "method", ())),
            "machine": machine_info(), "settings": suite.settings,
            "passed": sum(r["passed"] is True for r in recs), "failed": sum(r["passed"] is False for r in recs),
            "checks": recs}


def _scheme(rep: dict) -> str:
    """The report's scheme and the method keys set on top of it (``--set``)."""
    return rep.get("scheme", "paper") + "".join(f", {kv}" for kv in rep.get("method", []))


def _fmt(v) -> str:
    if v is None:
        return "—"
    if isinstance(v, float):
        if not math.isfinite(v):
            return "n/a"
        return f"{v:.4g}"
    return html.escape(str(v))


def report_html(rep: dict) -> str:
    """The report as one HTML page (figures referenced beside it, under figures/)."""
    e = html.escape
    verdict = {True: '<b class="ok">pass</b>', False: '<b class="bad">FAIL</b>', None: "reported"}
    m = rep["machine"]
    out = [
        "<!DOCTYPE html><html><head><meta charset='utf-8'><title>mpsflow validation report</title><style>",
        "body{font-family:sans-serif;max-width:1250px;margin:auto;padding:1em;color:#222}"
        "table{border-collapse:collapse;margin:.5em 0}td,th{border:1px solid #bbb;padding:3px 7px;font-size:13px}"
        "th{background:#eee}.ok{color:#080}.bad{color:#b00}img{max-width:100%;border:1px solid #ddd;margin:4px 0}"
        "p.note{font-size:13px;color:#444}code{background:#f4f4f4}",
        "</style></head><body>",
        f"<h1>mpsflow validation report ({e(rep['mode'])})</h1>",
        f"<p>mpsflow {e(rep['mpsflow'])} (commit {e(str(rep.get('commit')))}), started {e(rep['started'])}, {rep['wall_time_s']:.0f} s wall time"
        f"{'' if rep['complete'] else ' — <b>incomplete</b>'}; device {e(str(rep.get('device')))} "
        f"({e(str(rep.get('precision')))}), scheme {e(_scheme(rep))}, {rep['threads']} threads on {e(str(m['cpu']))} "
        f"({m['cpus']} CPUs), Python {e(m['python'])}, NumPy {e(m['numpy'])}, Numba {e(m['numba'])}, {e(m['platform'])}.</p>",
        f"<p>{rep['passed']} checks passed, {rep['failed']} failed. Every number below comes from the runs of this "
        "report; tolerances are fixed in the checks, <code>mpsflow/validation/checks/</code>.</p>",
        "<table><tr><th>check</th><th>verdict</th><th>run time [s]</th><th>what failed</th></tr>",
    ]
    for r in rep["checks"]:
        failed = "; ".join(f"{mt['name']} = {_fmt(mt['value'])} {mt['unit']} (tolerance {mt['compare']} "
                           f"{_fmt(mt['tolerance'])})" for mt in r["metrics"] if mt["passed"] is False)
        out.append(f"<tr><td><a href='#{e(r['name'])}'>{e(r['title'])}</a></td><td>{verdict[r['passed']]}</td>"
                   f"<td>{r['runtime_s']:.1f}</td><td>{e(failed)}</td></tr>")
    out.append("</table>")
    for r in rep["checks"]:
        out.append(f"<h2 id='{e(r['name'])}'>{e(r['title'])} — {verdict[r['passed']]}</h2>")
        out.append(f"<p class='note'>{e(r['notes'])}</p>")
        out.append("<p class='note'>settings: " + e(json.dumps(r["settings"])) + f"; run time {r['runtime_s']:.1f} s</p>")
        out.append("<table><tr><th>quantity</th><th>value</th><th>tolerance</th><th>verdict</th><th>reference</th></tr>")
        for mt in r["metrics"]:
            tol = "—" if mt["tolerance"] is None else f"{mt['compare']} {_fmt(mt['tolerance'])}"
            out.append(f"<tr><td>{e(mt['name'])}</td><td>{_fmt(mt['value'])} {e(mt['unit'])}</td><td>{e(tol)}</td>"
                       f"<td>{verdict[mt['passed']]}</td><td>{e(mt['reference'])}</td></tr>")
        out.append("</table>")
        det = r.get("details", {})
        if r["name"] == "ritter" and det.get("checkpoints"):
            out.append("<table><tr><th>t [s]</th><th>check point</th><th>x [m]</th><th>h Ritter [m]</th><th>h mpsflow [m]</th></tr>")
            for c in det["checkpoints"]:
                out.append(f"<tr><td>{c['t']:g}</td><td>{e(c['location'])}</td><td>{c['x']:.4g}</td>"
                           f"<td>{c['h_ritter']:.4g}</td><td>{c['h_mpsflow']:.4g}</td></tr>")
            out.append("</table>")
        if r["name"] == "bend" and "maxima_table" in det:
            out.append("<p>Probe maxima [Pa] for the three depths (paper Fig. 7):</p><pre>" + e(det["maxima_table"]) + "</pre>")
        for f in r["figures"]:
            out.append(f"<div><img src='{e(f)}' alt='{e(f)}'></div>")
    out.append("</body></html>")
    return "\n".join(out)


def report_markdown(rep: dict) -> str:
    """The report's numbers as Markdown (``report.md``), for reading on a forge."""
    v = {True: "pass", False: "**FAIL**", None: "reported"}
    m = rep["machine"]
    lines = [f"# mpsflow validation report ({rep['mode']})", "",
             f"mpsflow {rep['mpsflow']} (commit {rep.get('commit')}), {rep['started']}, {rep['wall_time_s']:.0f} s on {rep['threads']} threads "
             f"({m['cpu']}), scheme {_scheme(rep)}; {rep['passed']} checks passed, {rep['failed']} failed. "
             f"Generated by `mpsflow validate --{rep['mode']}"
             + (f" --scheme {rep['scheme']}" if rep.get("scheme", "paper") != DEFAULT_SCHEME else "")
             + "".join(f" --set {kv}" for kv in rep.get("method", []))
             + "`; figures and the full page: `report.html`.", ""]
    for r in rep["checks"]:
        lines += [f"## {r['title']} — {v[r['passed']]} ({r['runtime_s']:.0f} s)", "",
                  "| quantity | value | tolerance | verdict |", "|---|---|---|---|"]
        for mt in r["metrics"]:
            tol = "" if mt["tolerance"] is None else f"{mt['compare']} {_fmt(mt['tolerance'])}"
            lines.append(f"| {mt['name']} | {_fmt(mt['value'])} {mt['unit']} | {tol} | {v[mt['passed']]} |")
        lines += ["", r["notes"], ""]
        lines += [f"![{f}]({f})" for f in r["figures"] if f.endswith(".png")] + [""]
    return "\n".join(lines)




_HERE = re.compile(r"; (here [-+0-9.eE]+)")


def _cell(text: str) -> str:
    """Text for a Markdown table cell (a | inside a name would end the cell)."""
    return text.replace("|", "\\|")


def _key(name: str) -> str:
    """A metric's name without the value some names carry, so that reports line up."""
    return _HERE.sub("", name)


def comparison_markdown(reps: list[dict], sources: list[str]) -> str:
    """Several reports side by side (``mpsflow validate --compare``; e.g. the schemes of
    docs/method.md §7): per check, each report's verdict and run time, then every metric's value
    and verdict in each, with its tolerance. A check or metric a report lacks shows "—"."""
    v = {True: "pass", False: "**FAIL**", None: "reported"}
    label = [f"{_scheme(r)} ({r.get('mode')}, {r.get('commit')})" for r in reps]
    lines = ["# mpsflow validation reports side by side", "",
             "Generated by `mpsflow validate --compare " + " ".join(sources) + "` from their `report.json` files; "
             "no number here is typed in.", "",
             "| report | folder | checks passed / failed | complete | wall time [s] | threads |",
             "|---|---|---|---|---|---|"]
    for lab, src, r in zip(label, sources, reps):
        lines.append(f"| {lab} | `{src}` | {r['passed']} / {r['failed']} | {'yes' if r['complete'] else '**no**'} | "
                     f"{r['wall_time_s']:.0f} | {r['threads']} |")
    names = []
    for r in reps:
        names += [c["name"] for c in r["checks"] if c["name"] not in names]
    for name in names:
        recs = [next((c for c in r["checks"] if c["name"] == name), None) for r in reps]
        title = next(c["title"] for c in recs if c is not None)
        lines += ["", f"## {title}", "",
                  "| quantity | tolerance | " + " | ".join(label) + " |",
                  "|---|---|" + "---|" * len(reps),
                  "| **verdict** (run time) | | " + " | ".join(
                      "not run" if c is None else f"{v[c['passed']]} ({c['runtime_s']:.0f} s)" for c in recs) + " |"]
        metrics = []
        for c in recs:
            for mt in (c or {}).get("metrics", []):
                if _key(mt["name"]) not in metrics:
                    metrics.append(_key(mt["name"]))
        for mname in metrics:
            cells, tol = [], ""
            for c in recs:
                mt = None if c is None else next((m for m in c["metrics"] if _key(m["name"]) == mname), None)
                if mt is None:
                    cells.append("—")
                    continue
                if not tol and mt["tolerance"] is not None:
                    tol = f"{mt['compare']} {_fmt(mt['tolerance'])}"
                mark = "" if mt["passed"] is None else f" {v[mt['passed']]}"
                own = _HERE.search(mt["name"])  # a value the metric's name carries ("...; here 3.98")
                cells.append(f"{_fmt(mt['value'])} {mt['unit']}{mark}".strip() + (f" ({own.group(1)})" if own else ""))
            lines.append(f"| {_cell(mname)} | {tol} | " + " | ".join(_cell(c) for c in cells) + " |")
    return "\n".join(lines) + "\n"
