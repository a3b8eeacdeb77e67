"""The speed effects' signatures along a run: how air drag, speed friction and a slope offset
each change the speed and the arrival times, to first order, from the baseline run alone
(issue 36 item 3, groundwork; the diagnosis does not use them yet).

A small speed effect changes the sledge's speed along its path by the extra force along the
velocity over the total mass M (the first order of the run's equations; the feedback of the
speed change on the other forces is second order at the start and grows along the run):

* air drag (CdA): dv' = -rho/2 CdA v^2 / M (ski_fmu.effects: rho = AIR_DENSITY) -- grows as v^2;
* speed friction (dmu_dv): dv' = -dmu_dv v N / M, N the skis' total normal force -- as v N;
* a slope offset (delta, deg): dv' = g (cos a + mu sin a) cos(psi) delta -- the extra downhill
  gravity along the heading psi (from the fall line) and the lighter normal load's friction:
  the same all along, projected on the heading.

Their shapes differ, so with point times the survey's arrival-time residual tells them apart
where a single number (the total run time) cannot: at the time t the baseline reaches arc length
s the changed run is behind by ds(t) = integral dv dt, so it arrives dt(s) = -ds(t) / v(t) later
(not -integral dv / v dt, which holds at constant speed only: the sledge speeds up from 0.8 to
15 m/s, and that form made every strength 0.7 of the truth). ``signatures`` gives dv(t) and dt(s) per unit strength
from a baseline run's records; ``best_single`` scores an observed arrival-time residual against
each. tests/test_signatures.py checks them against engine runs with one effect on.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.integrate import cumulative_trapezoid

SPEED_EFFECTS = ("air_drag", "speed_friction", "slope_offset")


@dataclass(frozen=True)
class Signatures:
    """Per unit strength of each speed effect (air_drag: per m^2 CdA, speed_friction: per s/m,
    slope_offset: per deg), along the baseline run's records: ``dv`` name -> (n,) m/s at the
    times ``t``; ``dt`` name -> (n,) s, the arrival-time change at the arc lengths ``s``."""
    t: np.ndarray
    s: np.ndarray
    dv: dict
    dt: dict

    def arrival(self, name: str, s) -> np.ndarray:
        """The arrival-time change per unit strength at arc lengths ``s`` (m)."""
        return np.interp(s, self.s, self.dt[name])


def signatures(res, mass: float, slope_deg: float, mu: float) -> Signatures:
    """The first-order signatures of the speed effects along ``res`` (a
    ski_fmu.engine.SimResult of the baseline: t, speed of the reference point, heading, the
    skis' normal forces Fn), for a sledge of total ``mass`` (kg) on a slope of ``slope_deg``
    with the Coulomb friction ``mu``."""
    from ski_fmu.effects import AIR_DENSITY
    from ski_fmu.sledge import G
    if not mass > 0.0:
        raise ValueError("the sledge's mass must be positive")
    t = np.asarray(res.t, float)
    v = np.asarray(res.speed, float)
    if t.size < 3 or np.any(v <= 0.0):
        raise ValueError("a baseline run with at least 3 records moving forward is needed")
    psi = np.radians(np.asarray(res.heading, float))
    normal = np.asarray(res.Fn, float).reshape(len(t), -1).sum(axis=1)
    a = math.radians(slope_deg)
    rates = {
        "air_drag": -0.5 * AIR_DENSITY * v ** 2 / mass,
        "speed_friction": -v * normal / mass,
        "slope_offset": G * (math.cos(a) + mu * math.sin(a)) * math.radians(1.0) * np.cos(psi),
    }
    s = cumulative_trapezoid(v, t, initial=0.0)
    dv = {k: cumulative_trapezoid(r, t, initial=0.0) for k, r in rates.items()}
    # the changed run is behind by ds(t) = integral dv dt at equal times, and takes ds / v more
    # to reach the arc length the baseline reaches at t
    dt = {k: -cumulative_trapezoid(d, t, initial=0.0) / v for k, d in dv.items()}
    return Signatures(t=t, s=s, dv=dv, dt=dt)


def best_single(sig: Signatures, s, dt_obs, sigma_t: float) -> list:
    """Each speed effect alone fitted to an observed arrival-time residual ``dt_obs`` (s, the
    survey's point times minus the baseline's at the points' arc lengths ``s``) with the point
    times' noise ``sigma_t``: [(name, strength, chi2)], best first. The strength is the least-
    squares scale of the signature (its unit: the effect's parameter)."""
    dt_obs = np.asarray(dt_obs, float)
    if not sigma_t > 0.0:
        raise ValueError("sigma_t must be positive")
    out = []
    for name in SPEED_EFFECTS:
        col = sig.arrival(name, s)
        c = float(col @ dt_obs / (col @ col)) if col @ col > 0.0 else 0.0
        chi2 = float(np.sum(((dt_obs - c * col) / sigma_t) ** 2))
        out.append((name, c, chi2))
    return sorted(out, key=lambda x: x[2])


# Priors of the speed effects' strengths (Gaussian, per the effect library's typical ranges,
# ski_fmu.effects.EFFECTS: drag CdA 0.2-0.6 m^2, speed friction 0-0.01 s/m, slope offset -1..1
# deg): the middle of the range, half its width as the standard deviation.
SPEED_PRIORS = {"air_drag": (0.4, 0.2), "speed_friction": (0.005, 0.005),
                "slope_offset": (0.0, 1.0)}


def speed_posterior(sig: Signatures, s, dt_obs, sigma_t: float, priors: dict | None = None,
                    prior_odds: dict | None = None) -> dict:
    """Posterior probabilities of "none" and of each speed effect alone behind an arrival-time
    residual ``dt_obs`` at arc lengths ``s`` (point-time noise ``sigma_t``): each explanation's
    marginal likelihood with its strength's Gaussian prior (``priors``, default SPEED_PRIORS)
    integrated out. The signature is linear in the strength, so Laplace's evidence
    (evidence.log_evidence) is exact here; the first-order error of the signatures (up to a
    tenth of the signal along a whole run, tests/test_signatures.py) is not in the noise, so the
    probabilities are sharper than they should be at high signal. ``prior_odds``: the prior
    over explanations (default: equal). Returns {name: (probability, MAP strength, sd)}."""
    from .evidence import log_evidence, posterior
    priors = priors or SPEED_PRIORS
    y = np.asarray(dt_obs, float) / sigma_t
    logz, fits = {"none": -0.5 * float(y @ y)}, {"none": (0.0, 0.0)}
    for name in SPEED_EFFECTS:
        col = sig.arrival(name, s) / sigma_t
        mu, sd = priors[name]
        h = float(col @ col) + 1.0 / sd ** 2
        c = (float(col @ y) + mu / sd ** 2) / h
        r = y - c * col
        logz[name] = log_evidence(float(r @ r), [c], [mu], [sd], (-col)[:, None])
        fits[name] = (c, 1.0 / math.sqrt(h))
    p = posterior(logz, prior_odds)
    return {n: (p[n], *fits[n]) for n in logz}
