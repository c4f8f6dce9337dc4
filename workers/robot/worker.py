"""The robot worker: real trials from the broker, walked on the robot over its serial port.

`RobotWorker.evaluate(ctx)` is the `serve(fidelity="real", ...)` callback; `on_ready()` runs before each
pull. The safety rules (issue 5):
- out-of-bounds parameters are refused (TrialFailed) before the port is opened: outside the study's bounds
  or outside this robot's limits (the scenario's box unless the operator set others: limits.py);
- before each trial the operator confirms (Enter) that the robot stands ready, unless confirm=False; the
  confirmation holds until a trial runs (the pulls in between, while the optimizer decides, come back
  empty and ask nothing); after a fall or a fault the prompt asks for a reset first; while the port is
  missing (robot off, fake robot restarting) the worker waits and pulls nothing;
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
from simreal.workers.robot.real_trial import ParamsRefused, PlantFault, PlantInterrupted, check_bounds, walk_real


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
        self.confirmed = False  # the operator said the robot stands ready; holds until a trial runs
        self.trials = 0

    # --- serve() callbacks ----------------------------------------------------------------------------

    def on_ready(self) -> None:
        """Before each pull: wait for the port, then for the operator."""
        if self.stop.is_set():
            raise KeyboardInterrupt  # leave serve() between trials
        self.in_prompt = True  # the wait below is interruptible like a prompt
        announced = False
        while not os.path.exists(self.port):
            if not announced:
                self.say(f"waiting for the robot on {self.port} ...")
                announced = True
            if self.stop.wait(0.2):
                raise KeyboardInterrupt
        self.in_prompt = False
        if self.needs_reset:
            if self.confirm:
                self._ask(f"{self.needs_reset}: reset the robot (stand it up), then press Enter ")
            else:
                self.say(f"{self.needs_reset}; --no-confirm: assuming the robot was reset")
            self.needs_reset = None
            self.confirmed = True
        elif self.confirm and not self.confirmed:
            self._ask("Robot standing ready for the next real trial? Press Enter ")
            self.confirmed = True

    def _ask(self, prompt: str) -> None:
        self.in_prompt = True
        try:
            self.input_fn(prompt)
        except EOFError:  # no operator (stdin closed): stop rather than walk blind, and say why
            self.say("stdin is closed: nobody can confirm that the robot stands ready, so the worker stops "
                     "(--no-confirm walks without asking)")
            raise KeyboardInterrupt from None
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
            raise TrialFailed(f"{REFUSED_PREFIX}{exc}") from None
        too_far = self.walk_limits.problem(scenario.sequence)
        if too_far is not None:  # the study's walk, not these gains: failed (not refused), nothing moved
            raise TrialFailed(f"{too_far}; the robot did not move")
        stop_walk = _Either(self.interrupt, ctx.cancelled)
        self.in_trial = True  # from here a signal interrupts the walk (on_signal); before, it set only `stop`:
        if self.stop.is_set():  # nothing has moved, so the trial goes back to the queue, not to an operator
            self.in_trial = False
            raise TrialNotStarted("the robot worker is stopping; the robot did not move")
        self.confirmed = False  # the next trial asks again
        try:
            out = walk_real(scenario, params, self.port, self.baud, ctx.seed, self.safe_state, stop_walk,
                            progress=lambda f: ctx.progress(f, "walking"), cm_map=self.cm_map,
                            bounds=limits, realtime=self.realtime)
        except PlantInterrupted as exc:
            self.needs_reset = "the last trial was interrupted"
            reason = self.interrupt_reason if self.interrupt.is_set() else "cancelled by the broker"
            raise TrialInterrupted(f"{reason}: {exc}") from None
        except PlantFault as exc:
            self.needs_reset = f"the last trial failed ({exc})"
            raise TrialFailed(str(exc)) from None
        except Exception as exc:  # a bug: the plant has stopped the walk safely, but the robot may be anywhere
            self.needs_reset = f"the last trial stopped on an unexpected error ({type(exc).__name__}: {exc})"
            raise
        finally:
            self.in_trial = False
            self.trials += 1
            if self.interrupt.is_set():
                self.stop.set()  # an operator's Ctrl-C ends the worker once the trial is reported
        if out["fell"]:
            self.needs_reset = f"the robot fell ({out['fall_reason']})"
        components = {k: float(out[k]) for k in ("stability", "penalty", "sim_seconds", "wall_seconds",
                                                 "raw_stability")}
        if out["fell"]:
            components["safe_state_reached"] = float(bool(out["safe_state_reached"]))
        components |= {k: float(v) for k, v in out["timing"].items()}
        return {"cost": float(out["cost"]), "costs": out["costs"], "fell": bool(out["fell"]),
                "components": components}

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
