"""The robot's self-model: forward and inverse kinematics (mink), collisions, feasibility labels."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest

pytest.importorskip("mujoco")
pytest.importorskip("mink")
pytest.importorskip("armar")

from affordgrasp.affordances import FeasibilityLabels, GraspAffordance, grasp_frame
from affordgrasp.errors import InputError
from affordgrasp.execution import (
    ArmKinematics,
    SeenObstacles,
    grasp_variants,
    label_affordances,
)
from affordgrasp.execution._feasibility import (
    MAX_SHIFT,
    WALL_ROOM,
    plan_grasp,
    tcp_pose_from_labels,
    with_room,
)
from affordgrasp.execution._kinematics import R_FLIP_Z, rotation_angle
from affordgrasp.execution._seen import OWN_PALM_HEIGHT
from affordgrasp.execution._variants import DEFAULT_YAWS_DEG, LEVEL_BELOW, level_tilt_deg
from affordgrasp.geometry import SE3, BoxSpec
from affordgrasp.selection import is_executable
from affordgrasp.sim.cell import DEFAULT_SOURCE_BOX, DEFAULT_TARGET_BOX

pytestmark = pytest.mark.sim

# Top-down grasp: approach (TCP z) along robot -z, closing (TCP x) along robot +x.
R_TOP_DOWN = np.diag([1.0, -1.0, -1.0])


def _Rz(deg: float) -> np.ndarray:
    a = np.deg2rad(deg)
    return np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1.0]])


def _top_down(position: tuple[float, float, float], yaw_deg: float) -> SE3:
    return SE3.from_rotation_and_translation(_Rz(yaw_deg) @ R_TOP_DOWN, position)


@pytest.fixture(scope="module")
def kin() -> ArmKinematics:
    return ArmKinematics({"source_box": DEFAULT_SOURCE_BOX, "target_box": DEFAULT_TARGET_BOX})


# Poses 10-20 cm above the source box's rim, fingers across the box (yaw 90°) or diagonal,
# each with the arm on its side.
ABOVE_BOX = [
    ((x, y, z), yaw, "right" if y < 0 else "left")
    for x in (0.52, 0.62, 0.72)
    for y in (-0.15, 0.15)
    for z in (1.12, 1.2)
    for yaw in (45.0, 90.0)
]


def test_fk_of_ik_is_the_target_within_1mm_and_1deg_above_the_box(kin: ArmKinematics) -> None:
    """Every pose above the box is solved within joint limits; FK of the solution is the
    (possibly 180°-turned) target within 1 mm and 1°."""
    for position, yaw, arm in ABOVE_BOX:
        T = _top_down(position, yaw)
        r = kin.solve_ik(arm, T, q_seed=kin.home(arm), symmetric=True)
        assert r.success, f"{arm} arm cannot reach {position} at yaw {yaw}: {r.reason}"
        assert kin.within_limits(arm, r.q)
        T_fk = kin.fk(arm, r.q)
        assert np.linalg.norm(T_fk.translation - T.translation) < 1e-3
        R_wanted = T.rotation() @ (R_FLIP_Z if r.flipped else np.eye(3))
        assert np.rad2deg(rotation_angle(T_fk.rotation(), R_wanted)) < 1.0
        assert r.position_error_m < 1e-3 and r.rotation_error_rad < np.deg2rad(1.0)


def test_poses_far_away_are_unreachable(kin: ArmKinematics) -> None:
    """Poses 1.5 m from the box, or behind the robot, fail with a reason; q stays finite."""
    for position in ((2.1, 0.0, 1.0), (0.6, -1.9, 1.0), (-1.2, 0.0, 2.5)):
        for arm in ("right", "left"):
            r = kin.solve_ik(arm, _top_down(position, 0.0), q_seed=kin.home(arm), symmetric=True)
            assert not r.success
            assert r.reason is not None and "reach" in r.reason
            assert np.all(np.isfinite(r.q))


def test_symmetric_ik_takes_the_turned_grasp_when_only_that_one_is_reachable(
    kin: ArmKinematics,
) -> None:
    """Fingers pointing back at the robot are out of the right arm's reach; the same grasp
    turned 180° about its approach axis is solved instead, and says so."""
    T = _top_down((0.62, -0.1, 1.1), 180.0)
    plain = kin.solve_ik("right", T, q_seed=kin.home("right"))
    turned = kin.solve_ik("right", T, q_seed=kin.home("right"), symmetric=True)
    assert not plain.success
    assert turned.success and turned.flipped
    np.testing.assert_allclose(turned.T_robot_tcp.rotation(), T.rotation() @ R_FLIP_Z, atol=1e-9)
    fk = kin.fk("right", turned.q)
    assert rotation_angle(fk.rotation(), T.rotation() @ R_FLIP_Z) < np.deg2rad(1.0)


def test_home_is_free_and_a_hand_in_a_box_wall_collides(kin: ArmKinematics) -> None:
    """At home neither arm touches anything; a TCP inside the source box's right wall puts
    the hand into it, found with and without IK."""
    for arm in ("right", "left"):
        assert kin.collisions(arm, kin.home(arm)) == ()
    wall_y = DEFAULT_SOURCE_BOX.center[1] - DEFAULT_SOURCE_BOX.size[1] / 2
    T = _top_down((DEFAULT_SOURCE_BOX.center[0] - 0.05, wall_y - 0.005, 0.95), 0.0)
    hits = kin.hand_collisions("right", T)
    assert any("source_box/wall_right" in c.geom2 for c in hits)
    r = kin.solve_ik("right", T, q_seed=kin.home("right"))
    assert r.success, r.reason
    contacts = kin.collisions("right", r.q)
    assert any("source_box/wall_right" in c.geom2 for c in contacts)
    assert all(c.distance < 0 for c in contacts)


def test_a_tolerance_adds_to_the_floors_own_allowance(kin: ArmKinematics) -> None:
    """A top-down hand sunk 1.5 cm into the source box's floor collides; the floor's own
    allowance (1 cm) does not cover it, a path tolerance of 1 cm on top of it does."""
    box = DEFAULT_SOURCE_BOX
    allowance = kin.config.floor_allowance
    found = None
    for z in np.arange(box.floor_z + 0.06, box.floor_z - 0.02, -0.002):
        r = kin.solve_ik(
            "right", _top_down((box.center[0], 0.0, float(z)), 90.0), q_seed=kin.home("right")
        )
        if not r.success:
            continue
        floor = [c for c in kin.collisions("right", r.q) if "floor" in c.geom2]
        if floor and min(c.distance for c in floor) < -allowance - 0.004:
            found = r.q, min(c.distance for c in floor)
            break
    assert found is not None, "no pose sinks the hand into the floor"
    q, depth = found
    assert depth > -allowance - 0.01
    assert any("floor" in c.geom2 for c in kin.collisions("right", q))
    assert not any("floor" in c.geom2 for c in kin.collisions("right", q, tolerance=0.01))


def test_a_hand_inside_the_other_arm_is_a_self_collision(kin: ArmKinematics) -> None:
    """The right hand put where the left hand is (left arm at home) collides with the left arm."""
    T_left = kin.fk("left", kin.home("left"))
    T = SE3.from_rotation_and_translation(T_left.rotation(), T_left.translation - [0, 0.05, 0])
    r = kin.solve_ik("right", T, q_seed=kin.home("right"), symmetric=True)
    assert r.success
    contacts = kin.collisions("right", r.q, q_other=kin.home("left"))
    assert any(c.geom2.startswith("left_") for c in contacts), contacts


def test_grasp_variants_keep_the_centre_and_turn_about_approach_and_palm_axes() -> None:
    """Variants share the grasp centre; the flip turns x and y, the tilts turn about y."""
    T = _top_down((0.6, 0.0, 0.9), 30.0)
    variants = grasp_variants(T, (0.0, 20.0))
    assert [(f, t) for _, f, t in variants] == [
        (False, 0.0),
        (True, 0.0),
        (False, 20.0),
        (True, 20.0),
    ]
    for V, flipped, tilt in variants:
        np.testing.assert_allclose(V.translation, T.translation)
        R_rel = T.rotation().T @ V.rotation()
        expected_y = np.array([0.0, -1.0 if flipped else 1.0, 0.0])
        np.testing.assert_allclose(R_rel[:, 1], expected_y, atol=1e-12)
        assert np.rad2deg(np.arccos(np.clip(abs(R_rel[2, 2]), -1, 1))) == pytest.approx(tilt)


def _turned_about_y(T: SE3, deg: float) -> SE3:
    a = np.deg2rad(deg)
    R_y = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
    return SE3.from_rotation_and_translation(T.rotation() @ R_y, T.translation)


def test_level_variants_measure_their_tilt_from_the_horizontal() -> None:
    """An affordance leant 12° by its normals: with ``level`` each variant (flipped or not)
    stands at its tilt from level, about the same palm axis, at the same centre; without,
    the tilts add to the lean."""
    T = _turned_about_y(_top_down((0.6, 0.0, 0.82), 30.0), 12.0)
    assert level_tilt_deg(T.rotation()) == pytest.approx(12.0)
    for V, flipped, tilt in grasp_variants(T, (-15.0, 0.0), level=True):
        np.testing.assert_allclose(V.translation, T.translation)
        R_rel = T.rotation().T @ V.rotation()
        expected_y = np.array([0.0, -1.0 if flipped else 1.0, 0.0])
        np.testing.assert_allclose(R_rel[:, 1], expected_y, atol=1e-12)
        assert level_tilt_deg(V.rotation()) == pytest.approx(tilt, abs=1e-9)
    unlevelled = grasp_variants(T, (-15.0,))[0][0]
    assert level_tilt_deg(unlevelled.rotation()) == pytest.approx(-3.0)


def test_labels_take_low_grasps_at_their_tilt_from_level_and_high_ones_from_the_affordance(
    kin: ArmKinematics,
) -> None:
    """The same leant affordance, 1.5 cm over the source box's floor and 12 cm over it: the
    low one's chosen TCP stands at the labelled tilt from level, the high one's at the
    labelled tilt plus the lean (or minus it, turned 180°)."""
    floor = DEFAULT_SOURCE_BOX.floor_z
    for height, levelled in ((0.015, True), (0.12, False)):
        assert (height < LEVEL_BELOW) is levelled
        T = _turned_about_y(_top_down((0.6, -0.1, floor + height), 90.0), 12.0)
        a = GraspAffordance(T, width=0.04)
        (out,) = label_affordances(
            [a], kin, q_current={arm: kin.home(arm) for arm in ("right", "left")}, arms=("right",)
        )
        assert out.labels is not None
        arm = out.labels.arm
        assert arm is not None, out.labels.reason
        T_tcp = tcp_pose_from_labels(out, arm)
        assert T_tcp is not None and out.labels.tilt_deg is not None
        tilt = out.labels.tilt_deg
        lean = -12.0 if out.labels.flipped else 12.0
        expected = tilt if levelled else tilt + lean
        assert level_tilt_deg(T_tcp.rotation()) == pytest.approx(expected, abs=0.01)


def _affordance(
    position: tuple[float, float, float], closing: tuple[float, float, float]
) -> GraspAffordance:
    T = grasp_frame(np.asarray(position), np.array([0.0, 0.0, -1.0]), np.asarray(closing))
    return GraspAffordance(T, width=0.06)


def test_labels_mark_above_box_reachable_far_unreachable_and_wall_colliding(
    kin: ArmKinematics,
) -> None:
    """Above the box: reachable and collision-free, with the arm on its side; 1.5 m away:
    unreachable by both arms; in the front wall: reachable but not collision-free."""
    wall_x = DEFAULT_SOURCE_BOX.center[0] + DEFAULT_SOURCE_BOX.size[0] / 2
    affordances = [
        _affordance((0.62, -0.12, 1.12), (0.0, 1.0, 0.0)),
        _affordance((0.62, 0.12, 1.12), (0.0, 1.0, 0.0)),
        _affordance((2.1, 0.0, 1.0), (0.0, 1.0, 0.0)),
        _affordance((wall_x + 0.005, -0.1, 0.95), (0.0, 1.0, 0.0)),
    ]
    q = {arm: kin.home(arm) for arm in ("right", "left")}
    right, left, far, wall = label_affordances(affordances, kin, q_current=q)
    for a, arm in ((right, "right"), (left, "left")):
        assert a.labels is not None
        assert a.labels.feasible, a.labels.reason
        assert a.labels.arm == arm and arm in a.labels.arms
        assert a.labels.reason is None
        T_tcp = a.labels.T_robot_tcp
        assert T_tcp is not None and a.labels.q_grasp is not None
        assert a.labels.q_prepose is not None
        T_fk = kin.fk(arm, a.labels.q_grasp)
        assert np.linalg.norm(T_fk.translation - T_tcp.translation) < 1e-3
        T_pre = kin.fk(arm, a.labels.q_prepose)
        np.testing.assert_allclose(T_pre.translation - T_tcp.translation, [0, 0, 0.12], atol=1e-3)
    assert far.labels is not None
    assert not far.labels.reachable and far.labels.arm is None and far.labels.arms == ()
    assert "reach" in str(far.labels.reason)
    assert far.labels.T_robot_tcp is None and far.labels.q_grasp is None
    assert wall.labels is not None
    assert not wall.labels.collision_free and "wall_front" in str(wall.labels.reason)
    with pytest.raises(InputError, match="left"):
        label_affordances(affordances, kin, q_current={"right": q["right"]})


def test_labelling_30_affordances_labels_every_one(kin: ArmKinematics) -> None:
    """30 grasps spread over the box (heights, positions, closing directions) all get labels
    saying whether they are reachable, collision-free and with which arm."""
    rng = np.random.default_rng(4)
    affordances = []
    for _ in range(30):
        a = rng.uniform(0, np.pi)
        position = (rng.uniform(0.45, 0.8), rng.uniform(-0.25, 0.25), rng.uniform(0.83, 1.0))
        affordances.append(_affordance(position, (np.cos(a), np.sin(a), 0.0)))
    q = {arm: kin.home(arm) for arm in ("right", "left")}
    labelled = label_affordances(affordances, kin, q_current=q)
    assert len(labelled) == 30 and all(a.labels is not None for a in labelled)
    for a in labelled:
        assert a.labels is not None
        assert (a.labels.arm is None) == (not a.labels.reachable)
        d = a.labels.to_dict()
        chosen = ["flipped", "tilt_deg", "roll_deg", "yaw_deg", "tcp_wxyz_xyz", "q_grasp"]
        chosen += ["q_prepose"]
        assert list(d) == ["reachable", "collision_free", "arm", "arms", "reason"] + (
            chosen if a.labels.arm is not None else []
        )
        assert FeasibilityLabels.from_dict(json.loads(json.dumps(d))) == a.labels
    assert any(a.labels is not None and a.labels.reachable for a in labelled)


def test_lazy_labelling_stops_at_the_first_executable_and_leaves_the_rest(
    kin: ArmKinematics,
) -> None:
    """With ``until``, labelling goes in the given order and stops after the first grasp the
    predicate accepts (an unreachable one before it is labelled red); the rest come back
    unlabelled, in order, and a full labelling gives the same labels to the labelled ones."""
    affordances = [
        _affordance((2.1, 0.0, 1.0), (0.0, 1.0, 0.0)),  # unreachable
        _affordance((0.62, -0.12, 1.12), (0.0, 1.0, 0.0)),  # reachable
        _affordance((0.62, 0.12, 1.12), (0.0, 1.0, 0.0)),  # reachable, never labelled
    ]
    q = {arm: kin.home(arm) for arm in ("right", "left")}
    lazy = label_affordances(affordances, kin, q_current=q, until=is_executable)
    assert [a.labels is not None for a in lazy] == [True, True, False]
    assert lazy[2] is affordances[2]
    assert lazy[0].labels is not None and not lazy[0].labels.reachable
    full = label_affordances(affordances, kin, q_current=q)
    for a, b in zip(lazy[:2], full[:2], strict=True):
        assert a.labels is not None and b.labels is not None
        assert a.labels == b.labels


def test_joint_path_goes_around_the_box_walls_when_the_straight_one_collides(
    kin: ArmKinematics,
) -> None:
    """From a grasp deep in the source box to a release pose over the target box, the straight
    joint-space segment hits a wall; the planned path is collision-free from end to end."""
    grasp = _affordance((0.62, 0.08, 0.86), (0.0, 1.0, 0.0)).T_robot_grasp
    ik_a = kin.solve_ik("right", grasp, q_seed=kin.home("right"), avoid_collisions=True)
    place = _top_down((0.45, -0.62, DEFAULT_TARGET_BOX.top_z + 0.04), 0.0)
    ik_b = kin.solve_ik("right", place, q_seed=kin.home("right"), avoid_collisions=True)
    assert ik_a.success and not ik_a.contacts and ik_b.success and not ik_b.contacts
    assert not kin.segment_free("right", ik_a.q, ik_b.q)
    path = kin.plan_joint_path("right", ik_a.q, ik_b.q)
    assert path is not None and len(path) >= 3
    np.testing.assert_allclose(path[0], ik_a.q)
    np.testing.assert_allclose(path[-1], ik_b.q)
    for a, b in itertools.pairwise(path):
        assert kin.segment_free("right", a, b)
        assert kin.within_limits("right", b)
    again = kin.plan_joint_path("right", ik_a.q, ik_b.q)
    assert again is not None and np.array_equal(again, path), "planning must be repeatable"


def test_seen_points_in_the_way_of_the_hand_make_a_grasp_not_collision_free(
    kin: ArmKinematics,
) -> None:
    """Blocks of seen points where the wrist passes on the way down (on both sides, and where
    the hand turned about the vertical would put it, so that turning the hand does not help)
    make the grasp infeasible; the same points far away, or the grasped object's own top, do
    not."""
    a = _affordance((0.62, 0.05, 0.9), (0.0, 1.0, 0.0)).with_(segment=3)
    q = {arm: kin.home(arm) for arm in ("right", "left")}
    rng = np.random.default_rng(0)
    block = rng.uniform(-0.02, 0.02, size=(300, 3))
    own_top = np.array([0.62, 0.05, 0.91]) + block * [1.0, 1.0, 0.25]
    # Tall neighbours where the wrist passes, whichever way the hand is turned or tilted: 17.5
    # cm from the grasp along its closing direction, also turned by the labels' yaws.
    wrist = [
        0.175 * np.array([np.sin(np.radians(yaw)), side * np.cos(np.radians(yaw)), 0.0])
        for yaw in (0.0, *DEFAULT_YAWS_DEG)
        for side in (-1.0, 1.0)
    ]
    in_the_way = np.vstack(
        [np.array([0.62, 0.05, 1.0]) + w + block * [1.0, 1.0, 4.0] for w in wrist]
    )
    far = np.array([0.5, 0.22, 0.85]) + block
    labels_own = np.full(len(own_top), 3)

    def label(points: np.ndarray, labels: np.ndarray | None) -> FeasibilityLabels:
        out = label_affordances(
            [a], kin, q_current=q, arms=("right",), obstacles=SeenObstacles(points, labels)
        )[0]
        assert out.labels is not None
        return out.labels

    free = label(np.vstack([own_top, far]), np.concatenate([labels_own, np.full(300, 5)]))
    assert free.collision_free
    blocked = label(
        np.vstack([own_top, in_the_way]), np.concatenate([labels_own, np.full(len(in_the_way), 5)])
    )
    assert not blocked.collision_free and "seen points" in str(blocked.reason)


def test_the_palm_landing_on_a_higher_part_of_the_grasped_object_blocks_the_way_down(
    kin: ArmKinematics,
) -> None:
    """The grasped object's own points do not block the hand near the grasp: its top, just
    above the grasp centre, is where the palm stops by design. Where the object rises under
    the palm (6 cm or more above the grasp centre), the guarded approach would stop
    ``OWN_PALM_HEIGHT`` or more above the grasp and the fingers close over the object: those
    points block the way down, as another object's points do at any height."""
    T = _top_down((0.62, 0.0, 0.86), 90.0)
    block = np.random.default_rng(0).uniform(-0.015, 0.015, size=(200, 3)) * [1.0, 1.0, 0.3]

    def hits(dz: float, label: int) -> str | None:
        pts = np.array([0.62, 0.0, 0.86 + dz]) + block
        seen = SeenObstacles(pts, np.full(len(pts), label))
        return seen.sweep_hits(kin, "right", T, top_z=1.08, approach_height=0.13, own_segment=3)

    for dz in (0.01, 0.03, 0.05):
        assert hits(dz, 3) is None
    for dz in (0.06, 0.08):
        hit = hits(dz, 3)
        assert hit is not None and "palm" in hit
        height_cm = float(hit.split(" cm above")[0].split()[-1])
        assert height_cm >= OWN_PALM_HEIGHT * 100
        assert hits(dz, 5) is not None
    assert hits(0.03, 5) is not None


