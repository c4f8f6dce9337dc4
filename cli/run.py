"""`simreal run [STUDY]`: the embedded default — a whole study on this machine, on loopback.

It starts the broker, K sim workers, the fake robot and the robot worker (function workers for a
function study), runs the optimizer daemon in this process with a live display, and stops everything it
started, also on Ctrl-C. Everything lands in DIR: the ledger, the study as run (study.toml), the seed and
the schedule (run.json), the logs, result.json (and the report, where `simreal report` is installed).
Running again on the same DIR — `simreal run --out DIR` is enough — resumes the study with its seed and
schedule: the daemon rebuilds from the ledger and repeats no finished trial. A --seed, --sequential,
STUDY or --set that contradicts the run in DIR is refused; -k, --jobs and --function-delay may change.

The children run in sessions of their own (broker/processes.py), so Ctrl-C reaches this process alone,
which stops them by pid in the documented order: the robot worker first (it stops its trial safely and
reports it `interrupted`), then the fake robot, the sim workers, the broker last. Killed hard, this process
leaves no child behind: each child holds a lifeline to it and the lifelines of the roles started before
its own, so orphaned they stop by themselves in the same order (a child started again, a crashed broker,
waits for the pids of the later roles instead).
"""
from __future__ import annotations

import argparse
import json
import logging
import math
import os
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable

from simreal.broker.common_cli import stop_on_signals
from simreal.studies import Study, StudyError, load_study, parse_override, parse_study

if TYPE_CHECKING:  # the display imports the optimizer: only `simreal run` itself pays for that
    from simreal.cli.progress import Display

log = logging.getLogger("simreal.run")
SIM_NICE = 10  # the sim workers' niceness next to the robot's loops: a tenth of a normal process's CPU share
STOP_TIMEOUT = {"robot": 15.0}  # seconds from SIGTERM to SIGKILL; the robot's safe stop takes longest
DEFAULT_STOP_TIMEOUT = 5.0
MAX_RESTARTS = 3  # a child of these roles that died is started again this often, then the run stops
RESTARTED = ("broker", "sim")  # the fake robot and the robot worker are not: a walk cut off needs an operator
RUN_FILE = "run.json"  # besides study.toml, what a resume needs: the seed and the schedule
RUN_LOCK = ".run.lock"  # held by the run that uses DIR (its pid inside)
DEFAULTS: dict[str, Any] = {"seed": 0, "sequential": False, "sim_workers": 2, "jobs": 1, "function_delay": [0.2, 1.0]}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("study", nargs="?", default=None,
                        help="a shipped study (ankle2d, arm_ankle4d, forrester) or a .toml path; default ankle2d, "
                             "or the study already in --out when resuming")
    # Defaults None: a resumed run takes what it ran with from DIR/run.json (DEFAULTS for a new one).
    parser.add_argument("--sim-workers", "-k", type=int, default=None, metavar="K",
                        help="simulation workers (2; resuming: as the run had)")
    parser.add_argument("--jobs", type=int, default=None,
                        help="processes per sim worker for its repeats (1; resuming: as the run had)")
    parser.add_argument("--out", type=Path, default=None, metavar="DIR",
                        help="run folder (default runs/STUDY); an existing one is resumed")
    parser.add_argument("--port", type=int, default=7447, help="loopback port of the broker (7447)")
    parser.add_argument("--seed", type=int, default=None, help="the run's seed (0; resuming: the run's own)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a study key, e.g. --set termination.max_iterations=30 --set "
                             "budget.max_sim_trials=20 (repeatable)")
    parser.add_argument("--function-delay", type=float, nargs=2, default=None, metavar=("SIM", "REAL"),
                        help="seconds per trial of the function workers of a function study (0.2 1.0)")
    parser.add_argument("--sequential", action="store_true",
                        help="one trial at a time, as the paper ran (no simulations while the robot walks); "
                             "a resumed run keeps its schedule")
    parser.add_argument("--no-display", action="store_true", help="one line per update instead of a screen")
    parser.add_argument("--no-report", action="store_true", help="do not write the report at the end")


