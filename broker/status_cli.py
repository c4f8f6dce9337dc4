"""`simreal status [--json]`: workers (alive, fidelity, tasks, current trial) and trial counts per study and state."""
from __future__ import annotations

import argparse
import json
import sys

from simreal.broker.client import BrokerError, Client
from simreal.broker.common_cli import add_connection
from simreal.protocol.messages import STATES


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_connection(parser)
    parser.add_argument("--json", action="store_true", help="print JSON")


def _alive(worker: dict, lease: float | None) -> str:
    """yes, no, or silent: alive at the broker (its liveliness token is there) but it has sent nothing for
    longer than a lease, though a live worker pulls or heartbeats several times a lease: frozen (SIGSTOP),
    hung. The token alone cannot tell. (A robot worker waiting for its serial port says so in its hellos, at its
    operator's prompt in its heartbeats: "waiting for the robot on ...", "waiting for the operator".)"""
    if not worker["alive"]:
        return "no"
    seen = worker.get("last_seen_s")
    return "silent" if seen is not None and lease is not None and seen > lease else "yes"


def _seen(seconds: float | None) -> str:
    return "-" if seconds is None else f"{seconds:.0f} s ago" if seconds >= 10 else f"{seconds:.1f} s ago"


def format_status(status: dict) -> str:
    lines = [f"robot worker: {status.get('robot') or '-'}    lease: {status.get('lease')} s", "",
             f"{'WORKER':32} {'FIDELITY':8} {'ALIVE':6} {'SEEN':10} {'CURRENT':22} {'TASKS':20} PROGRESS"]
    for w in status["workers"]:
        progress = f"{100 * w['progress']:.0f}%" if w["current"] else w.get("note") or ""
        if w.get("message") and w["current"]:
            progress += f" {w['message']}"
        tasks = ",".join(w.get("tasks") or ["any"])  # what it takes: trials of other tasks wait for another
        lines.append(f"{w['name']:32} {w['fidelity']:8} {_alive(w, status.get('lease')):6} "
                     f"{_seen(w.get('last_seen_s')):10} {w['current'] or '-':22} {tasks:20} {progress}")
    lines += ["", f"{'STUDY':24} " + " ".join(f"{s:>11}" for s in STATES)]
    for study in sorted(set(status.get("studies", [])) | set(status["counts"])):
        per = status["counts"].get(study, {})
        lines.append(f"{study:24} " + " ".join(f"{per.get(s, 0):>11}" for s in STATES))
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    try:
        with Client(args.connect, args.zenoh_config, timeout=args.timeout) as client:
            status = client.status()
    except BrokerError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    print(json.dumps(status, indent=2) if args.json else format_status(status))
    return 0
