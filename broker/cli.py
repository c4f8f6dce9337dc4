"""`simreal broker`: run the trial broker (Zenoh router + queue + SQLite ledger) until SIGTERM/SIGINT."""
from __future__ import annotations

import argparse
import logging
import sys

from simreal.broker.common_cli import stop_on_signals
from simreal.broker.server import Broker
from simreal.broker.zconfig import DEFAULT_ENDPOINT, broker_config


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--listen", action="append", metavar="ENDPOINT",
                        help=f"endpoint to listen on (repeatable); default {DEFAULT_ENDPOINT}; "
                             "tcp/0.0.0.0:7447 opens it to other machines")
    parser.add_argument("--connect", action="append", metavar="ENDPOINT",
                        help="join an existing Zenoh router (zenohd) instead of being the router")
    parser.add_argument("--ledger", default="ledger.sqlite", metavar="PATH", help="SQLite ledger file")
    parser.add_argument("--zenoh-config", metavar="FILE", help="a Zenoh JSON5 config (TLS, usrpwd) to start from")
    parser.add_argument("--lease", type=float, default=3.0,
                        help="seconds an attempt lives without a heartbeat (default 3)")
    parser.add_argument("--max-attempts", type=int, default=3, help="attempts of a sim trial before it fails")
    parser.add_argument("--sync", choices=("normal", "full"), default="normal",
                        help="SQLite synchronous level: normal survives process death, full also power loss")
    parser.add_argument("--log-level", default="INFO")


def run(args: argparse.Namespace) -> int:
    logging.basicConfig(level=args.log_level.upper(), stream=sys.stderr,
                        format="%(asctime)s %(name)s %(levelname)s %(message)s")
    if args.lease <= 0 or args.max_attempts < 1:
        print("error: --lease must be > 0 and --max-attempts >= 1", file=sys.stderr)
        return 2
    try:
        config = broker_config(args.listen, args.connect, args.zenoh_config)
    except (FileNotFoundError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    stop = stop_on_signals()
    Broker(args.ledger, config, lease=args.lease, max_attempts=args.max_attempts, sync=args.sync).run(stop)
    return 0