def _resolve_study(args: argparse.Namespace, out: Path) -> Study:
    overrides = dict(parse_override(item) for item in args.set)
    saved = out / "study.toml"
    if saved.exists():
        ran = parse_study(saved.read_text(), str(saved))
        if args.study is None and not overrides:
            return ran
        wanted = load_study(args.study or ran.name, overrides)
        if wanted != ran:
            raise StudyError(f"{out} holds a run of {_how_it_differs(ran, wanted)} ({saved}); resume it without "
                             f"STUDY and --set, or choose another --out")
        return ran
    return load_study(args.study or "ankle2d", overrides)


def _how_it_differs(ran: Study, wanted: Study) -> str:
    """"study S with other settings: a.b 1 there, 2 here; ..." (the first three), or "a different study"."""
    if ran.name != wanted.name:
        return f"another study, {ran.name!r}"
    old = {**ran.settings(), **{f"task.{k}": v for k, v in ran.broker_spec()["task"].items()},
           **{f"parameters.{k}": v for k, v in ran.broker_spec()["bounds"].items()}}
    new = {**wanted.settings(), **{f"task.{k}": v for k, v in wanted.broker_spec()["task"].items()},
           **{f"parameters.{k}": v for k, v in wanted.broker_spec()["bounds"].items()}}
    changed = [f"{k} {old.get(k)!r} there, {new.get(k)!r} here" for k in sorted(set(old) | set(new))
               if old.get(k) != new.get(k)]
    if not changed:
        return "a different study"
    return f"{ran.name!r} with other settings: " + "; ".join(changed[:3]) + ("; ..." if len(changed) > 3 else "")


def _resolve_options(args: argparse.Namespace, out: Path) -> dict[str, Any]:
    """The seed and the schedule of the run: those stored in DIR when resuming (StudyError when --seed or
    --sequential contradicts them), else the defaults; given -k, --jobs, --function-delay win (resources).
    Sets them on `args`; returns what to store in DIR/run.json."""
    saved = out / RUN_FILE
    stored: dict[str, Any] = {}
    if saved.exists():
        try:
            stored = json.loads(saved.read_text())
        except ValueError as err:
            raise StudyError(f"{saved} is not the JSON `simreal run` writes ({err}); fix or remove it") from None
    elif (out / "result.json").exists():  # a run folder from before run.json: its result knows the seed
        seed = json.loads((out / "result.json").read_text()).get("seed")
        stored = {} if seed is None else {"seed": int(seed)}
    if args.seed is not None and "seed" in stored and args.seed != stored["seed"]:
        raise StudyError(f"{out} holds a run with --seed {stored['seed']}; resume it without --seed (or with "
                         f"--seed {stored['seed']}), or choose another --out")
    if args.sequential and stored.get("sequential") is False:
        raise StudyError(f"{out} holds an asynchronous run; resume it without --sequential, or choose another --out")
    given = {"seed": args.seed, "sequential": args.sequential or None, "sim_workers": args.sim_workers,
             "jobs": args.jobs, "function_delay": None if args.function_delay is None else list(args.function_delay)}
    options = {key: given[key] if given[key] is not None else stored.get(key, DEFAULTS[key]) for key in DEFAULTS}
    for key, value in options.items():
        setattr(args, key, tuple(value) if key == "function_delay" else value)
    return options


def resume_command(out: Path, port: int) -> str:
    """What resumes this run: DIR keeps the study, the seed and the schedule; the port is this machine's.
    Quoted for a shell: a DIR with a space or a quote in it is pasted back as one argument."""
    return f"simreal run --out {shlex.quote(str(out))}" + (f" --port {port}" if port != 7447 else "")


def _flag_error(args: argparse.Namespace) -> str | None:
    """What is wrong with a given flag, checked before anything is written or started (a child refusing its
    flag, or the daemon refusing a seed, would otherwise surface only after the run had started its broker)."""
    if args.sim_workers is not None and args.sim_workers < 0:
        return "--sim-workers must be ≥ 0"
    if args.jobs is not None and args.jobs < 1:
        return "--jobs must be ≥ 1"
    if args.seed is not None and args.seed < 0:
        return "--seed must be ≥ 0"
    if not 1 <= args.port <= 65535:
        return "--port must be in 1..65535"
    if args.function_delay is not None and not all(math.isfinite(d) and d >= 0 for d in args.function_delay):
        return "--function-delay takes two numbers of seconds ≥ 0"
    return None


