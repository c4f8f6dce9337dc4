"""Decision latency: wall time of one ask() against the number of observations and the dimension.

Data: n points uniform in the unit cube, one real per five sims, values of a smooth test function
J_sim(x) = Σ sin(3 x_d) + ½ Σ x_d², J_real = J_sim + 0.3 Σ cos(2 x_d). 50 representers, 100 innovations.
The reported figure is the median over repeats of the full ask() (representers, EP, acquisition search);
the phases come from Suggestion.timings.
"""
from __future__ import annotations

import time
from typing import Any

import numpy as np

from .api import MultiFidelityEntropySearch


def _value(x: np.ndarray, fidelity: str) -> float:
    v = float(np.sin(3 * x).sum() + 0.5 * (x * x).sum())
    return v + (0.3 * float(np.cos(2 * x).sum()) if fidelity == "real" else 0.0)


def measure(dim: int, n_obs: int, repeats: int, seed: int = 0) -> dict[str, Any]:
    rng = np.random.default_rng([seed, dim, n_obs])
    opt = MultiFidelityEntropySearch([(0.0, 1.0)] * dim, {"sim": 10.0, "real": 50.0}, seed,
                                     lengthscale_fraction=0.2, sigma_sim=1.0, sigma_error=0.5,
                                     mean_sim=0.0, mean_error=0.0, noise_sim=0.01, noise_error=0.05)
    for i, x in enumerate(rng.uniform(size=(n_obs, dim))):
        fid = "real" if i % 6 == 0 else "sim"
        opt.tell(x, fid, _value(x, fid))
    totals, phases = [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        s = opt.ask()
        totals.append(time.perf_counter() - t0)
        phases.append(s.timings)
        opt.forget_pending(s.x, s.fidelity)  # the same state for every repeat
    return {
        "dim": dim, "n_obs": n_obs, "repeats": repeats,
        "median_s": float(np.median(totals)), "min_s": float(np.min(totals)), "max_s": float(np.max(totals)),
        **{f"median_{k}_s": float(np.median([p[k] for p in phases]))
           for k in ("posterior", "representers", "ep", "acquisition")},
        "median_ep_sweeps": float(np.median([p["ep_sweeps"] for p in phases])),
        "delta_h_evaluations": float(np.median([p["delta_h_evaluations"] for p in phases])),
    }
