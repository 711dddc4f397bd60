"""Experiments: episodes of the paper's protocol in the simulated cell, judged by a referee."""

from affordgrasp.experiments._referee import FAILURE_REASONS, Verdict, judge

__all__ = ["FAILURE_REASONS", "Verdict", "judge"]
