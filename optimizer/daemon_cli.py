"""`simreal optimize STUDY`: the optimizer daemon for one study, against a running broker."""
from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path

from simreal.broker.common_cli import add_connection, stop_on_signals


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("study", help="a shipped study's name (ankle2d, arm_ankle4d, forrester) or a .toml path")
    add_connection(parser)
    parser.add_argument("--out", metavar="DIR", type=Path, help="write result.json here")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--sequential", action="store_true",
                        help="one trial at a time, as the paper ran (no simulations while the robot walks)")
    parser.add_argument("--log-level", default="INFO")


def run(args: argparse.Namespace) -> int:
    from simreal.broker.client import Client
    from simreal.optimizer.daemon import OptimizerDaemon
    from simreal.optimizer.threads import limit_blas_threads
    from simreal.studies import StudyError, load_study

    logging.basicConfig(level=args.log_level.upper(), stream=sys.stderr,
                        format="%(asctime)s %(name)s %(levelname)s %(message)s")
    try:
        study = load_study(args.study)
    except StudyError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    limit_blas_threads(1)  # small matrices: one BLAS thread is 2–3× faster on a loaded machine (threads.py)
    stop = stop_on_signals()
    with Client(args.connect, args.zenoh_config, timeout=args.timeout) as client:
        daemon = OptimizerDaemon(study, client, seed=args.seed, out_dir=args.out, sequential=args.sequential)
        result = daemon.run(stop_requested=stop.is_set)
    print(json.dumps(result, indent=2))
    return 0
