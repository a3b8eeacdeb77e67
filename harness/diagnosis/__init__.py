"""``ski-fmu diagnose``: where a simulation departs from a survey, which unmodelled effect causes
it, and how far the gap shrinks once the effect is added (DESIGN 8).

One module per step, in the order the method runs; each imports only the steps before it:

==================  ==========================================================================
``settings``        the fit settings, the noise assumed, the tests' thresholds, PARAM
``observations``    what is observed of the survey and with what noise (whitened: chi^2 = r.r)
``model``           simulations, residuals, fits and their scores; step 1, the baseline
``where``           step 2: where the baseline's residual exceeds the noise
``screening``       steps 3-4: each candidate screened by one probe, the promising refitted
``evidence``        marginal likelihoods and posterior probabilities of explanations (v3's,
                    groundwork: not used by the verdict yet)
``signatures``      the speed effects' first-order signatures in the speed and arrival times
                    (v3's, groundwork: not used by the verdict yet)
``selection``       steps 5-6: the verdict of the first term, the forward selection of more
``document``        step 7: the JSON document (DESIGN 9)
``method``          ``diagnose``, the steps in order
``report``          ``diagnosis.md`` and its figures from the document (not imported here;
                    it loads matplotlib when it draws them)
==================  ==========================================================================

Method
------
0. *Observations*: the cross-track offset of every survey point, the run time and the point
   times where the survey has them, each over its noise and the fit settings' own error; the
   snow's Table 1 measurements as priors on H and p* (their tension is evidence); every third
   point held out.
1. *Baseline*: H and p* of the baseline law fitted to all of it (DIAGNOSIS_CONFIG), from the best
   of a 3x3 start grid around the measured snow, continued from its best point while that gains.
2. *Where*: the residual along the track, smoothed over 3 points; the intervals beyond 3 sd of a
   3-point mean, their onset, direction, phase and the model's state there.
3. *Screening*: each candidate effect simulated once at a probe strength (survey_bias needs none,
   and is a candidate only where the track's start shows a frame error); a Gauss-Newton step with
   the baseline's Jacobian predicts the chi^2 each could remove. Only the promising ones are
   refitted (plastic_snow, a law switch that no probe at the compensating baseline snow
   predicts, always), with the construction term that screens best by the ranking's key.
4. *Refit*: effect parameters and the baseline's H, p* together on 2 of every 3 survey points
   (side by side; each from the better of the screening's estimate and the nested point), then
   each fitted point simulated at the converged settings and scored on the held-out third:
   score = chi^2_heldout (scaled to all points) + chi^2 of the run time + the snow's tension^2 +
   k ln(N) (a BIC-like penalty per parameter).
5. *Verdict* of the first term: ``none``, ``unexplained``, a term, or a group the data cannot
   separate (``selection``).
6. *Forward selection*: with the first term in the model, steps 3-5 again for the others; a
   further term is kept when it gains NONE_GAIN (scaled by the misfit its fit leaves) against
   the current model or its continuation and passes a Wald test of its strength; at most
   MAX_TERMS. The verdict is then the ordered list of the terms found, and the ``waterfall`` the
   gap after each (baseline -> +A -> +A+B). Every fitted strength carries its standard deviation
   from the fit's Jacobian, (J^T J)^-1 of the whitened residual (a linear estimate: where the
   track responds non-linearly, as near a grip loss, take it as a scale).
7. *Document*: the JSON of DESIGN 9.

The library holds physics effects, construction terms (the ski's bending and torsion scales,
camber, the sledge's load and centre of mass: what our ski and sledge files only estimate) and a
measurement effect (``ski_fmu.effects``). A verdict made of construction terms alone says that
the survey differs from our estimated ski and sledge, not that an unmodelled effect acts. How
the thresholds were calibrated: ``docs/diagnosis-calibration.md``.

The steps' own functions ``observations``, ``where`` and ``document`` are reached through their
modules (exported here they would hide the module of the same name).
"""
from .document import shrink_ratio
from .method import diagnose
from .model import Fit, Model, fit_model
from .observations import Observations
from .settings import DIAGNOSIS_CONFIG, EXPLAINED_MIN, PARAM, DiagnosisError

__all__ = ["DIAGNOSIS_CONFIG", "EXPLAINED_MIN", "PARAM", "DiagnosisError", "Fit", "Model",
           "Observations", "diagnose", "fit_model", "shrink_ratio"]