def test_an_arm_that_cannot_reach_the_target_box_takes_no_grasp(kin: ArmKinematics) -> None:
    """With the target box 1.6 m to the side no arm can place, so no grasp is feasible; with
    the cell's target box the right arm can."""
    a = _affordance((0.62, -0.12, 1.12), (0.0, 1.0, 0.0))
    q = {arm: kin.home(arm) for arm in ("right", "left")}
    far_box = BoxSpec(center=(0.5, -1.6, 0.87), size=(0.36, 0.40, 0.16))
    (far,) = label_affordances([a], kin, q_current=q, target_box=far_box)
    assert far.labels is not None and not far.labels.reachable and far.labels.arm is None
    assert "target box" in str(far.labels.reason)
    (near,) = label_affordances([a], kin, q_current=q, target_box=DEFAULT_TARGET_BOX)
    assert near.labels is not None and near.labels.collision_free
    assert near.labels.arm == "right"


def test_a_hand_straddling_a_wall_is_caught_at_its_pose_and_on_its_way_down(
    kin: ArmKinematics,
) -> None:
    """Fingers reaching out over the back wall, below its rim, cross the wall: the pose itself
    collides (the fingers' capsules pass through the 1 cm wall), and so does the way down."""
    # Seen in a generated scene: the left hand tilted 15°, turned to point its fingers back,
    # there 8 cm from the back wall (placed the same way relative to today's box).
    back_x = DEFAULT_SOURCE_BOX.center[0] - DEFAULT_SOURCE_BOX.size[0] / 2
    T = SE3(np.array([0.1271, 0.0364, 0.9903, -0.0436, back_x + 0.0777, 0.0993, 0.976]))
    hits = kin.hand_collisions("left", T)
    assert any("proximal" in c.geom1 and "wall_back" in c.geom2 for c in hits)
    assert min(c.distance for c in hits) < -0.02  # through the wall, not grazing it
    swept = kin.hand_sweep_collisions("left", T, top_z=1.08)
    assert swept is not None
    height, swept_hits = swept
    assert height == 0.0 and any("wall_back" in c.geom2 for c in swept_hits)
    clear = SE3.from_rotation_and_translation(T.rotation(), [0.62, 0.0, 0.976])
    assert kin.hand_collisions("left", clear) == ()
    assert kin.hand_sweep_collisions("left", clear, top_z=1.08) is None


