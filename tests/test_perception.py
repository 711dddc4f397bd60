"""Step I: crop to the box, voxel grid, outliers, normals, Euclidean clusters and region growing."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.typing import NDArray

from affordgrasp.errors import BoxEmptyError, EmptyCloudError, InputError
from affordgrasp.geometry import SE3, BoxSpec
from affordgrasp.io import CameraIntrinsics, PointCloud
from affordgrasp.perception import (
    PreprocessConfig,
    RadiusGraph,
    Segmentation,
    SegmentationConfig,
    crop_to_box,
    estimate_normals,
    preprocess,
    radius_outlier_mask,
    segment,
    segment_frame,
    statistical_outlier_mask,
    voxel_downsample,
)
from affordgrasp.testing import (
    DEFAULT_BOX,
    Cuboid,
    Cylinder,
    Pipe,
    Primitive,
    RenderedFrame,
    Table,
    box_walls,
    cluttered_box_scene,
    frame_to_cloud,
    head_camera,
    kinect_noise,
    labels_at,
    render,
)

BOX = DEFAULT_BOX
FLOOR = BOX.floor_z
N_FIXED = 6  # table, floor and four walls come first in every scene below


def _Ry(angle: float) -> NDArray[np.float64]:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _Rz(angle: float) -> NDArray[np.float64]:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def plate(side: int, tilt_deg: float, *, valley: bool) -> Cuboid:
    """A 10 x 12 x 1.2 cm plate tilted about the robot x axis; two of them meet along x.

    ``side`` (+1 or -1) picks the half along y; their top faces meet on the line y = 0 at 6 cm
    above the floor, as a ridge or (``valley``) a valley, with ``2 * tilt_deg`` between normals.
    """
    tilt = np.radians(tilt_deg) * (1 if valley else -1) * side
    R = _Rz(np.pi / 2) @ _Ry(tilt)  # local x (slope direction) along robot y
    down_slope = R @ np.array([side, 0.0, 0.0])
    normal = R @ np.array([0.0, 0.0, 1.0])
    crease = np.array([BOX.center[0], 0.0, FLOOR + 0.06])
    center = crease + down_slope * 0.05 - normal * 0.006
    return Cuboid(tuple(center), (0.10, 0.12, 0.012), tuple(map(tuple, R)))


def box_scene(
    objects: Sequence[Primitive], *, box: BoxSpec = BOX, elevation_deg: float = 55.0
) -> tuple[list[Primitive], CameraIntrinsics, SE3]:
    """Table, box and ``objects`` (labels N_FIXED...), and a head camera 1 m from the box."""
    primitives: list[Primitive] = [Table(box.floor_z - 0.01), *box_walls(box), *objects]
    look_at = (box.center[0], box.center[1], box.floor_z + 0.05)
    intrinsics, T_robot_camera = head_camera(
        look_at, elevation_deg=elevation_deg, azimuth_deg=float(np.degrees(box.yaw))
    )
    return primitives, intrinsics, T_robot_camera


def noisy(frame: RenderedFrame, seed: int) -> RenderedFrame:
    return frame.with_depth(kinect_noise(frame.depth, np.random.default_rng(seed)))


def composition(seg: Segmentation, frame: RenderedFrame) -> list[dict[int, int]]:
    """For each segment, how many of its points come from each primitive."""
    truth = labels_at(frame, seg.cloud.pixels)  # type: ignore[arg-type]
    out = []
    for idx in seg.segment_indices():
        values, counts = np.unique(truth[idx], return_counts=True)
        out.append(dict(zip(values.tolist(), counts.tolist(), strict=True)))
    return out


def purity(parts: dict[int, int]) -> float:
    return max(parts.values()) / sum(parts.values())


def owner(parts: dict[int, int]) -> int:
    return max(parts, key=lambda k: parts[k])


# --- crop -----------------------------------------------------------------------------------


@pytest.mark.parametrize("yaw", [0.0, 0.6, -2.2])
def test_crop_removes_every_wall_floor_and_table_point_and_keeps_the_objects(yaw: float) -> None:
    """Noisy or not, no box or table point survives preprocessing, and, without noise, every
    object point inside the box less the margins survives the crop."""
    box = BoxSpec(center=(0.62, 0.05, 0.91), size=(0.4, 0.56, 0.22), yaw=yaw)
    scene = cluttered_box_scene(3, 6, box=box)
    cfg = PreprocessConfig()
    for frame in (scene.render(), scene.render(noise_rng=np.random.default_rng(1))):
        cloud = frame_to_cloud(frame, scene.intrinsics)
        kept = preprocess(cloud, scene.T_robot_camera, box, config=cfg)
        truth = labels_at(frame, kept.pixels)  # type: ignore[arg-type]
        assert len(kept) > 1000
        assert set(np.unique(truth)) <= set(scene.object_indices)
    frame = scene.render()
    cloud = frame_to_cloud(frame, scene.intrinsics)
    cropped = crop_to_box(cloud, scene.T_robot_camera, box, config=cfg)
    truth_all = labels_at(frame, cloud.pixels)  # type: ignore[arg-type]
    p_box = box.to_box_frame(scene.T_robot_camera.apply(cloud.points))
    half = np.asarray(box.size) / 2
    inside = (
        np.all(np.abs(p_box[:, :2]) < half[:2] - cfg.wall_margin - 1e-4, axis=1)
        & (p_box[:, 2] > -half[2] + cfg.floor_margin + 1e-4)
        & (p_box[:, 2] < half[2] + cfg.above_rim - 1e-4)
    )
    wanted = inside & np.isin(truth_all, scene.object_indices)
    assert wanted.sum() > 2000
    kept_pixels = {tuple(px) for px in cropped.pixels.tolist()}  # type: ignore[union-attr]
    assert all(tuple(px) in kept_pixels for px in cloud.pixels[wanted].tolist())  # type: ignore[index]
    assert cropped.frame == "robot"


box_strategy = st.builds(
    lambda cx, cy, cz, sx, sy, sz, yaw: BoxSpec(center=(cx, cy, cz), size=(sx, sy, sz), yaw=yaw),
    st.floats(-1, 1),
    st.floats(-1, 1),
    st.floats(0, 1.5),
    st.floats(0.1, 0.8),
    st.floats(0.1, 0.8),
    st.floats(0.05, 0.5),
    st.floats(-np.pi, np.pi),
)
pose_strategy = st.builds(
    lambda q, t: SE3(np.concatenate([q, t])),
    st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(
        lambda q: float(np.linalg.norm(q)) > 0.1
    ),
    st.lists(st.floats(-2, 2), min_size=3, max_size=3),
)


@settings(max_examples=60, deadline=None)
@given(box=box_strategy, T_robot_camera=pose_strategy, seed=st.integers(0, 2**31))
def test_crop_agrees_with_transforming_every_point_for_any_box_pose(
    box: BoxSpec, T_robot_camera: SE3, seed: int
) -> None:
    """The crop keeps exactly the points that lie in the shrunk box once transformed, for any
    camera pose, box pose and yaw (points within 0.1 mm of a face are not judged)."""
    rng = np.random.default_rng(seed)
    cfg = PreprocessConfig(wall_margin=0.01, floor_margin=0.008, above_rim=0.05)
    # Half the points near the box (so some are inside), half anywhere in front of the camera.
    near = rng.uniform(-0.7, 0.7, (500, 3)) * np.asarray(box.size) + np.asarray(box.center)
    points_camera = np.concatenate(
        [T_robot_camera.inverse().apply(near), rng.uniform(-2, 2, (500, 3))]
    ).astype(np.float32)
    pixels = np.stack([np.arange(len(points_camera)), np.zeros(len(points_camera))], 1)
    cloud = PointCloud(points_camera, pixels=pixels.astype(np.int32))
    p_box = box.to_box_frame(T_robot_camera.apply(points_camera.astype(np.float64)))
    lo = np.array([*(-np.asarray(box.size[:2]) / 2 + 0.01), box.floor_z - box.center[2] + 0.008])
    hi = np.array([*(np.asarray(box.size[:2]) / 2 - 0.01), box.top_z - box.center[2] + 0.05])
    in_front = points_camera[:, 2] > 0
    inside = np.all((p_box >= lo) & (p_box <= hi), axis=1) & in_front
    margin = np.minimum(np.abs(p_box - lo), np.abs(p_box - hi)).min(axis=1)
    judged = margin > 1e-4
    try:
        cropped = crop_to_box(cloud, T_robot_camera, box, config=cfg)
    except BoxEmptyError:
        assert not inside[judged].any()
        return
    kept = np.zeros(len(points_camera), bool)
    kept[cropped.pixels[:, 0]] = True  # type: ignore[index]
    np.testing.assert_array_equal(kept[judged], inside[judged])
    expected_robot = T_robot_camera.apply(points_camera[cropped.pixels[:, 0]].astype(np.float64))  # type: ignore[index]
    np.testing.assert_allclose(cropped.points, expected_robot, atol=1e-5)


def test_non_finite_and_zero_depth_points_are_dropped_by_the_crop() -> None:
    """NaN, inf and zero-depth points never reach the robot-frame cloud, even with an
    axis-aligned camera whose transform multiplies some coordinates by zero."""
    T_robot_camera = SE3.from_rotation_and_translation(
        np.array([[1.0, 0, 0], [0, -1, 0], [0, 0, -1]]), [0.62, 0.0, 1.6]
    )
    good = T_robot_camera.inverse().apply(np.array([[0.62, 0.0, 0.9], [0.6, 0.1, 0.95]]))
    bad = np.array(
        [[np.nan, 0, 0.7], [np.inf, 0, 0.7], [0, -np.inf, 0.7], [0, 0, np.nan], [0, 0, 0]]
    )
    bad[:, :2] += good[0, :2]
    cloud = PointCloud(np.concatenate([good, bad]).astype(np.float32))
    box = BoxSpec(center=(0.62, 0.0, 0.91), size=(0.4, 0.56, 0.22))
    out = crop_to_box(cloud, T_robot_camera, box, config=PreprocessConfig())
    assert len(out) == 2
    assert np.all(np.isfinite(out.points))


# --- errors -----------------------------------------------------------------------------------


def test_nan_and_inf_only_input_raises_empty_cloud_error() -> None:
    """A cloud of only NaN, inf and zero-depth points raises EmptyCloudError, not BoxEmptyError."""
    pts = np.array([[np.nan, 0, 1], [np.inf, 1, 1], [0, 0, -np.inf], [0.1, 0.2, 0.0]], np.float32)
    with pytest.raises(EmptyCloudError, match="none is finite"):
        segment_frame(PointCloud(pts), SE3.identity(), BOX)


def test_empty_input_raises_empty_cloud_error() -> None:
    """A cloud without any point raises EmptyCloudError."""
    with pytest.raises(EmptyCloudError, match="empty"):
        preprocess(PointCloud(np.zeros((0, 3), np.float32)), SE3.identity(), BOX)


def test_an_empty_box_raises_box_empty_error_that_names_the_box() -> None:
    """A box with nothing in it raises BoxEmptyError saying where the box is and what to check."""
    primitives, intrinsics, T_robot_camera = box_scene([])
    frame = noisy(render(primitives, intrinsics, T_robot_camera), 0)
    cloud = frame_to_cloud(frame, intrinsics)
    with pytest.raises(
        BoxEmptyError, match=r"center \[0\.620, 0\.000, 0\.910\].*world_from_camera"
    ):
        segment_frame(cloud, T_robot_camera, BOX)


def test_a_wrong_camera_pose_raises_box_empty_error() -> None:
    """A camera pose that puts the whole cloud far from the box raises BoxEmptyError."""
    scene = cluttered_box_scene(0, 4)
    cloud = frame_to_cloud(scene.render(), scene.intrinsics)
    T_wrong = SE3.from_rotation_and_translation(np.eye(3), [5.0, 5.0, 5.0])
    with pytest.raises(BoxEmptyError, match="check world_from_camera"):
        preprocess(cloud, T_wrong, scene.box)


@pytest.mark.parametrize(
    ("make", "field"),
    [
        (lambda: PreprocessConfig(voxel_size=-0.001), "voxel_size"),
        (lambda: PreprocessConfig(wall_margin=float("nan")), "wall_margin"),
        (lambda: PreprocessConfig(outlier_radius=0.0), "outlier_radius"),
        (lambda: PreprocessConfig(min_neighbors=-1), "min_neighbors"),
        (lambda: PreprocessConfig(min_neighbors=2.5), "min_neighbors"),
        (lambda: PreprocessConfig(statistical_std_ratio=0.0), "statistical_std_ratio"),
        (lambda: SegmentationConfig(cluster_tolerance=0.0), "cluster_tolerance"),
        (lambda: SegmentationConfig(normal_rings=0), "normal_rings"),
        (lambda: SegmentationConfig(smoothness_deg=95.0), "smoothness_deg"),
        (lambda: SegmentationConfig(curvature_threshold=0.0), "curvature_threshold"),
        (lambda: SegmentationConfig(curvature_noise_factor=-1.0), "curvature_noise_factor"),
        (lambda: SegmentationConfig(min_cluster_size=50, max_cluster_size=10), "max_cluster_size"),
    ],
)
def test_configs_reject_bad_values_naming_the_field(make: object, field: str) -> None:
    """Every config checks its values where it is built and names the bad field."""
    with pytest.raises(InputError, match=field):
        make()  # type: ignore[operator]


def test_configs_are_keyword_only_and_their_repr_shows_every_value() -> None:
    """Configs take keywords only, and repr lists each field with its value."""
    with pytest.raises(TypeError):
        PreprocessConfig(0.004)  # type: ignore[misc]
    assert "voxel_size=0.006" in repr(PreprocessConfig(voxel_size=0.006))
    assert "smoothness_deg=12.5" in repr(SegmentationConfig(smoothness_deg=12.5))


# --- voxel grid and outliers ------------------------------------------------------------------


def test_voxel_downsample_keeps_one_measured_point_per_occupied_voxel() -> None:
    """Each occupied voxel keeps exactly one of its own input points, with that point's pixel and
    colour, and the one kept is the one nearest the voxel centre."""
    rng = np.random.default_rng(0)
    pts = rng.uniform(0, 0.05, (5000, 3)).astype(np.float32)
    colors = rng.integers(0, 255, (5000, 3)).astype(np.uint8)
    pixels = np.stack([np.arange(5000), np.arange(5000) % 7], 1).astype(np.int32)
    cloud = PointCloud(pts, colors, pixels)
    voxel = 0.01
    out = voxel_downsample(cloud, voxel)
    src = out.pixels[:, 0]  # type: ignore[index]
    np.testing.assert_array_equal(out.points, pts[src])
    np.testing.assert_array_equal(out.colors, colors[src])  # type: ignore[arg-type]
    origin = pts.min(axis=0)
    cell = lambda p: np.floor((p - origin) / voxel).astype(int)  # noqa: E731
    kept_cells = [tuple(c) for c in cell(out.points)]
    assert len(set(kept_cells)) == len(kept_cells)
    assert set(kept_cells) == {tuple(c) for c in cell(pts)}
    centre = (cell(pts) + 0.5) * voxel + origin
    d = np.linalg.norm(pts - centre, axis=1)
    best = {}
    for k, c in enumerate(map(tuple, cell(pts))):
        if c not in best or d[k] < d[best[c]]:
            best[c] = k
    assert {best[c] for c in kept_cells} == set(src.tolist())
    assert np.all(np.diff(src) > 0), "input order is kept"


def test_voxel_size_zero_keeps_the_cloud_and_negative_is_rejected() -> None:
    """Voxel size 0 keeps every point; a negative one raises InputError."""
    cloud = PointCloud(np.random.default_rng(1).uniform(0, 1, (50, 3)).astype(np.float32))
    assert len(voxel_downsample(cloud, 0.0)) == 50
    with pytest.raises(InputError, match="voxel_size"):
        voxel_downsample(cloud, -1.0)


def test_outlier_filters_drop_isolated_points_and_keep_a_surface() -> None:
    """Stray points go and every point of a densely sampled plane, corners included, stays under
    the radius filter; the statistical filter also drops the strays."""
    rng = np.random.default_rng(2)
    g = np.stack(np.meshgrid(np.arange(40), np.arange(40)), -1).reshape(-1, 2) * 0.004
    plane = np.c_[g, np.zeros(len(g))]
    stray = rng.uniform(0.3, 1.0, (30, 3))
    points = np.concatenate([plane, stray])
    keep = radius_outlier_mask(RadiusGraph.build(points, 0.009), 5)
    assert keep[: len(plane)].all()
    assert not keep[len(plane) :].any()
    keep_stat = statistical_outlier_mask(points, 8, 2.0)
    assert not keep_stat[len(plane) :].any()
    assert keep_stat[: len(plane)].mean() > 0.95
    cfg = PreprocessConfig(statistical_neighbors=8, voxel_size=0.0, wall_margin=0.0)
    cloud = PointCloud((points + np.array([0.5, 0.0, 0.81])).astype(np.float32))
    out = preprocess(
        cloud, SE3.identity(), BoxSpec(center=(0.5, 0, 1.2), size=(2, 2, 0.8)), config=cfg
    )
    assert len(plane) * 0.95 < len(out) <= len(plane)


def test_flying_pixels_at_depth_edges_do_not_make_segments() -> None:
    """Mixed depths between an object's edge and the floor behind it (a real sensor's flying
    pixels) stay a small minority of any segment and of all segmented points."""
    scene = cluttered_box_scene(4, 6)
    clean = scene.render()
    rng = np.random.default_rng(3)
    z = clean.depth
    flying = z.copy()
    for shift in ((0, 1), (1, 0), (0, -1), (-1, 0)):
        behind = np.roll(z, shift, axis=(0, 1))
        edge = (z > 0) & (behind - z > 0.02) & (flying == z)
        flying[edge] = (z + rng.uniform(0.1, 0.9, z.shape) * (behind - z))[edge]
    frame = clean.with_depth(kinect_noise(flying, rng))
    cloud = frame_to_cloud(frame, scene.intrinsics)
    air = np.abs(flying - z) > 0.015
    cropped = crop_to_box(cloud, scene.T_robot_camera, scene.box, config=PreprocessConfig())
    assert air[cropped.pixels[:, 1], cropped.pixels[:, 0]].sum() > 300  # type: ignore[index]
    seg = segment_frame(cloud, scene.T_robot_camera, scene.box)
    in_air = air[seg.cloud.pixels[:, 1], seg.cloud.pixels[:, 0]]  # type: ignore[index]
    for idx in seg.segment_indices():
        assert in_air[idx].mean() < 0.3
    assert in_air[seg.labels >= 0].mean() < 0.03


# --- normals ----------------------------------------------------------------------------------


def test_normals_face_the_camera_and_match_the_true_surface_normals() -> None:
    """On noisy tiles and a cylinder, normals point towards the camera and lie within a few
    degrees of the renderer's exact normals."""
    objects = [
        Cuboid((0.55, -0.12, FLOOR + 0.02), (0.12, 0.09, 0.04), 0.4),
        Cylinder((0.68, 0.08, FLOOR + 0.03), (0.3, 1.0, 0.0), 0.03, 0.16),
    ]
    primitives, intrinsics, T_robot_camera = box_scene(objects)
    frame = noisy(render(primitives, intrinsics, T_robot_camera), 5)
    seg = segment_frame(frame_to_cloud(frame, intrinsics), T_robot_camera, BOX)
    p = seg.cloud.points.astype(np.float64)
    to_camera = T_robot_camera.translation - p
    assert np.all(np.einsum("nd,nd->n", seg.normals, to_camera) >= 0)
    np.testing.assert_allclose(np.linalg.norm(seg.normals, axis=1), 1.0, atol=1e-5)
    px = seg.cloud.pixels
    truth = frame.normals_camera[px[:, 1], px[:, 0]] @ T_robot_camera.rotation().T  # type: ignore[index]
    angle = np.degrees(np.arccos(np.clip(np.einsum("nd,nd->n", truth, seg.normals), -1, 1)))
    assert np.median(angle) < 4.0
    assert seg.curvature.min() >= 0 and seg.curvature.max() <= 1 / 3 + 1e-6


