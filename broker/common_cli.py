"""Command-line options every simreal command that talks to the broker shares."""
from __future__ import annotations

import argparse
import math
import signal
import threading


def add_endpoint(parser: argparse.ArgumentParser) -> None:
    """--connect and --zenoh-config: how to reach the broker (workers wait for it as long as it takes)."""
    parser.add_argument("--connect", action="append", metavar="ENDPOINT",
                        help="broker endpoint (repeatable); default $SIMREAL_CONNECT, else tcp/127.0.0.1:7447")
    parser.add_argument("--zenoh-config", metavar="FILE",
                        help="a Zenoh JSON5 config (TLS, user/password) to start from")


def seconds(text: str) -> float:
    """argparse's type for --timeout: a finite number > 0 (a NaN deadline is never reached: the command would
    wait for an absent broker for ever, and a timeout of 0 or less gives it no chance to answer)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"{text} is not a finite number of seconds > 0")
    return value


def add_connection(parser: argparse.ArgumentParser) -> None:
    """The endpoint options and --timeout, for commands that give up when the broker does not answer."""
    add_endpoint(parser)
    parser.add_argument("--timeout", type=seconds, default=5.0, help="seconds to wait for the broker")


def stop_on_signals() -> threading.Event:
    """An event set by SIGTERM or SIGINT, so that a command can close its Zenoh session cleanly."""
    stop = threading.Event()

    def handler(signum: int, frame: object) -> None:
        stop.set()

    signal.signal(signal.SIGTERM, handler)
    signal.signal(signal.SIGINT, handler)
    return stop
