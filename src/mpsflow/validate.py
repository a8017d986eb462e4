"""``mpsflow validate``: the validation suite (docs/validation/README.md and the bend case, docs/bend/README.md) and its report.

Each check runs its cases, measures, compares with its reference (the data of ``shared/data``
copied into ``mpsflow/refdata``, or a closed-form solution), draws the result against the
reference and its error, and returns a record: metrics (value, tolerance, pass/fail), run time,
settings, figures. ``report.json`` and ``report.html`` (figures beside it, in ``figures/``) are
written from these records alone; no number in the report is typed in.

Checks: ``hydrostatic_2d``, ``hydrostatic_3d``, ``collapse_onset``, ``dambreak_2d``, ``ritter``, ``convergence``,
``bend``, one module each in ``mpsflow/validation/checks/``. ``--quick`` (the default) and
``--full`` differ only in spacings and in how much of the bend case runs (``validation.suite.MODES``).
This module is the command; the suite is ``mpsflow.validation.suite``, the report writer
``mpsflow.validation.report``.
"""

from __future__ import annotations

import json
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

from .config import DEFAULT_SCHEME, SCHEMES
from .output import atomic_write
from .validation.report import _fmt, report_dict, report_html, report_markdown
from .validation.suite import MODE_TIME, MODES, Suite, _cases_dir, metric  # noqa: F401  (the suite's names, for users and tests)


