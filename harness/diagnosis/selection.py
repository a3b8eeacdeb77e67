"""Steps 5 and 6, *verdict* and *forward selection*.

The first term's verdict: ``none`` when the baseline is at noise level (or no candidate gains
NONE_GAIN and the residual is near it); ``unexplained`` when the best candidate removes less
than half of the excess chi^2; the winner by rank_key (the score, plus EFFECT_BURDEN for an
effect, plus a construction term's squared distance from its estimate); a group of candidates
when their scores are within GROUP_DELTA of each other either way (the data cannot separate
them); without point times, a speed-effect winner is grouped with the other speed effects that
remove SPEED_SHARE of its gain (positions and one running time cannot tell drag, speed friction
and a slope offset apart); else the winning effect.

Then, with the first term in the model, screening, refits and decision again for the others
(each candidate refitted together with the terms found so far and the snow, from their fitted
values). A further term is kept when its strength is FURTHER_Z of its sd from neutral and it
gains NONE_GAIN (times the chi^2 per degree of freedom its fit leaves) in score against the
current model or, where that scores better, its continuation (CONTINUED); at most MAX_TERMS
terms. ``attribution_flags`` says what the verdict cannot vouch for.
"""
from __future__ import annotations

import math

import numpy as np

from ski_fmu.effects import EFFECTS, Effects

from ..fit import tension_sigma
from .model import Fit, Model, rescore_converged
from .observations import Observations
from .screening import refit_candidates, screen_candidates
from .settings import (AT_LIMIT, CLOSE_DELTA, CONTINUED, EFFECT_BURDEN, ESTIMATED_TERMS, EXPLAINED_MIN,
                       FURTHER_Z, GROUP_DELTA, NEXT_MIN_GAIN, NEXT_REFITS, NEXT_SIMS, NONE_CHI2,
                       NONE_CHI2_WEAK, NONE_GAIN, NONE_MAX, NONE_TENSION, PARAM, SPEED_EFFECTS,
                       SPEED_SHARE, TENSION_FLAG, burden, construction_tension, effects_of, tension2)


def noise_test(model: Model, base: Fit) -> tuple:
    """(chi^2 per observation of the baseline without priors, whether it is at noise level: that,
    no whitened residual beyond NONE_MAX and the snow within NONE_TENSION sd of its measurement)."""
    r = model.residual(base.sim, Effects(), base.H, base.p_star, prior=False)
    chi2_per = float(r @ r) / model.obs.n_obs
    tn = tension_sigma(model.run, base.H, base.p_star)
    calm = max(abs(tn["H"]), abs(tn["p_star"])) < NONE_TENSION
    return chi2_per, chi2_per < NONE_CHI2 and float(np.max(np.abs(r))) < NONE_MAX and calm


# ---- the ranking of one step's refits
def at_limit(fit: Fit) -> list:
    """The parameters of the term ``fit`` added that ended within AT_LIMIT of their allowed
    range's ends: [(name, value, bound), ...]."""
    if not fit.terms or PARAM[fit.effect].get("fixed"):
        return []
    info = EFFECTS[fit.effect]
    out = []
    for pname, v, (lo, hi) in zip(info.params, fit.theta, info.ranges):
        tol = AT_LIMIT * (hi - lo)
        if v <= lo + tol or v >= hi - tol:
            out.append((pname, float(v), lo if v <= lo + tol else hi))
    return out


def _limit_text(fit: Fit) -> str:
    return ", ".join(f"{p} {v:.3g} at {b:g}" for p, v, b in at_limit(fit)) or "inside its range"


def rank_key(fit: Fit) -> float:
    """What the ranking of the refits at one step sorts by: the score, plus EFFECT_BURDEN if the
    added term is an effect, plus the construction terms' squared distances from their estimates
    (their prior's -2 ln density up to a constant, in the score's units). The fits themselves are
    not held near the estimates (the construction terms then no longer take up a gap of model
    form), but a construction value fitted several sd off is as much a claim as an effect."""
    return fit.score + burden(fit.effect) + tension2(fit.effects)