def test_estimate_normals_of_a_plane_are_its_normal() -> None:
    """A noise-free plane's normals equal its normal, turned to the camera, and curvature is ~0."""
    g = np.stack(np.meshgrid(np.arange(30), np.arange(30)), -1).reshape(-1, 2) * 0.004
    n_true = np.array([0.0, 0.6, 0.8])
    u = np.array([1.0, 0.0, 0.0])
    v = np.cross(n_true, u)
    pts = g[:, :1] * u + g[:, 1:] * v
    normals, curvature = estimate_normals(pts, camera_position=-n_true)
    np.testing.assert_allclose(normals, np.broadcast_to(-n_true, normals.shape), atol=1e-5)
    assert curvature.max() < 1e-6


# --- segmentation -----------------------------------------------------------------------------


def test_separated_objects_give_one_pure_segment_each() -> None:
    """Three tiles apart from each other give exactly three segments, one per tile, each holding
    only that tile's points."""
    tiles = [
        Cuboid((0.55, -0.15, FLOOR + 0.0075), (0.10, 0.08, 0.015), 0.3),
        Cuboid((0.70, 0.0, FLOOR + 0.0075), (0.10, 0.08, 0.015), -0.5),
        Cuboid((0.55, 0.15, FLOOR + 0.0075), (0.10, 0.08, 0.015), 1.2),
    ]
    primitives, intrinsics, T_robot_camera = box_scene(tiles)
    clean = render(primitives, intrinsics, T_robot_camera)
    for seed in (0, 1):
        frame = noisy(clean, seed)
        seg = segment_frame(frame_to_cloud(frame, intrinsics), T_robot_camera, BOX)
        parts = composition(seg, frame)
        assert seg.n_segments == 3
        assert sorted(owner(p) for p in parts) == [6, 7, 8]
        assert all(purity(p) == 1.0 for p in parts)


