from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from affordgrasp.affordances import ExtractorConfig, GraspAffordance, pca
from affordgrasp.errors import InputError
from affordgrasp.geometry import BoxSpec
from affordgrasp.perception import Segmentation
from affordgrasp.selection._memory import FailureMemory, nearest_failure_distance

FLAT_PART = "flat part"  # how the reasons for skipping a flat part beyond the hand begin
_WHOLE = ExtractorConfig()


@dataclass
class SelectionContext:
    """What a policy may use: what the robot sees and remembers, never simulator ground truth.

    Attributes:
        box: The source box's inner volume.
        memory: Failed grasps of this episode.
        segmentation: The latest segmented cloud (robot frame), if any.
    """

    box: BoxSpec
    memory: FailureMemory = field(default_factory=FailureMemory)
    segmentation: Segmentation | None = None


def is_executable(a: GraspAffordance) -> bool:
    """True unless the feasibility labels say unreachable or colliding (unlabelled counts as ok)."""
    return a.labels is None or a.labels.feasible


class SelectionPolicy(Protocol):
    """Step V: choose the next affordance to execute, or None when none is acceptable.

    A policy may also offer ``rank(affordances, context)``: the candidates in its order of
    preference regardless of their feasibility labels, ``select`` taking the first executable
    one. The episode then labels lazily, in that order, until one is executable.
    """

    @property
    def name(self) -> str: ...

    def select(
        self, affordances: Sequence[GraspAffordance], context: SelectionContext
    ) -> GraspAffordance | None: ...


_POLICIES: dict[str, Callable[[], SelectionPolicy]] = {}


def register_policy(name: str, factory: Callable[[], SelectionPolicy]) -> None:
    """Make a policy selectable by name (``affordgrasp run --policy NAME``)."""
    if name in _POLICIES:
        raise InputError(f"a selection policy named {name!r} is already registered")
    _POLICIES[name] = factory


def policy_names() -> list[str]:
    return sorted(_POLICIES)


def get_policy(name: str) -> SelectionPolicy:
    """A new instance of the policy registered as ``name``."""
    try:
        return _POLICIES[name]()
    except KeyError:
        raise InputError(
            f"unknown selection policy {name!r}; choose one of {', '.join(policy_names())}"
        ) from None


@dataclass(frozen=True, kw_only=True)
class HighestFirst:
    """The paper's heuristic (Sec. IV-C): the highest affordance, skipping any closer than
    ``failure_radius`` to one of the last three failed grasps.

    Attributes:
        failure_radius: Skip radius around recent failures, m.
        recent_failures: How many recent failures to compare with (the paper: 3).
    """

    name: str = "highest"
    failure_radius: float = 0.05
    recent_failures: int = 3

    def skipped(
        self, affordances: Sequence[GraspAffordance], context: SelectionContext
    ) -> list[tuple[GraspAffordance, str]]:
        """The affordances :meth:`rank` leaves out, each with why."""
        return [
            (a, "at one of the last failed spots")
            for a in affordances
            if context.memory.distance_to_recent(a.position, self.recent_failures)
            < self.failure_radius
        ]

    def rank(
        self, affordances: Sequence[GraspAffordance], context: SelectionContext
    ) -> list[GraspAffordance]:
        """Highest first, those near the recent failures left out (labels not consulted)."""
        out = {id(a) for a, _ in self.skipped(affordances, context)}
        ok = [a for a in affordances if id(a) not in out]
        return sorted(ok, key=lambda a: -float(a.position[2]))

    def select(
        self, affordances: Sequence[GraspAffordance], context: SelectionContext
    ) -> GraspAffordance | None:
        return next((a for a in self.rank(affordances, context) if is_executable(a)), None)


def _length_pair(value: Sequence[float], name: str) -> tuple[float, float]:
    """``value`` as a (width > 0, height >= 0) pair in m, or an error naming ``name``."""
    try:
        w, h = (float(v) for v in value)
    except (TypeError, ValueError):
        w = h = float("nan")
    if not (np.isfinite(w) and np.isfinite(h) and w > 0 and h >= 0):
        raise InputError(
            f"ClearanceAware.{name} needs (width > 0, height >= 0) pairs in m, got {value!r}"
        )
    return w, h