def _last_clear_towards_the_right_wall(kin: ArmKinematics, z: float) -> SE3:
    """A top-down right hand at height ``z`` moved from the source box's middle towards its
    right wall, 0.5 mm at a time: the last pose where it touches nothing."""
    box = DEFAULT_SOURCE_BOX
    right_y = box.center[1] - box.size[1] / 2
    last = None
    for y in np.arange(box.center[1], right_y, -0.0005):
        T = _top_down((box.center[0], float(y), z), 90.0)
        if kin.hand_collisions("right", T):
            break
        last = T
    assert last is not None
    return last


def _keeps_room_from_walls(kin: ArmKinematics, T: SE3, top_z: float) -> bool:
    """The right hand's way down from ``top_z`` to ``T`` keeps ``WALL_ROOM`` from every wall,
    at every centimetre (floors and tables may come nearer)."""
    p = T.translation
    for z in np.arange(p[2], top_z, 0.01):
        up = SE3.from_rotation_and_translation(T.rotation(), [p[0], p[1], z])
        if any("wall" in c.geom2 for c in kin.hand_collisions("right", up, clearance=WALL_ROOM)):
            return False
    return True


def test_a_hand_that_just_clears_a_wall_is_caught_with_a_clearance(kin: ArmKinematics) -> None:
    """A top-down hand moved towards the right wall, 0.5 mm at a time, to the last pose where
    it touches nothing: there it passes within 2 mm of the wall, which a 2 mm clearance names
    at the pose and on the way down; in the middle of the box the clearance finds nothing."""
    box = DEFAULT_SOURCE_BOX
    z = box.floor_z + 0.05
    last = _last_clear_towards_the_right_wall(kin, z)
    assert last.translation[1] < box.center[1] - 0.1
    hits = kin.hand_collisions("right", last, clearance=0.002)
    assert hits and all("wall_right" in c.geom2 and 0 <= c.distance < 0.002 for c in hits)
    swept = kin.hand_sweep_collisions("right", last, top_z=box.top_z + 0.1, clearance=0.002)
    assert swept is not None and any("wall_right" in c.geom2 for c in swept[1])
    assert kin.hand_sweep_collisions("right", last, top_z=box.top_z + 0.1) is None
    middle = _top_down((box.center[0], box.center[1], z), 90.0)
    assert kin.hand_collisions("right", middle, clearance=0.002) == ()


