"""Posterior probabilities of explanations from approximate marginal likelihoods (DESIGN 8; the
foundation of diagnosis v3, issue 36 item 1; not yet used by the verdict).

An explanation M (none; a term; a combination; with the construction terms as nuisance) has
parameters theta (k of them) with independent Gaussian priors theta_j ~ N(mu_j, s_j^2): a
construction term's from its estimate's uncertainty, an effect's from its typical range (an
effect that only fits at the end of its range pays for it through the prior). Its fit leaves the
whitened residual r(theta) = (y - f(theta)) / sigma of n values (the survey's noise estimate
sigma), chi^2 = |r|^2. The marginal likelihood

    p(y | M) = integral N(y; f(theta), sigma^2) N(theta; mu, S) d theta

is approximated by Laplace's method about the maximum a posteriori theta*, with the
Gauss-Newton Hessian of the negative log posterior H = J^T J + S^-1 (J the Jacobian of r):

    log p(y | M) ~ -1/2 chi^2(theta*) - 1/2 sum ((theta*_j - mu_j) / s_j)^2 - 1/2 log det(S H)
                   - n/2 log(2 pi) - sum log sigma_i

Why Laplace: a fit already has chi^2, the MAP and J (the least-squares loop's), so the evidence
costs no simulation more; it is exact for a linear model with Gaussian noise and priors (tested
against the closed form N(y; A mu, sigma^2 I + A S A^T)), and a good approximation where the
posterior is near Gaussian. Where it is not, or the Jacobian is not to be trusted (a parameter
at the end of its range; a chi^2 gain of 188 with a 0.1-sd step, as the v2 note saw), the
profile evidence integrates exp(-chi^2 / 2) against the prior along the parameter
(``profile_log_evidence``, one parameter, from chi^2 on a grid).

The last two terms are the same for every explanation of one survey (the same data and noise)
and cancel in the posterior; ``log_evidence`` leaves them out unless ``constant=True``.
"""
from __future__ import annotations

import math

import numpy as np

LOG_2PI = math.log(2.0 * math.pi)


def log_evidence(chi2: float, theta, mu, s, jacobian, *, n: int = 0, sigma=None,
                 constant: bool = False) -> float:
    """Laplace's log marginal likelihood of an explanation (module docstring). ``chi2``: the
    whitened residual's sum of squares at the MAP ``theta`` (k,); ``mu``, ``s`` (k,): the
    priors' means and standard deviations (> 0); ``jacobian`` (n, k): of the whitened residual
    at theta. With ``constant`` also -n/2 log 2 pi - sum log sigma (``sigma``: the noise, n
    values or one)."""
    theta, mu, s = (np.atleast_1d(np.asarray(a, float)) for a in (theta, mu, s))
    if theta.size == 0:
        out = -0.5 * float(chi2)
    else:
        if np.any(~(s > 0.0)):
            raise ValueError("every prior standard deviation must be positive")
        J = np.asarray(jacobian, float).reshape(-1, theta.size)
        z = (theta - mu) / s
        # det(S H) = det(I + (J D)^T (J D)), D = diag(s): well conditioned for any scale
        JD = J * s
        sign, logdet = np.linalg.slogdet(np.eye(theta.size) + JD.T @ JD)
        if sign <= 0:
            raise ValueError("the Laplace matrix is not positive definite")
        out = -0.5 * float(chi2) - 0.5 * float(z @ z) - 0.5 * logdet
    if constant:
        n = int(n)
        sig = np.broadcast_to(np.asarray(1.0 if sigma is None else sigma, float), (n,))
        out += -0.5 * n * LOG_2PI - float(np.sum(np.log(sig)))
    return out


def profile_log_evidence(grid, chi2, mu: float, s: float) -> float:
    """The log marginal likelihood of a one-parameter explanation by integrating
    exp(-chi^2(theta) / 2) N(theta; mu, s^2) over ``grid`` (increasing, covering the posterior;
    trapezoids in theta), ``chi2`` the whitened chi^2 at each grid point (a profile: the other
    parameters refitted there). The same constant as ``log_evidence`` is left out."""
    grid, chi2 = np.asarray(grid, float), np.asarray(chi2, float)
    if grid.ndim != 1 or grid.size < 3 or np.any(np.diff(grid) <= 0.0) or chi2.shape != grid.shape:
        raise ValueError("an increasing grid of at least 3 points and one chi^2 per point")
    if not s > 0.0:
        raise ValueError("the prior standard deviation must be positive")
    log_f = -0.5 * chi2 - 0.5 * ((grid - mu) / s) ** 2 - math.log(s) - 0.5 * LOG_2PI
    top = float(np.max(log_f))
    w = np.exp(log_f - top)
    return top + math.log(float(np.sum(0.5 * (w[1:] + w[:-1]) * np.diff(grid))))


def posterior(log_evidences: dict, prior: dict | None = None) -> dict:
    """Posterior probabilities of explanations (name -> log marginal likelihood, all of one
    survey) under ``prior`` (name -> prior probability, > 0; None: equal), normalised over the
    explanations given."""
    names = list(log_evidences)
    if not names:
        return {}
    if prior is None:
        prior = {n: 1.0 for n in names}
    missing = [n for n in names if not prior.get(n, 0.0) > 0.0]
    if missing:
        raise ValueError(f"no positive prior probability for {', '.join(missing)}")
    a = np.array([float(log_evidences[n]) + math.log(prior[n]) for n in names])
    a -= np.max(a)
    p = np.exp(a)
    p /= p.sum()
    return dict(zip(names, p.tolist()))
