"""`simreal report DIR`: the Markdown report and PNG plots of a run folder (also run by `simreal run`).

Writes DIR/report.md, DIR/figures/*.png, DIR/report.json; for a gait study it walks the recommended,
expert and zero gains on the fake robot (`--walks N`, default 10) once and keeps the walks in
DIR/evaluation.json, so a second report does not walk again. `--no-walks` leaves that section out.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("dir", type=Path, metavar="DIR", help="a run folder written by `simreal run`")
    parser.add_argument("--walks", type=int, default=10, metavar="N",
                        help="evaluation walks per parameter set on the fake robot (10)")
    parser.add_argument("--no-walks", action="store_true", help="leave out the evaluation walks (quick look)")
    parser.add_argument("--jobs", type=int, default=2, help="processes for the evaluation walks (2)")


def write_report(run_dir: Path, walks: int = 10, evaluate: bool = True, jobs: int = 2) -> Path:
    """DIR/report.md of a run folder (what `simreal run` calls at the end of a run)."""
    from simreal.report.build import write_report as build

    return build(Path(run_dir), walks=walks, evaluate=evaluate, jobs=jobs)


def run(args: argparse.Namespace) -> int:
    from simreal.report.run_data import RunError
    from simreal.studies import StudyError

    if args.walks < 1:
        print("error: --walks must be ≥ 1", file=sys.stderr)
        return 2
    if args.jobs < 1:
        print("error: --jobs must be ≥ 1", file=sys.stderr)
        return 2
    try:
        path = write_report(args.dir, walks=args.walks, evaluate=not args.no_walks, jobs=args.jobs)
    except (RunError, StudyError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except OSError as err:  # a folder the user may read but not write (another's run, a read-only copy)
        print(f"error: cannot write the report into {args.dir}: {err}", file=sys.stderr)
        return 2
    print(f"report: {path}")
    return 0