def test_a_grasp_whose_hand_grazes_a_wall_is_shifted_away_from_it(kin: ArmKinematics) -> None:
    """A hand that just clears the right wall is moved a few millimetres towards the middle,
    where its way down keeps ``WALL_ROOM`` from every wall; a hand in the middle stays. A
    grasp 4 cm from the near wall, closing along it, is planned with that shift, and planned
    as asked without it."""
    box = DEFAULT_SOURCE_BOX
    z = box.floor_z + 0.05
    top_z = box.top_z + 0.1
    last = _last_clear_towards_the_right_wall(kin, z)
    assert not _keeps_room_from_walls(kin, last, top_z)
    roomy = with_room(kin, "right", last, top_z=top_z)
    assert roomy is not None
    shift = roomy.translation - last.translation
    assert 0 < shift[1] <= MAX_SHIFT and abs(shift[0]) < 1e-9 and abs(shift[2]) < 1e-9
    assert np.allclose(roomy.rotation(), last.rotation())
    assert _keeps_room_from_walls(kin, roomy, top_z)
    middle = _top_down((box.center[0], box.center[1], z), 90.0)
    assert with_room(kin, "right", middle, top_z=top_z) is None

    T = _top_down((box.center[0] - box.size[0] / 2 + 0.04, -0.0486, box.floor_z + 0.03), 90.0)
    asked = plan_grasp(kin, T, "right", q_current=kin.home("right"), room=0.0)
    shifted = plan_grasp(kin, T, "right", q_current=kin.home("right"))
    assert asked.feasible and asked.shift == 0.0
    assert shifted.feasible and 0 < shifted.shift <= MAX_SHIFT
    moved = shifted.T_robot_tcp_grasp.translation - T.translation
    assert moved[0] > 0  # away from the near wall, into the box
    assert _keeps_room_from_walls(kin, shifted.T_robot_tcp_grasp, top_z)


