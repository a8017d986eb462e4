"""The public Python API: load a case, run it, open a finished run (docs/api.md).

A run's folder is the product (the CLI writes the same one); :class:`Run` reads it back:
``summary.json`` as a dict, ``probes.csv`` as a pandas DataFrame with a ``time`` column, and the
particle frames of ``particles.pvd`` as :class:`Frame` objects, each read on demand.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

from .config import Case, CaseError, _toml_value
from .config import load_case as _load_case

__all__ = ["Frame", "Run", "load_case", "open_run", "run"]


def _overrides(set) -> list[str]:
    """``set``: a mapping ``{"method.gamma": 0.005}`` or ``--set`` strings ``["method.gamma=0.005"]``."""
    if set is None:
        return []
    if isinstance(set, str):
        return [set]
    if hasattr(set, "items"):
        return [f"{key}={_toml_value(value)}" for key, value in set.items()]
    return [str(s) for s in set]


def load_case(path, set=None, spacing: float | None = None) -> Case:
    """The case file at ``path``, with ``set`` overrides (a dict of dotted keys, or ``--set``
    strings) and an optional new ``spacing`` l0 (dt scaled with it, as ``--spacing``).
    Raises :class:`CaseError` with the CLI's one-line message on bad input."""
    return _load_case(path, overrides=_overrides(set), spacing=spacing)


@dataclass(frozen=True)
class Frame:
    """One particle frame: its time and file; :meth:`read` returns its point arrays."""

    time: float
    path: Path

    def read(self) -> dict:
        """The frame's arrays by name (``Points`` (n, 3), ``velocity``, ``pressure``, ``type``,
        ...), as NumPy arrays."""
        from .output import read_vtu

        return read_vtu(self.path)


class Run:
    """A run's output folder, read back. ``case``: the case as run; ``summary``: summary.json;
    ``probes``: probes.csv; ``frames``: the particle frames in time order."""

    def __init__(self, out):
        self.out = Path(out)
        if not (self.out / "summary.json").is_file():
            raise CaseError(f"{self.out}: [summary.json] not a run folder (no summary.json); "
                            f"run a case into it with mpsflow.run(case, out)")

    def __repr__(self) -> str:
        s = self.summary
        return f"Run({str(self.out)!r}, status={s.get('status')!r}, steps={s.get('steps')}, t={s.get('sim_time')})"

    @cached_property
    def case(self) -> Case:
        """The case as run (read once; the summary, probes and frames are read at each access,
        so a run still going shows its latest)."""
        return _load_case(self.out / "case.toml")

    @property
    def summary(self) -> dict:
        return json.loads((self.out / "summary.json").read_text())

    @property
    def probes(self):
        """probes.csv as a pandas DataFrame (``time`` then one column per probe and gauge);
        an empty one when the case has no probes."""
        import pandas as pd

        path = self.out / "probes.csv"
        return pd.read_csv(path) if path.is_file() else pd.DataFrame({"time": []})

    @property
    def frames(self) -> list[Frame]:
        path = self.out / "particles.pvd"
        if not path.is_file():
            return []
        rows = re.findall(r'<DataSet timestep="([^"]+)"[^>]*part="0" file="([^"]+)"', path.read_text())
        return [Frame(float(t), self.out / f) for t, f in rows]


def open_run(out) -> Run:
    """The finished (or stopped) run in folder ``out``."""
    return Run(out)


def run(case_or_path, out, *, end_time: float | None = None, steps: int | None = None,
        threads: int | None = None, device: str | None = None, progress: bool = False,
        overwrite: bool = False, set=None, spacing: float | None = None) -> Run:
    """Simulate a case (a :class:`Case` or a case file's path, then with ``set`` / ``spacing``
    as :func:`load_case`) into folder ``out``, as ``mpsflow run`` does, and return the
    :class:`Run`. ``end_time`` / ``steps`` limit it (default: the case's end time).

    Raises :class:`CaseError` on bad input, ``mpsflow.runner.Unstable`` when the run goes
    unstable (its outputs and last checkpoint kept) and ``mpsflow.outdir.RunError`` when
    ``out`` is not safe to write."""
    from .backends import check_device
    from .runner import check_run_length, run_case
    from .threads import check_threads

    if isinstance(case_or_path, Case):
        if set or spacing is not None:
            raise CaseError("mpsflow.run: [set, spacing] apply to a case file's path; "
                            "for a Case give them to mpsflow.load_case")
        case = case_or_path
    else:
        case = load_case(case_or_path, set=set, spacing=spacing)
    check_threads(threads)
    check_device(device, None)
    check_run_length(steps, end_time, names=("mpsflow.run steps", "mpsflow.run end_time"))
    run_case(case, Path(out), steps=steps, end_time=end_time, device=device, threads=threads,
             progress=progress, overwrite=overwrite, log=print if progress else (lambda *a, **k: None))
    return Run(out)
