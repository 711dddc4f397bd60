"""Feasibility labels: which arm can take a grasp affordance, from the robot's self-model alone.

A grasp is *reachable* with an arm when IK succeeds, within joint limits, for the grasp pose and
for its pre-pose (the grasp lifted by a fixed offset along the robot's z axis, same
orientation); it is *collision-free* when at both solutions the arm touches neither the robot's
body, the other arm, nor the known boxes and tables (``ArmKinematics.collisions``).

The hand's TCP may take a grasp in more than one way (``_variants``: flipped, tilted about the
palm's width axis, rolled about the closing axis, turned about the vertical), because
ARMAR-6's hand and last wrist link lie flat, ~40 cm long, at the height of a top-down grasp:
deep in a box many poses only fit turned or tilted, and a slightly turned hand holds low
objects better. The variants are tried in ``hand_variants``' order.

Objects are not in the self-model, but the head camera sees them: with ``SeenObstacles`` (the
segmented cloud of the box) a grasp is also not collision-free when the hand, moving down from
the safe height above the box to the grasp, would sweep through seen points of other objects.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from affordgrasp.affordances import FeasibilityLabels, GraspAffordance
from affordgrasp.errors import InputError
from affordgrasp.execution._collision import swept_poses
from affordgrasp.execution._kinematics import ARMS, ArmKinematics
from affordgrasp.execution._placing import SAFE_HEIGHT, can_place
from affordgrasp.execution._seen import SeenObstacles
from affordgrasp.execution._variants import (
    DEFAULT_ROLLS_DEG,
    DEFAULT_TILTS_DEG,
    DEFAULT_YAWS_DEG,
    hand_variants,
    low_over_floor,
)
from affordgrasp.geometry import SE3, BoxSpec
from affordgrasp.robot import Arm

# Choosing between two feasible arms: the one on the object's side unless the other's joints
# move this much less, rad.
SIDE_PREFERENCE_RAD = 1.0

# Steps of ``straight_up``, m: the executor's own lifts and retreats step 1 cm at a time.
UP_STEP = 0.01

# Room the open hand keeps from a box wall on its way down when the grasp allows it, m: a
# hand that passes a wall closer than this is shifted away from it (``with_room``).
WALL_ROOM = 0.003
# The largest such shift, m: well inside the 2 cm the open fingers leave on each side.
MAX_SHIFT = 0.008

# A wall's inward normal in its box's frame, by part name (``BoxSpec.wall_parts``).
_INWARD = {
    "wall_front": (-1.0, 0.0),
    "wall_back": (1.0, 0.0),
    "wall_left": (0.0, -1.0),
    "wall_right": (0.0, 1.0),
}


@dataclass(frozen=True)
class GraspPlan:
    """How one arm takes one grasp: the TCP poses and joint positions of grasp and pre-pose.

    Attributes:
        arm: "right" or "left".
        T_robot_tcp_grasp: TCP at the grasp (the affordance's pose, maybe turned or tilted).
        T_robot_tcp_prepose: The same lifted by the pre-pose offset along the robot's z.
        q_grasp: (8,) joint positions at the grasp, rad.
        q_prepose: (8,) joint positions at the pre-pose, rad.
        flipped: Turned 180° about the approach axis.
        tilt_deg: Turned about the TCP's y axis (palm width), degrees.
        reachable: IK succeeded for both poses within joint limits.
        collision_free: Neither solution collides.
        reason: Why it is not feasible, else None.
        roll_deg: Rolled about the TCP's x axis (closing), thumb side down, degrees.
        yaw_deg: Turned about the robot's vertical through the grasp centre, degrees.
        shift: Horizontal shift of the TCP from the asked grasp centre, m (``with_room``).
    """

    arm: Arm
    T_robot_tcp_grasp: SE3
    T_robot_tcp_prepose: SE3
    q_grasp: NDArray[np.float64]
    q_prepose: NDArray[np.float64]
    flipped: bool
    tilt_deg: float
    reachable: bool
    collision_free: bool
    reason: str | None
    roll_deg: float = 0.0
    yaw_deg: float = 0.0
    shift: float = 0.0

    @property
    def feasible(self) -> bool:
        return self.reachable and self.collision_free


def prepose_of(T_robot_tcp: SE3, offset: float) -> SE3:
    """The pre-pose above a grasp: ``offset`` m along the robot's +z, same orientation."""
    return SE3.from_rotation_and_translation(
        T_robot_tcp.rotation(), T_robot_tcp.translation + np.array([0.0, 0.0, offset])
    )


def sweep_top(kinematics: ArmKinematics, T_pre: SE3) -> float:
    """TCP height from which the hand comes down to the pre-pose: the safe height over the box
    below it, or the pre-pose itself."""
    p = T_pre.translation
    for box in kinematics.boxes.values():
        if box.contains(np.array([[p[0], p[1], box.center[2]]]))[0]:
            return max(p[2], box.top_z + SAFE_HEIGHT)
    return float(p[2])


def with_room(
    kinematics: ArmKinematics, arm: Arm, T_tcp: SE3, *, top_z: float, room: float = WALL_ROOM
) -> SE3 | None:
    """``T_tcp`` shifted horizontally away from the box walls that ``arm``'s open hand passes
    nearer than ``room`` m on its way down from ``top_z`` (clear of every wall by ``room``
    after the shift), or None when it has that room already or no shift up to ``MAX_SHIFT``
    gives it.

    The labels count only overlaps, but a hand that grazes a wall on its way down meets it:
    the wrist feels the touch as a collision. Shifting the grasp a few millimetres keeps the
    object well inside the open fingers. Floors and tables are not walls: the guarded
    approach stops on a floor by force."""
    walls = _tight_walls(kinematics, arm, T_tcp, top_z, room)
    if not walls:
        return None
    push = np.zeros(3)
    for inward in {k: v for k, v, _ in walls}.values():
        push += inward
    norm = float(np.linalg.norm(push))
    need = max(room - d for _, _, d in walls)
    if norm < 1e-9 or need > MAX_SHIFT:
        return None
    push /= norm
    for shift in (need + 0.001, min(2.0 * need + 0.001, MAX_SHIFT)):
        T = SE3.from_rotation_and_translation(T_tcp.rotation(), T_tcp.translation + shift * push)
        if not _tight_walls(kinematics, arm, T, top_z, room):
            return T
    return None


def _tight_walls(
    kinematics: ArmKinematics, arm: Arm, T_tcp: SE3, top_z: float, room: float
) -> list[tuple[str, NDArray[np.float64], float]]:
    """(wall, its inward normal in the robot frame, distance) for each box wall the open hand
    comes nearer than ``room`` at the first height on its way down where any does."""
    out = []
    for _, T in swept_poses(T_tcp, top_z=top_z):
        for c in kinematics.hand_collisions(arm, T, clearance=room):
            parts = c.geom2.split("/")
            box = kinematics.boxes.get(parts[1]) if len(parts) == 3 else None
            if box is None or parts[2] not in _INWARD:
                continue  # a floor or a table
            inward = box.R_robot_box() @ np.array([*_INWARD[parts[2]], 0.0])
            out.append((c.geom2, inward, c.distance))
        if out:
            return out
    return out


def plan_grasp(
    kinematics: ArmKinematics,
    T_robot_grasp: SE3,
    arm: Arm,
    *,
    q_current: ArrayLike,
    q_other: ArrayLike | None = None,
    prepose_offset: float = 0.12,
    tilts_deg: Sequence[float] = DEFAULT_TILTS_DEG,
    flips: bool = True,
    obstacles: SeenObstacles | None = None,
    segment: int | tuple[int, ...] = -1,
    lift_height: float = 0.22,
    level: bool | None = None,
    rolls_deg: Sequence[float] = DEFAULT_ROLLS_DEG,
    yaws_deg: Sequence[float] = DEFAULT_YAWS_DEG,
    width: float | None = None,
    room: float = WALL_ROOM,
) -> GraspPlan:
    """The best way for ``arm`` to take the grasp at ``T_robot_grasp`` (see the module doc).

    Variants whose hand (rigid in the TCP frame) would hit a box, or seen points, anywhere on
    its way straight down from the safe height to the grasp are ruled out without IK; the rest
    are tried by tilt in the order of ``tilts_deg``, and among the feasible ones of the first
    tilt that has any, the one whose grasp solution is nearest ``q_current`` wins. When none
    is feasible, the returned plan is the most nearly feasible (reachable but colliding over
    unreachable) with ``reason`` set.

    Args:
        kinematics: The robot's self-model with the known boxes.
        T_robot_grasp: Grasp pose (affordance frame: z approach, x closing), robot frame.
        arm: "right" or "left".
        q_current: (8,) current joint positions of ``arm``, rad (IK seed, preference).
        q_other: (8,) joint positions of the other arm for the collision checks (default home).
        prepose_offset: Height of the pre-pose above the grasp, m.
        tilts_deg: Turns about the TCP's y axis to try, degrees, in order.
        flips: Also try each variant turned 180° about the approach axis.
        obstacles: Seen points the hand must not sweep through on its way down.
        segment: The grasped object's segment label in ``obstacles`` (-1: unknown), or its
            labels (``GraspAffordance.segments``).
        lift_height: How far the executor lifts the object, m: the lifted pose must be
            reachable and clear of the robot too.
        level: Measure the tilts from level (``grasp_variants``); default: when the grasp
            is less than ``LEVEL_BELOW`` above a known box's floor. False for a TCP pose that
            is already turned (a labelled plan taken again).
        rolls_deg: Rolls about the closing axis, thumb side down (``thumb_down_roll``), tried
            at the first tilt once no unrolled variant is feasible; () for none.
        yaws_deg: Turns about the robot's vertical, tried at the first tilt once no tilt or
            roll is feasible, those that fit ``width`` (``yaw_fits``); () for none.
        width: The grasp's width, m (``GraspAffordance.width``); None: unknown.
        room: A variant whose hand passes a wall nearer than this on its way down is tried
            first shifted away from it (``with_room``), then as asked; 0 for none.
    """
    if not (np.isfinite(prepose_offset) and prepose_offset >= 0):
        raise InputError(f"prepose_offset must be >= 0 m, got {prepose_offset}")
    q_cur = np.asarray(q_current, dtype=np.float64)
    if level is None:
        level = low_over_floor(kinematics, T_robot_grasp.translation)
    variants = hand_variants(
        kinematics,
        arm,
        T_robot_grasp,
        tilts_deg=tilts_deg,
        flips=flips,
        level=level,
        rolls_deg=rolls_deg,
        yaws_deg=yaws_deg,
        width=width,
    )
    # The hand and last wrist link are rigid in the TCP frame: a pose where they hit a box
    # collides whatever the arm does, and costs no IK to rule out.
    free: list[tuple[SE3, SE3, bool, float, float, float, float]] = []
    first_hit: str | None = None

    def seen_hit(T_tcp: SE3, top_z: float) -> str | None:
        if obstacles is None:
            return None
        return obstacles.sweep_hits(
            kinematics,
            arm,
            T_tcp,
            top_z=top_z,
            approach_height=prepose_offset + 0.01,
            own_segment=segment,
        )

    for v in variants:
        T_tcp, flipped, tilt, roll, yaw = (
            v.T_robot_tcp,
            v.flipped,
            v.tilt_deg,
            v.roll_deg,
            v.yaw_deg,
        )
        T_pre = prepose_of(T_tcp, prepose_offset)
        top_z = sweep_top(kinematics, T_pre)
        swept = kinematics.hand_sweep_collisions(arm, T_tcp, top_z=top_z)
        if swept is not None:
            h, hits = swept
            first_hit = first_hit or f"hand: {hits[0]}, {h * 100:.0f} cm above the grasp"
            continue
        seen = seen_hit(T_tcp, top_z)
        if seen is not None:
            first_hit = first_hit or f"hand: {seen}"
            continue
        free.append((T_tcp, T_pre, flipped, tilt, roll, yaw, top_z))
    best: GraspPlan | None = None
    fallback: GraspPlan | None = None
    for T_tcp, T_pre, flipped, tilt, roll, yaw, top_z in free:
        if best is not None and (tilt, roll, yaw) != (best.tilt_deg, best.roll_deg, best.yaw_deg):
            break  # the first tilt (then roll, then yaw) with a feasible variant wins
        lift_z = max(T_tcp.translation[2] + lift_height, top_z)
        plan = None
        # A hand that grazes a wall on its way down is tried shifted away from it first,
        # then as asked.
        roomy = with_room(kinematics, arm, T_tcp, top_z=top_z, room=room) if room > 0 else None
        if roomy is not None and seen_hit(roomy, top_z) is None:
            plan = _plan_variant(
                kinematics,
                arm,
                roomy,
                prepose_of(roomy, prepose_offset),
                flipped,
                tilt,
                q_cur,
                q_other,
                lift_z,
                roll,
                yaw,
            )
            plan = replace(
                plan, shift=float(np.linalg.norm((roomy.translation - T_tcp.translation)[:2]))
            )
            if not plan.feasible:
                plan = None
        if plan is None:
            plan = _plan_variant(
                kinematics, arm, T_tcp, T_pre, flipped, tilt, q_cur, q_other, lift_z, roll, yaw
            )
        if plan.feasible:
            if best is None or _joint_distance(plan.q_grasp, q_cur) < _joint_distance(
                best.q_grasp, q_cur
            ):
                best = plan
        elif fallback is None or (plan.reachable and not fallback.reachable):
            fallback = plan
    if best is not None:
        return best
    if fallback is not None and (fallback.reachable or first_hit is None):
        return fallback
    # Every variant's hand hits something: still tell whether the arm could get there at all.
    T_tcp, tilt = variants[0].T_robot_tcp, variants[0].tilt_deg
    T_pre = prepose_of(T_tcp, prepose_offset)
    ik = kinematics.solve_ik(arm, T_tcp, q_seed=q_cur, symmetric=True, restarts=0)
    return GraspPlan(
        arm,
        ik.T_robot_tcp,
        prepose_of(ik.T_robot_tcp, prepose_offset),
        ik.q,
        ik.q,
        ik.flipped,
        tilt,
        ik.success,
        False,
        first_hit if ik.success else f"{ik.reason}; {first_hit}",
    )


def _plan_variant(
    kin: ArmKinematics,
    arm: Arm,
    T_tcp: SE3,
    T_pre: SE3,
    flipped: bool,
    tilt: float,
    q_cur: NDArray[np.float64],
    q_other: ArrayLike | None,
    lift_z: float,
    roll: float = 0.0,
    yaw: float = 0.0,
) -> GraspPlan:
    def plan(
        q_g: NDArray[np.float64],
        q_p: NDArray[np.float64],
        reachable: bool,
        free: bool,
        reason: str | None,
    ) -> GraspPlan:
        return GraspPlan(
            arm,
            T_tcp,
            T_pre,
            q_g,
            q_p,
            flipped,
            tilt,
            reachable,
            free,
            reason,
            roll_deg=roll,
            yaw_deg=yaw,
        )

    ik_g = kin.solve_ik(arm, T_tcp, q_seed=q_cur, avoid_collisions=True, q_other=q_other)
    if not ik_g.success:
        return plan(ik_g.q, ik_g.q, False, False, f"grasp: {ik_g.reason}")
    ik_p = kin.solve_ik(arm, T_pre, q_seed=ik_g.q, avoid_collisions=True, q_other=q_other)
    if not ik_p.success:
        return plan(ik_g.q, ik_p.q, False, False, f"pre-pose: {ik_p.reason}")
    for ik, what in ((ik_g, "grasp"), (ik_p, "pre-pose")):
        if ik.contacts:
            return plan(ik_g.q, ik_p.q, True, False, f"{what}: {ik.contacts[0]}")
    if lift_z > T_pre.translation[2]:
        # The lift goes on straight up above the pre-pose with the hand closed, as the
        # executor lifts: the arm must follow that line and clear the robot itself (the
        # other arm) up there too.
        why, reachable = straight_up(
            kin, arm, T_pre, ik_p.q, lift_z, q_other=q_other, hand_closed=True
        )
        if why is not None:
            return plan(ik_g.q, ik_p.q, reachable, False, f"lift: {why}")
    return plan(ik_g.q, ik_p.q, True, True, None)


def straight_up(
    kin: ArmKinematics,
    arm: Arm,
    T_from: SE3,
    q_from: NDArray[np.float64],
    z_to: float,
    *,
    q_other: ArrayLike | None = None,
    hand_closed: bool = False,
    along: bool = False,
) -> tuple[str | None, bool]:
    """Whether the TCP can go straight up from ``T_from`` (joints ``q_from``) to height
    ``z_to``, m, in ``UP_STEP`` steps as the executor moves (``ArmKinematics.ik_along``):
    clear of the boxes and the robot at the top (``along``: also every third step, as the
    executor checks its paths). (None, True) when it can, else (why not, whether IK got all
    the way)."""
    p = T_from.translation
    n = max(1, int(np.ceil((z_to - p[2]) / UP_STEP)))
    heights = np.linspace(p[2], z_to, n + 1)[1:]
    poses = [SE3.from_rotation_and_translation(T_from.rotation(), [p[0], p[1], z]) for z in heights]
    walk = kin.ik_along(
        arm,
        poses,
        q_from,
        check=lambda k: k == n - 1 or (along and k % 3 == 2),
        q_other=q_other,
        hand_closed=hand_closed,
    )
    if walk.failed is None:
        return None, True
    up = heights[walk.failed] - p[2]
    if walk.problem == "ik":
        return walk.reason, False
    if walk.problem == "jump":
        return f"the arm would jump between IK branches {up:.2f} m up", False
    return f"{walk.contact}, {up:.2f} m up", True


def _joint_distance(a: NDArray[np.float64], b: NDArray[np.float64]) -> float:
    return float(np.linalg.norm(a - b))


def label_affordances(
    affordances: Sequence[GraspAffordance],
    kinematics: ArmKinematics,
    *,
    q_current: Mapping[Arm, ArrayLike],
    prepose_offset: float = 0.12,
    arms: Sequence[Arm] = ARMS,
    tilts_deg: Sequence[float] = DEFAULT_TILTS_DEG,
    obstacles: SeenObstacles | None = None,
    target_box: BoxSpec | None = None,
    lift_height: float = 0.22,
    park_other: bool = True,
    until: Callable[[GraspAffordance], bool] | None = None,
) -> list[GraspAffordance]:
    """Copies of ``affordances`` with ``labels``: whether and how an arm in ``arms`` can take
    each (``FeasibilityLabels``: reachable, collision-free, which arm and why not; for the
    chosen arm how its TCP takes the grasp, see ``grasp_variants``, its pose and its joint
    positions at grasp and pre-pose). Labels an affordance already had are replaced.

    Args:
        affordances: Grasps to label, robot frame.
        kinematics: The robot's self-model with the known boxes.
        q_current: Current (8,) joint positions of each arm in ``arms``, rad; the other arm
            stays where it is for the collision checks.
        prepose_offset: Height of the pre-pose above the grasp, m.
        arms: Arms that may take the grasps.
        tilts_deg: Turns about the TCP's y axis to try (see ``grasp_variants``).
        obstacles: What the camera saw in the box; grasps whose hand would sweep through other
            objects on the way down are not collision-free.
        target_box: When given, an arm that cannot carry objects there (see
            :func:`can_place`) takes no grasp.
        lift_height: The executor's lift, m (``ExecutorConfig.lift_height``).
        park_other: The executor parks the idle arm first (``ExecutorConfig.park_other_arm``):
            check against the idle arm's park pose instead of where it is now.
        until: Label in the given order and stop after the first labelled affordance for
            which this is true (e.g. ``is_executable``, with the affordances in a policy's
            order); the rest are returned unlabelled. None labels all.
    """
    for arm in arms:
        if arm not in q_current:
            raise InputError(f"q_current needs the joint positions of the {arm} arm")
    current = {arm: np.asarray(q, dtype=np.float64) for arm, q in q_current.items()}

    def idle(other: Arm) -> NDArray[np.float64] | None:
        return kinematics.park(other) if park_other else current.get(other)

    cannot_place: dict[Arm, str | None] = {}
    for arm in arms:
        other: Arm = "left" if arm == "right" else "right"
        cannot_place[arm] = (
            None
            if target_box is None
            else can_place(kinematics, arm, target_box, q_current=current[arm], q_other=idle(other))
        )
    out = []
    for a in affordances:
        plans: dict[Arm, GraspPlan] = {}
        for arm in arms:
            other = "left" if arm == "right" else "right"
            why = cannot_place[arm]
            if why is not None:
                plans[arm] = _cannot_place(arm, a.T_robot_grasp, current[arm], prepose_offset, why)
                continue
            plans[arm] = plan_grasp(
                kinematics,
                a.T_robot_grasp,
                arm,
                q_current=current[arm],
                q_other=idle(other),
                prepose_offset=prepose_offset,
                tilts_deg=tilts_deg,
                obstacles=obstacles,
                segment=a.segments,
                lift_height=lift_height,
                width=a.width,
            )
        out.append(a.with_(labels=_labels(a, plans, current)))
        if until is not None and until(out[-1]):
            return out + list(affordances[len(out) :])
    return out


def _cannot_place(
    arm: Arm,
    T_robot_grasp: SE3,
    q_current: NDArray[np.float64],
    prepose_offset: float,
    reason: str,
) -> GraspPlan:
    return GraspPlan(
        arm,
        T_robot_grasp,
        prepose_of(T_robot_grasp, prepose_offset),
        q_current,
        q_current,
        False,
        0.0,
        False,
        False,
        reason,
    )


def _labels(
    a: GraspAffordance, plans: Mapping[Arm, GraspPlan], current: Mapping[Arm, NDArray[np.float64]]
) -> FeasibilityLabels:
    feasible: list[Arm] = [arm for arm, p in plans.items() if p.feasible]
    reachable: list[Arm] = [arm for arm, p in plans.items() if p.reachable]
    pool: list[Arm] = feasible or reachable
    chosen: Arm | None = None
    if pool:
        # The arm on the object's side (y < 0 is the robot's right), unless the other moves
        # clearly less.
        side: Arm = "right" if a.position[1] < 0 else "left"

        def cost(arm: Arm) -> float:
            d = _joint_distance(plans[arm].q_grasp, current[arm])
            return d + (0.0 if arm == side else SIDE_PREFERENCE_RAD)

        best_arm: Arm = min(pool, key=cost)
        chosen = best_arm
    if feasible:
        reason = None
    else:
        reason = "; ".join(f"{arm}: {p.reason}" for arm, p in plans.items()) or "no arm"
    if chosen is None:
        return FeasibilityLabels(False, False, reason=reason)
    p = plans[chosen]
    return FeasibilityLabels(
        reachable=True,
        collision_free=bool(feasible),
        arm=chosen,
        arms=tuple(feasible),
        reason=reason,
        flipped=p.flipped,
        tilt_deg=p.tilt_deg,
        roll_deg=p.roll_deg,
        yaw_deg=p.yaw_deg,
        tcp_wxyz_xyz=tuple(p.T_robot_tcp_grasp.wxyz_xyz),
        q_grasp=tuple(p.q_grasp),
        q_prepose=tuple(p.q_prepose),
    )


def tcp_pose_from_labels(affordance: GraspAffordance, arm: Arm) -> SE3 | None:
    """The TCP pose ``label_affordances`` chose for the grasp, if it chose ``arm``."""
    labels = affordance.labels
    return None if labels is None or labels.arm != arm else labels.T_robot_tcp


__all__ = [
    "MAX_SHIFT",
    "SAFE_HEIGHT",
    "WALL_ROOM",
    "GraspPlan",
    "label_affordances",
    "plan_grasp",
    "prepose_of",
    "tcp_pose_from_labels",
    "with_room",
]
