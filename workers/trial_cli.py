"""`simreal trial`: run one trial here — in simulation (default) or on a robot over its serial port.

    simreal trial --scenario ankle2d --params ankle_tilt.p=0.5,ankle_tilt.d=0.1 [--repeats N] [--seed S]
                  [--jobs J] [--gui] [--json]
    simreal trial --fidelity real --port /dev/ttyUSB0 [--baud B] [--no-confirm] --scenario ... --params ...

`--params expert` / `--params zero` use the scenario's expert or zero gains; `--sequence
on_spot_s=1,forward_s=2` shortens (or changes) the walk, e.g. for a first walk on new hardware.
"""
from __future__ import annotations

import argparse
import json
import sys

from simreal.protocol.params_text import parse_params


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", default="ankle2d", help="scenario name (ankle2d, arm_ankle4d)")
    parser.add_argument("--params", default=None,
                        help="NAME=VALUE,... (all of the scenario's parameters), or 'expert' or 'zero' (a sim "
                             "trial's default; a real trial walks only the gains it is given)")
    parser.add_argument("--fidelity", choices=("sim", "real"), default="sim")
    parser.add_argument("--sequence", default="", metavar="on_spot_s=S,forward_s=S,forward_speed=V",
                        help="change the scenario's walking sequence (seconds on the spot, seconds and speed forward)")
    parser.add_argument("--repeats", type=int, default=1, help="sim repeats N (the trial cost is their mean + ν)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--jobs", type=int, default=1, help="processes for the sim repeats")
    parser.add_argument("--gui", action="store_true", help="watch the sim trial in PyBullet's viewer (J = 1)")
    parser.add_argument("--json", action="store_true", help="print the whole result as JSON")
    parser.add_argument("--trace", metavar="FILE",
                        help="write each sim repeat's trace (t, phase, fused pitch/roll, deviations, e_P) as JSON")
    parser.add_argument("--port", help="serial port of the robot (--fidelity real)")
    parser.add_argument("--baud", type=int, default=1_000_000)
    parser.add_argument("--no-confirm", action="store_true", help="do not ask the operator before walking")


def _params(scenario, text: str) -> dict[str, float]:
    if text == "expert":
        return dict(scenario.expert)
    if text == "zero":
        return scenario.zero()
    return scenario.validate(parse_params(text))


def _with_sequence(scenario, text: str):
    import dataclasses

    changes = parse_params(text, "--sequence") if text else {}
    known = {f.name for f in dataclasses.fields(scenario.sequence)}
    unknown = sorted(set(changes) - known)
    if unknown:
        raise ValueError(f"--sequence: unknown {', '.join(unknown)}; the sequence has {', '.join(sorted(known))}")
    return scenario.with_sequence(**changes) if changes else scenario


def run(args: argparse.Namespace) -> int:
    from simreal.workers.gait.scenarios import get_scenario

    try:
        scenario = get_scenario(args.scenario)
        if args.params is None and args.fidelity == "real":
            raise ValueError("a real trial needs --params (NAME=VALUE,..., 'expert' or 'zero'): the robot walks "
                             "only gains it was given")
        params = _params(scenario, args.params or "zero")
        scenario = _with_sequence(scenario, args.sequence)
        if args.repeats < 1 or args.jobs < 1:
            raise ValueError("--repeats and --jobs must be ≥ 1")
    except ValueError as exc:
        print(f"simreal trial: {exc}", file=sys.stderr)
        return 2
    if args.fidelity == "real":
        if not args.port:
            print("simreal trial: --fidelity real needs --port PATH", file=sys.stderr)
            return 2
        from simreal.workers.robot.real_trial import run_real_trial

        try:
            result = run_real_trial(scenario=scenario, params=params, port=args.port, baud=args.baud,
                                    confirm=not args.no_confirm, seed=args.seed)
        except EOFError:
            print("simreal trial: stdin is closed: nobody can confirm that the robot stands ready "
                  "(--no-confirm walks without asking); the robot did not move", file=sys.stderr)
            return 1
        except Exception as exc:  # noqa: BLE001 - refused params, a link fault, an interrupt: say which
            print(f"simreal trial: real trial ended without a result: {type(exc).__name__}: {exc}",
                  file=sys.stderr)
            return 130 if type(exc).__name__ == "PlantInterrupted" else 1
    else:
        from simreal.workers.sim.trial import run_sim_trial

        try:
            result = run_sim_trial(scenario, params, repeats=args.repeats, seed=args.seed, jobs=args.jobs,
                                   gui=args.gui, trace=bool(args.trace))
        except RuntimeError as exc:  # no display for --gui, a simulation process that hung or died
            print(f"simreal trial: {exc}", file=sys.stderr)
            return 1
        if args.trace:
            traces = result.pop("traces")
            with open(args.trace, "w") as f:
                json.dump({"scenario": scenario.name, "params": params, "seeds": result["seeds"],
                           "traces": traces}, f)
    if args.json:
        print(json.dumps(result, default=float))
    else:
        falls = result.get("falls", int(result["fell"]))
        fell = f", fell in {falls} of {len(result['costs'])}" if result["fell"] else ""
        print(f"{scenario.name} {params}: cost {result['cost']:.4f} (stability {result['stability']:.4f} + "
              f"penalty {result['penalty']:.4f}){fell}")
    return 0
