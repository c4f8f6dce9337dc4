"""`simreal worker robot --port PATH`: serve real trials on the robot (or the fake robot) over serial."""
from __future__ import annotations

import argparse
import logging
import os
import signal
import sys

from simreal.broker.common_cli import add_endpoint
from simreal.workers.robot import registers as reg
from simreal.workers.robot.limits import MAX_DISTANCE_M, MAX_WALK_S
from simreal.workers.robot.serial_plant import SAFE_STATES


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--port", required=True, help="serial port of the CM730 (e.g. /dev/ttyUSB0) or the "
                        "fake robot's link")
    parser.add_argument("--baud", type=int, default=1_000_000)
    add_endpoint(parser)
    parser.add_argument("--no-confirm", action="store_true",
                        help="do not wait for the operator's Enter before each trial (fake robot, demos)")
    parser.add_argument("--safe-state", choices=SAFE_STATES, default="crouch",
                        help="where a fall or a fault leaves the robot (default: crouch)")
    parser.add_argument("--cm730", choices=sorted(reg.CM730_MAPS), default="custom",
                        help="CM730 register map (default: the robot's custom firmware)")
    parser.add_argument("--no-realtime", action="store_true",
                        help="walk without SCHED_FIFO (the 100 Hz cycle then follows the machine's load)")
    parser.add_argument("--limit", action="append", default=[], metavar="NAME=LO:HI",
                        help="this robot's limit for a gain (repeatable); a real trial outside it is refused "
                        "before anything moves, whatever the study's bounds (default: the scenario's box)")
    parser.add_argument("--max-walk-s", type=float, default=MAX_WALK_S, metavar="S",
                        help=f"the longest walk a study may ask of this robot (default {MAX_WALK_S:g} s)")
    parser.add_argument("--max-distance-m", type=float, default=MAX_DISTANCE_M, metavar="M",
                        help=f"the farthest forward walk a study may ask (default {MAX_DISTANCE_M:g} m)")
    parser.add_argument("--name", help="worker name (default real-<host>-<pid>)")
    parser.add_argument("--max-trials", type=int, help="exit after this many trials")
    parser.add_argument("--log-level", default="WARNING")


def port_problem(port: str) -> str | None:
    """Why `port` cannot be the robot's serial port, or None. Checked when the worker starts, without opening
    it (a missing port is waited for: the robot may be off): a forbidden one failed each trial in turn until
    the robot stood down."""
    if os.path.exists(port) and not os.access(port, os.R_OK | os.W_OK):
        return (f"serial port {port}: this user may not read and write it (add the user to the port's group, "
                "e.g. dialout, and log in again)")
    return None


def board_check(port: str, baud: int) -> str:
    """One line on the CM730 at `port`, pinged once at start: a wrong port, a wrong baud or a board switched off
    showed only at the first real trial, as its failure. Not an error: the robot may be switched on later (each
    trial checks it again before anything moves); the servos are not asked, they have no power before a trial."""
    from simreal.workers.robot.driver import Cm730Driver, LinkError

    if not os.path.exists(port):
        return f"{port} does not exist yet: the worker waits for it (robot off, or the fake robot not started)"
    try:
        driver = Cm730Driver.open(port, baud)
    except LinkError as exc:
        return f"warning: {exc}; each trial tries again"
    try:
        if driver.ping(reg.CM730_ID):
            return f"the CM730 (ID {reg.CM730_ID}) answers on {port} at {baud} baud"
        return (f"warning: no CM730 (ID {reg.CM730_ID}) answers on {port} at {baud} baud (the robot's power off? "
                "a wrong port or baud?); each trial checks again before anything moves")
    finally:
        driver.close()


def run(args: argparse.Namespace) -> int:
    from simreal.broker.worker_loop import WorkerRefused, serve
    from simreal.workers.robot.limits import WalkLimits, describe, parse_limit
    from simreal.workers.robot.realtime import BACKGROUND_PRIORITY, enter_realtime
    from simreal.workers.robot.worker import RobotWorker

    logging.basicConfig(level=args.log_level.upper(), stream=sys.stderr,
                        format="%(asctime)s %(name)s %(levelname)s %(message)s")
    # checked here, not at the first trial: a bad baud failed every trial at the port (0 is the tty's
    # hang-up, B0), and --max-trials 0 or less served nothing without a word
    if args.baud <= 0:
        print(f"error: --baud {args.baud}: must be a positive rate (the CM730's is 1000000)", file=sys.stderr)
        return 2
    if args.max_trials is not None and args.max_trials < 1:
        print(f"error: --max-trials {args.max_trials}: must be at least 1", file=sys.stderr)
        return 2
    try:
        limits = dict(parse_limit(text) for text in args.limit)
        walk_limits = WalkLimits(args.max_walk_s, args.max_distance_m)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    problem = port_problem(args.port)
    if problem is not None:
        print(f"error: {problem}", file=sys.stderr)
        return 2
    worker = RobotWorker(args.port, args.baud, confirm=not args.no_confirm, safe_state=args.safe_state,
                         cm_map=reg.CM730_MAPS[args.cm730], say=lambda m: print(m, flush=True),
                         realtime=not args.no_realtime, limits=limits, walk_limits=walk_limits)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda signum, frame: worker.on_signal(signum))
    if not args.no_realtime:
        # Every thread of this process (Zenoh's, the heartbeats, created after this line) inherits a low
        # real-time priority: a normal-priority thread that holds the GIL while the simulations take
        # both cores would stall the walk thread (SCHED_FIFO 20) behind it — a priority inversion
        # through the GIL, measured as IMU watchdog trips ("no valid IMU packet for 103 ms") in 4 of 17
        # real trials of `simreal run` with 2 sim workers.
        enter_realtime(BACKGROUND_PRIORITY)
    print(f"robot worker on {args.port} (safe state {args.safe_state}"
          f"{', no confirmation' if args.no_confirm else ''}; {describe(limits)}; {walk_limits.describe()})",
          flush=True)
    print(board_check(args.port, args.baud), flush=True)
    try:
        serve("real", worker.evaluate, connect=args.connect, zenoh_config=args.zenoh_config, tasks=["gait"],
              worker_name=args.name, on_ready=worker.on_ready, stop=worker.stop, max_trials=args.max_trials)
    except WorkerRefused as exc:
        print(f"error: refused by the broker: {exc}", file=sys.stderr)
        return 3
    except KeyboardInterrupt:
        pass
    print(f"robot worker stopped after {worker.summary()}", flush=True)
    if worker.no_operator:  # it cannot work: a service manager must not read success (`simreal trial`: 1 too)
        print("error: the robot worker stopped: stdin is closed, nobody can confirm a trial (--no-confirm "
              "walks without asking)", file=sys.stderr)
        return 1
    return 0
