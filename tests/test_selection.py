"""Step V: the selection policies and the memory of failed grasps."""

from __future__ import annotations

import numpy as np
import pytest

from affordgrasp.affordances import FeasibilityLabels, GraspAffordance, grasp_frame
from affordgrasp.errors import InputError
from affordgrasp.geometry import BoxSpec
from affordgrasp.io import PointCloud
from affordgrasp.perception import Segmentation
from affordgrasp.selection import (
    FLAT_PART,
    ClearanceAware,
    FailureMemory,
    HighestFirst,
    SelectionContext,
    get_policy,
    is_executable,
    only_flat_parts,
    policy_names,
)
from affordgrasp.testing import segmentation_of

BOX = BoxSpec(center=(0.62, 0.0, 0.91), size=(0.4, 0.56, 0.22))


def grasp(
    x: float, y: float, z: float, *, segment: int = 0, ok: bool = True, width: float = 0.05
) -> GraspAffordance:
    T = grasp_frame(np.array([x, y, z]), np.array([0, 0, -1.0]), np.array([1.0, 0, 0]))
    if ok:
        labels = FeasibilityLabels(
            reachable=True,
            collision_free=True,
            arm="right",
            arms=("right",),
            flipped=False,
            tilt_deg=0.0,
            roll_deg=0.0,
            tcp_wxyz_xyz=tuple(T.wxyz_xyz),
            q_grasp=(0.0,) * 8,
            q_prepose=(0.0,) * 8,
        )
    else:
        labels = FeasibilityLabels(False, False, reason="right: no IK solution for the arm")
    return GraspAffordance(T, width, segment, "oobb", 0.8, 10, 0, labels)


def test_highest_takes_the_highest_executable_affordance() -> None:
    """The paper's heuristic picks the highest grasp among those an arm can take."""
    low, high, higher_but_red = (
        grasp(0.6, 0, 0.85),
        grasp(0.7, 0.1, 0.9),
        grasp(0.6, -0.1, 0.95, ok=False),
    )
    chosen = HighestFirst().select([low, high, higher_but_red], SelectionContext(BOX))
    assert chosen is high


def test_the_failure_memory_makes_the_heuristic_skip_a_failed_spot() -> None:
    """After a failure at the highest grasp, the heuristic takes the next one; once three
    newer failures push it out of the last three, the old spot is allowed again."""
    high, low = grasp(0.7, 0.1, 0.9), grasp(0.55, -0.1, 0.85)
    memory = FailureMemory()
    memory.record(high.T_robot_grasp, "missed")
    context = SelectionContext(BOX, memory)
    assert HighestFirst().select([high, low], context) is low
    for k in range(3):
        memory.record(grasp(0.45, 0.2 - 0.05 * k, 0.85).T_robot_grasp, "missed")
    assert HighestFirst().select([high, low], context) is high


def test_every_policy_skips_a_spot_that_just_failed() -> None:
    """Right after a grasp failed at a spot, no policy takes an affordance within 5 cm of it,
    even when it is the only one left."""
    only = grasp(0.7, 0.1, 0.9)
    memory = FailureMemory()
    memory.record(grasp(0.72, 0.1, 0.9).T_robot_grasp, "missed")
    for name in policy_names():
        assert get_policy(name).select([only], SelectionContext(BOX, memory)) is None, name
        assert get_policy(name).select([only], SelectionContext(BOX)) is only, name


def _seg(points: np.ndarray) -> Segmentation:
    pts = points.astype(np.float32)
    return Segmentation(
        PointCloud(pts, frame="robot"), np.zeros(len(pts), np.int32),
        np.tile(np.float32([0, 0, 1]), (len(pts), 1)), np.zeros(len(pts), np.float32),
        np.array([0.1, 0.0, 1.7]),
    )  # fmt: skip


def test_a_failed_spot_counts_until_the_camera_sees_it_changed() -> None:
    """A pipe top seen again with fresh sensor noise is the same spot: the clearance policy
    skips it. Once the failed grasp has pushed the pipe 2 cm sideways, or it is gone, the spot
    has changed and the policy may try there again; the paper's heuristic skips it anyway."""
    rng = np.random.default_rng(2)
    top = rng.uniform([0.60, -0.06, 0.895], [0.64, 0.06, 0.90], (300, 3))
    retry = grasp(0.62, 0.0, 0.90)
    memory = FailureMemory()
    memory.record(grasp(0.62, 0.01, 0.90).T_robot_grasp, "missed", seen_points=top)
    same = top + rng.normal(0.0, 0.0015, top.shape)
    assert not memory.failures[0].spot_changed(same)
    assert ClearanceAware().select([retry], SelectionContext(BOX, memory, _seg(same))) is None
    moved = top + np.array([0.02, 0.0, 0.0])
    assert memory.failures[0].spot_changed(moved)
    assert memory.failures[0].spot_changed(np.zeros((0, 3)))
    context = SelectionContext(BOX, memory, _seg(moved))
    assert ClearanceAware().select([retry], context) is retry
    assert HighestFirst().select([retry], context) is None