@pytest.mark.parametrize("axis", [(1.0, 0.0, 0.0), (0.965, -0.061, 0.255), (1.0, 0.0, -0.3)])
def test_mujoco_finds_a_capsule_whose_axis_crosses_a_thin_box(axis: tuple[float, ...]) -> None:
    """The collider the self-model and the cell rely on: a finger (capsule) through a 1 cm wall,
    both its end caps outside the wall, is a contact about 3 cm deep. MuJoCo 4.0 and earlier
    report none (pyproject.toml requires 4.1)."""
    import mujoco

    xml = f"""<mujoco><worldbody>
      <geom name="wall" type="box" size="0.005 0.39 0.11" pos="0.375 0 0.91"/>
      <body mocap="true" pos="0.3828 0.139 0.9984">
        <geom name="finger" type="capsule" size="0.0095 0.024" zaxis="{" ".join(map(str, axis))}"/>
      </body></worldbody>
      <contact><pair geom1="finger" geom2="wall"/></contact></mujoco>"""
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    assert d.ncon >= 1
    assert min(d.contact[k].dist for k in range(d.ncon)) < -0.025


def test_body_spheres_cover_every_arm_and_hand_geom(kin: ArmKinematics) -> None:
    """Points sampled inside each collision primitive of both arms and hands, at home and at
    another pose, all lie inside the self filter's spheres; the spheres stay close to the
    robot (no sphere reaches far beyond the primitives)."""
    import mujoco

    rng = np.random.default_rng(0)
    q_bent = {arm: kin.home(arm) + rng.uniform(-0.3, 0.3, 8) for arm in ("right", "left")}
    for q in ({}, q_bent):
        spheres = kin.body_spheres(q, margin=0.0)
        cm = kin._model.collision  # the self-model's geoms at q (set by body_spheres)
        m, d = cm.model, cm.data
        arm_geoms = np.flatnonzero(cm.arm_geom["right"] | cm.arm_geom["left"])
        assert len(spheres) >= len(arm_geoms)
        for g in arm_geoms:
            size, t = m.geom_size[g], int(m.geom_type[g])
            local = rng.uniform(-1, 1, (400, 3))
            if t == mujoco.mjtGeom.mjGEOM_BOX:
                local *= size[:3]
            elif t == mujoco.mjtGeom.mjGEOM_SPHERE:
                local = local[np.linalg.norm(local, axis=1) <= 1] * size[0]
            else:  # capsule or cylinder: radius size[0], half-length size[1] along z
                local = local[np.hypot(local[:, 0], local[:, 1]) <= 1] * [size[0], size[0], size[1]]
            world = local @ d.geom_xmat[g].reshape(3, 3).T + d.geom_xpos[g]
            dist = np.linalg.norm(world[:, None] - spheres[None, :, :3], axis=2)
            assert (dist <= spheres[None, :, 3] + 1e-9).any(axis=1).all(), m.geom(g).name
        assert spheres[:, 3].max() < 0.15