def run_validate(args) -> int:
    import numba

    from .runner import RunError, prepare_out_dir

    from .threads import check_threads
    from .config import CaseError

    if args.compare:
        return run_compare(args)
    mode = "full" if args.full else "quick"
    try:
        check_threads(args.threads)
    except CaseError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if args.threads:
        numba.set_num_threads(int(args.threads))
        from .threads import fix as fix_threads

        fix_threads()
    names = Suite.CHECKS
    if args.only:
        names = tuple(n.strip() for n in args.only.split(",") if n.strip())
        bad = [n for n in names if n not in Suite.CHECKS]
        if bad:
            print(f"error: --only: unknown check(s) {', '.join(bad)}; the checks are {', '.join(Suite.CHECKS)}",
                  file=sys.stderr)
            return 2
    try:
        method = check_method_settings(args.set, args.scheme)
    except (CaseError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    from .backends import make_backend

    try:
        device = make_backend(args.device, args.precision).name  # fails here, before anything is written
    except (RuntimeError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    out = Path(args.out)
    try:
        _cases_dir()  # where it runs is checked before the report folder is touched
    except FileNotFoundError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    try:
        prepare_out_dir(out, args.overwrite, kind="validate")
    except RunError as e:
        print(f"error: {e}", file=sys.stderr)
        return 3
    suite = Suite(out, mode, log=lambda msg: print(msg, file=sys.stderr), device=device, precision=args.precision,
                  scheme=args.scheme, method=method)
    started = datetime.now(timezone.utc).isoformat(timespec="seconds")
    t0 = time.perf_counter()
    print(f"mpsflow validate --{mode} ({MODE_TIME[mode]}) on {device} ({args.precision}), scheme {args.scheme}{''.join(', ' + kv for kv in method)}: "
          f"{', '.join(names)} -> {out}", file=sys.stderr)

    def write(complete):
        rep = report_dict(suite, started, time.perf_counter() - t0, complete, numba.get_num_threads())
        atomic_write(out / "report.json", json.dumps(rep, indent=1, default=float) + "\n")
        atomic_write(out / "report.html", report_html(rep))
        atomic_write(out / "report.md", report_markdown(rep))
        return rep

    for name in names:
        print(f"  {name} ...", file=sys.stderr, flush=True)
        rec = suite.run_check(name)
        print(f"  {name}: {'pass' if rec['passed'] else 'FAIL' if rec['passed'] is False else 'reported'} "
              f"({rec['runtime_s']:.0f} s)", file=sys.stderr, flush=True)
        write(False)
    rep = write(True)
    print(f"{rep['passed']} passed, {rep['failed']} failed in {rep['wall_time_s']:.0f} s; report: {out / 'report.html'}")
    for r in rep["checks"]:
        for mt in r["metrics"]:
            mark = {True: "pass", False: "FAIL", None: "    "}[mt["passed"]]
            tol = "" if mt["tolerance"] is None else f" (tol {mt['compare']} {mt['tolerance']:g})"
            print(f"  [{mark}] {r['name']}: {mt['name']} = {_fmt(mt['value'])} {mt['unit']}{tol}")
    return 0 if rep["failed"] == 0 else 1


def check_method_settings(settings, scheme: str = DEFAULT_SCHEME) -> tuple[str, ...]:
    """``--set KEY=VALUE`` of validate: method keys only (a check chooses its own cases,
    spacings and times), each checked on a shipped case under ``scheme`` (``--scheme``) before
    anything is written; a :class:`CaseError` names the key and the fix."""
    from .config import CaseError, load_case

    out = []
    for kv in settings or ():
        key = kv.split("=", 1)[0].strip()
        if "=" not in kv or not key.startswith("method."):
            raise CaseError(f"--set {kv}: validate takes method keys only (method.KEY=VALUE, e.g. "
                            "method.divergence=hs): the checks choose their own cases, spacings and times")
        out.append(kv)
    try:  # all together (a key may need another: method.bulk_viscosity needs method.sound_speed)
        load_case(_cases_dir() / "dambreak_2d.toml", overrides=[f"method.scheme={scheme!r}", *out])
    except CaseError as e:  # an unknown key or a bad value: the case loader's line, said of its --set
        reason = str(e).split(": ", 1)[-1]
        named = [kv for kv in out if reason.startswith(f"[{kv.split('=', 1)[0].strip()}]")]
        raise CaseError(f"--set {named[0] if named else ' --set '.join(out)}: {reason}") from None
    return tuple(out)


def run_compare(args) -> int:
    """``--compare DIR ...``: the reports in those folders side by side, ``OUT/report.md``; no check runs."""
    from .runner import RunError, prepare_out_dir
    from .validation.report import comparison_markdown

    reps = []
    for d in args.compare:
        f = Path(d) / "report.json"
        try:
            rep = json.loads(f.read_text())
            rep["checks"], rep["passed"], rep["failed"]  # noqa: B018  (a report has these)
        except (OSError, ValueError, KeyError, TypeError) as e:
            print(f"error: --compare: {f} is not a validation report ({e.__class__.__name__}); give folders that "
                  "mpsflow validate wrote", file=sys.stderr)
            return 2
        reps.append(rep)
    if len(reps) < 2:
        print("error: --compare: give at least two report folders", file=sys.stderr)
        return 2
    out = Path(args.out)
    try:
        prepare_out_dir(out, args.overwrite, kind="validate")
    except RunError as e:
        print(f"error: {e}", file=sys.stderr)
        return 3
    atomic_write(out / "report.md", comparison_markdown(reps, [str(d) for d in args.compare]))
    print(f"{len(reps)} reports side by side: {out / 'report.md'}")
    return 0


def add_arguments(ap) -> None:
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--quick", action="store_true", help=f"the quick suite (default; {MODE_TIME['quick']})")
    g.add_argument("--full", action="store_true", help=f"the full suite: finer spacings, the bend at three depths "
                                                       f"to 8 s ({MODE_TIME['full']})")
    ap.add_argument("--out", required=True, help="report folder (new or empty unless --overwrite)")
    ap.add_argument("--only", metavar="NAMES", help="comma-separated subset of: " + ", ".join(Suite.CHECKS))
    ap.add_argument("--threads", type=int, help="CPU threads (default: all cores)")
    ap.add_argument("--device", default="cpu", choices=("cpu", "cuda", "auto"), help="where to compute (default cpu)")
    ap.add_argument("--precision", default="float64", choices=("float64", "float32"),
                    help="floating point precision (float32: CUDA only)")
    ap.add_argument("--overwrite", action="store_true", help="replace an existing report folder")
    ap.add_argument("--compare", nargs="+", metavar="DIR",
                    help="write the reports in these folders (each from mpsflow validate) side by side into "
                         "OUT/report.md, e.g. the same suite with two schemes; runs no check")
    ap.add_argument("--set", action="append", default=[], metavar="method.KEY=VALUE",
                    help="a method key for every case, on top of --scheme (repeatable; docs/case-format.md), e.g. "
                         "--set method.divergence=wall_normal; a check's own method keys still win")
    ap.add_argument("--scheme", default=DEFAULT_SCHEME, choices=tuple(SCHEMES),
                    help=f"method.scheme of every case (docs/method.md §7; default {DEFAULT_SCHEME}, as for a case that "
                         "names none; paper: the seed's scheme); a "
                         "check's own method keys still win")
