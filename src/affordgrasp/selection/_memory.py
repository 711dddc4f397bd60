from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from affordgrasp.affordances import GraspAffordance
from affordgrasp.errors import InputError
from affordgrasp.geometry import SE3
from affordgrasp.perception import Segmentation

# Radius around a failed grasp whose seen points are kept to tell later whether the spot has
# changed, m, and the mean point displacement that counts as a change, m (a look's voxelised
# cloud differs from the last one by 1.5-3 mm of sensor noise where nothing moved).
SPOT_RADIUS = 0.04
SPOT_CHANGE = 0.006

# Following a failed object from look to look (``FailureMemory.follow``). A failed grasp pushes
# or drags its object by a few centimetres: the object as last seen is shifted onto the new
# look (a translation, fitted to the nearest points within ``TRACK_REACH``, m), and a segment of
# the new look is the object if at least ``TRACK_SHARE`` of its points then lie within
# ``TRACK_RADIUS`` of it, m. Another object lying beside it shares only an edge band.
TRACK_REACH = 0.04
TRACK_RADIUS = 0.01
TRACK_SHARE = 0.5
# At most this many of the object's points are kept (a random subset), for memory and speed.
TRACK_POINTS = 400


@dataclass(frozen=True)
class FailedGrasp:
    """Where a grasp failed, as the robot saw it (its own commanded pose, not ground truth).

    Attributes:
        T_robot_grasp: The grasp pose that was executed.
        reason: Why it failed (missed, slipped, collided, ...).
        attempt: Index of the attempt in the episode.
        seen: (M, 3) points the camera saw within ``SPOT_RADIUS`` of the grasp centre when the
            grasp was chosen, robot frame, m; None when not kept.
        object_points: (K, 3) the grasped object's points as last seen, robot frame, m:
            its segments when the grasp was chosen, then followed look by look
            (``FailureMemory.follow``); empty once it is seen no more; None when not kept.
        object_segments: The labels of the object's segments in the last look followed.
    """

    T_robot_grasp: SE3
    reason: str
    attempt: int
    seen: NDArray[np.float64] | None = None
    object_points: NDArray[np.float64] | None = None
    object_segments: frozenset[int] = frozenset()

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
        self,
        T_robot_grasp: SE3,
        reason: str,
        *,
        seen_points: ArrayLike | None = None,
        labels: ArrayLike | None = None,
        segments: tuple[int, ...] = (),
    ) -> None:
        """Remember a failure; ``seen_points`` (N, 3), robot frame, m, is what the camera saw
        when the grasp was chosen (its part near the grasp is kept, see ``spot_changed``).
        With ``labels`` (N,), the segment label of each seen point, the points of the
        grasped object's ``segments`` are kept too, to follow it (``follow``)."""
        seen = obj = None
        segs: frozenset[int] = frozenset()
        if seen_points is not None:
            pts = np.asarray(seen_points, dtype=np.float64).reshape(-1, 3)
            near = np.linalg.norm(pts - T_robot_grasp.translation, axis=1) < SPOT_RADIUS
            seen = pts[near]
            if labels is not None and segments:
                lab = np.asarray(labels).reshape(-1)
                if lab.shape != (len(pts),):
                    raise InputError(
                        f"labels must have one entry per seen point ({len(pts)}), got {lab.shape}"
                    )
                obj = _subset(pts[np.isin(lab, segments)], len(self.failures))
                segs = frozenset(int(k) for k in segments)
        self.failures.append(
            FailedGrasp(T_robot_grasp, reason, len(self.failures), seen, obj, segs)
        )

    def record_grasp(
        self, affordance: GraspAffordance, reason: str, seen: Segmentation | None
    ) -> None:
        """Remember that ``affordance`` failed, with the look ``seen`` it was chosen in (its
        spot and its object, see ``record``)."""
        self.record(
            affordance.T_robot_grasp,
            reason,
            seen_points=None if seen is None else seen.cloud.points,
            labels=None if seen is None else seen.labels,
            segments=affordance.segments,
        )

    def follow(self, points: ArrayLike, labels: ArrayLike) -> None:
        """Follow each failed object into a new look: ``points`` (N, 3), robot frame, m, with
        ``labels`` (N,), their segments (-1: none). The object as last seen is shifted onto
        the new points (``shifted_onto``), and becomes the segments of which at least
        ``TRACK_SHARE`` of the points lie within ``TRACK_RADIUS`` of it: an object a failed
        grasp pushed along is still the one that resisted. When no segment matches, it is
        seen no more (taken, or out of view). Call it once a look, before the policy ranks."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        lab = np.asarray(labels).reshape(-1)
        if lab.shape != (len(pts),):
            raise InputError(f"labels must have one entry per point ({len(pts)}), got {lab.shape}")
        keys = np.unique(lab[lab >= 0])
        tree = cKDTree(pts) if len(pts) else None
        for i, f in enumerate(self.failures):
            if f.object_points is None or not len(f.object_points):
                continue
            segs: frozenset[int] = frozenset()
            if tree is not None:
                moved = shifted_onto(f.object_points, pts, tree)
                d, _ = cKDTree(moved).query(pts, distance_upper_bound=TRACK_RADIUS)
                near = np.isfinite(d)
                segs = frozenset(int(k) for k in keys if near[lab == k].mean() >= TRACK_SHARE)
            obj = _subset(pts[np.isin(lab, list(segs))], i)
            self.failures[i] = replace(f, object_points=obj, object_segments=segs)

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


def shifted_onto(
    old: NDArray[np.float64], new: NDArray[np.float64], tree: cKDTree, iterations: int = 8
) -> NDArray[np.float64]:
    """``old`` (K, 3) shifted onto ``new`` (N, 3; ``tree`` its KD-tree), m: the translation
    that moves old points onto their nearest new ones within ``TRACK_REACH``, refined
    ``iterations`` times from none (the median offset, so that a neighbour's points pull
    little). ``old`` unmoved when too few points are near."""
    shift = np.zeros(3)
    for _ in range(iterations):
        d, j = tree.query(old + shift, distance_upper_bound=TRACK_REACH)
        ok = np.isfinite(d)
        if ok.sum() < max(5, len(old) // 10):
            break
        step = np.median(new[j[ok]] - (old[ok] + shift), axis=0)
        shift += step
        if np.linalg.norm(step) < 1e-4:
            break
    return old + shift


def _subset(points: NDArray[np.float64], seed: int) -> NDArray[np.float64]:
    """At most ``TRACK_POINTS`` of ``points`` (N, 3), a reproducible random subset."""
    if len(points) <= TRACK_POINTS:
        return points.copy()
    pick = np.random.default_rng(seed).choice(len(points), TRACK_POINTS, replace=False)
    return points[np.sort(pick)]


def nearest_failure_distance(position: ArrayLike, failures: list[FailedGrasp]) -> float:
    """Distance, m, from ``position`` (3,) to the nearest of ``failures``, or inf."""
    if not failures:
        return float("inf")
    p = np.asarray(position, float)
    return float(min(np.linalg.norm(f.position - p) for f in failures))