@dataclass(frozen=True, kw_only=True)
class ClearanceAware:
    """Ours: rank by how free the hand's path is, as the point cloud shows it.

    Each executable affordance gets a cost from what a top-down grasp would meet: points inside
    the volume the two fingers sweep down to the grasp (other objects or walls in the way),
    points above the grasp centre that belong to other segments (the object lies under something),
    too little distance to the box walls for the fingers, nearness to any past failure, and
    past failures on the same object (the segment seen where a grasp failed): an object that
    has resisted twice waits until the others have been tried. Height is only a tie-breaker,
    so a high but blocked object is not chosen first. Grasps are skipped outright when too
    flat for the fingers, at a recent failed spot that has not changed, or, on an object that
    has resisted once, where the open fingertips would come down on it (``landing_points``).

    Attributes:
        finger_thickness: Finger width across the closing direction and depth along it, m.
        finger_length: How far above the grasp centre the swept finger volume reaches, m.
        landing_depth: How far below the grasp centre the open fingertips go before the hand
            closes (the approach runs past the centre until the wrist feels contact), m.
        max_landing_points: Once a grasp has failed on an object, its grasps with at least
            this many seen points where the open fingertips come down (beside the grasp, from
            its centre to ``landing_depth`` below) are skipped: the object widens under its
            top (a bracket lying as a tent), the fingertips land on it and the hand closes on
            nothing. Not from the first try: some first tries hold (docs/results.md).
        failure_radius: Radius around past failures that is avoided, m.
        object_radius: A failure counts against the segments seen within this distance of it, m.
        object_failure_cost: Cost of each past failure on the same object after its first
            (one failure may be the spot's fault, which ``failure_radius`` handles).
        recent_failures: Affordances within ``failure_radius`` of one of this many latest
            failures are skipped outright, as the paper's heuristic does, while the scene there
            has not changed (the same grasp would fail again); once the camera sees the spot
            changed (the failed grasp moved the object), its nearness only costs.
        min_grasp_height: Grasps whose centre is lower than this above the box floor are
            skipped, m: the fingers (2 cm thick) cannot close under so flat an object (a
            plate or a bracket's leg lying flat). Grasps that close around a whole object are
            the exception (``wide_grasps``).
        wide_grasps: (width, height) pairs, m: a grasp at least this wide (the fingers on
            one side of the object, the thumb on the other) may go down to this height: a
            plate 11 mm thick or more, closed across its whole width (the floating hand holds
            a 15 mm plate so, and not an 8 mm one).
        narrow_grasps: (width, height), m: a grasp narrower than this (a thin wall or leg
            between the fingers) needs to be this high: on a bracket's standing leg 2-3 cm
            tall the thumb sweeps over its top. The ``thorough`` policy lowers both rules to
            1 cm.
        min_part_height: A segment whose seen surface lies lower than this over the floor
            (the median height of its points: a flat part shows only its top) is a flat part
            too thin for the hand: nothing gets under a rigid plate thinner than about 1 cm
            lying on a floor, so its grasps are skipped and the part is reported as left for
            that reason, m.
        flat_height: A segment all of whose seen surface lies lower than this over the floor
            (the 95th percentile of its points' heights) is flat, m.
        max_whole_width: A flat segment wider than this across in every horizontal direction
            (its narrower extent, 2nd to 98th percentile, in the horizontal plane) is a flat
            part wider than the hand opens: the hand cannot close around all of it, and a
            flat part's edge alone is not held however thick the part is (the floating hand's
            trials are in docs/results.md). Its grasps are skipped and it is reported as left
            for that reason, m. The default is the extractors' widest whole-object grasp
            (``max_opening`` less ``clearance``).
        off_centre_cost: Cost of a grasp at an end of its object rather than in the middle,
            scaled by :meth:`off_centre` (0 in the middle, 1 at an end): held off its middle, a
            long object's weight turns it about the closing axis and out of the fingers (the
            floating hand's trials are in docs/results.md).
        low_off_centre_cost: ``off_centre_cost`` for a grasp whose centre is lower than
            ``low_height`` over the floor: the hand closes above it with only the fingertips
            and the thumb tip on the object, which a lever turns out of them (traced misses in
            docs/results.md).
        low_height: Below this over the floor a grasp closes with the TCP this high
            (``ExecutorConfig.close_height``), m.
        max_object_failures: Grasps on an object that has resisted this many are skipped
            ("resisted N grasps"): what failed three times from different spots is beyond this
            hand, and more tries only add failures.

    What each rule did in campaigns, on its tuning seeds and on held-out ones, is in
    docs/results.md.
    """

    name: str = "clearance"
    finger_thickness: float = 0.025
    finger_length: float = 0.10
    landing_depth: float = 0.02
    max_landing_points: int = 10
    failure_radius: float = 0.05
    object_radius: float = 0.03
    object_failure_cost: float = 3.0
    recent_failures: int = 3
    min_grasp_height: float = 0.022
    wide_grasps: tuple[tuple[float, float], ...] = ((0.085, 0.007),)
    narrow_grasps: tuple[float, float] = (0.025, 0.026)
    min_part_height: float = 0.010
    flat_height: float = 0.022
    max_whole_width: float = _WHOLE.max_opening - _WHOLE.clearance
    off_centre_cost: float = 2.0
    low_off_centre_cost: float = 6.0
    low_height: float = 0.04
    max_object_failures: int = 3

    def __post_init__(self) -> None:
        wide = tuple(_length_pair(p, "wide_grasps") for p in self.wide_grasps)
        object.__setattr__(self, "wide_grasps", wide)
        object.__setattr__(self, "narrow_grasps", _length_pair(self.narrow_grasps, "narrow_grasps"))
        if isinstance(self.max_object_failures, bool) or not (
            isinstance(self.max_object_failures, int) and self.max_object_failures >= 1
        ):
            raise InputError(
                "ClearanceAware.max_object_failures must be an integer >= 1, "
                f"got {self.max_object_failures!r}"
            )
        costs = ("off_centre_cost", "low_off_centre_cost")
        lengths = (
            "min_grasp_height",
            "min_part_height",
            "flat_height",
            "max_whole_width",
        )
        for name in (*lengths, "low_height", *costs):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                unit = "" if name in costs else " m"
                raise InputError(f"ClearanceAware.{name} must be >= 0{unit}, got {value!r}")

    def high_enough(self, a: GraspAffordance, floor_z: float) -> bool:
        """The grasp is not too low for the hand to close (``min_grasp_height``,
        ``wide_grasps``, ``narrow_grasps``)."""
        h = float(a.position[2]) - floor_z
        narrow_width, narrow_height = self.narrow_grasps
        need = self.min_grasp_height
        if a.width < narrow_width:
            need = max(need, narrow_height)
        if h >= need:
            return True
        return any((a.width >= w or a.whole) and h >= low for w, low in self.wide_grasps)

    def failed_segments(self, context: SelectionContext, tree: cKDTree | None) -> list[set[int]]:
        """For each past failure, the labels of the segments seen near it now, and of its
        object as the memory followed it (``FailureMemory.follow``): an object a failed grasp
        pushed away from the spot still counts as the one that resisted."""
        seg = context.segmentation
        if seg is None or tree is None:
            return []
        out = []
        for f in context.memory.failures:
            idx = tree.query_ball_point(f.position, r=self.object_radius)
            near = {int(v) for v in seg.labels[np.asarray(idx, dtype=np.intp)]} - {-1}
            out.append(near | set(f.object_segments))
        return out

    def opened(self, a: GraspAffordance) -> float:
        """Distance along the closing direction from the grasp centre to the middle of each
        open finger, m: half the grasp's width, 2 cm of clearance and ``finger_thickness``."""
        return a.width / 2 + 0.02 + self.finger_thickness

    def landing_points(self, a: GraspAffordance, points: NDArray[np.float32], tree: cKDTree) -> int:
        """Seen points where the open fingertips come down beside ``a``: boxes at the open
        fingers' distance along ±closing, from the grasp centre to ``landing_depth`` below it
        along the approach."""
        opened = self.opened(a)
        R = a.T_robot_grasp.rotation()
        half = 0.5 * self.landing_depth
        n = 0
        for sgn in (-1.0, 1.0):
            centre = a.position + sgn * opened * R[:, 0] + half * R[:, 2]
            radius = float(np.hypot(half, self.finger_thickness)) + 0.01
            idx = tree.query_ball_point(centre, r=radius)
            if idx:
                local = (points[idx] - centre) @ R
                n += int(
                    (
                        (np.abs(local[:, 0]) < self.finger_thickness / 2)
                        & (np.abs(local[:, 1]) < self.finger_thickness)
                        & (np.abs(local[:, 2]) < half)
                    ).sum()
                )
        return n

    def off_centre(self, a: GraspAffordance, seg: Segmentation) -> float:
        """Where ``a`` sits along its object, seen along the palm (the grasp's y axis): 0 in
        the middle, 1 at an end, 0 for objects shorter than 6 cm (no lever to speak of).

        The object is the grasp's Euclidean cluster (``Segmentation.clusters``; its segments
        without them), as far as it lies across the hand's span: region growing may split one
        object into several segments along its length (a bracket's standing leg in two)."""
        labels = seg.labels
        own = np.isin(labels, a.segments)
        if seg.clusters is not None and own.any():
            mine = seg.clusters[own]
            mine = mine[mine >= 0]
            if len(mine):
                own = seg.clusters == int(np.bincount(mine).argmax())
        if int(own.sum()) < 10:
            return 0.0
        local = (seg.cloud.points[own] - a.position) @ a.T_robot_grasp.rotation()
        along = local[np.abs(local[:, 0]) < a.width / 2 + 0.02, 1]
        if len(along) < 10:
            return 0.0
        lo, hi = float(along.min()), float(along.max())
        half = (hi - lo) / 2
        return 0.0 if half < 0.03 else min(1.0, abs(lo + hi) / 2 / half)

    def cost(
        self,
        a: GraspAffordance,
        context: SelectionContext,
        tree: cKDTree | None,
        failed_segments: Sequence[set[int]] = (),
    ) -> float:
        """Lower is better; dimensionless. ``failed_segments`` is :meth:`failed_segments`."""
        on_object = sum(not s.isdisjoint(a.segments) for s in failed_segments)
        c = self.object_failure_cost * max(0, on_object - 1)
        seg = context.segmentation
        # Walls: the opened fingers need width/2 + thickness of room on both sides.
        opened = self.opened(a)
        R = a.T_robot_grasp.rotation()
        tips = a.position + np.outer([-opened, opened], R[:, 0])
        wall = float(np.min(context.box.wall_distance(tips)))
        c += 4.0 * max(0.0, 0.01 - wall) / 0.01
        if seg is not None and tree is not None and len(seg.cloud):
            pts = seg.cloud.points
            # Finger volumes: boxes beside the grasp along ±closing, from the grasp centre up.
            hits = 0
            for sgn in (-1.0, 1.0):
                centre = a.position + sgn * opened * R[:, 0] - 0.5 * self.finger_length * R[:, 2]
                idx = tree.query_ball_point(centre, r=0.5 * self.finger_length + 0.01)
                if idx:
                    local = (pts[idx] - centre) @ R
                    inside = (
                        (np.abs(local[:, 0]) < self.finger_thickness / 2)
                        & (np.abs(local[:, 1]) < self.finger_thickness)
                        & (np.abs(local[:, 2]) < 0.5 * self.finger_length - 0.005)
                    )
                    hits += int(inside.sum())
            c += min(hits, 60) / 20.0
            # Covered: other segments' points above the centre within the hand's footprint.
            idx = tree.query_ball_point(a.position, r=max(0.04, a.width / 2 + 0.01))
            if idx:
                idx_arr = np.asarray(idx)
                other = ~np.isin(seg.labels[idx_arr], a.segments)
                above = pts[idx_arr, 2] > a.position[2] + 0.01
                c += min(int((other & above).sum()), 40) / 10.0
        # Failures: avoid every failed spot of the episode, the recent ones most.
        for k, f in enumerate(reversed(context.memory.failures)):
            d = float(np.linalg.norm(f.position - a.position))
            if d < self.failure_radius:
                c += 3.0 if k < 3 else 1.0
        if seg is not None and len(seg.cloud):
            low = float(a.position[2]) - context.box.floor_z < self.low_height
            c += (self.low_off_centre_cost if low else self.off_centre_cost) * self.off_centre(
                a, seg
            )
        c -= 0.5 * float(a.score)
        c -= 2.0 * float(a.position[2] - context.box.floor_z)  # tie-break: higher is better
        return c

    def flat_parts(self, context: SelectionContext) -> dict[int, str]:
        """The seen segments that are flat parts beyond this hand, each with why (a text that
        starts with :data:`FLAT_PART`): too thin (``min_part_height``), or flat and wider than
        the hand opens (``flat_height``, ``max_whole_width``)."""
        seg = context.segmentation
        if seg is None or not len(seg.cloud):
            return {}
        out = {}
        for k, idx in enumerate(seg.segment_indices()):
            if len(idx) < 3:
                continue
            pts = seg.cloud.points[idx]
            z = pts[:, 2] - context.box.floor_z
            middle, top = float(np.median(z)), float(np.percentile(z, 95))
            if middle < self.min_part_height:
                out[k] = f"{FLAT_PART} too thin for the hand (seen {middle * 1000:.0f} mm up)"
            elif top < self.flat_height:
                # Its extent across its principal axis in the horizontal plane (2nd to 98th
                # percentile): the narrower way the hand could close around it.
                level = np.column_stack([pts[:, :2], np.zeros(len(pts))])
                axes = pca(level)
                lo, hi = np.percentile((level - axes.mean) @ axes.axes[:, 1], [2, 98])
                across = float(hi - lo)
                if across > self.max_whole_width:
                    out[k] = (
                        f"{FLAT_PART} wider than the hand opens ({across * 100:.0f} cm across, "
                        f"seen {top * 1000:.0f} mm up)"
                    )
        return out

    def skipped(
        self,
        affordances: Sequence[GraspAffordance],
        context: SelectionContext,
        tree: cKDTree | None = None,
        failed: Sequence[set[int]] | None = None,
    ) -> list[tuple[GraspAffordance, str]]:
        """The affordances :meth:`rank` leaves out, each with why: a flat part too thin
        for the hand or wider than it opens (:meth:`flat_parts`), a recent failed spot
        unchanged since, too low for the fingers, an object that has resisted
        ``max_object_failures`` grasps, or the open fingertips landing on an object that has
        resisted before."""
        seen = None if context.segmentation is None else context.segmentation.cloud.points
        blocking = context.memory.recent(self.recent_failures, unchanged_in=seen)  # once a look
        flat = self.flat_parts(context)
        why: list[str | None] = []
        for a in affordances:
            beyond = [flat.get(k) for k in a.segments]
            if beyond and all(beyond):  # every part of the grasp is a flat part beyond the hand
                why.append(beyond[0])
            elif nearest_failure_distance(a.position, blocking) < self.failure_radius:
                why.append("at a recent failed spot that has not changed")
            elif not self.high_enough(a, context.box.floor_z):
                why.append("too low for the fingers to close")
            else:
                why.append(None)
        seg = context.segmentation
        if seg is not None and len(seg.cloud) and None in why:
            tree = cKDTree(seg.cloud.points) if tree is None else tree
            failed = self.failed_segments(context, tree) if failed is None else failed
            for k, a in enumerate(affordances):
                if why[k] is not None or all(f.isdisjoint(a.segments) for f in failed):
                    continue
                resisted = sum(not f.isdisjoint(a.segments) for f in failed)
                if resisted >= self.max_object_failures:
                    why[k] = f"the object resisted {resisted} grasps"
                elif self.landing_points(a, seg.cloud.points, tree) >= self.max_landing_points:
                    why[k] = "the open fingertips land on an object that resisted before"
        return [(a, w) for a, w in zip(affordances, why, strict=True) if w is not None]

    def rank(
        self, affordances: Sequence[GraspAffordance], context: SelectionContext
    ) -> list[GraspAffordance]:
        """Lowest cost first; what :meth:`skipped` names left out (labels not consulted)."""
        seg = context.segmentation
        tree = cKDTree(seg.cloud.points) if seg is not None and len(seg.cloud) else None
        failed = self.failed_segments(context, tree)
        out = {id(a) for a, _ in self.skipped(affordances, context, tree, failed)}
        ok = [a for a in affordances if id(a) not in out]
        return sorted(ok, key=lambda a: self.cost(a, context, tree, failed))

    def select(
        self, affordances: Sequence[GraspAffordance], context: SelectionContext
    ) -> GraspAffordance | None:
        return next((a for a in self.rank(affordances, context) if is_executable(a)), None)


