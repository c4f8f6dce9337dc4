"""Command-line options every simreal command that talks to the broker shares."""
from __future__ import annotations

import argparse
import signal
import threading


def add_endpoint(parser: argparse.ArgumentParser) -> None:
    """--connect and --zenoh-config: how to reach the broker (workers wait for it as long as it takes)."""
    parser.add_argument("--connect", action="append", metavar="ENDPOINT",
                        help="broker endpoint (repeatable); default $SIMREAL_CONNECT, else tcp/127.0.0.1:7447")
    parser.add_argument("--zenoh-config", metavar="FILE",
                        help="a Zenoh JSON5 config (TLS, user/password) to start from")


def add_connection(parser: argparse.ArgumentParser) -> None:
    """The endpoint options and --timeout, for commands that give up when the broker does not answer."""
    add_endpoint(parser)
    parser.add_argument("--timeout", type=float, default=5.0, help="seconds to wait for the broker")


def stop_on_signals() -> threading.Event:
    """An event set by SIGTERM or SIGINT, so that a command can close its Zenoh session cleanly."""
    stop = threading.Event()

    def handler(signum: int, frame: object) -> None:
        stop.set()

    signal.signal(signal.SIGTERM, handler)
    signal.signal(signal.SIGINT, handler)
    return stop