def test_a_grasp_labelled_feasible_is_one_its_arm_can_lift_straight_out(
    kin: ArmKinematics,
) -> None:
    """A state from `make demo` (seed 1): the right arm, its joints where an earlier grasp left
    them, and a grasp across a cable canal 15 cm from the wall nearest the robot. One IK at the
    lift's top, seeded at the pre-pose, finds a solution on another branch; the executor's lift,
    each IK seeded with the last, runs into the first joint's limit and fails 25 cm up. The
    labels follow the lift as the executor does, so that arm is not labelled able to take it;
    the left arm is, and its lift clears the rim."""
    from affordgrasp.execution import ExecutorConfig
    from affordgrasp.execution._feasibility import plan_grasp
    from affordgrasp.execution._held import HeldObject
    from affordgrasp.execution._motion import ArmState, MotionPlanner, placing_demonstration
    from affordgrasp.execution._report import PhaseFailure
    from affordgrasp.execution._variants import turn_about_y
    from affordgrasp.execution._vmp import VMP

    planner = MotionPlanner(kin, ExecutorConfig(), VMP().fit(placing_demonstration()))
    R = np.array([[1.0, -0.0063, 0.0], [-0.0063, -1.0, 0.0], [0.0, 0.0, -1.0]])
    T = SE3.from_rotation_and_translation(R, [0.5308, -0.0828, 0.8125])
    q_right = np.array([1.1891, 0.9709, 0.6779, 0.7691, 1.2310, -3.0502, -0.1521, -1.5199])
    for arm, q_current in (("right", q_right), ("left", kin.home("left"))):
        other = "left" if arm == "right" else "right"
        # Square to the canal (turned about the vertical, the right arm lifts it straight out).
        plan = plan_grasp(kin, T, arm, q_current=q_current, q_other=kin.park(other), yaws_deg=())
        assert plan.feasible == (arm == "left"), plan.reason
        if plan.feasible:
            state = ArmState(
                arm, kin.park(other), True, ExecutorConfig().path_tolerance, HeldObject()
            )
            lift = planner.lift(plan.q_grasp, state)
            assert lift is not None
            assert kin.fk(arm, lift.q[-1]).translation[2] >= DEFAULT_SOURCE_BOX.top_z + 0.04
    # The right arm at that grasp (turned -15° and flipped, as it was in the demo) cannot be
    # lifted straight out, though its grasp, its pre-pose and its lift's top each solve alone.
    T_tcp = SE3.from_rotation_and_translation(
        T.rotation() @ np.diag([-1.0, -1.0, 1.0]) @ turn_about_y(-15.0), T.translation
    )
    ik = kin.solve_ik("right", T_tcp, q_seed=q_right, restarts=0)
    assert ik.success
    top = SE3.from_rotation_and_translation(
        T_tcp.rotation(), T.translation + np.array([0.0, 0.0, 0.26])
    )
    assert kin.solve_ik("right", top, q_seed=ik.q).success
    state = ArmState("right", kin.park("left"), True, ExecutorConfig().path_tolerance, HeldObject())
    with pytest.raises(PhaseFailure, match="lift"):
        planner.lift(ik.q, state)


