"""harness/diagnosis/evidence.py against the exact evidence of linear-Gaussian problems: Laplace
is exact there, the profile integral converges to it, and posterior probabilities follow Bayes'
rule (issue 36 item 1)."""
import math

import numpy as np
import pytest

from harness.diagnosis.evidence import log_evidence, posterior, profile_log_evidence


def _problem(seed, n=40, k=3):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, k))
    sigma = rng.uniform(0.5, 2.0, size=n)
    mu, s = rng.normal(size=k), rng.uniform(0.3, 3.0, size=k)
    y = A @ (mu + s * rng.normal(size=k)) + sigma * rng.normal(size=n)
    return A, sigma, mu, s, y


def _exact(A, sigma, mu, s, y):
    """log N(y; A mu, diag(sigma^2) + A diag(s^2) A^T): the closed form."""
    C = np.diag(sigma ** 2) + (A * s ** 2) @ A.T
    d = y - A @ mu
    sign, logdet = np.linalg.slogdet(C)
    return -0.5 * (d @ np.linalg.solve(C, d) + logdet + len(y) * math.log(2 * math.pi))


def _map(A, sigma, mu, s, y):
    """The maximum a posteriori of the linear model, its whitened chi^2 and Jacobian."""
    Aw, yw = A / sigma[:, None], y / sigma
    H = Aw.T @ Aw + np.diag(1 / s ** 2)
    theta = np.linalg.solve(H, Aw.T @ yw + mu / s ** 2)
    r = yw - Aw @ theta
    return theta, float(r @ r), -Aw


@pytest.mark.parametrize("seed", range(5))
def test_laplace_is_exact_for_a_linear_gaussian_model(seed):
    A, sigma, mu, s, y = _problem(seed)
    theta, chi2, J = _map(A, sigma, mu, s, y)
    got = log_evidence(chi2, theta, mu, s, J, n=len(y), sigma=sigma, constant=True)
    assert got == pytest.approx(_exact(A, sigma, mu, s, y), abs=1e-9)


def test_the_profile_integral_converges_to_the_exact_evidence():
    A, sigma, mu, s, y = _problem(11, k=1)
    exact = _exact(A, sigma, mu, s, y) + 0.5 * len(y) * math.log(2 * math.pi) + np.log(sigma).sum()
    theta, _, J = _map(A, sigma, mu, s, y)
    sd = 1.0 / math.sqrt(float(J[:, 0] @ J[:, 0]) + 1.0 / s[0] ** 2)   # the posterior's
    errors = []
    for m in (41, 81, 161):
        grid = theta[0] + np.linspace(-8, 8, m) * sd                    # +- 8 posterior sd
        chi2 = [float(np.sum(((y - A[:, 0] * g) / sigma) ** 2)) for g in grid]
        errors.append(abs(profile_log_evidence(grid, chi2, mu[0], s[0]) - exact))
    # trapezoids on a smooth, rapidly decaying integrand: the error falls at least as h^2
    assert errors[-1] < 1e-6 and errors[1] <= errors[0] / 3.5 + 1e-12


def test_the_evidence_pays_for_a_parameter_the_data_do_not_need():
    """Occam's factor: data made without the second regressor give the one-term model the
    higher evidence, although the two-term fit's chi^2 is (never) worse."""
    rng = np.random.default_rng(3)
    n = 60
    A = rng.normal(size=(n, 2))
    sigma = np.full(n, 1.0)
    y = 0.8 * A[:, 0] + rng.normal(size=n)
    mu, s = np.zeros(2), np.full(2, 2.0)
    t1, c1, J1 = _map(A[:, :1], sigma, mu[:1], s[:1], y)
    t2, c2, J2 = _map(A, sigma, mu, s, y)
    assert c2 <= c1
    e1 = log_evidence(c1, t1, mu[:1], s[:1], J1)
    e2 = log_evidence(c2, t2, mu, s, J2)
    assert e1 > e2
    p = posterior({"one": e1, "two": e2})
    assert p["one"] > 0.5 and sum(p.values()) == pytest.approx(1.0)


def test_the_posterior_is_bayes_rule():
    p = posterior({"a": math.log(2.0), "b": 0.0, "c": 0.0}, prior={"a": 0.25, "b": 0.5, "c": 0.25})
    # a: 2 x 0.25 = 0.5, b: 1 x 0.5 = 0.5, c: 0.25, normalised by 1.25
    assert p == pytest.approx({"a": 0.4, "b": 0.4, "c": 0.2})
    with pytest.raises(ValueError, match="no positive prior"):
        posterior({"a": 0.0}, prior={"a": 0.0})