def test_policies_rank_without_labels_and_select_the_first_executable_of_their_order() -> None:
    """``rank`` orders the candidates whatever their labels (highest first for the paper's
    heuristic, cheapest for clearance); ``select`` takes the first executable one in that
    order, so labelling in rank order until one is executable chooses the same grasp."""
    high_red = grasp(0.62, 0.0, 0.95, ok=False)
    mid, low = grasp(0.70, 0.1, 0.90), grasp(0.55, -0.1, 0.85)
    context = SelectionContext(BOX)
    for policy in (HighestFirst(), ClearanceAware()):
        order = policy.rank([low, high_red, mid], context)
        assert order[0] is high_red  # labels are not consulted
        expected = next(a for a in order if is_executable(a))
        assert policy.select([low, high_red, mid], context) is expected
    assert HighestFirst().rank([low, high_red, mid], context) == [high_red, mid, low]


def test_no_policy_chooses_when_nothing_is_executable() -> None:
    """Only red (unreachable or colliding) affordances: every policy returns None."""
    reds = [grasp(0.6, 0, 0.9, ok=False), grasp(0.7, 0, 0.88, ok=False)]
    for name in policy_names():
        assert get_policy(name).select(reds, SelectionContext(BOX)) is None


def test_clearance_prefers_a_free_object_to_a_higher_covered_one() -> None:
    """A grasp whose finger volumes are full of another segment's points loses to a lower grasp
    with free space around it, although the heuristic would take the higher one."""
    rng = np.random.default_rng(0)
    covered = grasp(0.62, 0.0, 0.90, segment=0)
    free = grasp(0.62, 0.18, 0.86, segment=1)
    # Segment 0: a pipe top under the covered grasp; segment 2: an object right beside it,
    # reaching above it where the fingers must go; segment 1: the free object.
    pts = [
        rng.normal([0.62, 0.0, 0.90], [0.01, 0.03, 0.002], (150, 3)),
        rng.normal([0.62, 0.18, 0.86], [0.01, 0.03, 0.002], (150, 3)),
        rng.uniform([0.57, -0.05, 0.88], [0.67, 0.05, 0.97], (400, 3)),
    ]
    labels = np.concatenate([np.full(150, 0), np.full(150, 1), np.full(400, 2)]).astype(np.int32)
    points = np.concatenate(pts).astype(np.float32)
    seg = Segmentation(
        PointCloud(points, frame="robot"), labels, np.tile(np.float32([0, 0, 1]), (len(points), 1)),
        np.zeros(len(points), np.float32), np.array([0.1, 0.0, 1.7]),
    )  # fmt: skip
    context = SelectionContext(BOX, FailureMemory(), seg)
    assert HighestFirst().select([covered, free], context) is covered
    assert ClearanceAware().select([covered, free], context) is free


def _plate_and_fresh_object() -> tuple[Segmentation, GraspAffordance, GraspAffordance]:
    """A long plate seen as segment 0 (30 cm along y at x = 0.65), a small object as segment
    1, and a grasp on each: the plate's in its middle, the other lower."""
    rng = np.random.default_rng(1)
    plate = rng.uniform([0.63, -0.15, 0.84], [0.67, 0.15, 0.85], (600, 3))
    other = rng.normal([0.55, 0.20, 0.83], [0.01, 0.03, 0.002], (150, 3))
    points = np.concatenate([plate, other]).astype(np.float32)
    labels = np.concatenate([np.full(600, 0), np.full(150, 1)]).astype(np.int32)
    seg = Segmentation(
        PointCloud(points, frame="robot"), labels, np.tile(np.float32([0, 0, 1]), (len(points), 1)),
        np.zeros(len(points), np.float32), np.array([0.1, 0.0, 1.7]),
    )  # fmt: skip
    return seg, grasp(0.65, 0.0, 0.85, segment=0), grasp(0.55, 0.20, 0.83, segment=1)