def _last_error(log_path: Path, offset: int) -> str:
    """The last `error: ...` line of a child's log from `offset` (what it said as it exited; a resumed run's
    logs hold earlier runs' lines before), or ''."""
    errors = [line for line in _read_from(log_path, offset).splitlines() if line.startswith("error: ")]
    return errors[-1][len("error: "):][:300] if errors else ""


class Processes:
    """The children of this run, stopped in reverse order of their roles, each by its own pid. Each child
    holds the lifelines of the roles started before its own (broker/processes.py), so that, should this
    process die, they stop in that order by themselves."""

    def __init__(self, logs: Path) -> None:
        self.logs = logs
        self.groups: list[tuple[str, list[subprocess.Popen]]] = []
        self.started: dict[int, tuple[str, str, list[str]]] = {}  # pid → (role, name, argv)
        self.restarts: dict[str, int] = {}  # name → times restarted
        self.log_start: dict[int, int] = {}  # pid → size of its (appended) log when it started

    def start(self, role: str, name: str, argv: list[str]) -> subprocess.Popen:
        from simreal.broker.processes import spawn

        index = next((i for i, (group_role, _) in enumerate(self.groups) if group_role == role), len(self.groups))
        earlier = [p for _, procs in self.groups[:index] for p in procs]
        # started again after later roles: they cannot hold its lifeline, so it waits for their pids instead
        later = [(r, p) for r, procs in self.groups[index + 1:] for p in procs]
        log_start = _log_size(self.logs / f"{name}.log")
        proc = spawn(argv, str(self.logs / f"{name}.log"), outlives=earlier,
                     kill_after=STOP_TIMEOUT.get(role, DEFAULT_STOP_TIMEOUT), after=[p for _, p in later],
                     grace=max((STOP_TIMEOUT.get(r, DEFAULT_STOP_TIMEOUT) for r, _ in later), default=0.0))
        if index < len(self.groups):
            self.groups[index][1].append(proc)
        else:
            self.groups.append((role, [proc]))
        self.started[proc.pid] = (role, name, argv)
        self.log_start[proc.pid] = log_start
        log.info("started %s (pid %d): simreal %s", name, proc.pid, " ".join(argv))
        return proc

    def dead(self) -> list[subprocess.Popen]:
        return [p for _, procs in self.groups for p in procs if p.poll() is not None]

    def describe(self, proc: subprocess.Popen) -> str:
        role, name, _ = self.started[proc.pid]
        return f"{name} ({role}) pid {proc.pid} exited with {proc.returncode}"

    def check_alive(self) -> None:
        """RuntimeError naming every child that has exited (and what its log said last), while the run starts:
        a child that exits then (a flag it refuses, a crash on start) would otherwise cost the whole wait for
        the workers and end in a count of them that names none."""
        dead = self.dead()
        if dead:
            said = [(self.describe(p), _last_error(self.logs / f"{self.started[p.pid][1]}.log",
                                                   self.log_start.get(p.pid, 0))) for p in dead]
            raise RuntimeError("a process of this run exited while it started: " + "; ".join(
                f"{what}" + (f" ({text})" if text else "") for what, text in said) + f" (see {self.logs})")

    def restart(self, proc: subprocess.Popen) -> subprocess.Popen:
        """A dead child started again with the same arguments, in its place among its role's. (The children
        of later roles held the dead one's lifeline and cannot be given the new one's: should this process be
        killed hard afterwards, a restarted broker waits for their pids to end, up to their stop timeouts,
        so that the robot worker's last result still reaches it.)"""
        role, name, argv = self.started.pop(proc.pid)
        self.log_start.pop(proc.pid, None)
        proc.lifeline.close()  # type: ignore[attr-defined]  # it is dead: nothing holds its place any more
        for group_role, procs in self.groups:
            if group_role == role:
                procs.remove(proc)
        self.restarts[name] = self.restarts.get(name, 0) + 1
        return self.start(role, name, argv)

    def stop_all(self) -> None:
        from simreal.broker.processes import stop

        for role, procs in reversed(self.groups):
            stop(procs, timeout=STOP_TIMEOUT.get(role, DEFAULT_STOP_TIMEOUT))


