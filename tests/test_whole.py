"""Grasps around whole objects seen as several segments, and segment labels that follow the
latest frame through the temporal filter."""

from __future__ import annotations

import numpy as np

from affordgrasp.affordances import (
    FeasibilityLabels,
    GraspAffordance,
    TemporalFilter,
    grasp_frame,
    whole_object_affordances,
)
from affordgrasp.execution import ArmKinematics, SeenObstacles
from affordgrasp.geometry import BoxSpec
from affordgrasp.io import PointCloud
from affordgrasp.perception import Segmentation, segment
from affordgrasp.pipeline import labels_in_frame
from affordgrasp.selection import ClearanceAware, FailureMemory, SelectionContext

BOX = BoxSpec(center=(0.62, 0.0, 0.91), size=(0.4, 0.56, 0.22))
FLOOR = BOX.floor_z
CAMERA = np.array([0.1, 0.0, 1.7])


def canal_cloud(rng: np.random.Generator, *, width: float = 0.07, height: float = 0.024):
    """What the head camera sees of a cable canal lying open side up along y at x = 0.62: its
    floor's top (4 mm up), the tops and both faces of its two 4 mm walls; 3.5 mm apart, 1 mm
    noise."""
    step, t, length = 0.0035, 0.004, 0.24
    ys = np.arange(-length / 2, length / 2, step)
    out = []
    inner = width / 2 - t
    for x in np.arange(-inner + step, inner - step / 2, step):  # the floor between the walls
        out += [(0.62 + x, y, FLOOR + t) for y in ys]
    for sx in (-1.0, 1.0):
        for z in np.arange(t + step, height, step):  # inner and outer faces
            out += [(0.62 + sx * inner, y, FLOOR + z) for y in ys]
            out += [(0.62 + sx * width / 2, y, FLOOR + z) for y in ys]
        out += [(0.62 + sx * (width / 2 - t / 2), y, FLOOR + height) for y in ys]  # the top
    p = np.asarray(out) + rng.normal(0.0, 0.001, (len(out), 3))
    return PointCloud(p.astype(np.float32), frame="robot")


def test_a_cable_canal_split_into_segments_gets_grasps_around_all_of_it() -> None:
    """Region growing parts a canal into its floor and walls; the whole-object candidates close
    across the whole canal (its width plus clearance), name the segments they hold as parts,
    and sit between the walls below their tops."""
    seg = segment(canal_cloud(np.random.default_rng(0)), camera_position=CAMERA)
    assert seg.clusters is not None and len(np.unique(seg.clusters[seg.clusters >= 0])) == 1
    assert seg.n_segments >= 2, "region growing did not split the canal"
    whole = whole_object_affordances(seg, box=BOX)
    assert len(whole) >= 4
    for a in whole:
        assert a.source == "whole" and a.whole and a.segment in a.parts
        assert 0.078 <= a.width <= 0.088
        assert abs(a.closing[0]) > 0.99  # across the canal, not along it
        assert abs(a.position[0] - 0.62) < 0.01
        assert FLOOR + 0.008 < a.position[2] < FLOOR + 0.024
    ids = [a.id for a in whole]
    assert ids == list(range(len(whole)))


def test_one_segment_per_cluster_gives_no_whole_object_grasps() -> None:
    """A cluster that is a single segment, or a segmentation without clusters, adds nothing:
    the extractors already close across it."""
    seg = segment(canal_cloud(np.random.default_rng(1)), camera_position=CAMERA)
    one = Segmentation(
        seg.cloud, np.zeros(len(seg.labels), np.int32), seg.normals, seg.curvature,
        seg.camera_position, seg.clusters,
    )  # fmt: skip
    assert whole_object_affordances(one, box=BOX) == []
    unknown = Segmentation(seg.cloud, seg.labels, seg.normals, seg.curvature, seg.camera_position)
    assert whole_object_affordances(unknown, box=BOX) == []


def _grasp(x: float, z: float, *, width: float, segment: int = 0, parts=()) -> GraspAffordance:
    T = grasp_frame(np.array([x, 0.0, z]), np.array([0, 0, -1.0]), np.array([1.0, 0, 0]))
    return GraspAffordance(T, width, segment, "whole" if parts else "oobb", 0.5, parts=parts)


def test_the_filter_keeps_a_whole_object_grasp_apart_from_a_grasp_on_one_of_its_segments() -> None:
    """The floor of a canal and the canal as a whole give grasps at the same spot with the same
    closing line: two clusters, two representatives, the whole one keeping its parts."""
    f = TemporalFilter()
    rng = np.random.default_rng(3)
    for _ in range(10):
        dz = rng.normal(0, 0.001)
        f.update([
            _grasp(0.62, FLOOR + 0.004 + dz, width=0.06),
            _grasp(0.62, FLOOR + 0.014 + dz, width=0.08, parts=(0, 1, 2)),
        ])  # fmt: skip
    reps = f.representatives()
    assert len(reps) == 2
    assert sorted(r.parts for r in reps) == [(), (0, 1, 2)]


