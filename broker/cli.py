"""`simreal broker`: run the trial broker (Zenoh router + queue + SQLite ledger) until SIGTERM/SIGINT."""
from __future__ import annotations

import argparse
import logging
import math
import os
import sqlite3
import sys

import zenoh

from simreal.broker.common_cli import stop_on_signals
from simreal.broker.link import plain_zenoh_error
from simreal.broker.processes import hold_pid_lock
from simreal.broker.server import Broker
from simreal.broker.zconfig import DEFAULT_ENDPOINT, broker_config


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--listen", action="append", metavar="ENDPOINT",
                        help=f"endpoint to listen on (repeatable); default {DEFAULT_ENDPOINT}; "
                             "tcp/0.0.0.0:7447 opens it to other machines")
    parser.add_argument("--connect", action="append", metavar="ENDPOINT",
                        help="join an existing Zenoh router (zenohd) instead of being the router")
    parser.add_argument("--ledger", default="ledger.sqlite", metavar="PATH",
                        help="SQLite ledger file (ledger.sqlite in the folder the broker is started in)")
    parser.add_argument("--zenoh-config", metavar="FILE", help="a Zenoh JSON5 config (TLS, usrpwd) to start from")
    parser.add_argument("--lease", type=float, default=3.0,
                        help="seconds an attempt lives without a heartbeat (default 3)")
    parser.add_argument("--max-attempts", type=int, default=3, help="attempts of a sim trial before it fails")
    parser.add_argument("--sync", choices=("normal", "full"), default="normal",
                        help="SQLite synchronous level: normal survives process death, full also power loss")
    parser.add_argument("--log-level", default="INFO")


def run(args: argparse.Namespace) -> int:
    if not isinstance(logging.getLevelName(args.log_level.upper()), int):
        print(f"error: --log-level {args.log_level}: not a level (DEBUG, INFO, WARNING, ERROR)", file=sys.stderr)
        return 2
    logging.basicConfig(level=args.log_level.upper(), stream=sys.stderr,
                        format="%(asctime)s %(name)s %(levelname)s %(message)s")
    # not `args.lease <= 0` alone: NaN passes it, and a NaN or infinite lease never expires
    if not (math.isfinite(args.lease) and args.lease > 0) or args.max_attempts < 1:
        print("error: --lease must be a finite number > 0 and --max-attempts >= 1", file=sys.stderr)
        return 2
    # SQLite takes "" for a temporary database and ":memory:" for one in memory: a broker on either
    # would run and keep nothing (`--ledger "$UNSET"`).
    if args.ledger.strip() in ("", ":memory:"):
        print(f"error: --ledger {args.ledger!r} is not a file path", file=sys.stderr)
        return 2
    if os.path.isdir(args.ledger):
        print(f"error: --ledger {args.ledger} is a folder, not a ledger file", file=sys.stderr)
        return 2
    try:
        config = broker_config(args.listen, args.connect, args.zenoh_config)
    except (FileNotFoundError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    ledger_dir = os.path.dirname(os.path.abspath(args.ledger))
    if not os.path.isdir(ledger_dir):
        print(f"error: the ledger's folder {ledger_dir} does not exist", file=sys.stderr)
        return 2
    # One broker per ledger: a second writer would hand the same trials out twice. The OS releases
    # the lock when the holder dies, even by SIGKILL. The lock is named after the real path, so that the
    # ledger reached through a symlink is the same ledger.
    lock_path = os.path.realpath(args.ledger) + ".lock"
    try:
        lock, holder = hold_pid_lock(lock_path)
    except OSError as exc:
        print(f"error: ledger {args.ledger}: cannot create its lock file {lock_path}: {exc.strerror}",
              file=sys.stderr)
        return 2
    if lock is None:
        print(f"error: ledger {args.ledger} is in use by another broker (pid {holder})", file=sys.stderr)
        return 2
    if args.connect:
        where = f"a client of {', '.join(args.connect)}" + (f", listening on {', '.join(args.listen)}"
                                                            if args.listen else "")
    else:
        where = f"listening on {', '.join(args.listen or [DEFAULT_ENDPOINT])}"
    if args.zenoh_config:
        where += f" (and as {args.zenoh_config} says)"
    stop = stop_on_signals()
    try:
        Broker(args.ledger, config, lease=args.lease, max_attempts=args.max_attempts, sync=args.sync,
               where=where).run(stop)
    except sqlite3.DatabaseError as exc:
        print(f"error: ledger {args.ledger}: {exc}", file=sys.stderr)
        return 2
    except zenoh.ZError as exc:
        print(f"error: cannot start the Zenoh session (is the endpoint in use?): {plain_zenoh_error(exc)}",
              file=sys.stderr)
        return 2
    finally:
        lock.close()
    return 0
