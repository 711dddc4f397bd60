"""The synthetic RGB-D renderer: exact geometry, labels, noise and the cluttered-box generator."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.typing import NDArray

from affordgrasp.errors import InputError
from affordgrasp.geometry import BoxSpec
from affordgrasp.testing import (
    DEFAULT_BOX,
    Cuboid,
    Cylinder,
    Pipe,
    Primitive,
    Table,
    box_walls,
    cluttered_box_scene,
    frame_to_cloud,
    head_camera,
    kinect_noise,
    kinect_sigma,
    labels_at,
    render,
)


def sdf(prim: Primitive, points_robot: NDArray[np.float64]) -> NDArray[np.float64]:
    """Signed distance (m) of points (N, 3) to a primitive's material: < 0 inside, 0 on it."""
    if isinstance(prim, Table):
        return points_robot[:, 2] - prim.height
    assert isinstance(prim, Cuboid | Cylinder | Pipe)
    p = (points_robot - np.asarray(prim.center)) @ prim.R_robot_local
    if isinstance(prim, Cuboid):
        q = np.abs(p) - np.asarray(prim.size) / 2
    else:
        radial = np.hypot(p[:, 0], p[:, 1])
        if isinstance(prim, Cylinder):
            q_r = radial - prim.radius
        else:
            mid = (prim.outer_radius + prim.inner_radius) / 2
            q_r = np.abs(radial - mid) - (prim.outer_radius - prim.inner_radius) / 2
        q = np.stack([q_r, np.abs(p[:, 2]) - prim.length / 2], axis=1)
    return np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(axis=1), 0)


def robot_points(scene_frame, intrinsics, T_robot_camera):  # type: ignore[no-untyped-def]
    cloud = frame_to_cloud(scene_frame, intrinsics)
    return cloud, T_robot_camera.apply(cloud.points.astype(np.float64))


def test_every_labelled_pixel_lies_on_the_surface_of_its_primitive() -> None:
    """Back-projected depth of every pixel is on the surface of the primitive its label names."""
    scene = cluttered_box_scene(0, 8)
    frame = scene.render()
    cloud, pts = robot_points(frame, scene.intrinsics, scene.T_robot_camera)
    labels = labels_at(frame, cloud.pixels)  # type: ignore[arg-type]
    assert np.all(labels >= 0)
    for i, prim in enumerate(scene.primitives):
        on = labels == i
        assert on.sum() > 50, f"primitive {i} is barely visible"
        # float32 depth of ~1.5 m carries ~1e-7 m of rounding.
        assert np.abs(sdf(prim, pts[on])).max() < 2e-6


def test_no_surface_lies_in_front_of_a_rendered_hit() -> None:
    """Points along each ray before its hit are outside every primitive (first hit wins)."""
    scene = cluttered_box_scene(1, 8)
    frame = scene.render()
    _, pts = robot_points(frame, scene.intrinsics, scene.T_robot_camera)
    pick = np.random.default_rng(0).choice(len(pts), 3000, replace=False)
    origin = scene.T_robot_camera.translation
    fractions = np.linspace(0.02, 0.998, 60)
    samples = origin + (pts[pick][:, None, :] - origin) * fractions[None, :, None]
    samples = samples.reshape(-1, 3)
    for prim in scene.primitives:
        assert sdf(prim, samples).min() > -1e-6


def test_depth_of_a_plane_facing_the_camera_is_its_distance_everywhere() -> None:
    """Depth is camera z, not ray length: a plane 1.2 m below a downward camera reads 1.2 m."""
    intrinsics, T_robot_camera = head_camera((0.5, 0.0, 0.0), distance=1.2, elevation_deg=90)
    frame = render([Table(height=0.0)], intrinsics, T_robot_camera)
    np.testing.assert_allclose(frame.depth, 1.2, atol=1e-6)
    assert np.all(frame.labels == 0)
    assert np.abs(frame.normals_camera - np.array([0, 0, -1.0])).max() < 1e-6


def test_a_cuboid_occludes_the_table_with_its_top_at_the_right_depth() -> None:
    """Under a downward camera, pixels inside a cuboid's top read its label and top depth."""
    intrinsics, T_robot_camera = head_camera((0.0, 0.0, 0.0), distance=1.0, elevation_deg=90)
    box = Cuboid(center=(0.0, 0.0, 0.1), size=(0.2, 0.1, 0.2), yaw_or_R=0.3)
    frame = render([Table(height=0.0), box], intrinsics, T_robot_camera)
    cloud, pts = robot_points(frame, intrinsics, T_robot_camera)
    local = (pts - np.asarray(box.center)) @ box.R_robot_local
    inside_top = (np.abs(local[:, 0]) < 0.099) & (np.abs(local[:, 1]) < 0.049)
    lab = labels_at(frame, cloud.pixels)  # type: ignore[arg-type]
    assert inside_top.sum() > 1000
    assert np.all(lab[inside_top] == 1)
    np.testing.assert_allclose(
        frame.depth[cloud.pixels[inside_top, 1], cloud.pixels[inside_top, 0]],  # type: ignore[index]
        0.8,
        atol=1e-6,
    )
    # The image centre sees the cuboid top, 1.0 - 0.2 m away.
    assert frame.labels[240, 320] == 1
    assert frame.depth[240, 320] == pytest.approx(0.8, abs=1e-6)


