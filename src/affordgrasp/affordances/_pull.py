"""Pull affordances: drag an object away from a box wall, so that a grasp fits afterwards.

Beyond the paper (its outlook names more affordances such as pushing): ARMAR-6's hand and last
wrist link reach about 30 cm behind the grasp centre, level with it, so an object lying against
a wall of the box often has no grasp whose hand fits. Pressed on from above and dragged towards
the middle of the box by friction, it comes away from the wall. Two tools press:

- ``"palm"``: the open palm, lying flat, its centre far enough from the wall for the hand and
  the wrist beside it; it needs an object that reaches that far out from the wall.
- ``"fingertips"``: the open fingers, pointing at the wall with the wrist raised steeply behind
  them, press on the object's top wherever it is, and rake it in. The hand stays out over the
  box, so this works on objects lying right against a wall, which the palm cannot reach.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from affordgrasp.errors import InputError
from affordgrasp.geometry import BoxSpec
from affordgrasp.perception import Segmentation

PullTool = Literal["palm", "fingertips"]
# In the order tried on one object: on development seeds the fingertips' pulls failed far less
# often than the palm's (docs/results.md).
PULL_TOOLS: tuple[PullTool, ...] = ("fingertips", "palm")


@dataclass(frozen=True)
class PullAffordance:
    """Press the open hand on an object's top at ``contact`` and drag it along ``direction``.

    Attributes:
        contact: (3,) where the tool meets the object's top, robot frame, m: the palm's centre,
            or the line of the four fingertips' middle.
        direction: (3,) unit horizontal direction of the drag, robot frame (away from the wall).
        distance: How far to drag, m.
        segment: Label of the segment it came from.
        wall_distance: The segment's distance from the wall it is pulled away from, m.
        tool: What presses: ``"palm"`` or ``"fingertips"`` (see the module doc).
    """

    contact: NDArray[np.float64]
    direction: NDArray[np.float64]
    distance: float
    segment: int
    wall_distance: float
    tool: PullTool = "palm"

    def __post_init__(self) -> None:
        if self.tool not in PULL_TOOLS:
            raise InputError(f"pull tool must be one of {PULL_TOOLS}, got {self.tool!r}")

    def to_dict(self) -> dict[str, object]:
        return {
            "tool": self.tool,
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
        near_wall: Segments closer than this to a side wall get a pull, m: in ARMAR-6's reach
            map, a grasp closing across a wall is mostly refused within about 20 cm of it
            (the hand and the wrist behind it do not fit).
        half_width: Half the width of the hand and the last wrist link behind it (13.4 cm
            wide on ARMAR-6), m: lying along the wall, the palm's centre stays this far plus
            ``clearance`` from it.
        clearance: Room between the palm's edge and the wall, m.
        reach: The palm (9 cm wide) needs segment points within this horizontal distance of
            its centre (it must press on the object, not beside it), m.
        target_wall_distance: The drag leaves the segment this far from the wall, m.
        min_distance: Shortest drag, m.
        min_points: Smallest segment that gets a pull.
        fingertip_span: The fingertips press on the segment's points within this distance, along
            the wall, of the segment's middle (the four fingers span about 8 cm), m.
        fingertip_band: ... and within this distance below the highest of them: where the
            segment's top is, m.
    """

    near_wall: float = 0.2
    half_width: float = 0.07
    clearance: float = 0.015
    reach: float = 0.03
    target_wall_distance: float = 0.22
    min_distance: float = 0.05
    min_points: int = 30
    fingertip_span: float = 0.04
    fingertip_band: float = 0.01

    def __post_init__(self) -> None:
        for name in (
            "near_wall",
            "half_width",
            "reach",
            "target_wall_distance",
            "fingertip_span",
            "fingertip_band",
        ):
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
    """Pulls for each segment lying within ``near_wall`` of a side wall of ``box``: the palm's
    (when the segment reaches out far enough for it) and the fingertips'; nearest the wall
    first, in the order of ``PULL_TOOLS`` on one segment.

    The drag goes along the wall's inward normal until the segment would be
    ``target_wall_distance`` away. The palm presses where the segment's points are, as near the
    wall as the palm fits. The fingertips press on the segment's top near its middle along the
    wall.

    Args:
        segmentation: Robot-frame cloud and labels of one frame (step I).
        box: The box the objects lie in.
        config: Thresholds; defaults to ``PullConfig()``.
    """
    cfg = PullConfig() if config is None else config
    points = segmentation.cloud.points.astype(np.float64)
    half = np.asarray(box.size[:2]) / 2
    R = box.R_robot_box()
    labels, clusters = segmentation.labels, segmentation.clusters
    raked: set[int] = set()  # clusters that have their fingertip pull
    out: list[PullAffordance] = []
    for label, idx in enumerate(segmentation.segment_indices()):
        if len(idx) < cfg.min_points:
            continue
        local = box.to_box_frame(points[idx])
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
        direction = R @ np.array([inward[0], inward[1], 0.0])
        # (where, top, tool, gap): the palm's and the fingertips' presses on this segment.
        presses: list[tuple[NDArray[np.float64], float, PullTool, float]] = []

        # The palm: along the wall, the segment's middle; across, the object's centre, or
        # further in so that the palm clears the wall.
        xy = np.median(local[:, :2], axis=0)
        wall_coord = -half[axis] if sign == 0 else half[axis]
        least_in = cfg.half_width + cfg.clearance
        if (xy[axis] - wall_coord) * inward[axis] < least_in:
            xy[axis] = wall_coord + inward[axis] * least_in
        near = np.hypot(local[:, 0] - xy[0], local[:, 1] - xy[1]) <= cfg.reach
        if near.any():  # else the object is too narrow for the palm beside the wall
            presses.append((xy, float(local[near, 2].max()), "palm", gap))
        # The fingertips: the top of the object's middle part along the wall. The object is the
        # segment's Euclidean cluster: region growing splits a pipe into its crest and flanks,
        # and the one nearest the wall may be a flank well below the top.
        cluster = _cluster_of(segmentation, idx)
        if cluster is None or cluster not in raked:
            obj = local
            if cluster is not None and clusters is not None:
                raked.add(cluster)
                obj = box.to_box_frame(points[(clusters == cluster) & (labels >= 0)])
            along = 1 - axis
            middle = np.abs(obj[:, along] - np.median(obj[:, along])) <= cfg.fingertip_span
            top = float(obj[middle, 2].max())
            crest = obj[middle & (obj[:, 2] >= top - cfg.fingertip_band)]
            obj_gap = float(np.min((obj[:, axis] - wall_coord) * inward[axis]))
            presses.append((np.median(crest[:, :2], axis=0), top, "fingertips", obj_gap))
        for xy, z, tool, g in presses:
            contact = np.asarray(box.center) + R @ np.array([xy[0], xy[1], z])
            distance = float(max(cfg.min_distance, cfg.target_wall_distance - g))
            out.append(PullAffordance(contact, direction, distance, label, g, tool))
    out.sort(key=lambda a: (a.wall_distance, PULL_TOOLS.index(a.tool)))
    return out


def _cluster_of(segmentation: Segmentation, idx: NDArray[np.int64]) -> int | None:
    """The Euclidean cluster most of a segment's points ``idx`` lie in; None without clusters."""
    if segmentation.clusters is None:
        return None
    c = segmentation.clusters[idx]
    c = c[c >= 0]
    return int(np.bincount(c).argmax()) if len(c) else None