def test_representatives_take_the_segment_labels_of_the_latest_frame() -> None:
    """Segment labels are per frame: when the latest frame numbers the two objects the other
    way round, each representative takes the label its object has there, from its member in
    that frame, or from the points around it when that frame did not propose it."""
    f = TemporalFilter()
    near, far = 0.55, 0.70
    for _ in range(9):  # earlier frames: the near object is segment 0, the far one 1
        f.update([_grasp(near, FLOOR + 0.03, width=0.05, segment=0),
                  _grasp(far, FLOOR + 0.03, width=0.05, segment=1)])  # fmt: skip
    latest = [_grasp(far, FLOOR + 0.03, width=0.05, segment=0)]  # only the far one proposed
    f.update(latest)
    pts = np.array([[near + dx, 0.0, FLOOR + 0.03] for dx in (-0.01, 0.0, 0.01)]
                   + [[far + dx, 0.0, FLOOR + 0.03] for dx in (-0.01, 0.0, 0.01)])  # fmt: skip
    labels = np.array([1, 1, 1, 0, 0, 0], np.int32)  # the latest frame's numbering
    seg = Segmentation(
        PointCloud(pts.astype(np.float32), frame="robot"), labels,
        np.tile(np.float32([0, 0, 1]), (6, 1)), np.zeros(6, np.float32), CAMERA,
    )  # fmt: skip
    reps = labels_in_frame(f.clusters(), latest, seg)
    by_x = {round(float(r.position[0]), 2): r.segment for r in reps}
    assert by_x == {near: 1, far: 0}
    assert [r.segment for r in f.representatives()] != [r.segment for r in reps]


def _labelled(a: GraspAffordance) -> GraspAffordance:
    labels = FeasibilityLabels(
        reachable=True, collision_free=True, arm="right", arms=("right",), flipped=False,
        tilt_deg=0.0, roll_deg=0.0, tcp_wxyz_xyz=tuple(a.T_robot_grasp.wxyz_xyz),
        q_grasp=(0.0,) * 8, q_prepose=(0.0,) * 8,
    )  # fmt: skip
    return a.with_(labels=labels)


def test_clearance_takes_a_low_grasp_around_a_whole_object_and_skips_one_on_a_wall() -> None:
    """1.4 cm over the floor: a grasp closing across one 4 mm wall is too low for the fingers,
    one around the whole canal (its walls standing on the floor) is not."""
    seg = segment(canal_cloud(np.random.default_rng(4)), camera_position=CAMERA)
    wall = _labelled(_grasp(0.62 - 0.033, FLOOR + 0.014, width=0.015, segment=1))
    whole = _labelled(_grasp(0.62, FLOOR + 0.014, width=0.08, segment=0, parts=(0, 1, 2)))
    policy = ClearanceAware()
    context = SelectionContext(BOX, FailureMemory(), seg)
    why = dict((id(a), w) for a, w in policy.skipped([wall, whole], context))
    assert why.get(id(wall)) == "too low for the fingers to close"
    assert id(whole) not in why
    assert policy.select([wall, whole], context) is whole


def test_the_hand_may_touch_every_part_of_the_object_it_closes_around() -> None:
    """Seen points in the palm at the grasp do not block a grasp whose segments they belong
    to: a grasp around a whole object names all of its parts, and a part it does not name
    stays in the way."""
    kin = ArmKinematics({"source": BOX})
    T = grasp_frame(np.array([0.62, 0.0, FLOOR + 0.02]), np.array([0, 0, -1.0]),
                    np.array([1.0, 0, 0]))  # fmt: skip
    pad = next(g for g in kin.rigid_hand_geoms("right") if g.name.endswith("palm_pad"))
    centre = T.translation + T.rotation() @ pad.T_tcp_geom.translation
    pts = centre + np.random.default_rng(6).normal(0.0, 0.003, (20, 3))
    obstacles = SeenObstacles(pts, np.repeat([0, 1], 10))
    args = dict(top_z=float(T.translation[2]) + 0.02, approach_height=0.13)
    assert obstacles.sweep_hits(kin, "right", T, own_segment=(0, 1), **args) is None
    hit = obstacles.sweep_hits(kin, "right", T, own_segment=0, **args)
    assert hit is not None and "palm" in hit
