"""Feasibility labels: which arm can take a grasp affordance, from the robot's self-model alone.

A grasp is *reachable* with an arm when IK succeeds, within joint limits, for the grasp pose and
for its pre-pose (the grasp lifted by a fixed offset along the robot's z axis, same
orientation); it is *collision-free* when at both solutions the arm touches neither the robot's
body, the other arm, nor the known boxes and tables (``ArmKinematics.collisions``).

The hand's TCP may take a grasp in more than one way: closing has no sign, so the grasp turned
180° about its approach axis is the same grasp; and a power grasp wraps around the palm's width
axis (the TCP's y, a held cylinder's axis), so small turns about it keep the grasp. Both are
tried (in the order of ``DEFAULT_TILTS_DEG``, -15° first), because ARMAR-6's hand and last
wrist link lie flat, ~40 cm long, at the height of a top-down grasp: deep in a box many poses
only fit turned or tilted, and a slightly turned hand holds low objects better. For a grasp
less than ``LEVEL_BELOW`` over a box's floor the tilts are measured from level, not from the
extracted approach (``grasp_variants(level=True)``).

Objects are not in the self-model, but the head camera sees them: with ``SeenObstacles`` (the
segmented cloud of the box) a grasp is also not collision-free when the hand, moving down from
the safe height above the box to the grasp, would sweep through seen points of other objects.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from affordgrasp.affordances import FeasibilityLabels, GraspAffordance
from affordgrasp.errors import InputError
from affordgrasp.execution._kinematics import ARMS, R_FLIP_Z, ArmKinematics
from affordgrasp.execution._placing import SAFE_HEIGHT, can_place
from affordgrasp.execution._seen import SeenObstacles
from affordgrasp.geometry import SE3, BoxSpec
from affordgrasp.robot import Arm

# Turns about the TCP's y axis tried in this order, degrees. -15° first: a hand turned so, its
# fingertips and thumb tip meet low, and low objects are held where the hand as extracted (0°)
# pushes them away; negative turns also lift ARMAR-6's forearm off the box floor. The floating
# hand's trials and the campaigns behind the order are in docs/results.md.
DEFAULT_TILTS_DEG: tuple[float, ...] = (-15.0, 0.0, -30.0, 15.0, 30.0)

# Rolls about the TCP's x axis (the closing direction) tried, degrees, after every tilt of the
# unrolled hand has failed, each at the first tilt: the palm leans, its thumb side down, so the
# wrist rises away from a wall the hand closes along. A positive roll lowers the thumb on
# either hand (``thumb_down_roll``); the other sense, thumb side up, holds little
# (docs/results.md).
DEFAULT_ROLLS_DEG: tuple[float, ...] = (45.0, 50.0, 40.0)

# Choosing between two feasible arms: the one on the object's side unless the other's joints
# move this much less, rad.
SIDE_PREFERENCE_RAD = 1.0

# Steps of ``straight_up``, m: the executor's own lifts and retreats step 1 cm at a time.
UP_STEP = 0.01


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

    @property
    def feasible(self) -> bool:
        return self.reachable and self.collision_free


def prepose_of(T_robot_tcp: SE3, offset: float) -> SE3:
    """The pre-pose above a grasp: ``offset`` m along the robot's +z, same orientation."""
    return SE3.from_rotation_and_translation(
        T_robot_tcp.rotation(), T_robot_tcp.translation + np.array([0.0, 0.0, offset])
    )


def turn_about_y(deg: float) -> NDArray[np.float64]:
    """Rotation by ``deg`` degrees about y: post-multiplied, a turn about the TCP's y (the
    palm's width axis)."""
    a = np.deg2rad(deg)
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def level_tilt_deg(R_robot_tcp: NDArray[np.float64]) -> float | None:
    """How far the TCP is turned about its y axis from level, degrees: the angle of its
    closing axis (x) below the horizontal, in the sense of ``grasp_variants``' tilts (a
    top-down TCP tilted by ``t`` has ``t``). None when the y axis is too steep for it to mean
    anything (more than 60° from horizontal)."""
    x_z, z_z = float(R_robot_tcp[2, 0]), float(R_robot_tcp[2, 2])
    if np.hypot(x_z, z_z) < 0.5:
        return None
    return float(np.degrees(np.arctan2(x_z, -z_z)))


def _turn_about_x(deg: float) -> NDArray[np.float64]:
    a = np.deg2rad(deg)
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def thumb_down_roll(kinematics: ArmKinematics, arm: Arm, roll_deg: float) -> float:
    """The turn about the TCP's x axis, degrees, that lowers ``arm``'s thumb side by
    ``roll_deg``: the thumb sits on one side of the palm's width axis (y), mirrored on the
    left hand, so the same lean has opposite signs on the two hands."""
    thumb = [g for g in kinematics.rigid_hand_geoms(arm) if "thumb" in g.name]
    y = float(np.mean([g.T_tcp_geom.translation[1] for g in thumb])) if thumb else 0.0
    # A point at (y, z) of the TCP frame turned by a about x goes to z' = y sin a + z cos a:
    # lowering it (z, the approach, points down) takes a with the sign of y.
    return float(roll_deg) if y >= 0 else -float(roll_deg)


