"""Output folders: created with a marker, replaced only when mpsflow wrote them.

A run (or a validation report) writes ``.mpsflow-run`` into its folder before anything else: a
small JSON record with the run's id, what wrote it and when. ``--overwrite`` replaces a folder
only when it holds that marker and nothing but the entries mpsflow writes, and never the current
directory, a parent of it, the home directory (or a parent of it), a filesystem root or a
repository root. Anything else is refused with one line (:class:`RunError`, exit 3): a run never
deletes what it did not write.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import uuid
from datetime import datetime, timezone
from pathlib import Path

MARKER = ".mpsflow-run"

# Top-level entries that `mpsflow run`, `mpsflow plot` and `mpsflow validate` write into a folder.
WRITTEN = frozenset({
    MARKER, "particles.pvd", "vtk", "probes.csv", "summary.json", "case.toml", "log.txt",
    "centreline_profiles.csv", "checkpoints", "figures", "geometry", "motion", "meshes",
    "report.json", "report.html", "report.md", "runs",
})
_TEMPORARY = re.compile(r"^\..+\.tmp\d+$")  # output.atomic_write's temporary names


class RunError(RuntimeError):
    """A run could not start (bad output folder, nothing to resume): exit 3."""


def _written_by_mpsflow(name: str) -> bool:
    return name in WRITTEN or bool(_TEMPORARY.match(name))


def why_not_replaceable(out: Path) -> str | None:
    """Why ``--overwrite`` must not replace ``out`` (None: it may)."""
    r = Path(out).resolve()
    cwd, home = Path.cwd().resolve(), Path.home().resolve()
    if r == cwd or r in cwd.parents:
        return "it is the current directory or a parent of it"
    if r == home or r in home.parents:
        return "it is the home directory or a parent of it"
    if r.parent == r:
        return "it is a filesystem root"
    if (r / ".git").exists():
        return "it is a repository root (it holds .git)"
    if not (r / MARKER).is_file():
        return f"mpsflow did not write it (no {MARKER} marker)"
    foreign = sorted(e.name for e in r.iterdir() if not _written_by_mpsflow(e.name))
    if foreign:
        return f"it holds {foreign[0]!r}, which mpsflow did not write"
    return None


def write_marker(out: Path, kind: str) -> str:
    """Write the marker (the first file of a new output folder); returns the run id."""
    run_id = uuid.uuid4().hex
    rec = {"id": run_id, "kind": kind, "created": datetime.now(timezone.utc).isoformat(timespec="seconds")}
    with open(Path(out) / MARKER, "w") as f:
        f.write(json.dumps(rec) + "\n")
    return run_id


def prepare(out: Path, overwrite: bool, kind: str = "run") -> Path:
    """Make ``out`` ready for a new run: create it (or take it empty), or, with ``overwrite``,
    remove what an earlier mpsflow run wrote there; then write the marker."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise RunError(f"{out}: exists and is not a folder; choose another --out")
    if out.exists() and any(out.iterdir()):
        if not overwrite:
            raise RunError(f"{out}: output folder exists and is not empty; pass --overwrite to replace it "
                           "(or --resume to continue the run in it)")
        reason = why_not_replaceable(out)
        if reason:
            raise RunError(f"{out}: --overwrite refused: {reason}; choose a new --out folder")
        for entry in out.iterdir():
            if entry.is_dir() and not entry.is_symlink():
                shutil.rmtree(entry)
            else:
                os.remove(entry)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:  # a parent that is a file, a read-only or special file system
        raise RunError(f"{out}: cannot create the output folder ({e.strerror}); choose another --out") from None
    write_marker(out, kind)
    return out
