"""The robot worker: real trials from the broker, walked on the robot over its serial port.

`RobotWorker.evaluate(ctx)` is the `serve(fidelity="real", ...)` callback; `on_ready()` runs before each
pull. The safety rules (issue 5):
- out-of-bounds parameters are refused (TrialFailed) before the port is opened: outside the study's bounds
  or outside this robot's limits (the scenario's box unless the operator set others: limits.py);
- before each trial that would walk the operator sees it (id, study, gains, the walk's length) and
  confirms (Enter) that the robot stands ready, unless confirm=False; the prompt comes once the trial is
  in hand, so empty pulls while the optimizer decides ask nothing, and a refused trial asks nothing;
  after a fall or a fault the prompt asks for a reset first; while the port is missing (robot off, fake
  robot restarting) the worker waits and pulls nothing;
- no operator (stdin closed) or a signal at the prompt: the trial is handed back (TrialNotStarted,
  nothing moved) and the worker stops; `no_operator` tells its command to exit non-zero;
- a fall: safe state, the result has fell = True; a watchdog fault: TrialFailed(reason);
- SIGINT/SIGTERM during a trial: safe stop, TrialInterrupted, then the worker stops; before the walk has
  begun: TrialNotStarted, the trial is handed back (nothing moved); a broker cancel stops the walk the
  same way (TrialInterrupted) and the worker goes on.
The port is opened per trial, so a robot that went away and came back is simply used again.
"""
from __future__ import annotations

import os
import threading
from collections.abc import Callable

from simreal.protocol.records import REFUSED_PREFIX
from simreal.workers.robot import registers as reg
from simreal.workers.robot.limits import LIMIT, WalkLimits, robot_limits
from simreal.workers.robot.real_trial import (ParamsRefused, PlantFault, PlantInterrupted, ask_operator, check_bounds,
                                              describe_walk, walk_real)


