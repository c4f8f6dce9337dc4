"""One simulation trial: N repeats of a scenario's walk in PyBullet, spread over J processes.

The trial cost is the paper's J̄_sim(x) = (1/N) Σ_k S_k + ν(x) (S_k the stability integral of repeat k,
or its bounded fall cost), `simreal.workers.gait.cost`. Repeat k runs with its own seed, derived from
the trial seed by `numpy.random.SeedSequence(seed).spawn(N)`, so a trial is reproducible for a seed
whatever J is, and repeats differ (sensor noise, start state, pushes: the simulator's intrinsic error).

`SimTrialRunner` keeps a pool of J spawn-started processes alive across trials (a worker serves many);
`run_sim_trial` is the one-shot function. J = 1 runs in this process (and is the only way to use --gui).
"""
from __future__ import annotations

import threading
import time
from typing import Callable

import numpy as np

from simreal.workers.gait.scenarios import Scenario, get_scenario
from simreal.workers.sim.walker_pool import WalkerPool


def repeat_seeds(seed: int, repeats: int) -> list[int]:
    """Per-repeat seeds: the first 32-bit word of each child of SeedSequence(seed)."""
    if repeats < 1:
        raise ValueError(f"repeats must be ≥ 1, got {repeats}")
    if seed < 0:
        raise ValueError(f"seed must be ≥ 0, got {seed}")
    return [int(c.generate_state(1)[0]) for c in np.random.SeedSequence(seed).spawn(repeats)]


def _run_repeat(scenario: Scenario, params: dict[str, float], seed: int, sim_config, gui: bool = False,
                trace: bool = False, should_stop: Callable[[], bool] | None = None) -> dict:
    """One walk in a fresh PyBullet world (runs in a pool process or here; here `should_stop` may end it
    early, a cancel)."""
    from simreal.workers.gait.walk import run_walk
    from simreal.workers.sim.pybullet_plant import PyBulletPlant

    with PyBulletPlant(sim_config, seed=seed, gui=gui) as plant:
        result = run_walk(plant, scenario, params, seed=seed, trace=trace, should_stop=should_stop)
    out = result.summary()
    out["seed"] = seed
    if trace:
        out["trace"] = {k: v.tolist() for k, v in result.trace.items()}
    return out


def _resolve(scenario: Scenario | str) -> Scenario:
    return get_scenario(scenario) if isinstance(scenario, str) else scenario


def aggregate(scenario: Scenario, params: dict[str, float], walks: list[dict], wall_seconds: float) -> dict:
    """The trial result from its repeats (in repeat order)."""
    nu = scenario.penalty_of(params)
    stabilities = [float(w["stability"]) for w in walks]
    falls = [bool(w["fell"]) for w in walks]
    distances = [w["distance_m"] for w in walks if w["distance_m"] is not None]
    stability = float(np.mean(stabilities))
    mean_distance = float(np.mean(distances)) if distances else None
    out = {
        "cost": stability + nu,
        "costs": [s + nu for s in stabilities],
        "fell": any(falls),
        "falls": int(sum(falls)),
        "fell_repeats": falls,
        "fall_reasons": [w["fall_reason"] for w in walks if w["fell"]],
        "stability": stability,
        "stabilities": stabilities,
        "penalty": nu,
        "distance_m": mean_distance,
        "sim_seconds": float(sum(w["sim_seconds"] for w in walks)),
        "wall_seconds": wall_seconds,
        "seeds": [w["seed"] for w in walks],
        "repeats": len(walks),
        "scenario": scenario.name,
        "params": dict(params),
        "components": {"stability": stability, "penalty": nu, "falls": float(sum(falls)),
                       "fall_fraction": float(np.mean(falls)),
                       "distance_m": mean_distance if mean_distance is not None else 0.0,
                       "sim_seconds": float(sum(w["sim_seconds"] for w in walks))},
    }
    if all("trace" in w for w in walks):  # per-repeat traces for phase plots (trace=True)
        out["traces"] = [w["trace"] for w in walks]
    return out


