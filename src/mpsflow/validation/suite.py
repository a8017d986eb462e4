"""The validation suite: the modes' settings and :class:`Suite`, which runs the registered checks (``CHECKS``, one module each in ``checks/``)
into a report folder and keeps their records."""

from __future__ import annotations

import time
from pathlib import Path

from .metrics import metric

#: Settings of the two modes. Spacings of the dam breaks are given as divisions of the column
#: width a (l0 = a / N; Lobovský: of the water depth H, l0 = H / N, so that a/30 of the 2a-high
#: column and H/60 put the same number of particles over the depth); the bend depths map to the
#: l0 that makes each depth whole layers.
MODES = {
    "quick": {
        "hydrostatic": {"t_end": 1.0, "t_avg": 0.1, "spacing_2d": 0.01, "spacing_3d": 0.01},
        "collapse_onset": {"divisions": [20, 30, 45], "t": 0.002, "t_later": 0.008,
                           "divisions_3d": [18, 24], "t_3d": 0.0075, "push_divisions": [30, 60]},
        "dambreak_2d": {"divisions": 30, "T_end": 4.5},
        "lobovsky": {"divisions": [15, 30, 60], "t_star_end_h300": 7.0, "t_star_end_h600": 1.8},
        "ritter": {"spacing": 0.01, "times": [0.5, 0.625, 0.75, 0.875, 1.0]},
        "convergence": {"divisions_2d": [15, 30, 60], "T_end_2d": 3.0,
                        "divisions_3d": [8, 16, 32], "T_end_3d": 1.5},
        "bend": {"depths": {"0.58": 0.058}, "end_time": 4.0, "profile_times": [3.0]},
    },
    "full": {
        "hydrostatic": {"t_end": 1.0, "t_avg": 0.1, "spacing_2d": 0.005, "spacing_3d": 0.0075},
        "collapse_onset": {"divisions": [30, 45, 67.5], "t": 0.002, "t_later": 0.008,
                           "divisions_3d": [24, 36], "t_3d": 0.0075, "push_divisions": [30, 60]},
        "dambreak_2d": {"divisions": 45, "T_end": 4.5},
        "lobovsky": {"divisions": [20, 40, 80], "t_star_end_h300": 7.0, "t_star_end_h600": 1.8},
        "ritter": {"spacing": 0.005, "times": [0.5, 0.625, 0.75, 0.875, 1.0]},
        "convergence": {"divisions_2d": [20, 40, 80], "T_end_2d": 3.0,
                        "divisions_3d": [12, 24, 48], "T_end_3d": 1.5},
        "bend": {"depths": {"0.58": 0.058, "0.68": 0.68 / 12, "0.78": 0.06}, "end_time": 8.0,
                 "profile_times": [3.0, 5.0, 7.0]},
    },
}
#: Where the wall time of each mode's last committed run is recorded (report.json, wall_time_s).
MODE_TIME = {"quick": "its last run's time: docs/validation/report.json",
             "full": "its last run's time: docs/validation/full/report.json"}

def _cases_dir() -> Path:
    """The shipped case files the checks run: ``mpsflow/cases`` of an installed package (the wheel
    carries them), else ``cases/`` of the source tree; never a ``cases/`` of the working folder."""
    package = Path(__file__).resolve().parents[1]
    for c in (package / "cases", package.parents[1] / "cases"):
        if (c / "dambreak_2d.toml").exists():
            return c
    raise FileNotFoundError(f"the shipped case files (cases/*.toml) are missing from {package / 'cases'}: "
                            "reinstall mpsflow (pip install .)")


def _registry() -> dict:
    from .checks import bend, collapse_onset, convergence, dambreak_2d, hydrostatic, lobovsky, ritter

    # each entry looks its function up when called, so that a check module imported on its own
    # first (it imports this module, which builds the registry) is complete by then
    return {"hydrostatic_2d": lambda s: hydrostatic.hydrostatic(s, 2),
            "hydrostatic_3d": lambda s: hydrostatic.hydrostatic(s, 3),
            "collapse_onset": lambda s: collapse_onset.collapse_onset(s),
            "dambreak_2d": lambda s: dambreak_2d.dambreak_2d(s), "lobovsky": lambda s: lobovsky.lobovsky(s),
            "ritter": lambda s: ritter.ritter(s), "convergence": lambda s: convergence.convergence(s),
            "bend": lambda s: bend.bend(s)}


