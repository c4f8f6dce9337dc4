"""`simreal worker sim`: serve simulation trials from the broker with PyBullet.

    simreal worker sim [--connect ENDPOINT] [--jobs J] [--nice N] [--zenoh-config FILE] [--name NAME]
"""
from __future__ import annotations

import argparse
import logging
import os
import sys

from simreal.broker.common_cli import add_endpoint, stop_on_signals
from simreal.broker.worker_loop import WorkerRefused, serve
from simreal.protocol.tasks import GAIT

LOG_LEVELS = ("DEBUG", "INFO", "WARNING", "ERROR", "CRITICAL")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_endpoint(parser)
    parser.add_argument("--jobs", type=int, default=1,
                        help=f"processes for a trial's repeats (this machine has {os.cpu_count()} cores)")
    parser.add_argument("--nice", type=int, default=0, metavar="N",
                        help="lower this worker's CPU priority by N (0–19; its simulation processes inherit "
                             "it): on a machine it shares with the robot's 100 Hz loop or the fake robot")
    parser.add_argument("--name", help="worker name (default sim-<host>-<pid>)")
    parser.add_argument("--scenario", help="scenario for assignments whose task names none")
    parser.add_argument("--max-trials", type=int, help="exit after this many trials (≥ 1)")
    # choices: an unknown level is a usage error (exit 2), not logging's ValueError traceback
    parser.add_argument("--log-level", default="WARNING", type=str.upper, choices=LOG_LEVELS)


def run(args: argparse.Namespace) -> int:
    logging.basicConfig(level=args.log_level, stream=sys.stderr,
                        format="%(asctime)s %(name)s %(levelname)s %(message)s")
    if args.jobs < 1:
        print("error: --jobs must be ≥ 1", file=sys.stderr)
        return 2
    if args.max_trials is not None and args.max_trials < 1:
        print("error: --max-trials must be ≥ 1", file=sys.stderr)
        return 2
    cores = len(os.sched_getaffinity(0))
    if args.jobs > cores:  # allowed (a shared machine's cores may free up), but each walk then runs slower
        print(f"warning: --jobs {args.jobs} is more than the {cores} cores this process may use; the "
              "simulations share them and each trial takes longer", file=sys.stderr)
    if not 0 <= args.nice <= 19:
        print("error: --nice must be in 0..19", file=sys.stderr)
        return 2
    if args.nice:
        os.nice(args.nice)  # before the pool starts, so that every simulation process inherits it
    from simreal.workers.gait.scenarios import SCENARIOS
    from simreal.workers.sim.trial import SimTrialRunner
    from simreal.workers.sim.worker import make_evaluate

    if args.scenario is not None and args.scenario not in SCENARIOS:
        print(f"error: unknown scenario {args.scenario!r}; known: {', '.join(SCENARIOS)}", file=sys.stderr)
        return 2
    stop = stop_on_signals()
    with SimTrialRunner(args.jobs) as runner:
        try:
            serve("sim", make_evaluate(runner, args.scenario), connect=args.connect,
                  zenoh_config=args.zenoh_config, worker_name=args.name, stop=stop,
                  max_trials=args.max_trials, tasks=[GAIT])  # not a function study's trials: it would fail them
        except WorkerRefused as exc:
            print(f"error: refused by the broker: {exc}", file=sys.stderr)
            return 3
    return 0