class RobotWorker:
    def __init__(self, port: str, baud: int = 1_000_000, confirm: bool = True, safe_state: str = "crouch",
                 cm_map: reg.Cm730Map = reg.CUSTOM_CM730, input_fn: Callable[[str], str] = input,
                 say: Callable[[str], None] = print, stop: threading.Event | None = None,
                 realtime: bool = True, limits: dict[str, tuple[float, float]] | None = None,
                 walk_limits: WalkLimits = WalkLimits()) -> None:
        self.port, self.baud, self.confirm, self.safe_state, self.cm_map = port, baud, confirm, safe_state, cm_map
        self.input_fn, self.say, self.realtime = input_fn, say, realtime
        self.limits = dict(limits or {})  # the operator's --limit; other parameters: the scenario's box
        self.walk_limits = walk_limits  # the operator's --max-walk-s and --max-distance-m
        self.stop = stop or threading.Event()
        self.interrupt = threading.Event()  # set by a signal during a trial
        self.interrupt_reason = "interrupted"
        self.in_trial = False
        self.in_prompt = False  # blocked in input(): only an exception gets out of it
        self.needs_reset: str | None = None  # why the operator must reset the robot before the next trial
        self._waiting_for_port = False  # said once per wait
        self.no_operator = False  # stdin closed at a prompt: the worker cannot work (its command exits 1)
        self.trials = 0  # walks begun: walked to the end, failed or interrupted
        self.counts = dict.fromkeys(("walked", "fell", "failed", "interrupted", "refused"), 0)

    # --- serve() callbacks ----------------------------------------------------------------------------

    def on_ready(self) -> str | None:
        """Before each pull: None when the port is there (the operator is asked once a trial is in hand:
        evaluate), else why the worker does not pull, which serve() tells the broker before asking again."""
        if self.stop.is_set():
            raise KeyboardInterrupt  # leave serve() between trials
        if os.path.exists(self.port):
            self._waiting_for_port = False
            return None
        if not self._waiting_for_port:
            self.say(f"waiting for the robot on {self.port} ...")
            self._waiting_for_port = True
        return f"waiting for the robot on {self.port}"

    def _confirm(self, ctx, scenario, params: dict[str, float]) -> None:
        """Show the trial about to be walked; unless confirm=False, wait for the operator's Enter (after a
        fall or a fault: for the reset). The operator confirms these gains, not some trial to come."""
        gains = ", ".join(f"{k} = {v:.6g}" for k, v in params.items())
        head = (f"next real trial {ctx.trial_id} (study {ctx.study}, attempt {ctx.attempt}): {gains}; "
                f"{describe_walk(scenario.sequence)}")
        if not self.confirm:
            self.say(head)
            if self.needs_reset:
                self.say(f"{self.needs_reset}; --no-confirm: assuming the robot was reset")
        elif self.needs_reset:
            self._ask(ctx, f"{head}\n{self.needs_reset}: reset the robot (stand it up), then press Enter to walk ")
        else:
            self._ask(ctx, f"{head}\nRobot standing ready for this real trial? Press Enter to walk ")
        self.needs_reset = None

    def _ask(self, ctx, prompt: str) -> None:
        from simreal.broker.worker_loop import TrialNotStarted

        ctx.progress(0.0, "waiting for the operator")  # `simreal status` shows why the trial does not move
        self.in_prompt = True
        try:
            ask_operator(prompt, self.input_fn)
        except EOFError:  # no operator (stdin closed): stop rather than walk blind, and say why
            self.no_operator = True
            self.stop.set()
            self.say("stdin is closed: nobody can confirm that the robot stands ready, so the worker stops "
                     "(--no-confirm walks without asking)")
            raise TrialNotStarted("stdin is closed at the robot worker's prompt; the robot did not move") from None
        except KeyboardInterrupt:  # a signal at the prompt (on_signal set `stop`): hand the trial back
            raise TrialNotStarted("the robot worker was stopped at its prompt; the robot did not move") from None
        finally:
            self.in_prompt = False

    def evaluate(self, ctx) -> dict:
        from simreal.broker.worker_loop import TrialFailed, TrialInterrupted, TrialNotStarted
        from simreal.workers.sim.worker import scenario_for_task  # the same task format as the sim worker

        scenario = scenario_for_task(ctx.task or {}, "ankle2d")
        limits = robot_limits(scenario, self.limits)
        try:
            params = check_bounds(scenario.validate(ctx.params), ctx.bounds or scenario.bounds)
            params = check_bounds(params, limits, LIMIT)
        except (ParamsRefused, ValueError) as exc:
            self.counts["refused"] += 1
            raise TrialFailed(f"{REFUSED_PREFIX}{exc}") from None
        too_far = self.walk_limits.problem(scenario.sequence)
        if too_far is not None:  # the study's walk, not these gains: failed (not refused), nothing moved
            self.counts["refused"] += 1
            raise TrialFailed(f"{too_far}; the robot did not move")
        self._confirm(ctx, scenario, params)
        stop_walk = _Either(self.interrupt, ctx.cancelled)
        self.in_trial = True  # from here a signal interrupts the walk (on_signal); before, it set only `stop`:
        if self.stop.is_set():  # nothing has moved, so the trial goes back to the queue, not to an operator
            self.in_trial = False
            raise TrialNotStarted("the robot worker is stopping; the robot did not move")
        if ctx.cancelled.is_set():  # while the operator was at the prompt: do not power up for it
            self.in_trial = False
            raise TrialFailed("cancelled by the broker before the walk; the robot did not move")
        try:
            out = walk_real(scenario, params, self.port, self.baud, ctx.seed, self.safe_state, stop_walk,
                            progress=lambda f: ctx.progress(f, "walking"), cm_map=self.cm_map,
                            bounds=limits, realtime=self.realtime)
        except PlantInterrupted as exc:
            self.needs_reset = "the last trial was interrupted"
            reason = self.interrupt_reason if self.interrupt.is_set() else "cancelled by the broker"
            # an operator's stop holds the study up until someone decides (the optimizer waits): say how, here
            # at the robot, where the optimizer's log that says so is not read
            then = "" if not self.interrupt.is_set() else (
                f"; never re-run by itself: `simreal trials retry {ctx.trial_id}` walks it again, `simreal trials "
                f"abandon {ctx.trial_id}` lets the study go on without it")
            self._finished(ctx, "interrupted", f"{reason}: {exc}{then}")
            raise TrialInterrupted(f"{reason}: {exc}") from None
        except PlantFault as exc:
            self.needs_reset = f"the last trial failed ({exc})"
            self._finished(ctx, "failed", str(exc))
            raise TrialFailed(str(exc)) from None
        except Exception as exc:  # a bug: the plant has stopped the walk safely, but the robot may be anywhere
            self.needs_reset = f"the last trial stopped on an unexpected error ({type(exc).__name__}: {exc})"
            self._finished(ctx, "failed", f"{type(exc).__name__}: {exc}")
            raise
        finally:
            self.in_trial = False
            self.trials += 1
            if self.interrupt.is_set():
                self.stop.set()  # an operator's Ctrl-C ends the worker once the trial is reported
        fell = f"fell ({out['fall_reason']})" if out["fell"] else "did not fall"
        if out["fell"]:
            self.needs_reset = f"the robot fell ({out['fall_reason']})"
            self.counts["fell"] += 1
        self._finished(ctx, "walked", f"cost {float(out['cost']):.4f}, {fell}, "
                       f"{float(out['sim_seconds']):.2f} s walked")
        components = {k: float(out[k]) for k in ("stability", "penalty", "sim_seconds", "wall_seconds",
                                                 "raw_stability")}
        if out["fell"]:
            components["safe_state_reached"] = float(bool(out["safe_state_reached"]))
        components |= {k: float(v) for k, v in out["timing"].items()}
        return {"cost": float(out["cost"]), "costs": out["costs"], "fell": bool(out["fell"]),
                "components": components}

    def _finished(self, ctx, outcome: str, text: str) -> None:
        """Count the trial and say one line for it: the operator at the robot sees each outcome."""
        self.counts[outcome] += 1
        self.say(f"real trial {ctx.trial_id} {outcome}: {text}")

    def summary(self) -> str:
        """What the worker did, for its last line: "3 trial(s): 2 walked (1 fell), 1 failed"."""
        c = self.counts
        parts = [f"{self.trials} trial(s): {c['walked']} walked ({c['fell']} fell), {c['failed']} failed"]
        interrupted = self.trials - c["walked"] - c["failed"]  # also a second Ctrl-C's, which nothing counted
        if interrupted:
            parts.append(f"{interrupted} interrupted")
        if c["refused"]:
            parts.append(f"{c['refused']} refused before moving")
        return ", ".join(parts)

    def on_signal(self, signum: int) -> None:
        """SIGINT/SIGTERM: in a trial, stop it safely (a second signal forces the way out); idle, leave."""
        self.stop.set()
        if self.in_trial and not self.interrupt.is_set():
            import signal

            self.interrupt_reason = f"stopped by {signal.Signals(signum).name}"
            self.interrupt.set()
            return
        if self.in_prompt or self.interrupt.is_set():
            raise KeyboardInterrupt  # out of input(), or a second signal during a trial


class _Either:
    """`is_set()` of either event: the walk stops for a signal or for a broker cancel."""

    def __init__(self, a: threading.Event, b: threading.Event) -> None:
        self.a, self.b = a, b

    def is_set(self) -> bool:
        return self.a.is_set() or self.b.is_set()

    def set(self) -> None:
        self.a.set()