@pytest.mark.parametrize("valley", [False, True], ids=["ridge", "valley"])
def test_two_touching_boxes_meeting_at_an_angle_give_two_segments(valley: bool) -> None:
    """Two plates whose top faces touch along a line at 60 degrees (a ridge or a valley) are one
    Euclidean cluster, yet region growing gives exactly two segments, one per plate."""
    primitives, intrinsics, T_robot_camera = box_scene(
        [plate(+1, 30, valley=valley), plate(-1, 30, valley=valley)]
    )
    clean = render(primitives, intrinsics, T_robot_camera)
    for seed in (0, 1, 2):
        frame = noisy(clean, seed)
        cloud = frame_to_cloud(frame, intrinsics)
        seg = segment_frame(cloud, T_robot_camera, BOX)
        parts = composition(seg, frame)
        assert seg.n_segments == 2
        assert {owner(p) for p in parts} == {6, 7}
        assert all(purity(p) > 0.97 for p in parts)
        merged = segment_frame(
            cloud,
            T_robot_camera,
            BOX,
            segmentation_config=SegmentationConfig(smoothness_deg=89.0, curvature_threshold=1.0),
        )
        assert merged.n_segments == 1, "without region growing's tests they are one cluster"


@pytest.mark.parametrize(
    "shape",
    [
        Cylinder((0.62, 0.0, FLOOR + 0.025), (1.0, 0.0, 0.0), 0.025, 0.15),
        Cylinder((0.62, 0.0, FLOOR + 0.025), (0.0, 1.0, 0.0), 0.025, 0.15),
        Cylinder((0.62, 0.0, FLOOR + 0.025), (0.7, 0.7, 0.0), 0.025, 0.15),
        Pipe((0.62, 0.0, FLOOR + 0.03), (0.7, 0.7, 0.0), 0.03, 0.024, 0.15),
    ],
    ids=["cylinder-along-view", "cylinder-across-view", "cylinder-diagonal", "pipe"],
)
def test_a_5cm_cylinder_is_not_shattered(shape: Cylinder | Pipe) -> None:
    """A 5 cm cylinder (or 6 cm pipe) lying in the box gives at most two segments (side and end
    face), and the biggest holds at least 75% of its points."""
    primitives, intrinsics, T_robot_camera = box_scene([shape])
    clean = render(primitives, intrinsics, T_robot_camera)
    for seed in (0, 1, 2):
        frame = noisy(clean, seed)
        seg = segment_frame(frame_to_cloud(frame, intrinsics), T_robot_camera, BOX)
        sizes = [len(i) for i in seg.segment_indices()]
        assert 1 <= seg.n_segments <= 2
        assert sizes[0] >= 0.75 * len(seg.cloud)