def test_a_retreat_blocked_by_the_other_hand_rises_as_far_as_it_is_free(
    kin: ArmKinematics,
) -> None:
    """The right hand 5 cm over the box floor, the left hand held 22 cm above it. The straight
    way up to the safe height meets the left hand (``straight_up`` names it), and the
    recovery's ``rise`` stops short of it, well off the floor, where it would otherwise swing
    the open hand back through what it touched. With the left arm parked, both go all the way."""
    from affordgrasp.execution import ExecutorConfig
    from affordgrasp.execution._feasibility import straight_up, sweep_top
    from affordgrasp.execution._held import HeldObject
    from affordgrasp.execution._motion import ArmState, MotionPlanner, placing_demonstration
    from affordgrasp.execution._placing import top_down_at
    from affordgrasp.execution._vmp import VMP

    planner = MotionPlanner(kin, ExecutorConfig(), VMP().fit(placing_demonstration()))
    box = DEFAULT_SOURCE_BOX
    T = SE3.from_rotation_and_translation(top_down_at(np.pi / 2), [0.62, 0.05, box.floor_z + 0.05])
    q = kin.solve_ik("right", T, q_seed=kin.home("right")).q
    z_safe = sweep_top(kin, T)
    above = T.translation + np.array([0.0, 0.0, 0.22])
    block = SE3.from_rotation_and_translation(top_down_at(0.0), above)
    q_block = kin.solve_ik("left", block, q_seed=kin.home("left")).q
    assert not kin.collisions("right", q, q_other=q_block)
    for q_left, free in ((kin.park("left"), True), (q_block, False)):
        why, _ = straight_up(kin, "right", T, q, z_safe, q_other=q_left, along=True)
        rise = planner.rise(q, ArmState("right", q_left, False, 0.0, HeldObject()), z_safe)
        assert rise is not None
        top = kin.fk("right", rise.q[-1]).translation[2]
        if free:
            assert why is None
            assert top == pytest.approx(z_safe, abs=1e-3)
        else:
            assert why is not None and "left_" in why, why
            assert T.translation[2] + 0.08 < top < block.translation[2] - 0.03


