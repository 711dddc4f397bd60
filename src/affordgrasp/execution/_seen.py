"""What the head camera saw in the box, as obstacles for the hand's way down to a grasp.

Objects are not in the robot's self-model; ``SeenObstacles`` holds the segmented cloud of the
box so that the feasibility labels can refuse a grasp whose hand would sweep through seen points
of other objects on its way down.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial import cKDTree

from affordgrasp.errors import InputError
from affordgrasp.execution._kinematics import ArmKinematics
from affordgrasp.geometry import SE3
from affordgrasp.robot import Arm

__all__ = ["OWN_PALM_HEIGHT", "SeenObstacles"]

# Height above the grasp from which the palm and wrist must not meet the grasped object's own
# seen points on the way down, m: the guarded approach would stop that high on them and the
# fingers close above the object (the grasp centre lies ``ExtractorConfig.push_depth`` below
# the seen top and the palm's face 2.8 cm above the TCP, so a palm that stops on the object's
# top at the grasp is below it).
OWN_PALM_HEIGHT = 0.02


def _palm_like(name: str) -> bool:
    """A rigid hand part that is not a finger or the thumb: palm, flange, last wrist link."""
    return "proximal" not in name and "distal" not in name


class SeenObstacles:
    """Points the head camera saw in the box, for checking the hand's way down to a grasp.

    Args:
        points_robot: (N, 3) points, m, robot frame: the segmented cloud of the box
            (``Segmentation.cloud.points``), objects only (box and floor removed).
        labels: (N,) segment label of each point, or None. Points of the grasped segment do
            not count while the hand approaches it from its pre-pose (it is meant to touch it).
        min_hits: A hand part holding at least this many points collides (depth noise and
            stray points make single hits meaningless).
        step: Height step of the sweep, m.
    """

    def __init__(
        self,
        points_robot: ArrayLike,
        labels: ArrayLike | None = None,
        *,
        min_hits: int = 5,
        step: float = 0.015,
    ) -> None:
        pts = np.asarray(points_robot, dtype=np.float64).reshape(-1, 3)
        if not np.all(np.isfinite(pts)):
            raise InputError("obstacle points must be finite (robot frame, m)")
        self.points = pts
        self.labels = None if labels is None else np.asarray(labels).reshape(-1)
        if self.labels is not None and len(self.labels) != len(pts):
            raise InputError(f"{len(self.labels)} labels for {len(pts)} obstacle points")
        if min_hits < 1 or not step > 0:
            raise InputError(f"min_hits must be >= 1 and step > 0 m, got {min_hits}, {step}")
        self.min_hits = int(min_hits)
        self.step = float(step)
        self._tree = cKDTree(pts[:, :2]) if len(pts) else None

    def __repr__(self) -> str:
        return f"SeenObstacles({len(self.points)} points, min_hits={self.min_hits})"

    def sweep_hits(
        self,
        kinematics: ArmKinematics,
        arm: Arm,
        T_robot_tcp: SE3,
        *,
        top_z: float,
        approach_height: float,
        own_segment: int | tuple[int, ...] = -1,
    ) -> str | None:
        """What the hand hits moving straight down from TCP height ``top_z`` to ``T_robot_tcp``,
        as "<hand part> at <height> cm above the grasp", or None when the way is clear.

        Below ``approach_height`` above the grasp (the guarded approach) points of
        ``own_segment`` (one label, or every segment of a grasp around a whole object) are
        ignored by the fingers and the thumb, and by the palm and the wrist below
        ``OWN_PALM_HEIGHT``; the thumb within 2 cm of the grasp, where it meets the object by
        design, ignores every point.
        """
        if self._tree is None:
            return None
        geoms = kinematics.rigid_hand_geoms(arm)
        R = T_robot_tcp.rotation()
        t = T_robot_tcp.translation
        reach = max(
            float(np.linalg.norm((R @ g.T_tcp_geom.translation)[:2])) + g.radius for g in geoms
        )
        idx = self._tree.query_ball_point(t[:2], r=reach)
        if len(idx) < self.min_hits:
            return None
        idx = np.asarray(idx)
        pts = self.points[idx]
        owns = [k for k in np.atleast_1d(own_segment).tolist() if k >= 0]
        own = (
            np.zeros(len(idx), dtype=bool)
            if self.labels is None or not owns
            else np.isin(self.labels[idx], owns)
        )
        down_tcp = R.T @ np.array([0.0, 0.0, 1.0])
        base_tcp = (pts - t) @ R
        n_heights = int(np.floor(max(top_z - t[2], 0.0) / self.step + 1e-9)) + 1
        first: tuple[float, str, int] | None = None
        # Raising the hand by h lowers the points by h in its frame: a point passes a
        # primitive's centre at h = its offset along the down axis, and can only be inside it
        # for heights within the primitive's radius of that.
        centres = np.stack([g.T_tcp_geom.translation for g in geoms])
        rel = base_tcp[None, :, :] - centres[:, None, :]
        along_all = rel @ down_tcp
        across_all = np.linalg.norm(rel - along_all[..., None] * down_tcp, axis=2)
        for gi, g in enumerate(geoms):
            along = along_all[gi]
            near = (across_all[gi] <= g.radius) & (along >= -g.radius)
            near &= along <= (n_heights - 1) * self.step + g.radius
            if np.count_nonzero(near) < self.min_hits:
                continue
            cand, h_pass = base_tcp[near], along[near]
            cand_own = own[near]
            counts = np.zeros(n_heights, dtype=int)
            k0 = np.round(h_pass / self.step).astype(int)
            span = int(np.ceil(g.radius / self.step))
            for j in range(-span, span + 1):
                k = k0 + j
                ok = (k >= 0) & (k < n_heights)
                if not np.any(ok):
                    continue
                h = k[ok] * self.step
                inside = g.contains(cand[ok] - h[:, None] * down_tcp)
                # The grasped object's own points count in the approach only for the palm
                # and the wrist, and only higher than ``OWN_PALM_HEIGHT``: there the palm would
                # land on a higher part of the object and close above what it reached for.
                own_free = h < (OWN_PALM_HEIGHT if _palm_like(g.name) else approach_height)
                keep = inside & ~(cand_own[ok] & own_free)
                if "thumb" in g.name:
                    keep &= h >= 0.02  # the thumb meets the object near the grasp by design
                counts += np.bincount(k[ok][keep], minlength=n_heights)
            hit = np.flatnonzero(counts >= self.min_hits)
            if len(hit) and (first is None or hit[0] * self.step < first[0]):
                first = (float(hit[0] * self.step), g.name, int(counts[hit[0]]))
        if first is None:
            return None
        h, name, hits = first
        return f"{name} hits {hits} seen points {h * 100:.0f} cm above the grasp"