def test_cluttered_boxes_give_most_objects_a_segment_and_segments_lie_on_objects() -> None:
    """In noisy cluttered boxes, at least 95% of the objects with 300 visible pixels get a
    segment of their own, and at least 95% of the segments lie on one object (> 80% of points)."""
    covered = visible = pure = n_segments = 0
    for seed in range(6):
        scene = cluttered_box_scene(seed, 6)
        frame = scene.render(noise_rng=np.random.default_rng(seed + 50))
        seg = segment_frame(
            frame_to_cloud(frame, scene.intrinsics), scene.T_robot_camera, scene.box
        )
        parts = composition(seg, frame)
        on_object = [p for p in parts if purity(p) > 0.8 and owner(p) in scene.object_indices]
        seen = [o for o in scene.object_indices if (frame.labels == o).sum() >= 300]
        visible += len(seen)
        covered += len({owner(p) for p in on_object} & set(seen))
        pure += len(on_object)
        n_segments += seg.n_segments
    assert covered >= 0.95 * visible
    assert pure >= 0.95 * n_segments


def test_labels_are_contiguous_ordered_by_size_and_above_the_minimum() -> None:
    """Labels run 0..K-1 by decreasing size, unassigned points are -1, and no segment is below
    min_segment_size."""
    scene = cluttered_box_scene(9, 6)
    frame = scene.render(noise_rng=np.random.default_rng(0))
    cfg = SegmentationConfig(min_segment_size=40)
    seg = segment_frame(
        frame_to_cloud(frame, scene.intrinsics),
        scene.T_robot_camera,
        scene.box,
        segmentation_config=cfg,
    )
    assert seg.labels.dtype == np.int32 and seg.labels.min() >= -1
    sizes = [len(i) for i in seg.segment_indices()]
    assert set(np.unique(seg.labels[seg.labels >= 0])) == set(range(seg.n_segments))
    assert sizes == sorted(sizes, reverse=True)
    assert min(sizes) >= 40
    np.testing.assert_allclose(seg.camera_position, scene.T_robot_camera.translation)


