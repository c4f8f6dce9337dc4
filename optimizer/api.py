"""ask/tell facade of Multi-Fidelity Entropy Search (Marco et al. 2017; Rodriguez et al. 2018).

    x_{t+1}, i = argmax_{x ∈ X, i ∈ {sim, real}} ΔH_i(x) / w_i,
with ΔH the expected drop of the entropy of p_min over J_real = J_sim + ε (entropy_search), conditioned
on the told trials and on the pending ones (asked, not yet told: their covariance update needs no value).

State is the ordered list of tells (plus the pending points); each ask draws its random numbers from
(seed, number of tells, number of pending), so replaying the same tells with the same seed gives the
same next ask (restart-safety for the daemon that rebuilds from the ledger).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .acquisition_opt import maximize
from .entropy_search import EntropySearch
from .fall_model import FallModel
from .gp import MultiFidelityGP
from .hyperfit import fit_hyperparameters
from .kernels import MultiFidelityKernel
from .safety import REFUSED_RADIUS, SafeRealRegion, outside_balls
from .termination import EntropyTermination

FIDELITIES: dict[str, float] = {"sim": 0.0, "real": 1.0}
# "fixed": the configured kernel (the paper's); "fit": MAP of the lengthscales, σ_sim and σ_ε
# (optimizer/hyperfit.py) every `refit_every` tells; "fit_lengthscales": the same with σ_ε as configured
HYPERPARAMETER_MODES = ("fixed", "fit", "fit_lengthscales")


# p_min's EP grows as the cube of the representers: one 2D decision took 0.2 s with 50, 6 s with 200 and
# 27 s with 400 on this project's 2-core machine, and 800 ran out of its memory
MAX_REPRESENTERS = 400


# |y| at most: no cost of a real task comes near, and told ±1e300 the GP's posterior overflows to inf (the wire's
# simreal.protocol.messages.MAX_ABS_COST is the same bound).
MAX_ABS_Y = 1e15


class NoFeasiblePoint(RuntimeError):
    """No point satisfies the constraints of an ask (e.g. every real candidate is predicted to fall)."""


@dataclass(frozen=True)
class Suggestion:
    """x: parameters; fidelity: "sim" | "real"; gain: ΔH; gain_per_cost: ΔH/w of the chosen fidelity;
    gains: ΔH_i/w_i per fidelity compared (what the choice maximized); raw_gains: ΔH_i per fidelity;
    candidates: the best x per fidelity; entropy: H(p_min) before the step; timings: seconds per phase;
    decision: the ask's sequence number; choice: the fidelity the comparison chose, and stop_value its ΔH,
    what the entropy criterion records (they differ from fidelity and gain only when the choice could not
    run: `ask(available=...)`)."""

    x: np.ndarray
    fidelity: str
    gain: float
    gain_per_cost: float
    gains: dict[str, float]
    raw_gains: dict[str, float]
    candidates: dict[str, np.ndarray]
    entropy: float
    choice: str  # the fidelity argmax ΔH_i/w_i chose
    stop_value: float  # ΔH of the choice
    timings: dict[str, float] = field(default_factory=dict)
    decision: int = -1  # sequence number of this ask (history[i]["decision"]), for withdraw()


@dataclass
class _Told:
    x: np.ndarray  # original units
    fidelity: str
    y: float
    fell: bool


def _consider_seeds(best: dict, fn, seeds: np.ndarray) -> None:
    """S₀ belongs to the safe set whatever the bound says: the best seed replaces best[1.0] (real) when
    fn scores it higher."""
    if len(seeds):
        vals = fn(seeds, (1.0,))[:, 0]
        i = int(np.argmax(vals))
        if vals[i] > best[1.0][1]:
            best[1.0] = (seeds[i].copy(), float(vals[i]))


class MultiFidelityEntropySearch:
    """MF-ES over a box. Inputs are scaled to the unit cube internally; lengthscales are range fractions."""

    def __init__(
        self,
        bounds: list[tuple[float, float]] | np.ndarray,
        costs: dict[str, float] | None = None,
        seed: int = 0,
        *,
        lengthscale_fraction: float | list[float] = 0.125,
        alpha: float = 0.25,
        sigma_sim: float = 2.48,
        sigma_error: float = 2.07,
        mean_sim: float = 53.3502,
        mean_error: float = -37.1385,
        noise_sim: float = 0.001,
        noise_error: float = 0.05,
        n_representers: int = 50,
        n_innovations: int = 100,
        n_starts: int = 256,
        hyperparameters: str = "fixed",
        refit_every: int = 5,
        termination_threshold: float = 1e-3,
        termination_velocity: float = 0.9,
        min_iterations: int = 20,
        max_iterations: int = 300,
        min_real_trials: int = 0,
        fall_prior_probability: float = 0.1,
        safe_cost_limit: float | None = None,
        safe_confidence: float = 3.0,
        safe_starts: list[Any] | None = None,
        safe_step: float | None = None,
        safe_anchor_margin: float | None = None,
        refused_fall_evidence: bool = True,
        recommend_fall_cost: float | None = None,
    ):
        b = np.asarray(bounds, dtype=float)
        if b.ndim != 2 or b.shape[1] != 2 or len(b) == 0:
            raise ValueError("bounds must be a non-empty list of (low, high) pairs")
        if not np.all(np.isfinite(b)) or np.any(b[:, 1] <= b[:, 0]):
            raise ValueError("every bound needs finite low < high")
        costs = dict(costs if costs is not None else {"sim": 10.0, "real": 50.0})
        for name, w in costs.items():
            if name not in FIDELITIES:
                raise ValueError(f"unknown fidelity {name!r} in costs: expected 'sim' and/or 'real'")
            if not (isinstance(w, (int, float)) and math.isfinite(w) and w > 0):
                raise ValueError(f"cost of {name!r} must be a finite number > 0, got {w!r}")
        if "real" not in costs:
            raise ValueError("costs must include 'real': p_min lives on the real cost")
        # every ask seeds numpy with [seed, ...], which refuses a negative entry: say so here, not at that ask
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
        if hyperparameters not in HYPERPARAMETER_MODES:
            raise ValueError(f"hyperparameters must be one of {', '.join(HYPERPARAMETER_MODES)}, "
                             f"not {hyperparameters!r}")
        if not 2 <= n_representers <= MAX_REPRESENTERS or n_innovations < 1 or n_starts < 1:
            raise ValueError(f"need 2 <= n_representers <= {MAX_REPRESENTERS}, n_innovations >= 1, n_starts >= 1")
        self.bounds = b
        self.dim = len(b)
        self.costs = {k: float(v) for k, v in costs.items()}
        self.seed = int(seed)
        self.prior_kernel = MultiFidelityKernel.build(
            self.dim, lengthscale_fraction, alpha, sigma_sim, sigma_error, mean_sim, mean_error,
            noise_sim, noise_error)
        self.gp = MultiFidelityGP(self.prior_kernel, self.dim)
        self.n_representers, self.n_innovations, self.n_starts = n_representers, n_innovations, n_starts
        self.hyperparameters, self.refit_every = hyperparameters, max(1, int(refit_every))
        self.termination = EntropyTermination(termination_threshold, termination_velocity,
                                              min_iterations, max_iterations, int(min_real_trials))
        fall_kernel = MultiFidelityKernel.build(self.dim, lengthscale_fraction, alpha, 1.5, 0.75, 0, 0, 0, 0)
        self._fall = FallModel(fall_kernel, fall_prior_probability)
        self._fall_dirty = False
        # real candidates only inside the safe set (safety.py); None: only the fall gate of ask()
        self.safety: SafeRealRegion | None = None
        if safe_cost_limit is not None:
            seeds = np.array([self._to_unit(x, "safe start") for x in (safe_starts or [])]).reshape(-1, self.dim)
            self.safety = SafeRealRegion(float(safe_cost_limit), float(safe_confidence), seeds,
                                         None if safe_step is None else float(safe_step),
                                         None if safe_anchor_margin is None else float(safe_anchor_margin))
        elif safe_starts:
            raise ValueError("safe_starts need safe_cost_limit (the J_safe of the safe set)")
        if recommend_fall_cost is not None and not (math.isfinite(recommend_fall_cost) and recommend_fall_cost > 0):
            raise ValueError(f"the recommendation's fall cost must be a finite number > 0, got {recommend_fall_cost!r}")
        # S_fall: recommend the minimizer of the expected real cost with the fall classifier (recommend())
        self.recommend_fall_cost = None if recommend_fall_cost is None else float(recommend_fall_cost)
        self.told: list[_Told] = []
        self.refused: list[np.ndarray] = []  # real candidates the pre-trial check refused (original units)
        self._refused_fell: list[bool] = []  # per refusal: also told to the fall model as a simulated fall
        self.refused_fall_evidence = bool(refused_fall_evidence)  # tell_refused: also a sim fall label
        self._pending: list[tuple[np.ndarray, str]] = []  # (unit-cube x, fidelity)
        self.history: list[dict[str, Any]] = []
        self._decisions = 0
        self._termination_decisions: list[int] = []  # the ask behind each termination value, for withdraw()

    # ---- inputs -------------------------------------------------------------------------------
    def _to_unit(self, x: Any, what: str = "x") -> np.ndarray:
        try:
            arr = np.asarray(x, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise ValueError(f"{what} must be a sequence of {self.dim} numbers, got {x!r}") from None
        if arr.shape != (self.dim,):
            raise ValueError(f"{what} must have {self.dim} values, got {arr.size}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{what} must be finite, got {arr.tolist()}")
        lo, hi = self.bounds[:, 0], self.bounds[:, 1]
        tol = 1e-9 * (hi - lo)
        if np.any(arr < lo - tol) or np.any(arr > hi + tol):
            raise ValueError(f"{what} = {arr.tolist()} is outside the bounds {self.bounds.tolist()}")
        return np.clip((arr - lo) / (hi - lo), 0.0, 1.0)

    def _from_unit(self, u: np.ndarray) -> np.ndarray:
        """x = lo + u (hi − lo), clipped to [lo, hi]: at u = 1 the rounding of lo + (hi − lo) can exceed hi by
        an ulp (lo = −4.8, hi = 3.1 gives 3.1000000000000005), which the broker refuses as out of bounds."""
        lo, hi = self.bounds[:, 0], self.bounds[:, 1]
        return np.clip(lo + np.asarray(u) * (hi - lo), lo, hi)

    def _check_fidelity(self, fidelity: Any) -> str:
        """A fidelity that may be asked: one with a cost."""
        if fidelity not in self.costs:
            raise ValueError(f"unknown fidelity {fidelity!r}: expected one of {sorted(self.costs)}")
        return fidelity

    @staticmethod
    def _check_observed(fidelity: Any) -> str:
        """A fidelity that may be told or be pending: either δ of the model, also one that is not asked (a sim
        trial submitted by hand to a study without simulations informs J_real = J_sim + ε through k_sim)."""
        if isinstance(fidelity, str) and fidelity in FIDELITIES:
            return fidelity
        raise ValueError(f"unknown fidelity {fidelity!r}: expected one of {sorted(FIDELITIES)}")

    # ---- pending ------------------------------------------------------------------------------
    @property
    def pending(self) -> list[tuple[np.ndarray, str]]:
        """Points asked (or added) and not yet told or forgotten: (x, fidelity) in original units."""
        return [(self._from_unit(u), f) for u, f in self._pending]

    def add_pending(self, x: Any, fidelity: str) -> None:
        self._pending.append((self._to_unit(x), self._check_observed(fidelity)))

    def _find_pending(self, u: np.ndarray, fidelity: str) -> int | None:
        for i, (p, f) in enumerate(self._pending):
            if f == fidelity and np.allclose(p, u, rtol=0.0, atol=1e-9):
                return i
        return None

    def forget_pending(self, x: Any, fidelity: str) -> None:
        """Drop a pending point that will not return a value (a failed trial)."""
        i = self._find_pending(self._to_unit(x), self._check_observed(fidelity))
        if i is None:
            raise KeyError(f"no pending {fidelity} point at {np.asarray(x).tolist()}")
        del self._pending[i]

    # ---- tell ---------------------------------------------------------------------------------
    def tell(self, x: Any, fidelity: str, y: Any, fell: bool = False) -> None:
        """Condition on y at (x, fidelity); y must be finite (a fall is told as its bounded cost)."""
        fidelity = self._check_observed(fidelity)
        u = self._to_unit(x)
        if isinstance(y, bool) or not isinstance(y, (int, float, np.integer, np.floating)):
            raise ValueError(f"y must be a real number, got {y!r}")
        if not math.isfinite(float(y)):
            raise ValueError(f"y must be finite, got {y!r} (tell a fall as its bounded cost)")
        if abs(float(y)) > MAX_ABS_Y:
            raise ValueError(f"|y| must be at most {MAX_ABS_Y:g}, got {y!r}: the GP's posterior overflows (by ±1e300)")
        i = self._find_pending(u, fidelity)
        if i is not None:
            del self._pending[i]
        self.gp.add(u, FIDELITIES[fidelity], float(y))
        self.told.append(_Told(self._from_unit(u), fidelity, float(y), bool(fell)))
        self._fall_dirty = True
        for h in reversed(self.history):
            if h["y"] is None and h["fidelity"] == fidelity and np.allclose(h["u"], u, atol=1e-9):
                h["y"] = float(y)
                break
        if self.hyperparameters != "fixed" and len(self.told) % self.refit_every == 0:
            self.gp.set_kernel(fit_hyperparameters(self.gp, self.prior_kernel,
                                                   fit_error_std=self.hyperparameters == "fit"))

    def tell_refused(self, x: Any, fall_evidence: bool | None = None) -> None:
        """x was a real candidate and the pre-trial safety check refused it: it fell in the pessimistic
        simulation (workers/sim/safety_check.py), so the robot did not walk. The safe set keeps the ball of
        radius r/2 around x out (REFUSED_RADIUS without a step r; without a safe set the real asks still
        keep it out); the cost GP learns nothing (there was no walk). With `fall_evidence` (default
        `refused_fall_evidence`) the fall model also takes it as what it is, a simulation that fell at x
        (δ = 0: it raises the robot's P(fall) through k_sim, less than a fall of the robot itself would);
        without it (a real trial the operator gave up) the ball alone. A pending real point at x is dropped."""
        u = self._to_unit(x)
        i = self._find_pending(u, "real")
        if i is not None:
            del self._pending[i]
        evidence = self.refused_fall_evidence if fall_evidence is None else bool(fall_evidence)
        self.refused.append(self._from_unit(u))
        self._refused_fell.append(evidence)
        self._fall_dirty = self._fall_dirty or evidence

    def forget_refusal(self, x: Any) -> None:
        """x may be walked after all (the operator retried the trial that had kept it out): its refusal goes,
        ball and fall label."""
        u = self._to_unit(x)
        for i, r in enumerate(self.refused):
            if np.allclose(self._to_unit(r), u, atol=1e-9):
                del self.refused[i]
                self._fall_dirty = self._fall_dirty or self._refused_fell.pop(i)
                return
        raise KeyError(f"no refusal at {np.asarray(x).tolist()}")

    # ---- models -------------------------------------------------------------------------------
    def fall_probability(self, x: Any) -> np.ndarray:
        """P(fall) of real trials at points x (m, d) in original units, from the told `fell` flags."""
        arr = np.atleast_2d(np.asarray(x, dtype=float))
        u = np.array([self._to_unit(row) for row in arr])
        return self._fall_prob_unit(u)

    def _fall_prob_unit(self, u: np.ndarray) -> np.ndarray:
        if self._fall_dirty:
            told = self.told
            x = self.gp.x.reshape(-1, self.dim)
            d = np.array([FIDELITIES[t.fidelity] for t in told], float)
            fell = np.array([t.fell for t in told], bool)
            labelled = np.array(self._refused_fell, bool)
            if labelled.any():  # a fall of the check's (pessimistic) simulation
                x = np.vstack([x, self._refused_unit()[labelled]])
                d = np.concatenate([d, np.full(int(labelled.sum()), FIDELITIES["sim"], float)])
                fell = np.concatenate([fell, np.ones(int(labelled.sum()), bool)])
            self._fall.fit(x, d, fell)
            self._fall_dirty = False
        return self._fall.probability(u, 1.0)

    def real_cost_bound(self, x: Any) -> np.ndarray:
        """μ_real + β σ_real at points x (m, d) given the told trials: the safe set's test (≤ J_safe)."""
        if self.safety is None:
            raise ValueError("no safe set configured (safe_cost_limit)")
        arr = np.atleast_2d(np.asarray(x, dtype=float))
        return self.safety.upper_bound(self.gp.posterior(), np.array([self._to_unit(r) for r in arr]))

    def _real_feasibility(self, max_fall_probability: float | None):
        """The mask of allowed real candidates: P(fall) ≤ p and (with a safe set) μ + βσ ≤ J_safe."""
        checks = []
        if max_fall_probability is not None:
            p_max = float(max_fall_probability)
            checks.append(lambda u: self._fall_prob_unit(u) <= p_max)
        if self.safety is not None:
            told_post, safety = self.gp.posterior(), self.safety  # told data only: pending has no value
            stood, refused = self._growth_points(), self._refused_unit()
            checks.append(lambda u: safety.contains(told_post, u, stood, refused))
        elif self.refused:  # no safe set, but the robot is still not sent what was refused or given up
            refused = self._refused_unit()
            checks.append(lambda u: outside_balls(u, refused, REFUSED_RADIUS))
        if not checks:
            return None
        return lambda u: np.logical_and.reduce([c(u) for c in checks])

    def _stood(self) -> np.ndarray:
        """The unit-cube points of the real trials that did not fall (the safe set's anchors besides S₀)."""
        return np.array([self._to_unit(t.x) for t in self.told if t.fidelity == "real" and not t.fell]).reshape(
            -1, self.dim)

    def _growth_points(self) -> np.ndarray | None:
        """The real trials that stood and that the safe set grows from (SafeRealRegion.growing)."""
        return self.safety.growing(self.gp.posterior(), self._stood())

    def _refused_unit(self) -> np.ndarray:
        return np.array([self._to_unit(x) for x in self.refused]).reshape(-1, self.dim)

    def _gated_seeds(self, max_fall_probability: float | None) -> np.ndarray:
        """The safe starts S₀ that pass the fall gate. The gate applies to S₀ too, but S₀'s gains are
        declared to walk: a gate stricter than the prior p₀ (which asks for evidence that a point does not
        fall) must not shut them out before any evidence, only a fall probability that the evidence
        raised above both. A start that was refused or given up (`tell_refused`) is out like any other
        candidate in its ball, until `forget_refusal`: else the first real ask, S₀ while S is only S₀, sends
        the robot the very gains the operator abandoned, or the check refused, again and again."""
        seeds = self.safety.seeds
        if len(seeds) and self.refused:
            seeds = seeds[outside_balls(seeds, self._refused_unit(), self.safety.refused_radius)]
        if max_fall_probability is None or not len(seeds):
            return seeds
        p_seed = max(float(max_fall_probability), self._fall.prior_probability)
        return seeds[self._fall_prob_unit(seeds) <= p_seed]

    def _safe_candidates(self, rng: np.random.Generator) -> np.ndarray | None:
        """Starts inside the safe set's step balls (SafeRealRegion.sample_near), or None without a step."""
        if self.safety is None or self.safety.step is None:
            return None
        return self.safety.sample_near(rng, self._growth_points(), n=max(64, self.n_starts // 2))

    def _posterior(self, with_pending: bool = True):
        if with_pending and self._pending:
            px = np.array([p for p, _ in self._pending])
            pd = np.array([FIDELITIES[f] for _, f in self._pending])
            return self.gp.posterior(px, pd)
        return self.gp.posterior()

    def _rng(self, salt: int) -> np.random.Generator:
        # a refusal changes no count of told or pending: without its own count the next ask would draw
        # the same starts (absent while nothing was refused, so runs without refusals are unchanged)
        extra = [len(self.refused)] if self.refused else []
        return np.random.default_rng([self.seed, len(self.told), len(self._pending), salt, *extra])

    # ---- ask ----------------------------------------------------------------------------------
    def ask(self, fidelity: str | None = None, max_fall_probability: float | None = None,
            available: tuple[str, ...] | None = None) -> Suggestion:
        """The argmax over x (and over fidelities unless one is given) of ΔH/w; registers it as pending.

        max_fall_probability restricts real candidates to P(fall) <= p, and a configured safe set
        (safe_cost_limit) to μ_real + β σ_real <= J_safe or the safe starts; NoFeasiblePoint if none is found.

        available: the fidelities that can run now (None: all), for a choice whose winner may be out of
        budget. The choice is still made over every fidelity and its ΔH is what the entropy criterion
        records, as in the paper's sequential loop where both fidelities are always on offer; the
        suggestion is the best available point. Without it, asking only the real fidelity once the sims
        are spent would judge the stop on ΔH_real alone, which stays well above a threshold the choice
        between the fidelities reaches (termination.py).
        """
        names = [self._check_fidelity(fidelity)] if fidelity is not None else sorted(self.costs)
        if available is not None:
            available = tuple(self._check_fidelity(f) for f in available)
            if not set(available) & set(names):
                raise ValueError(f"none of the available fidelities {list(available)} is asked ({names})")
        if max_fall_probability is not None and not 0.0 <= float(max_fall_probability) <= 1.0:
            raise ValueError("max_fall_probability must be in [0, 1]")
        t0 = time.perf_counter()
        rng = self._rng(0)
        post = self._posterior()
        tp = time.perf_counter()
        es = EntropySearch(post, rng, self.n_representers, self.n_innovations)
        t1 = time.perf_counter()
        feasible = {}
        real_ok = self._real_feasibility(max_fall_probability) if "real" in names else None
        if real_ok is not None:
            feasible[1.0] = real_ok
        deltas = tuple(FIDELITIES[n] for n in names)
        starts = es.z
        near = self._safe_candidates(rng) if "real" in names else None
        if near is not None and len(near):
            starts = np.vstack([starts, near])
        best = maximize(es.delta_h, self.dim, rng, deltas, extra_starts=starts, n_starts=self.n_starts,
                        feasible=feasible)
        if "real" in names and self.safety is not None:
            _consider_seeds(best, es.delta_h, self._gated_seeds(max_fall_probability))
        t2 = time.perf_counter()
        raw = {n: best[FIDELITIES[n]][1] for n in names}
        per_cost = {n: raw[n] / self.costs[n] for n in names}
        ok = [n for n in names if np.isfinite(per_cost[n])]
        if not ok:
            why = [f"fall probability <= {max_fall_probability}"] if max_fall_probability is not None else []
            if self.safety is not None:
                why.append(f"real-cost bound μ + {self.safety.beta:g}σ <= {self.safety.max_cost:g} (the safe set)")
            raise NoFeasiblePoint(f"no {'/'.join(names)} point with {' and '.join(why) or 'a finite gain'}")
        choice = max(ok, key=lambda n: per_cost[n])
        runnable = [n for n in ok if available is None or n in available]
        if not runnable:
            raise NoFeasiblePoint(f"no {'/'.join(available or ())} point is feasible (the choice was {choice})")
        chosen = max(runnable, key=lambda n: per_cost[n])
        u = best[FIDELITIES[chosen]][0]
        s = Suggestion(
            x=self._from_unit(u), fidelity=chosen, gain=float(raw[chosen]), gain_per_cost=float(per_cost[chosen]),
            gains=per_cost, raw_gains=raw,
            candidates={n: self._from_unit(best[FIDELITIES[n]][0]) for n in names},
            entropy=es.entropy, decision=self._decisions, choice=choice, stop_value=float(raw[choice]),
            timings={"posterior": tp - t0, "representers": es.timings["representers"], "ep": es.timings["ep"],
                     "representers_ep": t1 - t0, "acquisition": t2 - t1, "total": t2 - t0,
                     "ep_sweeps": float(es.pmin.sweeps), "delta_h_evaluations": float(es.n_evaluated)},
        )
        self._pending.append((u.copy(), chosen))
        filtered = self.termination.update(s.stop_value)
        self._termination_decisions.append(self._decisions)
        self.history.append({"decision": self._decisions, "entropy": es.entropy, "delta_h": s.gain,
                             "stop_value": s.stop_value, "choice": choice,
                             "gain_per_cost": s.gain_per_cost, "filtered": filtered, "fidelity": chosen,
                             "x": s.x.copy(), "y": None, "gains": dict(per_cost), "u": u.copy()})
        self._decisions += 1
        return s

    def withdraw(self, s: Suggestion) -> None:
        """Undo an ask that will not be run: no longer pending, not a decision in history or termination."""
        u = self._to_unit(s.x)
        i = self._find_pending(u, s.fidelity)
        if i is not None:
            del self._pending[i]
        self.history = [h for h in self.history if h["decision"] != s.decision]
        if s.decision in self._termination_decisions:  # the latest ask or an earlier one
            i = self._termination_decisions.index(s.decision)
            del self._termination_decisions[i]
            self.termination.forget(i)

    # ---- recommend and stop -------------------------------------------------------------------
    def recommend(self, max_fall_probability: float | None = None) -> tuple[np.ndarray, float, float]:
        """(x, mean, std) at the minimizer of the posterior mean of J_real given the told data, or with
        `recommend_fall_cost` S_fall of the expected real cost

            E[J_real(x)] = (1 − P_fall(x)) μ_real(x) + P_fall(x) S_fall,

        P_fall from the fall classifier: the recommendation is the gains a lab then runs every day, and the
        GP of J_real, smooth, prices the risk of gains the robot walked once or twice near a cliff at
        nothing (ankle2d seed 8: gains with P_fall 0.084 that fell in 6 of 30 walks; most recommendations
        have 0.025–0.05). mean and std are μ_real and σ_real there.

        With a safe set the minimizer is sought inside it (gains the robot has walked safely near; the
        safe starts count), so that the recommendation is never a place the robot was not allowed to go;
        max_fall_probability: and where P(fall) ≤ p, the gate the real trials had (the safe starts pass
        as in `ask`). Without a safe set the gate and the refused balls still hold, over the whole box. Where
        no point passes them (an empty safe set, every point gated), the minimizer over the whole box."""
        post = self.gp.posterior()
        s_fall = self.recommend_fall_cost

        def neg_cost(u: np.ndarray, _: tuple[float, ...]) -> np.ndarray:
            m = post.mean_var(u, 1.0)[0]
            if s_fall is not None:
                p = self._fall_prob_unit(u)
                m = (1.0 - p) * m + p * s_fall
            return -m[:, None]

        data = self.gp.x if len(self.gp) else None
        inside = self._real_feasibility(max_fall_probability)
        best = None
        if inside is not None:
            starts = data
            if self.safety is not None:
                near = self._safe_candidates(self._rng(2))
                parts = [p for p in (data, self.safety.seeds, near) if p is not None and len(p)]
                starts = np.vstack(parts) if parts else None
            best = maximize(neg_cost, self.dim, self._rng(1), (1.0,), extra_starts=starts, n_starts=256,
                            n_local=3, iters=12, feasible={1.0: inside})
            if self.safety is not None:
                _consider_seeds(best, neg_cost, self._gated_seeds(max_fall_probability))
            if not np.isfinite(best[1.0][1]):
                best = None
        if best is None:
            best = maximize(neg_cost, self.dim, self._rng(1), (1.0,), extra_starts=data, n_starts=256,
                            n_local=3, iters=12)
        u = best[1.0][0]
        m, v = post.mean_var(u[None, :], 1.0)
        return self._from_unit(u), float(m[0]), float(np.sqrt(v[0]))

    def should_stop(self) -> bool:
        """The paper's entropy criterion on the filtered E[ΔH] of the chosen points (not before
        `min_real_trials` real trials are told; termination.py says why)."""
        return self.termination.should_stop(len(self.told), self.told_real())

    def told_real(self) -> int:
        """How many real trials have been told (the entropy criterion's `min_real_trials` counts these)."""
        return sum(t.fidelity == "real" for t in self.told)