def test_clearance_turns_to_another_object_after_two_failures_on_one() -> None:
    """Two failed grasps on a long plate (at spots 10 cm along it from the candidate, so
    outside the spot radius) make the clearance policy take a lower, fresh object; one failure
    does not."""
    seg, on_plate, fresh = _plate_and_fresh_object()
    memory = FailureMemory()
    context = SelectionContext(BOX, memory, seg)
    policy = ClearanceAware()
    memory.record(grasp(0.65, -0.10, 0.85).T_robot_grasp, "missed")
    assert policy.select([on_plate, fresh], context) is on_plate
    memory.record(grasp(0.65, 0.10, 0.85).T_robot_grasp, "missed")
    assert policy.select([on_plate, fresh], context) is fresh


def test_clearance_skips_a_ridge_whose_object_widens_where_the_fingertips_land() -> None:
    """A bracket lying as a tent (two legs sloping 8 cm out from a 3 cm high ridge): the
    ridge is narrow, but the open fingertips would come down on the legs, so once a grasp has
    failed on it the clearance policy does not take it again; the same ridge standing alone (a
    plate on its edge) it still takes, and the tent it tries first."""
    rng = np.random.default_rng(2)
    floor = BOX.floor_z
    t = rng.uniform(0, 1, 1500)
    side = np.where(rng.uniform(size=1500) < 0.5, -1.0, 1.0)
    tent = np.stack(
        [0.65 + side * 0.08 * t, rng.uniform(-0.1, 0.1, 1500), floor + 0.03 * (1 - t)], axis=1
    )
    edge = np.stack(
        [
            rng.normal(0.65, 0.002, 400),
            rng.uniform(-0.1, 0.1, 400),
            rng.uniform(floor, floor + 0.03, 400),
        ],
        axis=1,
    )
    ridge = grasp(0.65, 0.0, floor + 0.025)
    for points, taken in ((tent, False), (edge, True)):
        pts = points.astype(np.float32)
        seg = Segmentation(
            PointCloud(pts, frame="robot"), np.zeros(len(pts), np.int32),
            np.tile(np.float32([0, 0, 1]), (len(pts), 1)), np.zeros(len(pts), np.float32),
            np.array([0.1, 0.0, 1.7]),
        )  # fmt: skip
        memory = FailureMemory()
        context = SelectionContext(BOX, memory, seg)
        assert ClearanceAware().select([ridge], context) is ridge  # the first try
        memory.record(grasp(0.65, 0.08, floor + 0.025).T_robot_grasp, "missed")  # 8 cm along
        assert (ClearanceAware().select([ridge], context) is ridge) == taken


def test_clearance_skips_grasps_too_flat_for_the_fingers() -> None:
    """A 2 cm wide grasp 1.5 cm above the box floor (a bracket's leg lying flat) is not taken
    by the clearance policy, which takes one 3 cm up instead; the paper's heuristic takes the
    higher either way."""
    flat = grasp(0.6, 0.0, BOX.floor_z + 0.015, width=0.02)
    low_but_ok = grasp(0.7, 0.1, BOX.floor_z + 0.03)
    assert ClearanceAware().select([flat], SelectionContext(BOX)) is None
    assert ClearanceAware().select([flat, low_but_ok], SelectionContext(BOX)) is low_but_ok
    assert HighestFirst().select([flat], SelectionContext(BOX)) is flat


def test_clearance_takes_a_low_grasp_across_a_whole_thick_plate() -> None:
    """A 10 cm wide grasp 8 mm above the floor (across a thick plate) is kept; as low but
    narrower, lower still, or a 5 cm wide grasp 1.6 cm up, it is skipped."""
    floor = BOX.floor_z
    plate = grasp(0.6, 0.1, floor + 0.008, width=0.10)
    assert ClearanceAware().select([plate], SelectionContext(BOX)) is plate
    skipped = [
        grasp(0.6, 0.1, floor + 0.008, width=0.06),  # not across the whole plate
        grasp(0.6, 0.1, floor + 0.005, width=0.10),  # a plate too thin to hold
        grasp(0.6, 0.0, floor + 0.016, width=0.05),  # around a low canal: 0 of 6 held
    ]
    for a in skipped:
        assert ClearanceAware().select([a], SelectionContext(BOX)) is None
    canal_rule = ClearanceAware(wide_grasps=((0.04, 0.015), (0.085, 0.007)))
    assert canal_rule.select([skipped[2]], SelectionContext(BOX)) is skipped[2]
    assert ClearanceAware(wide_grasps=()).select([plate], SelectionContext(BOX)) is None
    for bad in (((0.05, float("nan")),), ((0.05,),)):
        with pytest.raises(InputError, match="wide_grasps"):
            ClearanceAware(wide_grasps=bad)  # type: ignore[arg-type]


