"""Experiments: episodes of the paper's protocol in the simulated cell, judged by a referee."""

from affordgrasp.experiments._coverage import Coverage, score_affordances, visible_object_points
from affordgrasp.experiments._referee import FAILURE_REASONS, Verdict, judge

__all__ = [
    "FAILURE_REASONS",
    "Coverage",
    "Verdict",
    "judge",
    "score_affordances",
    "visible_object_points",
]
