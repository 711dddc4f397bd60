from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from affordgrasp.geometry import SE3

# Radius around a failed grasp whose seen points are kept to tell later whether the spot has
# changed, m, and the mean point displacement that counts as a change, m (a look's voxelised
# cloud differs from the last one by 1.5-3 mm of sensor noise where nothing moved).
SPOT_RADIUS = 0.04
SPOT_CHANGE = 0.006


@dataclass(frozen=True)
class FailedGrasp:
    """Where a grasp failed, as the robot saw it (its own commanded pose, not ground truth).

    Attributes:
        T_robot_grasp: The grasp pose that was executed.
        reason: Why it failed (missed, slipped, collided, ...).
        attempt: Index of the attempt in the episode.
        seen: (M, 3) points the camera saw within ``SPOT_RADIUS`` of the grasp centre when the
            grasp was chosen, robot frame, m; None when not kept.
    """

    T_robot_grasp: SE3
    reason: str
    attempt: int
    seen: NDArray[np.float64] | None = None

    @property
    def position(self) -> NDArray[np.float64]:
        return self.T_robot_grasp.translation

    def spot_changed(self, points_now: ArrayLike) -> bool:
        """Whether the spot looks different in ``points_now`` (N, 3), robot frame, m: the mean
        distance between the points seen there then and now, both ways, exceeds
        ``SPOT_CHANGE`` (the object was moved or taken away). False without ``seen``."""
        if self.seen is None:
            return False
        now = np.asarray(points_now, dtype=np.float64).reshape(-1, 3)
        now = now[np.linalg.norm(now - self.position, axis=1) < SPOT_RADIUS]
        if len(now) == 0 or len(self.seen) == 0:
            return len(now) != len(self.seen)
        d = np.linalg.norm(self.seen[:, None, :] - now[None, :, :], axis=2)
        chamfer = 0.5 * (d.min(axis=1).mean() + d.min(axis=0).mean())
        return bool(chamfer > SPOT_CHANGE)


@dataclass
class FailureMemory:
    """The robot's memory of failed grasps, which the selection policies consult.

    Attributes:
        failures: Every failure of the episode, oldest first.
    """

    failures: list[FailedGrasp] = field(default_factory=list)

    def record(
        self, T_robot_grasp: SE3, reason: str, *, seen_points: ArrayLike | None = None
    ) -> None:
        """Remember a failure; ``seen_points`` (N, 3), robot frame, m, is what the camera saw
        when the grasp was chosen (its part near the grasp is kept, see ``spot_changed``)."""
        seen = None
        if seen_points is not None:
            pts = np.asarray(seen_points, dtype=np.float64).reshape(-1, 3)
            near = np.linalg.norm(pts - T_robot_grasp.translation, axis=1) < SPOT_RADIUS
            seen = pts[near]
        self.failures.append(FailedGrasp(T_robot_grasp, reason, len(self.failures), seen))

    def clear(self) -> None:
        self.failures.clear()

    def recent(self, k: int = 3, *, unchanged_in: ArrayLike | None = None) -> list[FailedGrasp]:
        """The last ``k`` failures (the paper compares against the last three); with
        ``unchanged_in`` (the points seen now, (N, 3)), only those whose spot has not changed
        since (``FailedGrasp.spot_changed``)."""
        rec = self.failures[-k:] if k > 0 else []
        if unchanged_in is not None:
            rec = [f for f in rec if not f.spot_changed(unchanged_in)]
        return rec

    def distance_to_recent(self, position: ArrayLike, k: int = 3) -> float:
        """Distance, m, from ``position`` (3,) to the nearest of the last ``k`` failures, or inf."""
        return nearest_failure_distance(position, self.recent(k))

    def __len__(self) -> int:
        return len(self.failures)


def nearest_failure_distance(position: ArrayLike, failures: list[FailedGrasp]) -> float:
    """Distance, m, from ``position`` (3,) to the nearest of ``failures``, or inf."""
    if not failures:
        return float("inf")
    p = np.asarray(position, float)
    return float(min(np.linalg.norm(f.position - p) for f in failures))
