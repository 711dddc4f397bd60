"""The neutral referee of the paper's experiments, in simulation.

The referee is the only part of an episode that reads simulator ground truth: it judges each
grasp execution from where the objects ended up, as the paper's referee did by looking.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from affordgrasp.sim.cell import ObjectState

FAILURE_REASONS = (
    "missed",
    "slipped",
    "collided",
    "dropped outside",
    "unreachable",
    "timeout",
    "aborted",
)
# The executor's own failure codes, as the referee names them.
_ROBOT_REASONS = {"dropped": "slipped"}


@dataclass(frozen=True)
class Verdict:
    """The referee's judgement of one grasp execution.

    Attributes:
        success: True iff an object ended up in the target box (the paper's criterion).
        objects_placed: Names of the objects that newly arrived in the target box.
        reason: For a failure, one of :data:`FAILURE_REASONS`; None on success.
        objects_moved: Names of objects that moved more than 2 cm (ground truth).
    """

    success: bool
    objects_placed: tuple[str, ...]
    reason: str | None
    objects_moved: tuple[str, ...]


def judge(
    before: Sequence[ObjectState], after: Sequence[ObjectState], *, robot_reason: str | None
) -> Verdict:
    """Judge one execution from the ground-truth object states before and after it.

    Args:
        before: Object states when the execution started.
        after: Object states when the robot was back at its initial pose.
        robot_reason: What the robot itself reported as the failure (missed, slipped, collided,
            unreachable, aborted), or None when it believes it placed an object.
    """
    was_in_target = {s.name for s in before if s.in_target}
    placed = tuple(s.name for s in after if s.in_target and s.name not in was_in_target)
    b = {s.name: s for s in before}
    moved = tuple(
        s.name for s in after if s.name in b and np.linalg.norm(s.com - b[s.name].com) > 0.02
    )
    if placed:
        return Verdict(True, placed, None, moved)
    # A failure: an object that was in the source box and is now in neither box was dropped
    # outside; otherwise take the robot's own account, and if it believed it placed something
    # while nothing arrived, the object slipped out on the way.
    was_in_source = {s.name for s in before if s.in_box}
    outside = [
        s.name for s in after if s.name in was_in_source and not s.in_box and not s.in_target
    ]
    robot_says = _ROBOT_REASONS.get(robot_reason, robot_reason) if robot_reason else None
    if outside:
        reason = "dropped outside"
    elif robot_says in FAILURE_REASONS:
        reason = str(robot_says)
    else:
        reason = "slipped"
    return Verdict(False, (), reason, moved)
