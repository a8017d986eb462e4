"""Command line: ``mpsflow run CASE.toml --out DIR ...`` (see ``mpsflow run --help``)."""

from __future__ import annotations

import argparse
import sys

from ._version import __version__
from .config import CaseError, load_case


class _Parser(argparse.ArgumentParser):
    """argparse with its usage errors on one line (exit 2), like every other user error."""

    def error(self, message):
        self.exit(2, f"error: {self.prog}: {message} (see {self.prog} --help)\n")


def _parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="mpsflow", description="MPS (Moving Particle Semi-implicit) solver for free-surface flow.")
    ap.add_argument("--version", action="version", version=f"mpsflow {__version__}")
    sub = ap.add_subparsers(dest="command", required=True)

    r = sub.add_parser("run", help="simulate a case file", description=(
        "Simulate CASE.toml and write DIR/particles.pvd (+ DIR/vtk/*.vtu), DIR/probes.csv, "
        "DIR/summary.json, DIR/case.toml (the case as run) and DIR/log.txt."))
    r.add_argument("case", nargs="?", help="case file (TOML); not needed with --resume")
    r.add_argument("--out", help="output folder (must be new or empty unless --overwrite)")
    r.add_argument("--resume", metavar="DIR", help="continue the run in DIR from its last checkpoint "
                   "(--steps / --end-time count from the run's start)")
    lim = r.add_mutually_exclusive_group()
    lim.add_argument("--steps", type=int, help="number of time steps (0: build particles, write summary.json, stop)")
    lim.add_argument("--end-time", type=float, help="simulated end time [s] (default: the case's time.end_time)")
    r.add_argument("--spacing", type=float, help="particle spacing l0 [m]; dt is scaled by the same factor (constant Courant number)")
    r.add_argument("--output-interval", type=float, help="simulated time between particle outputs [s]")
    r.add_argument("--threads", type=int, help="CPU threads, 1 to the number of cores (default: all cores)")
    r.add_argument("--device", choices=("cpu", "cuda", "auto"),
                   help="where to compute (default cpu; auto: CUDA when a GPU is usable; --resume keeps the run's)")
    r.add_argument("--precision", choices=("float64", "float32"),
                   help="floating point precision (default float64; float32: CUDA only; --resume keeps the run's)")
    r.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a case value, e.g. --set method.gamma=0.02 --set time.dt=5e-4 (repeatable)")
    r.add_argument("--overwrite", action="store_true", help="replace an existing output folder")
    r.add_argument("--no-progress", action="store_true", help="no progress bar")
    pl = sub.add_parser("plot", help="figures of a run (probes, centreline profiles, snapshots)",
                        description="Render the figures of the run in DIR (headless) into DIR/figures or --figdir.")
    pl.add_argument("dir", nargs="+", help="run folder (several with --maxima)")
    pl.add_argument("--figdir", help="where to write the figures (default DIR/figures)")
    pl.add_argument("--maxima", metavar="PNG", help="compare the probe maxima of several runs (paper Fig. 7): "
                    "write this figure and print a Markdown table")
    b = sub.add_parser("bench", help="the paper's CPU-vs-GPU timing table on this hardware",
                       description="Time a case on one core, all cores and the GPU; print the paper's Table 3 "
                                   "beside it (Markdown) and write JSON.")
    from .bench import add_arguments

    add_arguments(b)
    v = sub.add_parser("validate", help="run the validation suite and write a report",
                       description="Run the validation suite (hydrostatics 2D/3D, 2D dam break against Martin & Moyce "
                                   "and Koshizuka & Oka, Ritter's dry bed, convergence with l0, the bend case) and "
                                   "write DIR/report.html, DIR/report.json and DIR/figures/*.png. Run it from the "
                                   "repository root (it reads cases/*.toml). Exit status 0 when every check passes, "
                                   "1 when one fails.")
    from .validate import add_arguments as add_validate_arguments

    add_validate_arguments(v)
    return ap


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    if args.command == "run":
        return _run(args)
    if args.command == "plot":
        from .plot import plot_maxima_comparison, plot_run

        try:
            if args.maxima:
                print(plot_maxima_comparison(args.dir, args.maxima))
                return 0
            made = [p for d in args.dir for p in plot_run(d, args.figdir)]
        except (OSError, CaseError) as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
        print("\n".join(str(p) for p in made))
        return 0
    if args.command == "validate":
        from .validate import run_validate

        return run_validate(args)
    if args.command == "bench":
        from .bench import run_bench

        return run_bench(args)
    return 2


def _run(args) -> int:
    from .backends import check_device
    from .runner import Interrupted, RunError, Unstable, check_run_length, run_case
    from .threads import check_threads

    overrides = list(args.set)
    if args.output_interval is not None:
        overrides.append(f"time.output_interval={args.output_interval!r}")
    try:
        check_threads(args.threads)
        if args.resume:
            given = [flag for flag, v in (("a case file", args.case), ("--out", args.out), ("--set", args.set),
                                          ("--spacing", args.spacing), ("--output-interval", args.output_interval),
                                          ("--overwrite", args.overwrite)) if v]
            if given:
                raise CaseError(f"--resume: [{given[0]}] a resumed run continues as it was set up; only --steps, "
                                f"--end-time, --threads and --no-progress may be given with --resume")
            case, out = None, args.resume
        else:
            if not args.case or not args.out:
                raise CaseError("mpsflow run: [CASE, --out] give a case file and --out DIR (or --resume DIR)")
            check_device(args.device, args.precision)
            case, out = load_case(args.case, overrides=overrides, spacing=args.spacing), args.out
        check_run_length(args.steps, args.end_time)
        run_case(case, out, steps=args.steps, end_time=args.end_time, device=args.device,
                 precision=args.precision, threads=args.threads, progress=not args.no_progress,
                 overwrite=args.overwrite, resume=bool(args.resume))
    except CaseError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except Unstable as e:
        print(f"error: unstable: {e}", file=sys.stderr)
        return 4
    except Interrupted as e:
        print(f"stopped: {e}", file=sys.stderr)
        return 128 + int(e.signum)
    except RunError as e:
        print(f"error: {e}", file=sys.stderr)
        return 3
    except RuntimeError as e:  # e.g. --device cuda without a GPU
        print(f"error: {e}", file=sys.stderr)
        return 2
    except MemoryError as e:
        print(f"error: out of memory ({e}); use a coarser --spacing", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
