"""`simreal bench broker`: round trip per trial through the broker (submit to result) and failover times.

Starts a broker and N instant function workers on a free loopback port. The round trip (median_ms,
p99_ms) is measured with one trial in flight, so that it is the broker's own latency; the throughput
with N trials in flight (N submitter threads, each submit -> wait), the pool kept busy, whose round
trips are reported too (loaded_median_ms, loaded_p99_ms: by Little's law ≈ N / throughput).
Then (unless --no-failover) it measures how long until a SIGKILLed worker's sim trial is
requeued (liveliness DELETE) and a SIGSTOPped one's (lease expiry), from the ledger's own timestamps.
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import tempfile
import threading
import time

from simreal.broker.client import Client
from simreal.broker.processes import endpoint, free_port, start_broker, start_function_worker, stop, wait_workers

STUDY = {"bounds": {"x1": [0.0, 1.0]}, "task": {"function": "forrester"}}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--workers", type=int, default=8)
    parser.add_argument("--trials", type=int, default=2000)
    parser.add_argument("--repeat", type=int, default=3, help="runs; the figures are medians over them")
    parser.add_argument("--lease", type=float, default=3.0)
    parser.add_argument("--no-failover", action="store_true", help="skip the kill/freeze requeue measurement")
    parser.add_argument("--json", action="store_true", help="print JSON only")


def _percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))]


def round_trips(client: Client, study: str, trials: int, concurrency: int) -> tuple[list[float], float]:
    latencies: list[float] = []
    lock = threading.Lock()
    counter = iter(range(trials))

    def submitter() -> None:
        while True:
            with lock:
                i = next(counter, None)
            if i is None:
                return
            t0 = time.perf_counter()
            client.wait(client.submit(study, "sim", {"x1": (i % 1000) / 1000}), timeout=30)
            dt = time.perf_counter() - t0
            with lock:
                latencies.append(dt)

    threads = [threading.Thread(target=submitter) for _ in range(concurrency)]
    start = time.perf_counter()
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return latencies, time.perf_counter() - start


def _running(client: Client, tid: str, timeout: float = 10.0) -> None:
    deadline = time.monotonic() + timeout
    while client.get(tid).state != "running":
        if time.monotonic() > deadline:
            raise TimeoutError(f"trial {tid} did not start")
        time.sleep(0.01)


def _requeued_after(client: Client, tid: str, t0: float, timeout: float = 20.0) -> float:
    """Seconds from t0 until the trial's first attempt was closed by the broker (ledger time)."""
    deadline = time.monotonic() + timeout
    while True:
        record = client.get(tid)
        if record.attempts and record.attempts[0]["ended"] is not None:
            return record.attempts[0]["ended"] - t0
        if time.monotonic() > deadline:
            raise TimeoutError(f"trial {tid} was not requeued within {timeout} s")
        time.sleep(0.01)


def failover(client: Client, port: int, logs: str) -> dict:
    slow = [start_function_worker(port, "--delay", "60", log_path=f"{logs}/slow{i}.log") for i in range(2)]
    try:
        wait_workers(client, 2)
        tids = [client.submit("failover", "sim", {"x1": 0.1 * (i + 1)}) for i in range(2)]
        for tid in tids:
            _running(client, tid)
        # worker names end in "-<pid>" (default_worker_name): find which process holds which trial
        trial_of = {int(client.get(t).attempts[0]["worker"].rsplit("-", 1)[1]): t for t in tids}
        killed, frozen = slow
        t_kill = time.time()
        os.kill(killed.pid, signal.SIGKILL)
        kill_s = _requeued_after(client, trial_of[killed.pid], t_kill)
        t_stop = time.time()
        os.kill(frozen.pid, signal.SIGSTOP)
        freeze_s = _requeued_after(client, trial_of[frozen.pid], t_stop)
        return {"requeue_after_sigkill_s": round(kill_s, 3), "requeue_after_sigstop_s": round(freeze_s, 3)}
    finally:
        stop(slow)


def bench(workers: int, trials: int, repeat: int, lease: float, with_failover: bool) -> dict:
    with tempfile.TemporaryDirectory(prefix="simreal-bench-") as tmp:
        port = free_port()
        broker = start_broker(port, f"{tmp}/ledger.sqlite", "--lease", str(lease), log_path=f"{tmp}/broker.log")
        procs = [start_function_worker(port, log_path=f"{tmp}/w{i}.log") for i in range(workers)]
        try:
            with Client(endpoint(port), timeout=20.0) as client:
                client.create_study("bench", STUDY)
                client.create_study("failover", STUDY)
                wait_workers(client, workers)
                round_trips(client, "bench", min(200, trials), workers)  # warm up
                runs = []
                for _ in range(repeat):
                    # latency: one trial in flight; throughput: one in flight per worker (the pool kept busy)
                    lat, _ = round_trips(client, "bench", trials, 1)
                    loaded, elapsed = round_trips(client, "bench", trials, workers)
                    runs.append({"median_ms": statistics.median(lat) * 1e3, "p99_ms": _percentile(lat, 0.99) * 1e3,
                                 "throughput_per_s": trials / elapsed,
                                 "loaded_median_ms": statistics.median(loaded) * 1e3,
                                 "loaded_p99_ms": _percentile(loaded, 0.99) * 1e3})
                out = {"workers": workers, "trials": trials, "repeat": repeat, "in_flight": workers}
                for key in runs[0]:
                    out[key] = round(statistics.median(r[key] for r in runs), 3)
                out["runs"] = [{k: round(v, 3) for k, v in r.items()} for r in runs]
                if with_failover:
                    stop(procs)
                    procs = []
                    out["lease_s"] = lease
                    out.update(failover(client, port, tmp))
                return out
        finally:
            stop(procs + [broker])


def run(args: argparse.Namespace) -> int:
    if args.workers < 1 or args.trials < 1 or args.repeat < 1:
        raise SystemExit("error: --workers, --trials and --repeat must be >= 1")
    result = bench(args.workers, args.trials, args.repeat, args.lease, not args.no_failover)
    print(json.dumps(result, indent=None if args.json else 2))
    return 0