def _ranked(fits: dict) -> list:
    """The refits that may win, best first (by rank_key). A term that ended at the limit of its
    allowed range may not: what it fits is not the effect it describes. An effect is ranked
    behind a construction term unless it scores EFFECT_BURDEN better (by less where the
    construction value is fitted far from its estimate)."""
    ok = [f for f in fits.values() if not at_limit(f)]
    return sorted(ok, key=rank_key)


# ---- the first term
def separating_measurement(names) -> str:
    names = set(names)
    if names <= set(SPEED_EFFECTS):
        return ("times along the track (GNSS or synchronised video point times) would separate them: "
                "drag grows with v^2, speed friction with v, a slope offset acts from the start")
    if "survey_bias" in names:
        return "a control point of the survey frame (or the start and end points measured twice)"
    return "speed and penetration measurements along the track (times, groove depth)"


def _term(best: Fit, ranked: list, cur_score: float, obs: Observations) -> tuple:
    """(term, note) of the winner ``best`` among the ``ranked`` refits: its name, or the group
    of candidates the data cannot separate from it (names, best first) with the measurement
    that would separate them."""
    limit = 2 if obs.sigma_t else 3
    gain = cur_score - best.score
    # without point times the speed effects differ only where the skis skid, by less than the
    # refits' own error: those that remove nearly as much as the winner (SPEED_SHARE of its
    # gain) join its group
    speed = not obs.sigma_t and best.effect in SPEED_EFFECTS
    # within GROUP_DELTA either way: a candidate ranked behind the winner (by the burden or its
    # estimate's tension, rank_key) that fits better by more is separated by the data, and a
    # flag reports it (attribution_flags)
    group = [f.effect for f in ranked if abs(f.score - best.score) < GROUP_DELTA
             or (speed and f.effect in SPEED_EFFECTS and cur_score - f.score >= SPEED_SHARE * gain)][:limit]
    if len(group) > 1:
        return group, "the data cannot separate " + ", ".join(group) + "; " + separating_measurement(group)
    return best.effect, ""


def _verdict(base: Fit, fits: dict, at_noise: bool, obs: Observations, chi2_per: float = math.inf,
             provisional: bool = False):
    """The first term's verdict: (verdict, note, winning fit or None). With ``provisional``, a
    winner that gains NONE_GAIN but removes less than EXPLAINED_MIN of the excess chi^2 is
    returned so that further terms may be sought; the caller then checks the share of all terms
    together."""
    if at_noise:
        return "none", "the baseline's residual is at the survey's noise level", None
    if not fits:
        return "unexplained", "no candidate effect promises to reduce the residual", None
    ranked = _ranked(fits)
    if not ranked:
        return ("unexplained", "every candidate refitted ends at the limit of its range ("
                + ", ".join(f"{n} {_limit_text(f)}" for n, f in fits.items()) + ")", None)
    best = ranked[0]
    excess = base.score - obs.n_obs
    gain = base.score - best.score
    if gain < NONE_GAIN and chi2_per < NONE_CHI2_WEAK:
        return ("none", f"no candidate improves the score by {NONE_GAIN:g} or more (best: {best.effect}, "
                f"{gain:+.1f}) and the residual is close to the noise (chi^2 per observation "
                f"{chi2_per:.1f})", None)
    weak = gain < EXPLAINED_MIN * excess
    kept = provisional and weak and gain >= NONE_GAIN and excess > 0
    if not kept and (gain <= 0 or excess <= 0 or weak):
        return ("unexplained", f"the best candidate ({best.effect}) removes {100 * max(gain, 0) / max(excess, 1e-9):.0f} % "
                "of the excess chi^2 (less than half)", None)
    term, note = _term(best, ranked, base.score, obs)
    return term, note, best


def _law_first(base: Fit, fits: dict, at_noise: bool):
    """The law before the terms within it: a law switch (plastic_snow for an elastic baseline)
    that gains NONE_GAIN is the first term, whatever else scores better alone; construction
    terms and effects are then sought within that law (a form switch that also keeps the
    elastic runs' grip can otherwise come first, and the law's screening at the next step, at a
    snow that compensates the elastic law, never asks for its refit). ((term, note), fit) or
    None."""
    if at_noise:
        return None
    laws = [f for n, f in fits.items() if PARAM[n].get("from_measured") and not at_limit(f)]
    if not laws:
        return None
    f = min(laws, key=lambda x: x.score)
    gain = base.score - f.score
    if gain < NONE_GAIN:
        return None
    better = [g.effect for g in fits.values() if g.score < f.score]
    note = (f"the law first: {f.effect} gains {gain:.0f} in score"
            + (f" ({', '.join(better)} scored better alone; sought within the law next)" if better else ""))
    return (f.effect, note), f


