"""`simreal optimize STUDY`: the optimizer daemon for one study, against a running broker.

The broker may go away mid-study (killed, restarted on its ledger, its host rebooted): the daemon then
waits for it as the workers do, as long as it takes, and goes on from the ledger — a fresh
`OptimizerDaemon` rebuilt from it, the documented restart path — instead of ending with "no reply from
the broker" after `--timeout` seconds. `--timeout` bounds each request and the first connection only.
"""
from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from collections.abc import Callable
from pathlib import Path

from simreal.broker.common_cli import add_connection, stop_on_signals

log = logging.getLogger("simreal.optimizer.daemon")
RETRY_S = 1.0  # between two looks for a broker that stopped answering


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("study", help="a shipped study's name (ankle2d, arm_ankle4d, forrester) or a .toml path")
    add_connection(parser)
    parser.add_argument("--out", metavar="DIR", type=Path, help="write result.json and study.toml (the study as run, with its --set overrides) here")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a study key, e.g. --set termination.max_iterations=30 (repeatable)")
    parser.add_argument("--sequential", action="store_true",
                        help="one trial at a time, as the paper ran (no simulations while the robot walks)")
    parser.add_argument("--log-level", default="INFO")


def run(args: argparse.Namespace) -> int:
    from simreal.broker.client import BrokerError, Client
    from simreal.optimizer.threads import limit_blas_threads
    from simreal.studies import StudyError, load_study, parse_override

    logging.basicConfig(level=args.log_level.upper(), stream=sys.stderr,
                        format="%(asctime)s %(name)s %(levelname)s %(message)s")
    if args.seed < 0:  # the optimizer's random streams take seeds ≥ 0 (as `simreal run --seed`)
        print("error: --seed must be ≥ 0", file=sys.stderr)
        return 2
    try:
        study = load_study(args.study, dict(parse_override(item) for item in args.set))
    except StudyError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    if args.out is not None:  # the study as run, its --set overrides in it: what `simreal report DIR` reads
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "study.toml.tmp").write_text(study.source)
        (args.out / "study.toml.tmp").replace(args.out / "study.toml")
    limit_blas_threads(1)  # small matrices: one BLAS thread is 2–3× faster on a loaded machine (threads.py)
    stop = stop_on_signals()
    with Client(args.connect, args.zenoh_config, timeout=args.timeout) as client:
        try:
            result = run_through_broker_restarts(study, client, stop.is_set, seed=args.seed, out_dir=args.out,
                                                 sequential=args.sequential)
        except BrokerError as err:
            if err.code != "conflict" or "spec" not in str(err):
                raise
            # create_study's conflict: the study's bounds or task (a --set of task.*) differ from the ledger's
            print(f"error: {err} on this broker's ledger: to resume it, give the --set overrides that created it; "
                  f"for a new study, another name (--set name=NAME) or the broker on another ledger", file=sys.stderr)
            return 1
    print(json.dumps(result, indent=2))
    return 0


def run_through_broker_restarts(study, client, stop_requested: Callable[[], bool], **options) -> dict:
    """`OptimizerDaemon(study, client, **options).run(stop_requested)`; when the broker stops answering
    mid-study, wait for it (until `stop_requested()`), then run a fresh daemon rebuilt from the ledger. A
    daemon that lost the broker midway through a decision may hold an ask that was never submitted (or
    submitted without its reply): only the ledger says which, so the daemon is rebuilt rather than
    continued. Stopped while the broker is gone: BrokerUnavailable, as before."""
    from simreal.broker.client import BrokerUnavailable
    from simreal.optimizer.daemon import OptimizerDaemon

    while True:
        daemon = OptimizerDaemon(study, client, **options)
        try:
            return daemon.run(stop_requested=stop_requested)
        except BrokerUnavailable as exc:
            if stop_requested():
                raise
            log.warning("the broker stopped answering (%s); waiting for it, then going on from its ledger", exc)
        while True:
            try:
                client.status()
                break
            except BrokerUnavailable:
                if stop_requested():
                    raise
                time.sleep(RETRY_S)
        log.warning("the broker answers again: rebuilding %s from its ledger", study.name)
