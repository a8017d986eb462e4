"""CPU threads shared with the other mpsflow runs on the machine (docs/performance.md, "Two runs
at once").

Numba's OpenMP threads spin-wait after each parallel region, and a step has hundreds of regions
(each PCG iteration several). Two runs that each use every core therefore keep preempting each
other's spinning threads and can run tens of times slower than one alone; making the threads
sleep instead (``OMP_WAIT_POLICY=PASSIVE``) cures that but doubles the cost of a small run alone.
So a stepping run shares the cores instead: it registers itself (a heartbeat file per process in
a per-user folder of the temp directory) and, at most once a second, sets its thread count to
cores ÷ (runs stepping now), at least 1. Alone it keeps every core. A thread count given by the
user (``--threads``, :func:`fix`) or ``MPSFLOW_SHARE_THREADS=0`` turns this off. Results depend
on the thread count at round-off (parallel reductions), so a run that changed its thread count is
not bitwise the run that kept it: give ``--threads`` for bitwise reproducible runs.
"""

from __future__ import annotations

import atexit
import os
import tempfile
import time
from pathlib import Path

from .errors import CaseError

#: How often a stepping run looks for others, and how old a heartbeat may be to count [s].
CHECK_EVERY_S = 1.0
ALIVE_S = 5.0


def registry() -> Path:
    uid = os.getuid() if hasattr(os, "getuid") else 0
    return Path(os.environ.get("MPSFLOW_RUN_REGISTRY", Path(tempfile.gettempdir()) / f"mpsflow-runs-{uid}"))


class ThreadShare:
    """The process's share of the cores: :meth:`adapt` is called at every step (cheap)."""

    def __init__(self):
        self.enabled = os.environ.get("MPSFLOW_SHARE_THREADS", "1") != "0"
        self.cores = None  # the thread pool's size (NUMBA_NUM_THREADS), read at the first step
        self.me = None
        self._next = 0.0
        self.changes: list[tuple[float, int]] = []  # (wall time since the first step, threads)
        self._t0 = None

    def fix(self) -> None:
        """The user chose the thread count: keep it."""
        self.enabled = False

    def others(self, now: float | None = None) -> int:
        """Other processes stepping now (a heartbeat younger than ALIVE_S); stale files removed."""
        now = time.time() if now is None else now
        n = 0
        try:
            entries = list(registry().iterdir())
        except OSError:
            return 0
        for f in entries:
            if f == self.me or not f.name.isdigit():
                continue
            try:
                age = now - f.stat().st_mtime
                os.kill(int(f.name), 0)
            except ProcessLookupError:
                f.unlink(missing_ok=True)
                continue
            except (OSError, ValueError):
                continue
            n += age < ALIVE_S
        return n

    def _heartbeat(self) -> None:
        if self.me is None:
            reg = registry()
            reg.mkdir(parents=True, exist_ok=True)
            self.me = reg / str(os.getpid())
            atexit.register(lambda: self.me.unlink(missing_ok=True))
        self.me.touch()

    def adapt(self) -> None:
        if not self.enabled:
            return
        mono = time.monotonic()
        if mono < self._next:
            return
        self._next = mono + CHECK_EVERY_S
        import numba

        if self.cores is None:
            self.cores = numba.config.NUMBA_NUM_THREADS
        if self._t0 is None:
            self._t0 = mono
        if self.cores <= 1:
            return
        try:
            self._heartbeat()
            want = max(1, self.cores // (1 + self.others()))
        except OSError:  # no writable temp directory: keep the threads
            return
        if want != numba.get_num_threads():
            numba.set_num_threads(want)
            self.changes.append((mono - self._t0, want))


SHARE = ThreadShare()


def fix() -> None:
    SHARE.fix()


def check_threads(threads) -> None:
    """``--threads``: 1 to the cores Numba can use (:class:`CaseError` otherwise)."""
    if threads is None:
        return
    import numba

    most = numba.config.NUMBA_NUM_THREADS
    if not 1 <= threads <= most:
        raise CaseError(f"--threads: [threads] must be between 1 and {most} (the cores Numba can use), got {threads}")