def _wait_for(path: Path, proc: subprocess.Popen, timeout: float, stop: Callable[[], bool]) -> None:
    from simreal.broker.processes import Stopped

    deadline = time.monotonic() + timeout
    while not path.exists():
        if stop():
            raise Stopped(f"stopped while waiting for the fake robot's {path}")
        if proc.poll() is not None:
            raise RuntimeError(f"the fake robot exited with {proc.returncode} before opening {path}")
        if time.monotonic() > deadline:
            raise TimeoutError(f"the fake robot did not open {path} within {timeout} s")
        time.sleep(0.05)


def _wait_for_broker(proc: subprocess.Popen, log_path: Path, offset: int, connect: str, timeout: float,
                     stop: Callable[[], bool]) -> None:
    """Until the broker this run started says it is ready (its log, from `offset`). Nothing else of the run
    may connect before: another broker already listening at `connect` (a `simreal broker`, another
    `simreal run`) would answer them, and this run's study and workers would land in its ledger."""
    from simreal.broker.processes import Stopped

    ready = f"broker ready (pid {proc.pid})"
    deadline = time.monotonic() + timeout
    while True:
        text = _read_from(log_path, offset)
        if ready in text:
            return
        if proc.poll() is not None:
            errors = [line for line in text.splitlines() if line.startswith("error: ")]
            why = errors[-1][len("error: "):] if errors else f"it exited with {proc.returncode}"
            if "Address already in use" in why:
                why = (f"{connect} is in use (another `simreal broker` or `simreal run`?); "
                       f"choose another --port")
            raise RuntimeError(f"the run's broker did not start: {why} (see {log_path})")
        if stop():
            raise Stopped("stopped while waiting for the broker")
        if time.monotonic() > deadline:
            raise TimeoutError(f"the run's broker was not ready within {timeout} s (see {log_path})")
        time.sleep(0.05)


def _log_size(path: Path) -> int:
    return path.stat().st_size if path.exists() else 0


def _read_from(path: Path, offset: int) -> str:
    try:
        with open(path, "rb") as f:
            f.seek(offset)
            return f.read().decode(errors="replace")
    except FileNotFoundError:
        return ""


def start_roles(study: Study, args: argparse.Namespace, out: Path, procs: Processes, connect: str,
                stop: Callable[[], bool] = lambda: False) -> None:
    """Broker first, then the workers that the study needs. Ctrl-C meanwhile (`stop`): `Stopped`."""
    from simreal.broker.client import Client
    from simreal.broker.processes import wait_workers

    log_path = procs.logs / "broker.log"
    start = _log_size(log_path)  # the log is appended to when resuming
    broker = procs.start("broker", "broker",
                         ["broker", "--listen", connect, "--ledger", str(out / "ledger.sqlite")])
    _wait_for_broker(broker, log_path, start, connect, timeout=60.0, stop=stop)
    task = study.task
    sim_on, real_on = study.fidelities["sim"].enabled, study.fidelities["real"].enabled
    if task["kind"] == "function":
        sim_delay, real_delay = args.function_delay
        for i in range(args.sim_workers if sim_on else 0):
            procs.start("sim", f"sim-{i + 1}", ["worker", "function", "--function", task["function"], "--fidelity",
                                                 "sim", "--delay", str(sim_delay), "--connect", connect,
                                                 "--name", f"sim-{i + 1}"])
        if real_on:
            procs.start("robot", "real-1", ["worker", "function", "--function", task["function"], "--fidelity",
                                             "real", "--delay", str(real_delay), "--connect", connect,
                                             "--name", "real-1"])
    else:
        # The simulations share this machine with the fake robot and the robot worker, whose 100 Hz loops
        # must not wait for a core: the sims run niced. Where SCHED_FIFO is permitted it ranks the loops
        # first anyway (measured: the same late cycles with or without, README); where it is not, this is
        # what does.
        nice = ["--nice", str(SIM_NICE)] if real_on else []
        for i in range(args.sim_workers if sim_on else 0):
            procs.start("sim", f"sim-{i + 1}", ["worker", "sim", "--connect", connect, "--jobs", str(args.jobs),
                                                 "--name", f"sim-{i + 1}", *nice])
        if real_on:
            link = out / "robot.pty"
            fake = procs.start("fake-robot", "fake-robot", ["fake-robot", "--link", str(link), "--seed",
                                                             str(args.seed)])
            _wait_for(link, fake, timeout=60.0, stop=stop)
            # the emulated robot walks what the study searches: its limits are the study's bounds (a real
            # robot's worker keeps the scenario's box unless its operator sets --limit)
            limits = [f"--limit={n}={lo!r}:{hi!r}" for n, (lo, hi) in study.bounds.items()]
            limits += _walk_limits(task)
            procs.start("robot", "robot", ["worker", "robot", "--port", str(link), "--connect", connect,
                                           "--no-confirm", "--name", "robot", *limits])
    expected = (args.sim_workers if sim_on else 0) + int(real_on)

    def stop_or_died() -> bool:
        procs.check_alive()
        return stop()

    with Client(connect, timeout=30.0) as client:
        wait_workers(client, expected, timeout=90.0, stop=stop_or_died)


