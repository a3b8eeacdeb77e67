"""What the diagnosis observes of a survey, and with what noise.

* positions: the signed cross-track offset of every survey point from the simulated track,
  over sigma_pos = sqrt(noise^2 + SIGMA_DISC^2) (noise: the survey header's ``noise_m``, else
  estimated from the baseline residual's point-to-point roughness, see ``rough_noise``;
  SIGMA_DISC: the fit settings' own track error);
* the total running time (header ``run_time_s``), sigma_T = sqrt(run_time_sd^2 + SIGMA_T_DISC^2);
* point times (column ``t_s``) where the survey has them, sigma_t = sqrt(POINT_T_SD^2 + SIGMA_T_DISC^2);
* every third point (from the second) held out from the fits, to score them on.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..metrics import track_length
from ..tracks import Track
from .settings import (DEFAULT_NOISE, DEFAULT_T_SD, MIN_POINTS, POINT_T_SD, SIGMA_DISC, SIGMA_T_DISC,
                       DiagnosisError)


@dataclass
class Observations:
    survey: Track
    sigma_pos: float                   # the sigmas are built by set_noise
    sigma_T: float | None              # None: the survey has no run time
    sigma_t: float | None              # None: no point times
    held: np.ndarray                   # bool (n,): held-out points
    noise_source: str = ""
    noise_pos: float = DEFAULT_NOISE   # m: the survey's own point noise (sigma_pos without the model's)
    sd_T: float = DEFAULT_T_SD         # s: the survey's run-time noise
    disc_pos: float = SIGMA_DISC       # m: the fit settings' track error
    disc_T: float = SIGMA_T_DISC       # s: their run-time (and point-time) error
    disc_source: str = "assumed (SIGMA_DISC, SIGMA_T_DISC)"

    def set_noise(self, noise_pos=None, disc_pos=None, disc_T=None) -> None:
        """Update the survey noise or the fit settings' error and the sigmas built from them."""
        if noise_pos is not None:
            self.noise_pos = noise_pos
        if disc_pos is not None:
            self.disc_pos = disc_pos
        if disc_T is not None:
            self.disc_T = disc_T
        self.sigma_pos = math.hypot(self.noise_pos, self.disc_pos)
        self.sigma_T = math.hypot(self.sd_T, self.disc_T) if self.survey.run_time is not None else None
        self.sigma_t = math.hypot(POINT_T_SD, self.disc_T) if self.survey.t is not None else None

    @property
    def n_obs(self) -> int:
        return len(self.survey) * (2 if self.sigma_t else 1) + (1 if self.sigma_T else 0)


def rough_noise(offsets) -> float:
    """Point scatter from second differences (robust): for white noise sd(d2) = sqrt(6) sigma."""
    d2 = np.diff(offsets, 2)
    if len(d2) < 3:
        return DEFAULT_NOISE
    return float(1.4826 * np.median(np.abs(d2 - np.median(d2))) / math.sqrt(6.0))


def _check_survey(run, survey: Track) -> None:
    """Refuse a survey too short to hold a part out, or one of another run (DiagnosisError)."""
    if len(survey) < MIN_POINTS:
        raise DiagnosisError(f"{survey.path or 'the survey'} has {len(survey)} points: a diagnosis "
                             f"needs at least {MIN_POINTS} (a third is held out from the fits)")
    if survey.run is not None and survey.run != run.name:
        raise DiagnosisError(f"{survey.path or 'the survey'} is a track of run {survey.run!r}, "
                             f"not of {run.name!r} (header 'run')")
    length = float(track_length(survey.xy)[-1])
    if not 0.6 * run.track_length <= length <= 1.4 * run.track_length or np.hypot(*survey.xy[0]) > 2.0:
        raise DiagnosisError(
            f"{survey.path or 'the survey'} does not look like a track of run {run.name}: it is "
            f"{length:.1f} m long (the run's s = {run.track_length:g} m) and starts "
            f"{np.hypot(*survey.xy[0]):.1f} m from the origin")


def observations(run, survey: Track) -> Observations:
    """The survey checked against the run, its held-out points and its noise (from its header,
    else the defaults: DEFAULT_NOISE, DEFAULT_T_SD)."""
    _check_survey(run, survey)
    meta = survey.meta
    held = (np.arange(len(survey)) % 3) == 1
    noise = meta.get("noise_m")
    src = "survey header noise_m"
    try:
        noise = float(noise) if noise is not None else None
    except ValueError:
        noise = None
    if noise is None:
        noise, src = DEFAULT_NOISE, "default (header has no noise_m)"
    try:
        t_sd = float(meta.get("run_time_noise_s", DEFAULT_T_SD))
    except ValueError:
        t_sd = DEFAULT_T_SD
    obs = Observations(survey=survey, sigma_pos=math.nan, sigma_T=None, sigma_t=None, held=held,
                       noise_source=src, noise_pos=noise, sd_T=t_sd)
    obs.set_noise()                    # the sigmas from the noise and the fit settings' error
    return obs