#: The checks, in report order: name -> function(suite) -> record.
CHECKS = _registry()


class Suite:
    """Runs the checks of one mode into ``out`` and keeps their records."""

    def __init__(self, out: Path, mode: str = "quick", log=print, device: str = "cpu", precision: str = "float64",
                 scheme: str | None = None, method: tuple = ()):
        self.out, self.mode, self.log = Path(out), mode, log
        self.device, self.precision = device, precision
        from ..config import DEFAULT_SCHEME

        self.scheme = scheme or DEFAULT_SCHEME  # method.scheme of every case (docs/method.md §7); a check's keys win
        self.method = tuple(method)  # "method.KEY=VALUE" for every case, after the scheme; a check's own keys win
        self.settings = MODES[mode]
        self.figdir = self.out / "figures"
        self.figdir.mkdir(parents=True, exist_ok=True)
        self.cases = _cases_dir()
        self.records: list[dict] = []
        self.cache: dict = {}  # dam-break histories shared by checks

    # -- helpers -----------------------------------------------------------------------------
    def case(self, name, spacing=None, overrides=()):
        from ..config import load_case

        scheme = [f"method.scheme={self.scheme!r}"]  # over a case's own (the bend's files name 'paper')
        return load_case(self.cases / f"{name}.toml", overrides=scheme + list(self.method) + list(overrides),
                         spacing=spacing)

    def figure(self, fig, name: str) -> str:
        from ..plot import _plt

        path = self.figdir / name
        fig.savefig(path, dpi=80)
        _plt().close(fig)
        return f"figures/{name}"

    def dambreak(self, name: str, a: float, divisions: int, T_end: float, dt_power: int = 1):
        """(T, Z, h/H0) of the dam break ``name`` at l0 = a / divisions, to T = t sqrt(2g/a).
        ``dt_power`` 2: below the case's spacing dt shrinks like l0² (instead of l0)."""
        from ..runner import check_stability, make_simulation
        from .analysis import dambreak_history

        case = self.case(name, spacing=a / divisions)
        if dt_power == 2:
            base = self.case(name)
            if case.l0 < base.l0:
                case = self.case(name, spacing=a / divisions,
                                 overrides=[f"time.dt={base.time['dt'] * (case.l0 / base.l0) ** 2!r}"])
        key = (name, divisions, case.time["dt"])
        have = self.cache.get(key)
        if have is not None and have[0][-1] >= T_end - 1e-9:
            T, Z, H = have
            m = T <= T_end + 1e-9
            return T[m], Z[m], H[m]
        sim = make_simulation(case, self.device, self.precision)
        hist = dambreak_history(sim, a, T_end, check=lambda st: check_stability(sim, st))
        if sim.last.lost_particles:  # the particle count never changes; lost ones are only counted
            self.log(f"  {name} a/{divisions}: {sim.last.lost_particles} particles lost")
        self.cache[key] = hist
        return hist

    # -- checks ------------------------------------------------------------------------------

    CHECKS = tuple(CHECKS)

    def check_function(self, name: str):
        """The function that runs check ``name`` (one of CHECKS) on this suite and returns its record."""
        return lambda: CHECKS[name](self)

    def run_check(self, name: str) -> dict:
        fn = self.check_function(name)
        from ..config import CaseError
        from ..runner import Unstable

        t0 = time.perf_counter()
        try:
            rec = fn()
        except Unstable as e:  # the check fails; the suite goes on
            rec = {"title": f"{name}: a run went unstable", "settings": {}, "figures": [],
                   "metrics": [metric("runs finished without going unstable", 0.0, "", 1.0, ">=")],
                   "notes": f"unstable: {e}"}
            self.log(f"  {name}: unstable: {e}")
        except CaseError as e:  # the report's settings are refused by one of the check's cases: it fails, the suite goes on
            rec = {"title": f"{name}: a case refused the report's settings", "settings": {}, "figures": [],
                   "metrics": [metric("the check's cases accept the report's settings", 0.0, "", 1.0, ">=")],
                   "notes": f"refused: {e}"}
            self.log(f"  {name}: refused: {e}")
        rec = {"name": name, **rec, "runtime_s": time.perf_counter() - t0}
        verdicts = [m["passed"] for m in rec["metrics"] if m["passed"] is not None]
        rec["passed"] = all(verdicts) if verdicts else None
        self.records.append(rec)
        return rec