def _walk_limits(task: dict) -> list[str]:
    """The emulated robot's --max-walk-s and --max-distance-m: the study's walk where it is longer or
    farther than a robot worker's defaults (a lab's robot keeps its operator's limits)."""
    from simreal.workers.gait.scenarios import get_scenario
    from simreal.workers.robot.limits import MAX_DISTANCE_M, MAX_WALK_S

    walk = get_scenario(task["scenario"]).with_sequence(**task.get("sequence", {})).sequence
    distance = abs(walk.forward_speed) * walk.forward_s
    return [f"--max-walk-s={max(MAX_WALK_S, walk.duration)!r}", f"--max-distance-m={max(MAX_DISTANCE_M, distance)!r}"]


def run(args: argparse.Namespace) -> int:
    problem = _flag_error(args)
    if problem is not None:
        print(f"error: {problem}", file=sys.stderr)
        return 2
    try:
        name = args.study or "ankle2d"
        out = args.out or Path("runs") / Path(name).stem
        study = _resolve_study(args, out)
        options = _resolve_options(args, out)
    except StudyError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    try:
        out.mkdir(parents=True, exist_ok=True)
        lock = _lock_run_folder(out)
    except OSError as err:
        print(f"error: cannot use {out} as the run folder: {err}", file=sys.stderr)
        return 2
    if isinstance(lock, str):
        print(f"error: {lock}", file=sys.stderr)
        return 2
    try:
        return _run_in(out, study, options, args)
    finally:
        lock.close()


def _lock_run_folder(out: Path):
    """The open lock file of DIR (held until closed, released by the OS when this process dies), or what
    holds it. One run per folder: a second `simreal run --out DIR` rewrote DIR/study.toml and run.json, what
    the running run resumes from, before its broker found the ledger in use."""
    from simreal.broker.processes import hold_pid_lock

    lock, holder = hold_pid_lock(str(out / RUN_LOCK))
    if lock is None:
        return f"{out} is in use by another simreal run (pid {holder}); stop it first, or choose another --out"
    return lock


