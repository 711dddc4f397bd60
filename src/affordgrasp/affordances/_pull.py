"""Pull affordances: drag an object away from a box wall, so that a grasp fits afterwards.

Beyond the paper (its outlook names more affordances such as pushing): ARMAR-6's hand and last
wrist link reach about 30 cm behind the grasp centre, level with it, so an object lying against
a wall of the box often has no grasp whose hand fits. Pressed on from above with the open palm
and dragged towards the middle of the box by friction, it comes away from the wall.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from affordgrasp.errors import InputError
from affordgrasp.geometry import BoxSpec
from affordgrasp.perception import Segmentation


@dataclass(frozen=True)
class PullAffordance:
    """Press the open palm on an object's top at ``contact`` and drag it along ``direction``.

    Attributes:
        contact: (3,) where the palm's centre meets the object's top, robot frame, m.
        direction: (3,) unit horizontal direction of the drag, robot frame (away from the wall).
        distance: How far to drag, m.
        segment: Label of the segment it came from.
        wall_distance: The segment's distance from the wall it is pulled away from, m.
    """

    contact: NDArray[np.float64]
    direction: NDArray[np.float64]
    distance: float
    segment: int
    wall_distance: float

    def to_dict(self) -> dict[str, object]:
        return {
            "contact": [round(float(v), 6) for v in self.contact],
            "direction": [round(float(v), 6) for v in self.direction],
            "distance": round(self.distance, 6),
            "segment": self.segment,
            "wall_distance": round(self.wall_distance, 6),
        }


@dataclass(frozen=True, kw_only=True)
class PullConfig:
    """When and how objects are pulled away from walls.

    Attributes:
        near_wall: Segments closer than this to a side wall get a pull, m.
        half_width: Half the width of the hand and the last wrist link behind it (13.4 cm
            wide on ARMAR-6), m: lying along the wall, the palm's centre stays this far plus
            ``clearance`` from it.
        clearance: Room between the palm's edge and the wall, m.
        reach: The palm (9 cm wide) needs segment points within this horizontal distance of
            its centre (it must press on the object, not beside it), m.
        target_wall_distance: The drag leaves the segment this far from the wall, m.
        min_distance: Shortest drag, m.
        min_points: Smallest segment that gets a pull.
    """

    near_wall: float = 0.07
    half_width: float = 0.07
    clearance: float = 0.015
    reach: float = 0.03
    target_wall_distance: float = 0.15
    min_distance: float = 0.05
    min_points: int = 30

    def __post_init__(self) -> None:
        for name in ("near_wall", "half_width", "reach", "target_wall_distance"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise InputError(f"PullConfig.{name} must be a positive distance in m, got {v!r}")
        if not (np.isfinite(self.clearance) and self.clearance >= 0) or self.min_distance < 0:
            raise InputError("PullConfig.clearance and min_distance must be >= 0 m")
        if self.min_points < 1:
            raise InputError(f"PullConfig.min_points must be >= 1, got {self.min_points}")


def pull_affordances(
    segmentation: Segmentation, box: BoxSpec, *, config: PullConfig | None = None
) -> list[PullAffordance]:
    """One pull per segment lying within ``near_wall`` of a side wall of ``box``, nearest the
    wall first.

    The palm presses where the segment's points are, as near the wall as the palm fits; the drag
    goes along the wall's inward normal until the segment would be ``target_wall_distance`` away.

    Args:
        segmentation: Robot-frame cloud and labels of one frame (step I).
        box: The box the objects lie in.
        config: Thresholds; defaults to ``PullConfig()``.
    """
    cfg = PullConfig() if config is None else config
    points = segmentation.cloud.points.astype(np.float64)
    half = np.asarray(box.size[:2]) / 2
    R = box.R_robot_box()
    out: list[PullAffordance] = []
    for label, idx in enumerate(segmentation.segment_indices()):
        if len(idx) < cfg.min_points:
            continue
        p = points[idx]
        local = box.to_box_frame(p)
        # Distance of the segment to each side wall: x-, x+, y-, y+ (box frame).
        gaps = np.array(
            [
                local[:, 0].min() + half[0],
                half[0] - local[:, 0].max(),
                local[:, 1].min() + half[1],
                half[1] - local[:, 1].max(),
            ]
        )
        wall = int(np.argmin(gaps))
        gap = float(gaps[wall])
        if gap >= cfg.near_wall:
            continue
        axis, sign = divmod(wall, 2)  # sign 0: the wall at -half, pull towards +
        inward = np.zeros(2)
        inward[axis] = 1.0 if sign == 0 else -1.0
        # Along the wall: the segment's middle; across: the object's centre, or further in so
        # that the palm clears the wall.
        xy = np.median(local[:, :2], axis=0)
        wall_coord = -half[axis] if sign == 0 else half[axis]
        least_in = cfg.half_width + cfg.clearance
        if (xy[axis] - wall_coord) * inward[axis] < least_in:
            xy[axis] = wall_coord + inward[axis] * least_in
        near = np.hypot(local[:, 0] - xy[0], local[:, 1] - xy[1]) <= cfg.reach
        if not near.any():
            continue  # the object is too narrow for the palm beside the wall
        top = float(local[near, 2].max())
        contact = np.asarray(box.center) + R @ np.array([xy[0], xy[1], top])
        direction = R @ np.array([inward[0], inward[1], 0.0])
        distance = max(cfg.min_distance, cfg.target_wall_distance - gap)
        out.append(PullAffordance(contact, direction, float(distance), label, gap))
    out.sort(key=lambda a: a.wall_distance)
    return out