def test_a_pipe_seen_along_its_axis_shows_its_hole() -> None:
    """Seen down its axis, a standing pipe shows the table through its hole and its top ring."""
    intrinsics, T_robot_camera = head_camera((0.0, 0.0, 0.0), distance=1.0, elevation_deg=90)
    pipe = Pipe(
        center=(0, 0, 0.1), axis=(0, 0, 1), outer_radius=0.05, inner_radius=0.04, length=0.2
    )
    frame = render([Table(height=0.0), pipe], intrinsics, T_robot_camera)
    v, u = 240, 320  # ray through (319.5 + 0.5, 239.5 + 0.5): 1.6 mm off the axis on the table
    assert frame.labels[v, u] == 0
    assert frame.depth[v, u] == pytest.approx(1.0, abs=1e-6)
    # A pixel whose ray meets the top ring (radius 45 mm at the top, 0.8 m away).
    u_ring = round(intrinsics.cx + 0.045 / 0.8 * intrinsics.fx)
    assert frame.labels[240, u_ring] == 1
    assert frame.depth[240, u_ring] == pytest.approx(0.8, abs=1e-6)
    # Rays that enter the hole off-centre hit the inner wall, below the rim.
    # A ray (a, b, 1) meets the inner wall where z * hypot(a, b) equals the inner radius.
    u_wall = round(intrinsics.cx + 0.035 / 0.8 * intrinsics.fx)
    a, b = (u_wall - intrinsics.cx) / intrinsics.fx, (240 - intrinsics.cy) / intrinsics.fy
    assert frame.labels[240, u_wall] == 1
    assert frame.depth[240, u_wall] == pytest.approx(0.04 / np.hypot(a, b), abs=1e-6)
    assert 0.8 < frame.depth[240, u_wall] < 1.0
    solid = Cylinder(center=(0, 0, 0.1), axis=(0, 0, 1), radius=0.05, length=0.2)
    frame_solid = render([Table(height=0.0), solid], intrinsics, T_robot_camera)
    assert frame_solid.labels[v, u] == 1
    assert frame_solid.depth[v, u] == pytest.approx(0.8, abs=1e-6)


def test_a_lying_cylinder_shows_its_curved_side_at_the_analytic_depth() -> None:
    """The top of a lying cylinder is nearest the camera; the silhouette is 2r wide."""
    intrinsics, T_robot_camera = head_camera((0.0, 0.0, 0.0), distance=1.0, elevation_deg=90)
    cyl = Cylinder(center=(0, 0, 0.03), axis=(0, 1, 0), radius=0.03, length=0.3)
    frame = render([Table(height=0.0), cyl], intrinsics, T_robot_camera)
    on = frame.labels == 1
    # The nearest pixel centres are half a pixel (1.1 mm) off the top line: x^2 / 2r = 2e-5 m.
    x = 0.5 / intrinsics.fx * 0.94
    assert frame.depth[on].min() == pytest.approx(1.0 - 0.03 - np.sqrt(0.03**2 - x**2), abs=1e-6)
    # The axis (robot y) runs along the image rows (image right is robot -y); across it, the
    # silhouette at the widest point (z = 0.03) spans 2r at 0.97 m, along it L at 0.94 m or more.
    across = np.count_nonzero(on[:, 320])
    assert abs(across - 2 * 0.03 / 0.97 * intrinsics.fx) <= 2
    along = np.count_nonzero(on[240])
    assert 0.3 / 0.97 * intrinsics.fx - 2 <= along <= 0.3 / 0.94 * intrinsics.fx + 2


