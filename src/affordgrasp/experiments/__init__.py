"""Experiments: episodes of the paper's protocol in the simulated cell, judged by a referee."""

from affordgrasp.experiments._coverage import Coverage, score_affordances, visible_object_points
from affordgrasp.experiments._episode import MODES, EpisodeConfig, Look, run_episode
from affordgrasp.experiments._left import ONLY_FLAT_PARTS
from affordgrasp.experiments._referee import FAILURE_REASONS, Verdict, judge
from affordgrasp.experiments._results import EpisodeResult, GraspRecord

__all__ = [
    "FAILURE_REASONS",
    "MODES",
    "ONLY_FLAT_PARTS",
    "Coverage",
    "EpisodeConfig",
    "EpisodeResult",
    "GraspRecord",
    "Look",
    "Verdict",
    "judge",
    "run_episode",
    "score_affordances",
    "visible_object_points",
]