def test_a_grasp_is_turned_about_the_vertical_only_while_the_object_fits_the_open_hand(
    kin: ArmKinematics,
) -> None:
    """A low grasp across a canal in the middle of the box, closing towards the wall nearest
    the robot: square, every tilt puts the forearm through that wall or the fingers through
    the floor; turned 30° or 40° about the vertical it is feasible, its centre kept and its
    approach still down. An object as wide as the open hand is not turned (``yaw_fits``)."""
    from affordgrasp.execution._feasibility import plan_grasp
    from affordgrasp.execution._variants import yaw_fits

    floor = DEFAULT_SOURCE_BOX.floor_z
    T = grasp_frame(
        np.array([0.643, 0.0, floor + 0.013]), np.array([0, 0, -1.0]), np.array([1.0, 0, 0])
    )
    for arm, other in (("right", "left"), ("left", "right")):
        square = plan_grasp(
            kin, T, arm, q_current=kin.home(arm), q_other=kin.park(other), yaws_deg=()
        )
        assert not square.feasible, arm
    turned = plan_grasp(
        kin, T, "right", q_current=kin.home("right"), q_other=kin.park("left"), width=0.06
    )
    assert turned.feasible and abs(turned.yaw_deg) in (30.0, 40.0), turned.reason
    np.testing.assert_allclose(turned.T_robot_tcp_grasp.translation, T.translation, atol=1e-9)
    closing = turned.T_robot_tcp_grasp.rotation()[:, 0]
    assert np.degrees(
        np.arccos(abs(closing[0]) / np.hypot(closing[0], closing[1]))
    ) == pytest.approx(abs(turned.yaw_deg), abs=1e-6)
    wide = plan_grasp(
        kin, T, "right", q_current=kin.home("right"), q_other=kin.park("left"), width=0.11
    )
    assert not wide.feasible and wide.yaw_deg == 0.0
    assert yaw_fits(0.07, 40.0) and not yaw_fits(0.11, 30.0) and yaw_fits(None, 40.0)


def test_whether_an_arm_can_place_is_answered_once_per_self_model_and_other_arm(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """``can_place`` does not depend on where the arm is now, only on the boxes and the other
    arm: asked again from another arm pose it gives the first answer without planning again;
    with the other arm elsewhere, or for another self-model, it plans again."""
    from affordgrasp.execution import _placing

    planned: list[str] = []
    real = _placing._placing_verdict

    def counting(*args: object, **kwargs: object) -> str | None:
        planned.append(str(args[1]))
        return real(*args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(_placing, "_placing_verdict", counting)
    fresh = ArmKinematics({"source": DEFAULT_SOURCE_BOX, "target": DEFAULT_TARGET_BOX})
    home = fresh.home("right")
    first = _placing.can_place(fresh, "right", DEFAULT_TARGET_BOX, q_current=home)
    moved = home + 0.1
    assert _placing.can_place(fresh, "right", DEFAULT_TARGET_BOX, q_current=moved) == first
    assert planned == ["right"]
    _placing.can_place(
        fresh, "right", DEFAULT_TARGET_BOX, q_current=home, q_other=fresh.park("left")
    )
    another = ArmKinematics({"source": DEFAULT_SOURCE_BOX, "target": DEFAULT_TARGET_BOX})
    _placing.can_place(another, "right", DEFAULT_TARGET_BOX, q_current=home)
    assert planned == ["right"] * 3


def test_release_poses_come_in_candidate_order_each_reachable_and_distinct(
    kin: ArmKinematics,
) -> None:
    """The transport's fallbacks: ``find_place_poses`` yields several distinct release poses
    above the target box in ``place_candidates``' order, each reached by IK without
    collision."""
    from affordgrasp.execution._placing import R_TOP_DOWN, find_place_poses, place_candidates

    home = kin.home("right")
    poses = list(
        itertools.islice(
            find_place_poses(kin, "right", DEFAULT_TARGET_BOX, R_robot_tcp=R_TOP_DOWN, q_seed=home),
            4,
        )
    )
    assert len(poses) == 4
    keys = [
        tuple(np.round(T.wxyz_xyz, 6)) for T in place_candidates(DEFAULT_TARGET_BOX, R_TOP_DOWN)
    ]
    order = [keys.index(tuple(np.round(T.wxyz_xyz, 6))) for T, _ in poses]
    assert order == sorted(set(order))  # in the candidates' order, no pose twice
    for T, q in poses:
        inside = DEFAULT_TARGET_BOX.contains(
            np.array([[*T.translation[:2], DEFAULT_TARGET_BOX.center[2]]])
        )[0]
        assert inside
        assert np.allclose(kin.fk("right", q).translation, T.translation, atol=2e-3)
        assert not kin.collisions("right", q)