def test_box_walls_bound_exactly_the_inner_volume() -> None:
    """Box parts touch the inner volume from outside: floor top at floor_z, walls at its sides."""
    box = BoxSpec(center=(0.62, 0.1, 0.91), size=(0.4, 0.56, 0.22), yaw=0.4)
    parts = box_walls(box, wall_thickness=0.01)
    assert len(parts) == 5
    inner = box.to_box_frame(
        np.random.default_rng(0).uniform(-0.5, 0.5, (20000, 3)) * box.size + box.center
    )
    inside = np.all(np.abs(inner) < np.asarray(box.size) / 2, axis=1)
    samples_robot = inner[inside] @ box.R_robot_box().T + np.asarray(box.center)
    for part in parts:
        assert sdf(part, samples_robot).min() > -1e-9
    sx, sy, sz = box.size
    c = [box.to_box_frame(p.corners_robot()) for p in parts]
    assert c[0][:, 2].max() == pytest.approx(-sz / 2, abs=1e-9)  # floor top
    assert c[1][:, 0].max() == pytest.approx(-sx / 2, abs=1e-9)
    assert c[2][:, 0].min() == pytest.approx(sx / 2, abs=1e-9)
    assert c[3][:, 1].max() == pytest.approx(-sy / 2, abs=1e-9)
    assert c[4][:, 1].min() == pytest.approx(sy / 2, abs=1e-9)
    np.testing.assert_allclose([ci[:, 2].max() for ci in c[1:]], sz / 2, atol=1e-9)  # rims


def test_head_camera_sits_behind_and_above_and_looks_at_the_target() -> None:
    """The camera is at smaller x and higher z than the target, 1 m away, with OpenCV axes."""
    target = np.array([0.62, 0.0, 0.85])
    intrinsics, T_robot_camera = head_camera(target, distance=1.0, elevation_deg=55)
    position = T_robot_camera.translation
    assert position[0] < target[0] and position[2] > target[2]
    assert np.linalg.norm(position - target) == pytest.approx(1.0)
    np.testing.assert_allclose(T_robot_camera.inverse().apply(target), [0, 0, 1.0], atol=1e-9)
    R = T_robot_camera.rotation()
    np.testing.assert_allclose(R[:, 0], [0, -1, 0], atol=1e-9)  # image right = robot -y
    assert R[2, 1] < 0  # image down points down in the world
    assert np.degrees(np.arcsin(-R[2, 2])) == pytest.approx(55)
    hfov = 2 * np.degrees(np.arctan(intrinsics.width / 2 / intrinsics.fx))
    assert hfov == pytest.approx(73.0)
    assert (intrinsics.width, intrinsics.height) == (640, 480)


@pytest.mark.parametrize("z", [0.6, 1.0, 2.0])
def test_kinect_noise_has_the_documented_sigma_and_dropout(z: float) -> None:
    """Axial noise has mean 0 and sigma 0.0012 + 0.0019 (z - 0.4)^2; 1% of pixels drop out."""
    depth = np.full((480, 640), z, dtype=np.float32)
    depth[:10] = 0.0
    noisy = kinect_noise(depth, np.random.default_rng(1), dropout=0.01)
    assert np.all(noisy[:10] == 0)
    valid = noisy[10:] > 0
    assert valid.mean() == pytest.approx(0.99, abs=0.002)
    err = noisy[10:][valid].astype(np.float64) - z
    sigma = 0.0012 + 0.0019 * (z - 0.4) ** 2
    assert kinect_sigma(z) == pytest.approx(sigma)
    assert abs(err.mean()) < 4 * sigma / np.sqrt(valid.sum())
    assert err.std() == pytest.approx(sigma, rel=0.01)


def test_noisy_scene_render_drops_labels_with_the_depth() -> None:
    """Pixels that lose their return in a noisy render have no label either."""
    scene = cluttered_box_scene(2)
    clean = scene.render()
    noisy = scene.render(noise_rng=np.random.default_rng(0))
    assert np.all((noisy.depth > 0) == (noisy.labels >= 0))
    lost = (clean.depth > 0) & (noisy.depth == 0)
    assert 0.005 < lost.sum() / (clean.depth > 0).sum() < 0.015
    assert np.abs(noisy.depth - clean.depth)[noisy.depth > 0].max() < 0.05


def test_frame_to_cloud_keeps_pixels_colours_and_projects_back() -> None:
    """Each point projects onto its own pixel and carries that pixel's colour."""
    scene = cluttered_box_scene(3)
    frame = scene.render()
    cloud = frame_to_cloud(frame, scene.intrinsics)
    assert cloud.frame == "camera"
    assert len(cloud) == int((frame.depth > 0).sum())
    assert cloud.pixels is not None and cloud.colors is not None
    uv = scene.intrinsics.project(cloud.points)
    np.testing.assert_allclose(uv, cloud.pixels, atol=1e-3)
    np.testing.assert_array_equal(cloud.colors, frame.rgb[cloud.pixels[:, 1], cloud.pixels[:, 0]])
    with pytest.raises(InputError, match="intrinsics"):
        frame_to_cloud(frame, head_camera((0, 0, 0), width=320, height=240)[0])


