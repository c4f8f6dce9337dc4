"""Type-II maximum a posteriori fit of the multi-fidelity kernel's hyperparameters.

θ = (log l_1..l_d, log σ_sim, log σ_ε) — or without σ_ε, which stays as configured (`fit_error_std=False`:
a robot study's few real points, falls among them at several times a walk's cost, can drive it far from
its prior) — maximizes log p(y | A, θ) + log p(θ) with independent log-normal
priors centred on the configured values (std `prior_std` in log space) and box bounds, by L-BFGS-B with
finite-difference gradients. α, the prior means and the noise stay as configured: with the few real
points of a robot study they are poorly identified, which is why the paper fixes all of them.
"""
from __future__ import annotations

import numpy as np
from scipy.optimize import minimize

from .gp import MultiFidelityGP
from .kernels import MultiFidelityKernel, RationalQuadratic


def _with_theta(base: MultiFidelityKernel, theta: np.ndarray) -> MultiFidelityKernel:
    dim = len(base.k_sim.lengthscales)
    ls = np.exp(theta[:dim])
    return base.with_params(
        k_sim=RationalQuadratic(float(np.exp(theta[dim])), base.k_sim.alpha, ls),
        k_err=RationalQuadratic(float(np.exp(theta[dim + 1])), base.k_err.alpha, ls.copy()),
    )


def fit_hyperparameters(gp: MultiFidelityGP, prior: MultiFidelityKernel, prior_std: float = 1.0,
                        lengthscale_bounds: tuple[float, float] = (0.02, 2.0),
                        fit_error_std: bool = True) -> MultiFidelityKernel:
    """MAP kernel for the GP's told data; returns `prior` unchanged when there are < 3 points."""
    if len(gp) < 3:
        return prior
    dim = len(prior.k_sim.lengthscales)
    theta0 = np.concatenate([np.log(prior.k_sim.lengthscales),
                             [np.log(prior.k_sim.sigma), np.log(max(prior.k_err.sigma, 1e-6))]])
    lo = np.concatenate([np.full(dim, np.log(lengthscale_bounds[0])), theta0[dim:] - 4.0])
    hi = np.concatenate([np.full(dim, np.log(lengthscale_bounds[1])), theta0[dim:] + 4.0])

    if not fit_error_std:  # θ without its last entry; σ_ε is put back as configured
        theta0, lo, hi = theta0[:-1], lo[:-1], hi[:-1]
    fixed = [] if fit_error_std else [np.log(max(prior.k_err.sigma, 1e-6))]

    def full(theta: np.ndarray) -> np.ndarray:
        return np.concatenate([theta, fixed])

    def objective(theta: np.ndarray) -> float:
        try:
            nll = gp.neg_log_marginal_likelihood(_with_theta(prior, full(theta)))
        except np.linalg.LinAlgError:
            return 1e12
        return nll + 0.5 * float(((theta - theta0) / prior_std) @ ((theta - theta0) / prior_std))

    res = minimize(objective, theta0, method="L-BFGS-B", bounds=list(zip(lo, hi)),
                   options={"maxiter": 60})
    theta = res.x if np.isfinite(res.fun) and res.fun <= objective(theta0) else theta0
    return _with_theta(prior, full(theta))