def _first_term(base: Fit, fits: dict, at_noise: bool, obs: Observations, chi2_per: float,
                max_terms: int) -> tuple:
    """(term, note, winner or None) of the first step: the law first, else the verdict
    (provisional where further terms may be sought: a first term that removes less than half of
    the excess on its own is kept while they are, and judged with them at the end)."""
    law = _law_first(base, fits, at_noise)
    if law is not None:
        (term, note), winner = law
        return term, note, winner
    return _verdict(base, fits, at_noise, obs, chi2_per, provisional=max_terms > 1)


# ---- a further term
def strength_z(fit: Fit) -> float:
    """The Wald test's z of the term ``fit`` added: |value - neutral| / sd for one parameter (the
    sd the Jacobian's at the noise the survey states; not scaled by the fit's dispersion: the
    score gain a further term needs already grows with it, see further_gain_needed). For several
    parameters the joint test, W = d' C^-1 d with their covariance C, as the z of the same
    p-value: a frame error's shift and rotation are strongly correlated, each sd alone can be
    large while together they are well determined. inf for a switch, which has no sd, and where
    the sd is unknown: the test cannot refuse it."""
    if not fit.terms or PARAM[fit.effect].get("fixed"):
        return math.inf
    d = np.array(fit.theta, float) - np.array(PARAM[fit.effect]["start"], float)
    sds = fit.sd.get(fit.effect, ())
    if len(sds) != len(d) or not all(isinstance(s, float) and math.isfinite(s) and s > 0.0 for s in sds):
        return math.inf
    if len(d) == 1:
        return float(abs(d[0]) / sds[0])
    C = fit.cov.get(fit.effect)
    try:
        W = float(d @ np.linalg.solve(np.array(C, float), d)) if C is not None else math.nan
    except np.linalg.LinAlgError:
        W = math.nan
    if not (math.isfinite(W) and W >= 0.0):
        return float(np.max(np.abs(d) / np.array(sds)))      # the marginal test: conservative
    from scipy.stats import chi2, norm
    p = float(chi2.sf(W, len(d)))
    return math.inf if p <= 0.0 else float(norm.isf(0.5 * p))


def further_gain_needed(fit: Fit) -> float:
    """The score a further term's fit must gain to be kept: NONE_GAIN, times the chi^2 per degree
    of freedom the fit leaves when that is above 1 (see the constants)."""
    return NONE_GAIN * max(1.0, fit.dispersion)


def _further_term(cur: Fit, fits: dict, obs: Observations) -> tuple:
    """(term, note, winner or None) of a further step: the best refit whose strength passes the
    Wald test (FURTHER_Z), kept when it gains further_gain_needed against ``cur``."""
    z = {f.effect: strength_z(f) for f in fits.values()}
    ranked = _ranked(fits)
    weak = [f for f in ranked if z[f.effect] < FURTHER_Z]
    ranked = [f for f in ranked if z[f.effect] >= FURTHER_Z]
    if not ranked:
        why = ("every further term refitted ends at the limit of its range" if not weak else
               "no further term's strength is " + f"{FURTHER_Z:g} sd from its neutral value ("
               + ", ".join(f"{f.effect} {z[f.effect]:.1f} sd" for f in weak) + ")")
        return None, why, None
    best = ranked[0]
    gain = cur.score - best.score
    need = further_gain_needed(best)
    if gain < need:
        return None, (f"no further term gains {need:.0f} in score (best: "
                      f"{best.effect}, {gain:+.1f}; {NONE_GAIN:g} times the chi^2 "
                      f"per degree of freedom left, {best.dispersion:.2f})"), None
    term, note = _term(best, ranked, cur.score, obs)
    return term, note, best


# ---- the forward selection
def screened_tension2(name: str, entry: dict) -> float:
    """The squared distance from its estimate (in sd, as in rank_key) of a construction term at
    its screened value ``entry["theta"]``; 0 for any other term (construction_tension is 0 there)."""
    return tension2(effects_of({name: tuple(entry["theta"])}))