def test_cluttered_scene_is_deterministic_per_seed() -> None:
    """The same seed gives the same scene; another seed gives another one."""
    a, b, c = cluttered_box_scene(5), cluttered_box_scene(5), cluttered_box_scene(6)
    assert a.primitives == b.primitives
    assert a.primitives != c.primitives
    np.testing.assert_array_equal(a.render().depth, b.render().depth)


@pytest.mark.parametrize("seed", range(4))
def test_cluttered_scene_objects_are_inside_the_box_and_do_not_interpenetrate(seed: int) -> None:
    """No object pokes out of the box's inner volume or into another object."""
    scene = cluttered_box_scene(seed, 8)
    rng = np.random.default_rng(seed)
    objects = [scene.primitives[i] for i in scene.object_indices]
    assert len(objects) == 8
    assert scene.object_indices == tuple(range(6, 14))
    for k, obj in enumerate(objects):
        corners = obj.corners_robot()
        assert corners is not None
        lo, hi = corners.min(0), corners.max(0)
        samples = rng.uniform(lo, hi, (4000, 3))
        samples = samples[sdf(obj, samples) < 0]
        assert len(samples) > 100
        assert np.all(scene.box.contains(samples))
        for j, other in enumerate(objects):
            if j != k:
                assert sdf(other, samples).min() > -1e-4, f"objects {k} and {j} interpenetrate"


def test_touching_cuboids_share_a_face() -> None:
    """With touch_probability 1, a second cuboid is placed flush against the first."""
    scene = cluttered_box_scene(11, 2, kinds=("cuboid",), touch_probability=1.0)
    a, b = (scene.primitives[i] for i in scene.object_indices)
    assert isinstance(a, Cuboid) and isinstance(b, Cuboid)
    # Points on b's surface facing a: sample b's surface densely and take the nearest to a.
    rng = np.random.default_rng(0)
    local = rng.uniform(-0.5, 0.5, (200000, 3)) * np.asarray(b.size)
    face = rng.integers(0, 3, len(local))
    local[np.arange(len(local)), face] = np.sign(local[np.arange(len(local)), face]) * (
        np.asarray(b.size)[face] / 2
    )
    surface_b = local @ b.R_robot_local.T + np.asarray(b.center)
    gap = sdf(a, surface_b)
    assert gap.min() > -1e-6
    assert gap.min() < 1e-3


def test_rendering_a_cluttered_scene_is_deterministic() -> None:
    """Rendering the same 640x480 scene twice gives the same depth, colours and labels."""
    scene = cluttered_box_scene(4, 8)
    a, b = scene.render(), scene.render()
    np.testing.assert_array_equal(a.depth, b.depth)
    np.testing.assert_array_equal(a.rgb, b.rgb)
    np.testing.assert_array_equal(a.labels, b.labels)


def test_scene_spec_carries_the_camera_box_and_objects() -> None:
    """The scene's SceneSpec has its camera pose, box, intrinsics and object list."""
    scene = cluttered_box_scene(0)
    spec = scene.scene_spec()
    assert spec.box == DEFAULT_BOX == scene.box
    assert spec.intrinsics == scene.intrinsics
    np.testing.assert_allclose(spec.T_robot_camera.wxyz_xyz, scene.T_robot_camera.wxyz_xyz)
    assert [o["kind"] for o in spec.extra["objects"]] == [
        type(scene.primitives[i]).__name__.lower() for i in scene.object_indices
    ]


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda: Pipe((0, 0, 0), (0, 0, 1), 0.02, 0.03, 0.1), "inner_radius"),
        (lambda: Cylinder((0, 0, 0), (0, 0, 0), 0.02, 0.1), "axis"),
        (lambda: Cuboid((0, 0, 0), (0.1, -0.1, 0.1)), "size"),
        (lambda: Cuboid((0, 0, 0), (0.1, 0.1, 0.1), np.diag([1.0, 1.0, -1.0])), "rotation"),
        (lambda: Cuboid((0, 0, 0), (0.1, 0.1, 0.1), color=(0, 0, 300)), "color"),
        (lambda: head_camera((0, 0, 0), elevation_deg=0), "elevation"),
        (lambda: cluttered_box_scene(0, 60, max_attempts=20), "fewer objects"),
        (lambda: render([Table(0.0), "cube"], *head_camera((0, 0, 0))), "Primitive"),  # type: ignore[list-item]
    ],
)
def test_bad_arguments_raise_input_errors_that_say_what_is_wrong(make, message) -> None:  # type: ignore[no-untyped-def]
    """Malformed shapes, cameras and scene requests raise InputError naming the problem."""
    with pytest.raises(InputError, match=message):
        make()
