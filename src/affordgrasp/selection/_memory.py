from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from affordgrasp.geometry import SE3


@dataclass(frozen=True)
class FailedGrasp:
    """Where a grasp failed, as the robot saw it (its own commanded pose, not ground truth).

    Attributes:
        T_robot_grasp: The grasp pose that was executed.
        reason: Why it failed (missed, slipped, collided, ...).
        attempt: Index of the attempt in the episode.
    """

    T_robot_grasp: SE3
    reason: str
    attempt: int

    @property
    def position(self) -> NDArray[np.float64]:
        return self.T_robot_grasp.translation


@dataclass
class FailureMemory:
    """The robot's memory of failed grasps, which the selection policies consult.

    Attributes:
        failures: Every failure of the episode, oldest first.
    """

    failures: list[FailedGrasp] = field(default_factory=list)

    def record(self, T_robot_grasp: SE3, reason: str) -> None:
        self.failures.append(FailedGrasp(T_robot_grasp, reason, len(self.failures)))

    def clear(self) -> None:
        self.failures.clear()

    def recent(self, k: int = 3) -> list[FailedGrasp]:
        """The last ``k`` failures (the paper compares against the last three)."""
        return self.failures[-k:] if k > 0 else []

    def distance_to_recent(self, position: ArrayLike, k: int = 3) -> float:
        """Distance, m, from ``position`` (3,) to the nearest of the last ``k`` failures, or inf."""
        rec = self.recent(k)
        if not rec:
            return float("inf")
        p = np.asarray(position, float)
        return float(min(np.linalg.norm(f.position - p) for f in rec))

    def __len__(self) -> int:
        return len(self.failures)