def _refit_names(screen: dict, cands, n_refit: int, obs: Observations, first: bool) -> list:
    """Which candidates to refit: the n_refit most promising (a law switch always at the first
    step; at a further step only those predicted to gain NEXT_MIN_GAIN, since a further term
    must gain NONE_GAIN to be kept), and without point times every speed effect once one of
    them is among them."""
    order = sorted(screen, key=lambda n: -screen[n]["predicted_gain"])
    always = [n for n in order if PARAM[n].get("from_measured")] if first else []
    floor = 0.0 if first else NEXT_MIN_GAIN
    names = (always + [n for n in order if screen[n]["predicted_gain"] > floor
                       and n not in always])[:max(n_refit, len(always))]
    # the nuisance alternative: an effect is named only if it beats the construction terms by
    # EFFECT_BURDEN in rank_key, which charges a construction value its squared distance from
    # its estimate, so the construction term that screens best *by that key* (its predicted gain
    # less its screened value's tension^2) is refitted beside the effects. At the first step it
    # is added unless it is among them. At a further step (which keeps its cost) it takes the
    # last effect's place, if no construction term is among them and the screening ranks it
    # above that effect by the same key (the effect's predicted gain less EFFECT_BURDEN).
    def key(n):                  # rank_key's charges at the screened value, against the gain
        return screen[n]["predicted_gain"] - burden(n) - screened_tension2(n, screen[n])
    nuisance = sorted((n for n in order if EFFECTS[n].construction and screen[n]["predicted_gain"] > floor),
                      key=lambda n: -key(n))
    if nuisance and names and nuisance[0] not in names:
        if first or len(names) < 2:
            names.append(nuisance[0])
        elif not any(EFFECTS[n].construction for n in names) and key(nuisance[0]) > key(names[-1]):
            names[-1] = nuisance[0]
    if obs.sigma_t is None and any(n in SPEED_EFFECTS for n in names):
        # without point times the speed effects leave nearly the same signature (DESIGN 8):
        # refit them all, so that the verdict can name the group they form
        names += [n for n in SPEED_EFFECTS if n in cands and n not in names]
    return names


def _refits(model: Model, cur: Fit, names, screen: dict, steps: list, *, first: bool, max_sims: int,
            final_config, log) -> tuple:
    """(fits, current model) of one step: the refits (scored at ``final_config`` where given) and
    ``cur``, or its continuation where that scores better: it then replaces the last step's fit,
    and every candidate's gain is taken against it (see CONTINUED)."""
    log(f"refits: {', '.join(names)} ...")
    fits = refit_candidates(model, cur, names, screen,
                            max_sims=max_sims if first else min(max_sims, NEXT_SIMS),
                            continuation=not first)
    if final_config is not None:
        rescore_converged(model, list(fits.values()), config=final_config)
    cont = fits.pop(CONTINUED, None)
    if cont is not None and cont.score < cur.score:
        log(f"{' + '.join(cur.terms)} continued: score {cur.score:.1f} -> {cont.score:.1f}")
        steps[-1]["fit"] = cont
        steps[-1]["continued_from_score"] = cur.score
        cur = cont
    return fits, cur


def _unexplained(base: Fit, steps: list, obs: Observations) -> dict | None:
    """The step that calls the verdict unexplained when the terms found remove less than
    EXPLAINED_MIN of the baseline's excess chi^2 together (None when they remove enough)."""
    found = [st for st in steps if st["fit"] is not None]
    if not found:
        return None
    excess = base.score - obs.n_obs
    share = (base.score - found[-1]["fit"].score) / excess if excess > 0 else 0.0
    if share < EXPLAINED_MIN:
        terms = " + ".join("/".join(t) if isinstance(t, list) else t for t in (st["term"] for st in found))
        return dict(screen=steps[0]["screen"], fits=steps[0]["fits"], term="unexplained",
                    fit=None, unexplained=True,
                    note=f"the best terms found ({terms}) remove {100 * max(share, 0):.0f} % of "
                         "the excess chi^2 (less than half)")
    return None