def thorough() -> ClearanceAware:
    """``clearance`` that also takes the low grasps it skips: down to 1 cm over the floor, and
    thin walls from 1 cm up (``min_grasp_height`` and ``narrow_grasps``). Since low grasps close
    with the TCP 4 cm up (``ExecutorConfig.close_height``) their fingers sweep the floor, and
    brackets, cable canals and thick plates lying flat are held. It clears more objects and
    fails more grasps than ``clearance`` (docs/results.md)."""
    return ClearanceAware(name="thorough", min_grasp_height=0.01, narrow_grasps=(0.025, 0.01))


register_policy("highest", HighestFirst)
register_policy("clearance", ClearanceAware)
register_policy("thorough", thorough)


def only_flat_parts(
    affordances: Sequence[GraspAffordance],
    skipped: Sequence[tuple[GraspAffordance, str]],
    segmentation: Segmentation | None,
    min_points: int,
) -> bool:
    """Whether what the robot sees is only flat parts beyond its hand: there is at least one
    affordance, the policy skipped every one as a flat part (its reason starts with
    ``FLAT_PART``), and no segment of ``min_points`` points or more is without an affordance
    (an object the extractors found no grasp on is not known to be flat)."""
    if segmentation is None or not affordances:
        return False
    flat = {id(a) for a, why in skipped if why.startswith(FLAT_PART)}
    if any(id(a) not in flat for a in affordances):
        return False
    grasped = {int(k) for a in affordances for k in a.segments}
    sizes = [len(idx) for idx in segmentation.segment_indices()]
    return all(k in grasped for k, n in enumerate(sizes) if n >= min_points)