def grasp_variants(
    T_robot_grasp: SE3, tilts_deg: Sequence[float] = DEFAULT_TILTS_DEG, *, level: bool = False
) -> list[tuple[SE3, bool, float]]:
    """(TCP pose, flipped, tilt in degrees) ways to take a grasp, in order of preference.

    With ``level``, each tilt is measured from level (the robot's horizontal) instead of from
    the affordance's own pose: the affordance is first turned about its y axis until its
    closing axis is horizontal. For a grasp low over a floor what the fingers meet depends on
    how the hand stands to the floor, not to the object's seen normals (which lean the
    extracted approach by up to ``ExtractorConfig.max_tilt_deg``)."""
    R = T_robot_grasp.rotation()
    p = T_robot_grasp.translation
    out = []
    for tilt in tilts_deg:
        for flipped in (False, True):
            R_f = R @ (R_FLIP_Z if flipped else np.eye(3))
            turn = float(tilt)
            own = level_tilt_deg(R_f) if level else None
            if own is not None:
                turn = float(tilt) - own
            R_tcp = R_f @ turn_about_y(turn)
            out.append((SE3.from_rotation_and_translation(R_tcp, p), flipped, float(tilt)))
    return out


# Grasps whose centre is lower than this above a known box's floor take their tilts from level
# (``grasp_variants(level=True)``), m: so low, what the fingers meet depends on how the hand
# stands to the floor, while higher up grasps held about equally at every tilt
# (docs/results.md).
LEVEL_BELOW = 0.03


def _low_over_floor(kinematics: ArmKinematics, p: NDArray[np.float64]) -> bool:
    """The point ``p`` (3,) lies over a known box's floor, less than ``LEVEL_BELOW`` above it."""
    box = kinematics.box_under(p)
    return box is not None and bool(p[2] - box.floor_z < LEVEL_BELOW)


def sweep_top(kinematics: ArmKinematics, T_pre: SE3) -> float:
    """TCP height from which the hand comes down to the pre-pose: the safe height over the box
    below it, or the pre-pose itself."""
    p = T_pre.translation
    for box in kinematics.boxes.values():
        if box.contains(np.array([[p[0], p[1], box.center[2]]]))[0]:
            return max(p[2], box.top_z + SAFE_HEIGHT)
    return float(p[2])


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
    """
    if not (np.isfinite(prepose_offset) and prepose_offset >= 0):
        raise InputError(f"prepose_offset must be >= 0 m, got {prepose_offset}")
    q_cur = np.asarray(q_current, dtype=np.float64)
    if level is None:
        level = _low_over_floor(kinematics, T_robot_grasp.translation)
    base = [v for v in grasp_variants(T_robot_grasp, tilts_deg, level=level) if flips or not v[1]]
    variants = [(T, flipped, tilt, 0.0) for T, flipped, tilt in base]
    first = [v for v in base if v[2] == base[0][2]] if base else []
    for roll in rolls_deg:
        R_roll = _turn_about_x(thumb_down_roll(kinematics, arm, roll))
        variants += [
            (SE3.from_rotation_and_translation(T.rotation() @ R_roll, T.translation), f, t, roll)
            for T, f, t in first
        ]
    # The hand and last wrist link are rigid in the TCP frame: a pose where they hit a box
    # collides whatever the arm does, and costs no IK to rule out.
    free: list[tuple[SE3, SE3, bool, float, float, float]] = []
    first_hit: str | None = None
    for T_tcp, flipped, tilt, roll in variants:
        T_pre = prepose_of(T_tcp, prepose_offset)
        top_z = sweep_top(kinematics, T_pre)
        swept = kinematics.hand_sweep_collisions(arm, T_tcp, top_z=top_z)
        if swept is not None:
            h, hits = swept
            first_hit = first_hit or f"hand: {hits[0]}, {h * 100:.0f} cm above the grasp"
            continue
        if obstacles is not None:
            seen = obstacles.sweep_hits(
                kinematics,
                arm,
                T_tcp,
                top_z=top_z,
                approach_height=prepose_offset + 0.01,
                own_segment=segment,
            )
            if seen is not None:
                first_hit = first_hit or f"hand: {seen}"
                continue
        free.append((T_tcp, T_pre, flipped, tilt, roll, top_z))
    best: GraspPlan | None = None
    fallback: GraspPlan | None = None
    for T_tcp, T_pre, flipped, tilt, roll, top_z in free:
        if best is not None and (tilt, roll) != (best.tilt_deg, best.roll_deg):
            break  # the first tilt (then roll) with a feasible variant wins
        lift_z = max(T_tcp.translation[2] + lift_height, top_z)
        plan = _plan_variant(
            kinematics, arm, T_tcp, T_pre, flipped, tilt, q_cur, q_other, lift_z, roll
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
    T_tcp, flipped, tilt, _ = variants[0]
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
) -> GraspPlan:
    def plan(
        q_g: NDArray[np.float64],
        q_p: NDArray[np.float64],
        reachable: bool,
        free: bool,
        reason: str | None,
    ) -> GraspPlan:
        return GraspPlan(
            arm, T_tcp, T_pre, q_g, q_p, flipped, tilt, reachable, free, reason, roll_deg=roll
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
        tcp_wxyz_xyz=tuple(p.T_robot_tcp_grasp.wxyz_xyz),
        q_grasp=tuple(p.q_grasp),
        q_prepose=tuple(p.q_prepose),
    )


def tcp_pose_from_labels(affordance: GraspAffordance, arm: Arm) -> SE3 | None:
    """The TCP pose ``label_affordances`` chose for the grasp, if it chose ``arm``."""
    labels = affordance.labels
    return None if labels is None or labels.arm != arm else labels.T_robot_tcp


__all__ = [
    "DEFAULT_ROLLS_DEG",
    "DEFAULT_TILTS_DEG",
    "LEVEL_BELOW",
    "SAFE_HEIGHT",
    "GraspPlan",
    "grasp_variants",
    "label_affordances",
    "level_tilt_deg",
    "plan_grasp",
    "prepose_of",
    "tcp_pose_from_labels",
    "thumb_down_roll",
]