def _slab(
    x: float, y: float, across: float, along: float, top: float, turn_deg: float = 30.0
) -> np.ndarray:
    """The seen top of a flat part lying on the floor of ``BOX``: a grid of points ``across``
    (box x) by ``along`` (box y) m, ``top`` m over the floor, turned about the vertical."""
    u, v = np.meshgrid(
        np.linspace(-across / 2, across / 2, 25), np.linspace(-along / 2, along / 2, 40)
    )
    c, s = np.cos(np.deg2rad(turn_deg)), np.sin(np.deg2rad(turn_deg))
    xy = np.stack([u.ravel(), v.ravel()], axis=1) @ np.array([[c, s], [-s, c]])
    z = np.full(len(xy), BOX.floor_z + top)
    return np.column_stack([xy[:, 0] + x, xy[:, 1] + y, z])


def test_clearance_names_flat_parts_too_thin_or_too_wide_for_the_hand() -> None:
    """Seen from above: an 8 mm plate is too thin, a 15 mm plate 16 cm across is wider than the
    hand opens, the same plate 9 cm across is neither (the hand closes around it), nor is a
    part standing 3 cm high however wide. Their grasps are skipped with those reasons, and
    the episode's stop rule holds only while every affordance is such a part and no seen
    segment is without one."""
    thin = _slab(0.55, -0.15, 0.12, 0.20, 0.008)
    wide = _slab(0.70, 0.10, 0.16, 0.25, 0.015)
    narrow = _slab(0.55, 0.15, 0.09, 0.20, 0.015)
    tall = _slab(0.70, -0.12, 0.16, 0.25, 0.03)
    seg = segmentation_of(thin, wide, narrow, tall)
    context = SelectionContext(BOX, FailureMemory(), seg)
    flat = ClearanceAware().flat_parts(context)
    assert set(flat) == {0, 1}
    assert flat[0].startswith(FLAT_PART + " too thin")
    assert flat[1].startswith(FLAT_PART + " wider than the hand opens (16 cm across")
    on = [grasp(float(p[:, 0].mean()), float(p[:, 1].mean()), BOX.floor_z + 0.025, segment=k)
          for k, p in enumerate((thin, wide, narrow, tall))]  # fmt: skip
    why = dict((id(a), w) for a, w in ClearanceAware().skipped(on, context))
    assert why[id(on[0])].startswith(FLAT_PART) and why[id(on[1])].startswith(FLAT_PART)
    assert id(on[2]) not in why and id(on[3]) not in why
    assert ClearanceAware().select(on[:2], context) is None
    # Only flat parts, and nothing seen without an affordance: the episode may stop.
    two = SelectionContext(BOX, FailureMemory(), segmentation_of(thin, wide))
    pairs = ClearanceAware().skipped(on[:2], two)
    assert only_flat_parts(on[:2], pairs, two.segmentation, min_points=20)
    # A third segment the extractors found no grasp on: not known to be flat.
    three = SelectionContext(BOX, FailureMemory(), segmentation_of(thin, wide, tall))
    pairs = ClearanceAware().skipped(on[:2], three)
    assert not only_flat_parts(on[:2], pairs, three.segmentation, min_points=20)
    # A grasp on a part the hand can take: not only flat parts.
    mixed = SelectionContext(BOX, FailureMemory(), segmentation_of(thin, wide, narrow))
    pairs = ClearanceAware().skipped(on[:3], mixed)
    assert not only_flat_parts(on[:3], pairs, mixed.segmentation, min_points=20)