def test_segment_frame_equals_preprocess_then_segment() -> None:
    """segment_frame (which reuses the outlier filter's neighbour pairs) gives the same result as
    calling preprocess and segment one after the other."""
    scene = cluttered_box_scene(2, 6)
    cloud = frame_to_cloud(scene.render(noise_rng=np.random.default_rng(2)), scene.intrinsics)
    a = segment_frame(cloud, scene.T_robot_camera, scene.box)
    pre = preprocess(cloud, scene.T_robot_camera, scene.box)
    b = segment(pre, camera_position=scene.T_robot_camera.translation)
    np.testing.assert_array_equal(a.cloud.points, b.cloud.points)
    np.testing.assert_array_equal(a.labels, b.labels)
    np.testing.assert_allclose(a.normals, b.normals, atol=1e-6)


def test_segment_rejects_a_bad_camera_position_and_accepts_an_empty_cloud() -> None:
    """A camera position that is not 3 finite numbers raises InputError; an empty cloud gives an
    empty segmentation."""
    cloud = PointCloud(np.zeros((0, 3), np.float32), frame="robot")
    with pytest.raises(InputError, match="camera_position"):
        segment(cloud, camera_position=[0.0, np.nan, 1.0])
    empty = segment(cloud, camera_position=[0.0, 0.0, 1.0])
    assert empty.n_segments == 0 and empty.normals.shape == (0, 3)


def test_a_full_640x480_frame_is_segmented_the_same_way_every_time() -> None:
    """A full noisy cluttered frame (about 230k points) goes through step I and gives the same
    labels on a second run (speed is bench/bench_pipeline.py's job, not a test's)."""
    scene = cluttered_box_scene(1, 6)
    cloud = frame_to_cloud(scene.render(noise_rng=np.random.default_rng(1)), scene.intrinsics)
    assert len(cloud) > 200_000
    a = segment_frame(cloud, scene.T_robot_camera, scene.box)
    b = segment_frame(cloud, scene.T_robot_camera, scene.box)
    assert a.n_segments >= 3
    np.testing.assert_array_equal(a.labels, b.labels)
