"""`simreal worker function`: serve trials of a two-fidelity test function (no PyBullet)."""
from __future__ import annotations

import argparse
import logging
import sys

from simreal.broker.common_cli import add_endpoint, stop_on_signals
from simreal.broker.worker_loop import WorkerRefused, serve
from simreal.protocol.tasks import function_task
from simreal.workers.function.functions import FUNCTIONS
from simreal.workers.function.worker import make_evaluate


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--function", choices=sorted(FUNCTIONS), default="forrester")
    parser.add_argument("--fidelity", choices=("sim", "real"), default="sim",
                        help="sim = the low fidelity, real = the high one")
    parser.add_argument("--delay", type=float, default=0.0, help="seconds each trial takes")
    parser.add_argument("--name", help="worker name (default <fidelity>-<host>-<pid>)")
    add_endpoint(parser)
    parser.add_argument("--max-trials", type=int, help="exit after this many trials")
    parser.add_argument("--log-level", default="WARNING")


def run(args: argparse.Namespace) -> int:
    logging.basicConfig(level=args.log_level.upper(), stream=sys.stderr,
                        format="%(asctime)s %(name)s %(levelname)s %(message)s")
    if args.delay < 0:
        print("error: --delay must be >= 0", file=sys.stderr)
        return 2
    stop = stop_on_signals()
    try:
        serve(args.fidelity, make_evaluate(args.function, args.delay), connect=args.connect,
              zenoh_config=args.zenoh_config, worker_name=args.name, stop=stop, max_trials=args.max_trials,
              tasks=[function_task(args.function)])  # only its function's studies: not a gait's, nor another's
    except WorkerRefused as exc:
        print(f"error: refused by the broker: {exc}", file=sys.stderr)
        return 3
    return 0