def test_clearance_wants_narrow_grasps_higher() -> None:
    """A 1.5 cm wide grasp (a bracket's standing leg between the fingers) 2.4 cm above the
    floor is skipped, one 3 cm up is taken; a 5 cm wide grasp 2.4 cm up is taken."""
    floor = BOX.floor_z
    leg_low = grasp(0.6, 0.0, floor + 0.024, width=0.015)
    leg_high = grasp(0.6, 0.0, floor + 0.03, width=0.015)
    pipe = grasp(0.6, 0.1, floor + 0.024, width=0.05)
    assert ClearanceAware().select([leg_low], SelectionContext(BOX)) is None
    assert ClearanceAware().select([leg_high], SelectionContext(BOX)) is leg_high
    assert ClearanceAware().select([pipe], SelectionContext(BOX)) is pipe
    no_rule = ClearanceAware(narrow_grasps=(0.025, 0.0))
    assert no_rule.select([leg_low], SelectionContext(BOX)) is leg_low
    with pytest.raises(InputError, match="narrow_grasps"):
        ClearanceAware(narrow_grasps=(-0.01, 0.02))


def test_thorough_takes_the_low_grasps_clearance_skips_and_ranks_like_it() -> None:
    """``thorough`` takes a bracket's leg lying 1.5 cm up and a standing leg 1.2 cm up that
    ``clearance`` skips, not one 5 mm up; among grasps both take, it picks the same one."""
    floor = BOX.floor_z
    thorough, clearance = get_policy("thorough"), get_policy("clearance")
    assert thorough.name == "thorough"
    flat_leg = grasp(0.6, 0.0, floor + 0.015, width=0.02)
    standing_leg = grasp(0.6, 0.0, floor + 0.012, width=0.015)
    too_low = grasp(0.6, 0.0, floor + 0.005, width=0.02)
    for a in (flat_leg, standing_leg):
        assert clearance.select([a], SelectionContext(BOX)) is None
        assert thorough.select([a], SelectionContext(BOX)) is a
    assert thorough.select([too_low], SelectionContext(BOX)) is None
    both = [grasp(0.6, 0.0, floor + 0.05), grasp(0.7, 0.1, floor + 0.08)]
    assert thorough.select(both, SelectionContext(BOX)) is clearance.select(
        both, SelectionContext(BOX)
    )


def test_unknown_policy_names_are_refused_with_the_choices() -> None:
    """get_policy names the registered policies when asked for one that does not exist."""
    with pytest.raises(InputError, match=r"clearance.*highest|highest.*clearance"):
        get_policy("telepathy")


def _bar(labels_split: bool) -> Segmentation:
    """A bar 30 cm long along y at x = 0.65, its top 5 cm over the floor; with
    ``labels_split`` region growing has made it two segments (y < 0 and y >= 0) of one
    Euclidean cluster."""
    rng = np.random.default_rng(7)
    pts = rng.uniform([0.64, -0.15, BOX.floor_z + 0.049], [0.66, 0.15, BOX.floor_z + 0.05],
                      (900, 3)).astype(np.float32)  # fmt: skip
    labels = (pts[:, 1] >= 0).astype(np.int32) if labels_split else np.zeros(900, np.int32)
    return Segmentation(
        PointCloud(pts, frame="robot"), labels, np.tile(np.float32([0, 0, 1]), (900, 1)),
        np.zeros(900, np.float32), np.array([0.1, 0.0, 1.7]), np.zeros(900, np.int32),
    )  # fmt: skip


def test_clearance_takes_a_long_object_near_its_middle() -> None:
    """Of two grasps on a 30 cm bar, alike but for where they sit along it, the clearance
    policy takes the one in the middle: held at an end, the bar's weight turns it out of the
    fingers. The object is the Euclidean cluster, so a bar split into two segments still has
    its middle where the bar has it."""
    policy = ClearanceAware()
    z = BOX.floor_z + 0.04
    middle, end = grasp(0.65, 0.0, z), grasp(0.65, 0.12, z)
    seg = _bar(labels_split=False)
    assert policy.off_centre(middle, seg) < 0.05
    assert 0.75 < policy.off_centre(end, seg) < 0.85
    context = SelectionContext(BOX, FailureMemory(), seg)
    assert policy.select([end, middle], context) is middle
    split = _bar(labels_split=True)
    half_way = grasp(0.65, 0.075, z, segment=1)  # the middle of segment 1, a quarter of the bar
    assert 0.45 < policy.off_centre(half_way, split) < 0.55
    assert ClearanceAware(off_centre_cost=0.0).cost(end, context, None) < policy.cost(
        end, context, None
    )


