"""`simreal fake-robot --link PATH [--gap FILE] [--seed S]`: the emulated robot on a pseudo-terminal."""
from __future__ import annotations

import argparse
import signal
import sys

from simreal.workers.robot import registers as reg

SERIAL_PRIORITY = 30  # above the worker's loop (20) and the physics (10): replies first


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--link", required=True, help="path of the symlink to the pty slave (the 'port')")
    parser.add_argument("--gap", default=None, help="reality-gap TOML file (default: the built-in gap)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the emulated robot's randomness")
    parser.add_argument("--cm730", choices=sorted(reg.CM730_MAPS), default="custom",
                        help="CM730 register map to emulate (default: the robot's custom firmware)")
    parser.add_argument("--backend", choices=("pybullet", "simple"), default="pybullet",
                        help="physics: PyBullet with the gap (default) or a simple servo model (protocol tests)")
    parser.add_argument("--wire-baud", type=int, default=1_000_000,
                        help="answer as late as the bytes take at this baud rate on the real bus (at most the "
                             "robot worker's --baud: its late-answer check takes a sooner answer for a late one)")
    parser.add_argument("--no-realtime", action="store_true",
                        help="do not ask for SCHED_FIFO for the real-time loop")
    parser.add_argument("--duration", type=float, default=None, help="exit after this many seconds")


def run(args: argparse.Namespace) -> int:
    from simreal.workers.robot.emulated import build_robot
    from simreal.workers.robot.fake_robot import FakeRobotServer, LinkRefused, claim_link
    from simreal.workers.robot.gap import load_gap

    if args.wire_baud <= 0:
        print("fake-robot: --wire-baud must be > 0 (a bus answers no sooner than its bytes take)", file=sys.stderr)
        return 2
    try:
        gap = load_gap(args.gap)
    except ValueError as exc:
        print(f"fake-robot: {exc}", file=sys.stderr)
        return 2
    try:  # before the robot is built: a PATH in use is refused at once, and nothing at PATH is touched
        lock = claim_link(args.link)
    except LinkRefused as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    robot = build_robot(args.backend, gap, args.seed, reg.CM730_MAPS[args.cm730], separate_process=True,
                        realtime=not args.no_realtime)
    server = FakeRobotServer(robot, args.link, wire_baud=args.wire_baud)

    def _stop(signum, frame):  # noqa: ARG001
        server.stop.set()

    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    rt = "normal scheduling"
    if not args.no_realtime:
        from simreal.workers.robot.realtime import enter_realtime

        rt = enter_realtime(SERIAL_PRIORITY)[1]
    print(f"fake robot ready: {args.link} -> {server.slave_name} (backend {args.backend}, seed {args.seed}, {rt})",
          flush=True)
    try:
        stats = server.serve(args.duration)
    finally:
        server.close()
        lock.close()  # only once the link is gone: until then PATH is this fake robot's
    print(f"fake robot stopped: {stats.ticks} ticks, {stats.overruns} overruns, {stats.requests} requests",
          flush=True)
    return 0