def select_terms(model: Model, base: Fit, cands, screen0: dict, *, n_refit: int, max_sims: int,
                 max_terms: int, final_config, at_noise: bool, chi2_per: float, log) -> list:
    """Steps 3-6: screening, refits and the decision, first for one term, then for each further
    term with those found so far in the model (forward selection). Returns the steps: dicts with
    the screening, the refitted fits, the decision (``term``: a name, a group list or None;
    ``note``) and the chosen fit."""
    obs = model.obs
    steps, cur, remaining = [], base, list(cands)
    for level in range(max_terms):
        first = level == 0
        # every remaining candidate is screened again: what the first screening ranked low can
        # be what is left once a large gap is fitted
        screen = screen0 if first else screen_candidates(model, cur, remaining)
        names = _refit_names(screen, list(screen), n_refit if first else NEXT_REFITS, obs, first)
        log(("screening: " if first else f"term {level + 1}, screening with {', '.join(cur.terms)}: ")
            + ", ".join(f"{n} {screen[n]['predicted_gain']:.0f}"
                        for n in sorted(screen, key=lambda n: -screen[n]["predicted_gain"])))
        if not names:
            if first:
                term, note, winner = _verdict(base, {}, at_noise, obs, chi2_per)
                steps.append(dict(screen=screen, fits={}, term=term, note=note, fit=winner))
            break
        fits, cur = _refits(model, cur, names, screen, steps, first=first, max_sims=max_sims,
                            final_config=final_config, log=log)
        if first:
            term, note, winner = _first_term(base, fits, at_noise, obs, chi2_per, max_terms)
        else:
            term, note, winner = _further_term(cur, fits, obs)
        steps.append(dict(screen=screen, fits=fits, term=term, note=note, fit=winner))
        if winner is None:
            break
        cur = winner
        named = term if isinstance(term, list) else [term]
        remaining = [n for n in remaining if n not in named and n not in cur.terms]
        if not remaining:
            break
    unexplained = _unexplained(base, steps, obs)
    if unexplained is not None:
        steps.insert(0, unexplained)
    return steps


def attribution_flags(run, steps: list, final: Fit | None) -> list:
    """What the verdict cannot vouch for: close alternatives to a term found, a group mixing a
    construction term with an effect, the final snow's tension beyond TENSION_FLAG sigma (the
    terms may stand in for something the library lacks)."""
    flags = []
    for st in steps:
        win = st.get("fit")
        if win is None:
            continue
        named = st["term"] if isinstance(st["term"], list) else [st["term"]]
        if len(named) > 1 and len({EFFECTS[n].construction for n in named}) > 1:
            flags.append(f"{' / '.join(named)}: a construction estimate and an effect leave the same "
                         "track here; which one acts the survey cannot say")
        close = [(f.effect, f.score - win.score) for f in st["fits"].values()
                 if f.effect not in named and f.score - win.score < CLOSE_DELTA]
        for name, d in sorted(close, key=lambda x: x[1]):
            if d < 0:
                f = st["fits"][name]
                why = ("it ends at its range's limit" if at_limit(f) else
                       f"an effect must beat a construction term by {EFFECT_BURDEN:g}, and a construction "
                       "value pays its squared distance from its estimate" if rank_key(f) > rank_key(win) else
                       "the selection's rules (a law first, a further term's Wald test) did not keep it")
                flags.append(f"{win.effect}: {name} fits better (score {d:+.1f}) but is not named: {why}")
            else:
                flags.append(f"{win.effect}: {name} fits nearly as well (score +{d:.1f})")
    if final is not None:
        tn = tension_sigma(run, final.H, final.p_star)
        worst = max(tn, key=lambda k: abs(tn[k]))
        if abs(tn[worst]) > TENSION_FLAG:
            flags.append(f"the fitted snow's {'H' if worst == 'H' else 'p*'} is {tn[worst]:+.1f} sigma from its "
                         "measurement: the terms found may stand in for something the library lacks")
        for n, z in zip(ESTIMATED_TERMS, construction_tension(final.effects)):
            if abs(z) > TENSION_FLAG:
                flags.append(f"{n} is fitted {z:+.1f} sigma from its estimate ({final.values[n][0]:.3g}): "
                             "it may stand in for something the library lacks")
    return flags