def test_clearance_weighs_an_end_more_in_a_grasp_low_over_the_floor() -> None:
    """Held low (the hand closing above the grasp, the fingertips on the object), a bar's end
    costs ``low_off_centre_cost`` rather than ``off_centre_cost``: the end grasp low on the
    bar costs more than a centred grasp would with a recent failure beside it (3), while the
    same end grasp higher up does not."""
    policy = ClearanceAware()
    seg = _bar(labels_split=False)
    context = SelectionContext(BOX, FailureMemory(), seg)
    for z, cost in (
        (BOX.floor_z + 0.03, policy.low_off_centre_cost),
        (BOX.floor_z + 0.045, policy.off_centre_cost),
    ):
        middle, end = grasp(0.65, 0.0, z), grasp(0.65, 0.12, z)
        extra = policy.cost(end, context, None) - policy.cost(middle, context, None)
        assert extra == pytest.approx(cost * policy.off_centre(end, seg), abs=0.01)
        assert (extra > 3.0) == (cost == policy.low_off_centre_cost)
    with pytest.raises(InputError, match="low_off_centre_cost must be >= 0"):
        ClearanceAware(low_off_centre_cost=float("nan"))


def test_clearance_gives_up_an_object_that_resisted_three_grasps() -> None:
    """After three failed grasps at different spots of one plate, its remaining grasps are
    skipped with that reason and a fresh object is taken; after two they are not skipped."""
    seg, on_plate, fresh = _plate_and_fresh_object()
    memory = FailureMemory()
    context = SelectionContext(BOX, memory, seg)
    policy = ClearanceAware()
    for y in (-0.12, 0.12):
        memory.record(grasp(0.65, y, 0.85).T_robot_grasp, "missed")
    assert on_plate not in [a for a, _ in policy.skipped([on_plate], context)]
    memory.record(grasp(0.65, -0.07, 0.85).T_robot_grasp, "missed")
    assert policy.skipped([on_plate, fresh], context) == [
        (on_plate, "the object resisted 3 grasps")
    ]
    assert policy.select([on_plate, fresh], context) is fresh
    assert policy.select([on_plate], context) is None
    with pytest.raises(InputError, match="max_object_failures"):
        ClearanceAware(max_object_failures=0)
    with pytest.raises(InputError, match="off_centre_cost must be >= 0, got -1"):
        ClearanceAware(off_centre_cost=-1.0)


def test_an_object_pushed_along_by_its_failed_grasps_is_still_the_one_that_resisted() -> None:
    """A bracket 12 cm long that each missed grasp pushes 4 cm further along y, with a pipe
    lying 1.5 cm beside it: followed from look to look, the bracket counts its three failures
    and is given up, though each failed spot is left behind it; the pipe beside it inherits
    none of them. Without following (no labels recorded), the bracket would be tried again."""
    rng = np.random.default_rng(3)
    bracket = rng.uniform([0.60, -0.06, 0.82], [0.63, 0.06, 0.825], (400, 3))
    pipe = rng.uniform([0.645, -0.20, 0.82], [0.67, 0.20, 0.83], (500, 3))
    followed, unfollowed = FailureMemory(), FailureMemory()
    policy = ClearanceAware()
    for k in range(3):
        shift = np.array([0.0, 0.04 * k, 0.0])
        seg = segmentation_of(bracket + shift, pipe)
        followed.follow(seg.cloud.points, seg.labels)
        spot = grasp(0.615, 0.04 * k, 0.85).T_robot_grasp
        followed.record(
            spot, "missed", seen_points=seg.cloud.points, labels=seg.labels, segments=(0,)
        )
        unfollowed.record(spot, "missed", seen_points=seg.cloud.points)
    seg = segmentation_of(bracket + np.array([0.0, 0.12, 0.0]), pipe)
    followed.follow(seg.cloud.points, seg.labels)
    assert [f.object_segments for f in followed.failures] == [frozenset({0})] * 3
    on_bracket, on_pipe = grasp(0.615, 0.15, 0.85, segment=0), grasp(0.657, -0.1, 0.85, segment=1)
    skipped = policy.skipped([on_bracket, on_pipe], SelectionContext(BOX, followed, seg))
    assert skipped == [(on_bracket, "the object resisted 3 grasps")]
    assert policy.skipped([on_bracket, on_pipe], SelectionContext(BOX, unfollowed, seg)) == []
    # Taken away, the object is seen no more, and its failures count against nothing.
    seg = segmentation_of(pipe)
    followed.follow(seg.cloud.points, seg.labels)
    assert all(f.object_segments == frozenset() for f in followed.failures)
    with pytest.raises(InputError, match="one entry per point"):
        followed.follow(seg.cloud.points, seg.labels[:-1])
