"""``ski-fmu diagnose-benchmark``: blind virtual surveys, diagnosed without being told the truth.

Two populations (``--population``), each a module with the same functions (``runner``):
``perturbed`` (the default, benchmark v2: surveys of a perturbed simulator, a different but
honest implementation of the same design) and ``own`` (the first benchmark, kept for comparison:
surveys of our own model). ``common`` holds what they share; ``runner`` builds, diagnoses, judges
and summarises the cases of either.

A wrong case above the floor is told apart further: the truth's refit (the evidence fit) is
scored as the diagnosis scores its candidates and compared with the best score among every model
the diagnosis fitted. ``search``: the truth scores better and removes at least half the
baseline's excess chi^2, so a better search (screening, starts, budgets) could have named it;
``weak``: it scores better but removes less than half (the rules would call it `unexplained`:
the form gap dominates the residual); ``form``: it scores no better, so the survey, seen
through our model, is explained at least as well by something else, and no rule that picks by
the score names the truth (the perturbed simulator's form gap is taken up by other terms).
"""
from .common import STRENGTH, TRUTH_CONFIG, best_score_tried, gap_to_truth, miss_kind
from .own import OWN_LIBRARY, VISIBLE, build_case, make_cases, snow_absorbed_change
from .perturbed import FLOOR_CHI2, PHYSICS, draw_form
from .perturbed import build_case as build_perturbed_case
from .perturbed import correct as correct_perturbed
from .perturbed import make_cases as make_perturbed_cases
from .perturbed import summarise as summarise_perturbed
from .runner import case_shrink, correct, format_summary, run_benchmark, summarise, truth_evidence

__all__ = ["FLOOR_CHI2", "OWN_LIBRARY", "PHYSICS", "STRENGTH", "TRUTH_CONFIG", "VISIBLE",
           "best_score_tried", "build_case", "build_perturbed_case", "case_shrink", "correct",
           "correct_perturbed", "draw_form", "format_summary", "gap_to_truth", "make_cases",
           "make_perturbed_cases", "miss_kind", "run_benchmark", "snow_absorbed_change",
           "summarise", "summarise_perturbed", "truth_evidence"]
