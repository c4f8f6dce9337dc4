"""The `simreal` command: one entry point whose subcommands live in the packages that own them.

Each subcommand is a module with `add_arguments(parser)` and `run(args) -> int`. Modules are imported
only when their subcommand runs, so `simreal status` does not pay for importing PyBullet.
"""
from __future__ import annotations

import argparse
import importlib
import os
import sys

# (words, module, one-line help). Two words make a group: `simreal worker sim`.
SUBCOMMANDS: list[tuple[tuple[str, ...], str, str]] = [
    (("broker",), "simreal.broker.cli", "run the trial broker (Zenoh router, queue, SQLite ledger)"),
    (("status",), "simreal.broker.status_cli", "show workers and trial counts"),
    (("trials",), "simreal.broker.trials_cli", "list, show, retry, abandon, export or submit trials"),
    (("worker", "function"), "simreal.workers.function.cli", "serve trials of a two-fidelity test function"),
    (("worker", "sim"), "simreal.workers.sim.cli", "serve simulation trials with PyBullet"),
    (("worker", "robot"), "simreal.workers.robot.cli", "serve real trials on the robot over its serial port"),
    (("fake-robot",), "simreal.workers.robot.fake_cli", "emulate the robot's CM730 and servos on a pseudo-terminal"),
    (("trial",), "simreal.workers.trial_cli", "run one trial here, in simulation or on a robot"),
    (("optimize",), "simreal.optimizer.daemon_cli", "run the MF-ES optimizer daemon for a study"),
    (("run",), "simreal.cli.run", "run a whole study on this machine (broker, workers, fake robot, optimizer)"),
    (("report",), "simreal.cli.report", "write the Markdown report and plots of a run"),
    (("experiment",), "simreal.report.experiment_cli", "reproduce the paper's comparison against the fake robot"),
    (("bench", "broker"), "simreal.broker.bench", "benchmark the broker's round trip"),
    (("bench", "optimizer"), "simreal.optimizer.bench", "benchmark MF-ES sample efficiency and latency"),
    (("bench", "sim"), "simreal.workers.sim.bench", "benchmark the simulation's speed"),
    (("bench", "serial"), "simreal.workers.robot.bench", "benchmark the serial cycle against the fake robot"),
    (("bench", "system"), "simreal.cli.bench_system", "whole-system wall-clock: K sim workers vs a sequential loop"),
]


def _available(module: str) -> bool:
    return importlib.util.find_spec(module) is not None


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="simreal", description="Tune a robot controller by Multi-Fidelity Entropy Search over parallel "
        "simulations and a real robot. `simreal run` does a whole study on this machine.")
    top = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    groups: dict[str, argparse._SubParsersAction] = {}
    for words, module, help_text in SUBCOMMANDS:
        if not _available(module):
            continue
        if len(words) == 1:
            sub = top.add_parser(words[0], help=help_text, description=help_text)
        else:
            if words[0] not in groups:
                group = top.add_parser(words[0], help=f"{words[0]} commands")
                groups[words[0]] = group.add_subparsers(dest="subcommand", metavar="KIND", required=True)
            sub = groups[words[0]].add_parser(words[1], help=help_text, description=help_text)
        sub.set_defaults(_module=module, _parser=sub)
        importlib.import_module(module).add_arguments(sub)
    return parser


def _users_error(exc: BaseException) -> str | None:
    """The `error: ...` text of an error the user can cause and fix, or None (a bug: keep its traceback).
    A refusal or silence of the broker (simreal.broker.link.BrokerError), Zenoh refusing an endpoint or a
    configuration (zenoh.ZError), a file or a device (OSError). The modules are loaded if such an error was
    raised, so checking imports nothing."""
    link, zenoh = sys.modules.get("simreal.broker.link"), sys.modules.get("zenoh")
    if link is not None and isinstance(exc, link.BrokerError):
        return str(exc)
    if zenoh is not None and isinstance(exc, zenoh.ZError):
        return f"Zenoh: {exc}"
    if isinstance(exc, OSError):
        return str(exc)
    return None


def main(argv: list[str] | None = None) -> int:
    """Run one subcommand. What a user can cause — a broker not running or gone, a path that does not exist,
    a reader of stdout that went away (`| head`) — ends in one `error: ...` line, not a traceback."""
    try:
        args, unknown = build_parser().parse_known_args(argv)
        if unknown:  # the subcommand's usage, not the top level's (parse_args would show `simreal [-h] COMMAND`)
            args._parser.error(f"unrecognized arguments: {' '.join(unknown)}")
        module = importlib.import_module(args._module)
        return int(module.run(args) or 0)
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        # stdout's reader is gone: say nothing more there (also not at the interpreter's final flush)
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141  # as a shell reports a command ended by SIGPIPE
    except Exception as exc:  # noqa: BLE001 - only the user's errors below; anything else keeps its traceback
        text = _users_error(exc)
        if text is None:
            raise
        print(f"error: {text}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