def _run_in(out: Path, study: Study, options: dict[str, Any], args: argparse.Namespace) -> int:
    """`run` once DIR is this process's: the children, the study, the report."""
    from simreal.broker.client import BrokerUnavailable, Client
    from simreal.broker.processes import Stopped
    from simreal.cli.progress import Display
    from simreal.optimizer.daemon_cli import run_through_broker_restarts
    from simreal.optimizer.threads import limit_blas_threads

    logs = out / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    resuming = (out / "ledger.sqlite").exists()
    (out / "study.toml").write_text(study.source)
    (out / RUN_FILE).write_text(json.dumps(options, indent=2) + "\n")
    logging.basicConfig(level=logging.INFO, filename=str(out / "run.log"),
                        format="%(asctime)s %(name)s %(levelname)s %(message)s")
    connect = f"tcp/127.0.0.1:{args.port}"
    print(f"simreal run: {study.name} in {out} ({'resuming' if resuming else 'new'}; seed {args.seed}, "
          f"{'sequential' if args.sequential else 'asynchronous'}, -k {args.sim_workers}); "
          f"broker at {connect}; logs in {logs}", flush=True)
    limit_blas_threads(1)  # the daemon runs here: small matrices, one BLAS thread is faster (threads.py)
    stop = stop_on_signals()
    procs = Processes(logs)
    display = Display(interval=1.0) if not args.no_display else Display(stream=_NonTTY(sys.stdout))
    code, started = 0, False
    try:
        start_roles(study, args, out, procs, connect, stop=stop.is_set)
        started = True

        def stop_requested() -> bool:
            for proc in procs.dead():
                what, (role, name, _) = procs.describe(proc), procs.started[proc.pid]
                if role in RESTARTED and procs.restarts.get(name, 0) < MAX_RESTARTS:
                    # A simulation worker holds no robot: its trial goes back to the queue (the broker sees
                    # its token go). The broker's state is its ledger: started again on it, the workers
                    # reconnect and re-deliver, the daemon rebuilds from it, and nothing is lost.
                    offset = _log_size(logs / f"{name}.log")
                    new = procs.restart(proc)
                    notice(f"simreal run: {what}; started it again (pid {new.pid}, restart "
                           f"{procs.restarts[name]} of {MAX_RESTARTS}; see {logs / (name + '.log')})", display)
                    log.warning("%s; restarted as pid %d", what, new.pid)
                    if role == "broker":
                        _wait_for_broker(new, logs / f"{name}.log", offset, connect, timeout=60.0, stop=stop.is_set)
                    continue
                raise RuntimeError(f"a process of this run died: {what} (see {logs})")
            return stop.is_set()

        with Client(connect, timeout=10.0) as client:
            result = run_through_broker_restarts(study, client, stop_requested, seed=args.seed, out_dir=out,
                                                 on_progress=display, sequential=args.sequential)
        print(json.dumps(result, indent=2))
        if result["stopped_by"] == "stopped by the operator":
            print(f"stopped; resume with: {resume_command(out, args.port)}")
            code = 130
    except Stopped:
        print(f"stopped while starting; resume with: {resume_command(out, args.port)}")
        code = 130
    except (RuntimeError, TimeoutError) as err:
        dead = [procs.describe(p) for p in procs.dead()]
        if dead and isinstance(err, BrokerUnavailable):  # the broker died under a request: say so
            err = RuntimeError(f"a process of this run died: {'; '.join(dead)} (see {logs}); then: {err}")
        print(f"error: {err}", file=sys.stderr)
        if started:
            print(f"resume with: {resume_command(out, args.port)} (a real trial cut off is `interrupted`, or "
                  f"`failed` where the robot's link went first: `simreal trials list --ledger "
                  f"{shlex.quote(str(out / 'ledger.sqlite'))}` shows it; retry or abandon an interrupted one once "
                  "the run is back)", file=sys.stderr)
        code = 1
    finally:
        procs.stop_all()
    if code == 0 and not args.no_report:
        code = _report_unless_stopped(out, stop.is_set())
    return code


def _report_unless_stopped(out: Path, stopped: bool) -> int:
    """Write the report (its evaluation walks take a minute or more) unless Ctrl-C or SIGTERM came while the
    children stopped, or comes while it is written: the study is complete either way, and what the report
    walked is only kept once whole (report/evaluation.py), so `simreal report DIR` can write it later."""
    later = f"the study is complete; write its report with: simreal report {shlex.quote(str(out))}"
    if stopped:
        print(f"stopped before the report; {later}")
        return 130
    # The children are stopped: nothing is left to stop in order, so a signal may now end this process's
    # work at once (stop_on_signals' handlers only set an event, which nothing reads any more).
    previous = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    try:
        _report(out)
    except KeyboardInterrupt:
        print(f"stopped while writing the report; {later}")
        return 130
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return 0


def notice(text: str, display: Display | None = None) -> None:
    """A line for the operator mid-run: on the display's screen (a terminal's), else on stdout, and in the log
    alone when stdout can no longer be written (its pipe's reader exited, its terminal hung up): a lost notice
    must not end the study."""
    if display is not None and display.note(text):
        return
    try:
        print(text, flush=True)
    except OSError as exc:
        log.warning("%s (stdout cannot be written: %s)", text, exc)


def _report(out: Path) -> None:
    try:
        from simreal.cli.report import write_report
    except ImportError:
        return
    path = write_report(out)
    print(f"report: {path}")


class _NonTTY:
    """A stream wrapper that reports it is no terminal, for --no-display."""

    def __init__(self, stream) -> None:
        self._stream = stream

    def isatty(self) -> bool:
        return False

    def write(self, text: str) -> int:
        return self._stream.write(text)

    def flush(self) -> None:
        self._stream.flush()

