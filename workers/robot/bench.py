"""`simreal bench serial --json`: the robot worker's 100 Hz serial cycle against the fake robot.

Starts `simreal fake-robot` (PyBullet backend, default gap) on a fresh pty link, then runs the serial
plant's cycle (bulk read → attitude filter → sync write, paced on an absolute 10 ms schedule) for
`--cycles` cycles holding the start pose. Reports the median period between cycle starts, the p99 of
|period − 10 ms| (jitter), the median and p99 of the bulk-read round trip, and the bytes one cycle puts
on the wire (measured; at 1 Mbps, 8N1, each byte takes 10 µs). `--direct` adds the real-time factor
of one direct evaluation of the emulated robot (the ground truth path, no pty).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--cycles", type=int, default=1000, help="cycles to time (default 1000 = 10 s)")
    parser.add_argument("--backend", choices=("pybullet", "simple"), default="pybullet",
                        help="fake robot physics (default pybullet, as in a real trial)")
    parser.add_argument("--port", help="use this port (a running fake robot or a robot) instead of starting one")
    parser.add_argument("--direct", action="store_true",
                        help="also time one direct evaluation of the emulated robot (no pty): its real-time factor")
    parser.add_argument("--no-realtime", action="store_true",
                        help="do not ask for SCHED_FIFO (the loops then follow the machine's load)")


def _start_fake(link: str, backend: str, rt: bool) -> subprocess.Popen:
    proc = subprocess.Popen([sys.executable, "-m", "simreal.cli", "fake-robot", "--link", link,
                             "--backend", backend] + ([] if rt else ["--no-realtime"]),
                            stdout=subprocess.PIPE, text=True)
    line = proc.stdout.readline()
    if "ready" not in line:
        proc.kill()
        raise RuntimeError(f"fake robot did not start: {line!r}")
    return proc


def measure(port: str, cycles: int, rt: bool = True) -> dict:
    from simreal.workers.gait.plant import CONTROL_DT
    from simreal.workers.robot.driver import Cm730Driver
    from simreal.workers.robot.realtime import realtime
    from simreal.workers.robot.serial_plant import SerialPlant

    driver = Cm730Driver.open(port)
    plant = SerialPlant(driver, record_cycles=True, ramp_s=0.2, settle_s=0.2)
    try:
        with realtime(rt) as rt_ok:
            round_trips, wire = _run_cycles(plant, driver, cycles)
    finally:
        plant.close()
    starts = np.array(plant.stats.cycle_starts)
    periods = np.diff(starts) * 1e3
    jitter = np.abs(periods - CONTROL_DT * 1e3)
    return {
        "period_ms_median": round(float(np.median(periods)), 4),
        "jitter_ms_p99": round(float(np.percentile(jitter, 99)), 4),
        "jitter_ms_max": round(float(jitter.max()), 4),
        "bulk_read_ms_median": round(float(np.median(round_trips)), 4),
        "bulk_read_ms_p99": round(float(np.percentile(round_trips, 99)), 4),
        "bytes_per_cycle": round(wire, 1),
        "bytes_per_cycle_nominal": driver.bytes_per_cycle,
        "wire_ms_at_1mbps": round(wire * 10 / 1e3, 3),
        "late_cycles": plant.stats.late_cycles,
        "checksum_errors": driver.checksum_errors,
        "cycles": cycles,
        "realtime": rt_ok,
    }


def _run_cycles(plant, driver, cycles: int) -> tuple[list[float], float]:
    from simreal.workers.gait.plant import JointCommand

    plant.reset()
    plant.stats.cycle_starts.clear()
    sent0, recv0 = driver.stats.bytes_sent, driver.stats.bytes_received
    round_trips = []
    hold = JointCommand(plant.start_pose)
    for _ in range(cycles):
        state = plant.read()
        round_trips.append(state.extra["cycle_ms"])
        plant.write(hold)
    wire = (driver.stats.bytes_sent - sent0 + driver.stats.bytes_received - recv0) / cycles
    plant.safe_stop()
    return round_trips, wire


def run(args: argparse.Namespace) -> int:
    if args.cycles < 10:
        print("error: --cycles must be ≥ 10", file=sys.stderr)
        return 2
    proc = None
    tmp = None
    port = args.port
    if port is None:
        tmp = tempfile.mkdtemp(prefix="simreal_bench_")
        port = os.path.join(tmp, "ttyFAKE")
        proc = _start_fake(port, args.backend, not args.no_realtime)
        time.sleep(0.2)
    try:
        result = measure(port, args.cycles, not args.no_realtime)
    finally:
        if proc is not None:
            proc.terminate()
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            if tmp and os.path.isdir(tmp):
                for name in os.listdir(tmp):
                    os.unlink(os.path.join(tmp, name))
                os.rmdir(tmp)
    result["backend"] = args.backend if args.port is None else "external"
    if args.direct:
        from simreal.workers.robot.direct import evaluate_direct

        out = evaluate_direct("ankle2d", {"ankle_tilt.p": 0.0, "ankle_tilt.d": 0.0}, seed=0)
        result["direct_walk_s"] = round(out["sim_seconds"], 2)
        result["direct_wall_s"] = round(out["wall_seconds"], 3)
        result["direct_realtime_factor"] = round(out["sim_seconds"] / out["wall_seconds"], 2)
    if args.json:
        print(json.dumps(result))
    else:
        for k, v in result.items():
            print(f"{k:>24}: {v}")
    return 0