class SimTrialRunner:
    """Runs sim trials; with jobs > 1 over a pool of spawn-started processes kept across trials."""

    def __init__(self, jobs: int = 1, repeat_timeout: float = 600.0) -> None:
        if jobs < 1:
            raise ValueError(f"jobs must be ≥ 1, got {jobs}")
        self.jobs = jobs
        self.repeat_timeout = repeat_timeout  # s without any repeat finishing: a pool process is stuck or dead
        self._pool = None
        self._lock = threading.Lock()

    def _get_pool(self) -> WalkerPool:
        if self._pool is None or self._pool.closed:
            self._pool = WalkerPool(self.jobs)
        return self._pool

    def run(self, scenario: Scenario | str, params: dict[str, float], repeats: int = 1, seed: int = 0,
            sim_config=None, gui: bool = False, trace: bool = False,
            progress: Callable[[int, int], None] | None = None,
            cancelled: threading.Event | None = None) -> dict:
        """Run the trial; progress(done, total) after each repeat. Raises ValueError on bad input and
        RuntimeError("cancelled") when `cancelled` is set (in one process also mid-walk; in the pool the
        running repeats are terminated)."""
        sc = _resolve(scenario)
        params = sc.validate(params)
        seeds = repeat_seeds(int(seed), int(repeats))
        if sim_config is None:
            from simreal.workers.sim.pybullet_plant import SimConfig
            sim_config = SimConfig()
        t0 = time.perf_counter()
        walks: list[dict | None] = [None] * len(seeds)
        with self._lock:
            if self.jobs == 1 or gui or len(seeds) == 1:
                for k, s in enumerate(seeds):
                    if cancelled is not None and cancelled.is_set():
                        raise RuntimeError("cancelled")
                    walks[k] = _run_repeat(sc, params, s, sim_config, gui, trace,
                                           cancelled.is_set if cancelled is not None else None)
                    if cancelled is not None and cancelled.is_set():
                        raise RuntimeError("cancelled")  # mid-walk: the walk stopped early, nobody wants it
                    if progress is not None:
                        progress(k + 1, len(seeds))
            else:
                self._run_in_pool(sc, params, seeds, sim_config, trace, walks, progress, cancelled)
        return aggregate(sc, params, walks, time.perf_counter() - t0)

    def _run_in_pool(self, sc: Scenario, params: dict[str, float], seeds: list[int], sim_config, trace: bool,
                     walks: list, progress: Callable[[int, int], None] | None,
                     cancelled: threading.Event | None) -> None:
        """Fill `walks` from the pool. A trial that ends early (cancel, timeout, a repeat that raised, a dead process)
        terminates the repeats still running: nobody wants them, and the next trial would queue behind."""
        pool = self._get_pool()

        def take(k: int, walk: dict) -> None:
            walks[k] = walk
            if progress is not None:
                progress(sum(w is not None for w in walks), len(seeds))

        pool.map(_run_repeat, [(sc, params, s, sim_config, False, trace) for s in seeds], take,
                 should_stop=cancelled.is_set if cancelled is not None else (lambda: False),
                 timeout=self.repeat_timeout)

    def _terminate(self) -> None:
        if self._pool is not None:
            self._pool.terminate()
            self._pool = None

    def close(self) -> None:
        if self._pool is not None:
            self._pool.close()
            self._pool = None

    def __enter__(self) -> "SimTrialRunner":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def run_sim_trial(scenario: Scenario | str, params: dict[str, float], repeats: int = 1, seed: int = 0,
                  jobs: int = 1, sim_config=None, gui: bool = False, trace: bool = False) -> dict:
    """One sim trial with a pool that lives for this call only (see `SimTrialRunner` to keep one)."""
    with SimTrialRunner(min(jobs, max(1, repeats))) as runner:
        return runner.run(scenario, params, repeats=repeats, seed=seed, sim_config=sim_config, gui=gui,
                          trace=trace)
