"""mpsflow: a fast, validated MPS (Moving Particle Semi-implicit) solver for free-surface flow.

The public API (docs/api.md): :func:`load_case`, :func:`run`, :func:`open_run`, :class:`Run`,
:class:`Frame`, :class:`CaseError`.
"""

from ._version import __version__


def source_digest(root=None) -> str:
    """A hash of every source file of the package (``root``: its folder, default this one)."""
    import hashlib
    from pathlib import Path

    here = Path(root) if root is not None else Path(__file__).resolve().parent
    h = hashlib.sha256()
    for f in sorted(here.rglob("*.py")):
        h.update(f.relative_to(here).as_posix().encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def _numba_cache_by_source() -> None:
    """Numba's on-disk cache of a kernel (``cache=True``) is keyed on the file that holds the kernel,
    not on the ``register_jitable`` functions inlined into it from other files: after an upgrade
    that changed only ``operators.py`` it would load the old machine code, and a run would compute
    with the old physics without a word. So the cache lives in a folder named after
    :func:`source_digest` (under ``$NUMBA_CACHE_DIR`` when that is set, else the user's cache
    folder): changed sources compile afresh. Nothing is written here; Numba creates the folder
    when it first saves a kernel. The variable is set for child processes too."""
    import os

    from numba.core import config

    name = f"numba-{__version__}-{source_digest()}"
    base = os.environ.get("NUMBA_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"), "mpsflow")
    path = base if os.path.basename(os.path.normpath(base)) == name else os.path.join(base, name)
    os.environ["NUMBA_CACHE_DIR"] = path  # numba re-reads its config from the environment
    config.CACHE_DIR = path


_numba_cache_by_source()

from .api import Frame, Run, load_case, open_run, run  # noqa: E402  (after the cache is placed)
from .config import CaseError  # noqa: E402

__all__ = ["CaseError", "Frame", "Run", "__version__", "load_case", "open_run", "run"]
