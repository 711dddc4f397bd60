"""Steps II and III on real geometry: sampled and ray-cast pipes, plates and bars in a box."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from numpy.typing import NDArray

from affordgrasp.affordances import (
    AffordanceExtractor,
    ExtractorConfig,
    FeasibilityLabels,
    GraspAffordance,
    OobbExtractor,
    PcaExtractor,
    _extractors,
    closing_from_principal_axes,
    extract_affordances,
    extractor_names,
    get_extractor,
    grasp_frame,
    manual_affordance,
    oriented_bounding_box,
    oriented_bounding_box_pca,
    pca,
    points_under_line,
    register_extractor,
)
from affordgrasp.errors import InputError
from affordgrasp.geometry import SE3, BoxSpec
from affordgrasp.io import PointCloud
from affordgrasp.perception import Segmentation
from affordgrasp.testing import (
    Cuboid,
    Pipe,
    box_walls,
    frame_to_cloud,
    head_camera,
    kinect_noise,
    render,
)

BOX = BoxSpec(center=(0.6, 0.0, 0.1), size=(0.5, 0.4, 0.2))  # floor at z = 0
CAMERA = np.array([0.2, 0.0, 1.0])  # above and in front of the box, like the head camera
CFG = ExtractorConfig()


def _horizontal(yaw: float) -> NDArray[np.float64]:
    return np.array([np.cos(yaw), np.sin(yaw), 0.0])


def sample_pipe(
    rng: np.random.Generator,
    *,
    yaw: float,
    radius: float = 0.025,
    length: float = 0.3,
    center_xy: tuple[float, float] = (0.6, 0.0),
    n: int = 4000,
    sigma: float = 0.0015,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Visible side of a pipe lying on the box floor: points (M, 3) and unit normals (M, 3)."""
    a = _horizontal(yaw)
    b = _horizontal(yaw + np.pi / 2)
    center = np.array([*center_xy, radius])
    theta = rng.uniform(0, 2 * np.pi, n)
    t = rng.uniform(-length / 2, length / 2, n)
    normals = np.cos(theta)[:, None] * b + np.sin(theta)[:, None] * np.array([0, 0, 1.0])
    points = center + t[:, None] * a + radius * normals
    visible = np.einsum("ij,ij->i", CAMERA - points, normals) > 0
    points = points[visible] + rng.normal(0, sigma, (int(visible.sum()), 3))
    return points, normals[visible]


def sample_cuboid(
    rng: np.random.Generator,
    *,
    size: tuple[float, float, float],
    yaw: float = 0.0,
    center_xy: tuple[float, float] = (0.6, 0.0),
    density: float = 60000.0,
    sigma: float = 0.0015,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Visible faces of a cuboid resting on the box floor (``density`` points per m²)."""
    half = np.asarray(size) / 2
    R = np.array([_horizontal(yaw), _horizontal(yaw + np.pi / 2), [0, 0, 1.0]]).T
    center = np.array([*center_xy, half[2]])
    points, normals = [], []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            others = [k for k in range(3) if k != axis]
            area = 4 * half[others[0]] * half[others[1]]
            m = max(int(density * area), 1)
            local = rng.uniform(-half, half, (m, 3))
            local[:, axis] = sign * half[axis]
            normal = R[:, axis] * sign
            p = center + local @ R.T
            if (CAMERA - center) @ normal > 0 and not (axis == 2 and sign < 0):
                points.append(p)
                normals.append(np.tile(normal, (m, 1)))
    p = np.concatenate(points)
    return p + rng.normal(0, sigma, p.shape), np.concatenate(normals)


def pipe_frame(yaw: float, radius: float = 0.025, center_xy=(0.6, 0.0)):
    return np.array([*center_xy, radius]), _horizontal(yaw)


def on_pipe_error(
    position: NDArray[np.float64], center, axis, radius: float, length: float
) -> tuple[float, float]:
    """(|distance from the axis - radius|, |position along the axis| - half length), m."""
    d = position - center
    along = float(d @ axis)
    radial = float(np.linalg.norm(d - along * axis))
    return abs(radial - radius), abs(along) - length / 2


# --- PCA and OOBB ---------------------------------------------------------------------------


def test_pca_finds_the_axes_of_an_anisotropic_cloud():
    """PCA returns orthonormal right-handed axes along the directions of largest spread."""
    rng = np.random.default_rng(1)
    R = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    R[:, 2] *= np.sign(np.linalg.det(R))
    local = rng.normal(size=(5000, 3)) * [0.1, 0.03, 0.005]
    axes = pca(local @ R.T + [1.0, 2.0, 3.0])
    np.testing.assert_allclose(axes.axes.T @ axes.axes, np.eye(3), atol=1e-9)
    assert np.linalg.det(axes.axes) == pytest.approx(1.0)
    assert np.all(np.diff(axes.variances) <= 0)
    for k in range(3):
        assert abs(axes.axes[:, k] @ R[:, k]) > 0.99
    np.testing.assert_allclose(axes.mean, [1, 2, 3], atol=0.01)
    np.testing.assert_allclose(np.sqrt(axes.variances), [0.1, 0.03, 0.005], rtol=0.05)


@pytest.mark.parametrize(
    "bad", [np.zeros((0, 3)), np.zeros((4, 2)), np.array([[0, 0, np.nan]]), np.zeros(3)]
)
def test_pca_and_oobb_reject_malformed_points(bad):
    """Empty, wrongly shaped or non-finite points raise an InputError that says so."""
    for f in (pca, oriented_bounding_box, oriented_bounding_box_pca):
        with pytest.raises(InputError, match="point"):
            f(bad)


def test_oobb_of_a_rotated_plate_matches_its_true_size():
    """The footprint box of a yawed cuboid's visible points has its true length, width, height."""
    rng = np.random.default_rng(2)
    points, _ = sample_cuboid(rng, size=(0.2, 0.08, 0.03), yaw=0.7, sigma=0.0)
    box = oriented_bounding_box(points)
    np.testing.assert_allclose(box.extent, [0.2, 0.08, 0.03], atol=0.003)
    assert abs(box.R[:, 0] @ _horizontal(0.7)) > 0.999
    assert abs(box.R[2, 2]) == pytest.approx(1.0)  # the height is the smallest extent here


point_sets = arrays(
    np.float64,
    st.tuples(st.integers(1, 40), st.just(3)),
    elements=st.floats(-1.0, 1.0, allow_nan=False, width=32),
)


def _footprint_area(extent, R):
    horizontal = np.abs(R[2]) < 0.5
    return float(np.prod(extent[horizontal]))


@settings(max_examples=150, deadline=None)
@given(points=point_sets)
def test_oobb_contains_all_points_and_has_sorted_orthonormal_axes(points):
    """Both OOBBs contain every point, have orthonormal right-handed axes and sorted extents."""
    for box in (oriented_bounding_box(points), oriented_bounding_box_pca(points)):
        assert np.all(box.contains(points, margin=1e-7))
        np.testing.assert_allclose(box.R.T @ box.R, np.eye(3), atol=1e-9)
        assert np.linalg.det(box.R) == pytest.approx(1.0)
        assert np.all(np.diff(box.extent) <= 1e-12)
        assert np.all(box.extent >= 0)


@settings(max_examples=150, deadline=None)
@given(points=point_sets, yaw=st.floats(-np.pi, np.pi), shift=st.floats(-2, 2), seed=st.integers())
def test_oobb_is_minimal_and_invariant_to_point_order_and_yaw(points, yaw, shift, seed):
    """The footprint is the minimum-area rectangle, whatever the point order, yaw or position."""
    box = oriented_bounding_box(points)
    area = _footprint_area(box.extent, box.R)
    # No rectangle at any of 360 headings is smaller than the one found.
    angles = np.linspace(0, np.pi / 2, 360, endpoint=False)
    dirs = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    normals = np.stack([-dirs[:, 1], dirs[:, 0]], axis=1)
    brute = np.ptp(points[:, :2] @ dirs.T, axis=0) * np.ptp(points[:, :2] @ normals.T, axis=0)
    assert area <= brute.min() + 1e-9

    c, s = np.cos(yaw), np.sin(yaw)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    moved = points[np.random.default_rng(seed % 2**32).permutation(len(points))] @ R.T + shift
    other = oriented_bounding_box(moved)
    scale = 1e-9 + 1e-7 * max(1.0, float(np.abs(moved).max()))
    assert _footprint_area(other.extent, other.R) == pytest.approx(area, abs=scale)
    assert other.extent[np.abs(other.R[2]) > 0.5] == pytest.approx(
        box.extent[np.abs(box.R[2]) > 0.5], abs=scale
    )


def test_oobb_of_collinear_or_single_points_is_degenerate_not_an_error():
    """One point or points on a line give a zero-width box along the line."""
    one = oriented_bounding_box(np.array([[0.1, 0.2, 0.3]]))
    np.testing.assert_allclose(one.extent, 0)
    line = np.array([[0, 0, 0], [1, 1, 0], [2, 2, 0.0]])
    box = oriented_bounding_box(line)
    np.testing.assert_allclose(box.extent, [np.sqrt(8), 0, 0], atol=1e-12)
    assert abs(box.R[:, 0] @ [np.sqrt(0.5), np.sqrt(0.5), 0]) == pytest.approx(1.0)


# --- OOBB and PCA extractors ----------------------------------------------------------------


@pytest.mark.parametrize("seed", range(5))
def test_oobb_candidates_lie_across_a_pipe_at_fixed_intervals(seed):
    """On a pipe at a random heading every candidate closes across it, sits on its surface,
    fits its diameter, approaches from above, and candidates are one interval apart."""
    rng = np.random.default_rng(seed)
    yaw = rng.uniform(-np.pi, np.pi)
    radius, length = 0.025, 0.3
    points, normals = sample_pipe(rng, yaw=yaw, radius=radius, length=length)
    grasps = OobbExtractor(CFG).extract(points, normals, 3, box=BOX, rng=rng)
    center, axis = pipe_frame(yaw, radius)

    expected = 1 + int((length - 2 * CFG.end_margin) // CFG.interval)
    assert len(grasps) == expected
    for g in grasps:
        assert abs(g.closing @ axis) < np.sin(np.radians(3))
        radial_err, beyond_end = on_pipe_error(g.position, center, axis, radius, length)
        assert radial_err < 0.015 and beyond_end < 0
        assert g.width - CFG.clearance == pytest.approx(2 * radius, abs=0.008)
        assert g.approach[2] < -np.cos(np.radians(CFG.max_tilt_deg)) + 1e-9
        assert 0 <= g.score <= 1
        assert (g.segment, g.source, g.support, g.id) == (3, "oobb", 1, -1)
    along = np.sort([(g.position - center) @ axis for g in grasps])
    np.testing.assert_allclose(np.diff(along), CFG.interval, atol=0.001)
    assert abs(along.mean()) < 0.01  # centred on the pipe


def test_oobb_places_candidates_at_the_configured_interval():
    """A smaller interval gives proportionally more candidates on the same pipe."""
    rng = np.random.default_rng(5)
    points, normals = sample_pipe(rng, yaw=0.3)
    cfg = ExtractorConfig(interval=0.02)
    grasps = OobbExtractor(cfg).extract(points, normals, 0, box=BOX, rng=rng)
    center, axis = pipe_frame(0.3)
    along = np.sort([(g.position - center) @ axis for g in grasps])
    assert len(grasps) == 1 + int((0.3 - 2 * cfg.end_margin) // 0.02)
    np.testing.assert_allclose(np.diff(along), 0.02, atol=0.001)


def test_grasp_centre_is_pushed_into_the_object_below_its_top():
    """The centre is push_depth below the visible top, and within 2 cm of a visible point."""
    rng = np.random.default_rng(6)
    points, normals = sample_pipe(rng, yaw=1.0, sigma=0.0005)
    cfg = ExtractorConfig(max_tilt_deg=0.0)
    for g in OobbExtractor(cfg).extract(points, normals, 0, box=BOX, rng=rng):
        assert g.position[2] == pytest.approx(2 * 0.025 - cfg.push_depth, abs=0.003)
        assert np.min(np.linalg.norm(points - g.position, axis=1)) < 0.02
        np.testing.assert_allclose(g.approach, [0, 0, -1], atol=1e-9)


def test_push_depth_stays_above_the_floor_for_a_thin_plate():
    """On a 6 mm plate the centre goes at most half the plate's height down, never below it."""
    rng = np.random.default_rng(7)
    points, normals = sample_cuboid(rng, size=(0.2, 0.05, 0.006), sigma=0.0003)
    grasps = OobbExtractor(CFG).extract(points, normals, 0, box=BOX, rng=rng)
    assert grasps
    for g in grasps:
        assert 0.0025 < g.position[2] < 0.0045


def test_tilt_follows_a_sloped_surface_within_the_limit():
    """On a plate tilted 30° the approach tilts towards its normal but only up to max_tilt_deg."""
    rng = np.random.default_rng(8)
    points, normals = sample_cuboid(rng, size=(0.2, 0.06, 0.01), sigma=0.0)
    tilt = np.radians(30)
    Rx = np.array([[1, 0, 0], [0, np.cos(tilt), -np.sin(tilt)], [0, np.sin(tilt), np.cos(tilt)]])
    center = np.array([0.6, 0.0, 0.05])
    points = (points - [0.6, 0.0, 0.005]) @ Rx.T + center
    normals = normals @ Rx.T
    for limit in (10.0, 40.0):
        cfg = ExtractorConfig(max_tilt_deg=limit)
        grasps = OobbExtractor(cfg).extract(points, normals, 0, box=BOX, rng=rng)
        assert grasps
        for g in grasps:
            angle = np.degrees(np.arccos(-g.approach[2]))
            assert angle == pytest.approx(min(limit, 30.0), abs=1.5)


def test_random_axis_choice_for_a_square_plate_is_seeded_and_uses_both_axes():
    """On a square plate the line of candidates follows either side, chosen by the rng alone."""
    points, normals = sample_cuboid(
        np.random.default_rng(9), size=(0.1, 0.1, 0.01), yaw=0.4, sigma=0.0005
    )
    side_a, side_b = _horizontal(0.4), _horizontal(0.4 + np.pi / 2)

    def closing_sides(seed: int) -> set[str]:
        grasps = OobbExtractor(CFG).extract(
            points, normals, 0, box=BOX, rng=np.random.default_rng(seed)
        )
        assert grasps
        sides = set()
        for g in grasps:
            if abs(g.closing @ side_a) > 0.99:
                sides.add("a")
            elif abs(g.closing @ side_b) > 0.99:
                sides.add("b")
            else:
                raise AssertionError(f"closing {g.closing} is along neither side")
        assert len(sides) == 1
        return sides

    runs = [closing_sides(seed) for seed in range(20)]
    assert set().union(*runs) == {"a", "b"}
    for seed in (0, 7):
        again = OobbExtractor(CFG).extract(
            points, normals, 0, box=BOX, rng=np.random.default_rng(seed)
        )
        first = OobbExtractor(CFG).extract(
            points, normals, 0, box=BOX, rng=np.random.default_rng(seed)
        )
        assert [g.to_dict() for g in again] == [g.to_dict() for g in first]


def test_a_clearly_longer_side_is_always_chosen_without_randomness():
    """A 10 x 7 cm plate always gets candidates along its 10 cm side, for any seed."""
    points, normals = sample_cuboid(np.random.default_rng(10), size=(0.1, 0.07, 0.01), yaw=-0.3)
    long_side = _horizontal(-0.3)
    for seed in range(10):
        grasps = OobbExtractor(CFG).extract(
            points, normals, 0, box=BOX, rng=np.random.default_rng(seed)
        )
        assert grasps and all(abs(g.closing @ long_side) < 0.02 for g in grasps)


def test_slices_wider_than_the_hand_are_skipped_but_the_rest_are_kept():
    """On a T-shaped object the slices through its 20 cm head give nothing; the bar still does."""
    rng = np.random.default_rng(11)
    bar, bar_n = sample_cuboid(rng, size=(0.3, 0.04, 0.03), center_xy=(0.6, 0.0))
    head, head_n = sample_cuboid(rng, size=(0.04, 0.2, 0.03), center_xy=(0.6 + 0.17, 0.0))
    points, normals = np.concatenate([bar, head]), np.concatenate([bar_n, head_n])
    grasps = OobbExtractor(CFG).extract(points, normals, 0, box=BOX, rng=rng)
    assert grasps
    for g in grasps:
        assert g.width <= CFG.max_opening
        assert g.position[0] < 0.6 + 0.15 - CFG.slice_width / 2 + 0.005
        assert abs(g.closing[1]) > 0.99


def test_objects_wider_than_the_hand_everywhere_are_taken_by_their_rim():
    """A 20 x 20 cm plate lying flat needs more than the hand's 12 cm opening in every slice
    and at its top: no candidate across it, from PCA none at all; the OOBB extractor grasps
    the strips along two opposite edges instead, closing across the edge, on the plate."""
    rng = np.random.default_rng(12)
    points, normals = sample_cuboid(rng, size=(0.2, 0.2, 0.02))
    assert PcaExtractor(CFG).extract(points, normals, 0, box=BOX, rng=rng) == []
    rim = OobbExtractor(CFG).extract(points, normals, 0, box=BOX, rng=rng)
    assert len(rim) >= 4 and {a.source for a in rim} == {"ridge"}
    centre = points.mean(axis=0)
    for a in rim:
        assert a.width <= CFG.edge_width + CFG.clearance + 1e-9
        out = np.abs((a.position - centre)[:2] @ a.closing[:2])  # across the edge
        assert 0.1 - CFG.edge_width - 0.005 <= out <= 0.1 + 0.005, out
        assert np.min(np.linalg.norm(points - a.position, axis=1)) < CFG.max_surface_distance
    # Both edges, on opposite sides of the centre.
    sides = {np.sign(round(float((a.position - centre)[:2] @ rim[0].closing[:2]), 3)) for a in rim}
    assert sides == {-1.0, 1.0}


def test_segments_too_small_or_too_sparse_give_nothing():
    """A 8 mm blob and a segment of 10 points give no candidate from either extractor."""
    rng = np.random.default_rng(13)
    blob = np.array([0.6, 0.0, 0.01]) + rng.uniform(-0.004, 0.004, (200, 3))
    sparse, _ = sample_pipe(rng, yaw=0.0, n=4000)
    sparse = sparse[:10]
    up = np.tile([0, 0, 1.0], (200, 1))
    for cls in (OobbExtractor, PcaExtractor):
        assert cls(CFG).extract(blob, up, 0, box=BOX, rng=rng) == []
        assert cls(CFG).extract(sparse, up[:10], 0, box=BOX, rng=rng) == []
        assert cls(CFG).extract(np.zeros((0, 3)), np.zeros((0, 3)), 0, box=BOX, rng=rng) == []


def test_extractors_reject_points_and_normals_that_do_not_match():
    """Normals of another shape than the points raise an InputError naming both shapes."""
    points, _ = sample_pipe(np.random.default_rng(14), yaw=0.0)
    with pytest.raises(InputError, match="normals must match"):
        OobbExtractor(CFG).extract(points, points[:-1], 0, box=BOX, rng=np.random.default_rng(0))


@pytest.mark.parametrize("seed", range(3))
def test_pca_candidate_lies_across_the_pipe_at_its_middle(seed):
    """The PCA extractor gives one grasp across the pipe, near its middle, on its surface."""
    rng = np.random.default_rng(100 + seed)
    yaw = rng.uniform(-np.pi, np.pi)
    points, normals = sample_pipe(rng, yaw=yaw)
    (g,) = PcaExtractor(CFG).extract(points, normals, 1, box=BOX, rng=rng)
    center, axis = pipe_frame(yaw)
    assert abs(g.closing @ axis) < np.sin(np.radians(3))
    radial_err, _ = on_pipe_error(g.position, center, axis, 0.025, 0.3)
    assert radial_err < 0.015
    assert abs((g.position - center) @ axis) < 0.02
    assert g.source == "pca" and g.segment == 1
    assert g.width - CFG.clearance == pytest.approx(0.05, abs=0.008)


def test_pca_closing_is_orthogonal_to_a_tilted_first_component():
    """For a tilted first component the closing stays horizontal and orthogonal to it."""
    first = np.array([np.cos(0.6), 0.0, np.sin(0.6)])
    second = np.array([-np.sin(0.6), 0.0, np.cos(0.6)])  # its projection runs along the object
    c = closing_from_principal_axes(first, second)
    assert abs(c[2]) < 1e-12 and abs(c @ first) < 1e-12
    vertical = closing_from_principal_axes(np.array([0, 0, 1.0]), np.array([0.6, 0.8, 0]))
    np.testing.assert_allclose(vertical, [0.6, 0.8, 0])


# --- registry and the per-frame entry point ------------------------------------------------


def test_both_paper_extractors_are_registered_by_name():
    """'oobb' and 'pca' are registered and built with the given config."""
    assert {"oobb", "pca"} <= set(extractor_names())
    cfg = ExtractorConfig(interval=0.05)
    for name in ("oobb", "pca"):
        e = get_extractor(name, cfg)
        assert isinstance(e, AffordanceExtractor)
        assert e.name == name
        assert e.config == cfg
        assert "interval=0.05" in repr(e)


def test_unknown_extractor_names_fail_with_the_registered_names():
    """Asking for an unregistered name raises an InputError listing the known ones."""
    with pytest.raises(InputError, match=r"registered: .*oobb"):
        get_extractor("nope")


@dataclass(frozen=True)
class _TopPointExtractor:
    """A tiny real extractor: one vertical grasp at the segment's highest point."""

    config: ExtractorConfig = field(default_factory=ExtractorConfig)
    name: ClassVar[str] = "test-top-point"

    def extract(self, points_robot, normals, segment, *, box, rng):
        top = points_robot[np.argmax(points_robot[:, 2])]
        T = grasp_frame(top, np.array([0, 0, -1.0]), np.array([1.0, 0, 0]))
        return [GraspAffordance(T, 0.05, segment, "oobb", 0.5)]


@pytest.fixture
def registered_top_point():
    register_extractor(_TopPointExtractor.name)(_TopPointExtractor)
    yield _TopPointExtractor.name
    del _extractors._REGISTRY[_TopPointExtractor.name]


def test_new_extractors_register_by_name_and_run_in_extract_affordances(registered_top_point):
    """A registered extractor is listed, refuses a duplicate name and runs on every segment."""
    assert registered_top_point in extractor_names()
    with pytest.raises(InputError, match="already registered"):
        register_extractor(registered_top_point)(_TopPointExtractor)
    seg, _ = _two_object_segmentation()
    grasps = extract_affordances(seg, box=BOX, extractors=(registered_top_point,))
    assert sorted(g.segment for g in grasps) == [0, 1, 2]  # the crumb has enough points


def _two_object_segmentation() -> tuple[Segmentation, dict[str, float]]:
    rng = np.random.default_rng(20)
    pipe, pipe_n = sample_pipe(rng, yaw=0.2, center_xy=(0.55, -0.1), length=0.2)
    plate, plate_n = sample_cuboid(rng, size=(0.12, 0.06, 0.02), center_xy=(0.7, 0.1))
    crumb = np.array([0.45, 0.12, 0.005]) + rng.uniform(-0.003, 0.003, (30, 3))
    noise = rng.uniform([0.4, -0.15, 0.0], [0.8, 0.15, 0.1], (20, 3))
    points = np.concatenate([pipe, plate, crumb, noise])
    normals = np.concatenate([pipe_n, plate_n, np.tile([0, 0, 1.0], (50, 1))])
    labels = np.concatenate(
        [np.zeros(len(pipe)), np.ones(len(plate)), np.full(30, 2), np.full(20, -1)]
    ).astype(np.int32)
    seg = Segmentation(
        cloud=PointCloud(points, frame="robot"),
        labels=labels,
        normals=normals.astype(np.float32),
        curvature=np.zeros(len(points), np.float32),
        camera_position=CAMERA,
    )
    return seg, {"pipe": 0, "plate": 1, "crumb": 2}


def test_extract_affordances_runs_every_extractor_on_every_segment():
    """Every real segment gets OOBB and PCA candidates with its label; the crumb gets none;
    ids are the list positions."""
    seg, label = _two_object_segmentation()
    grasps = extract_affordances(seg, box=BOX, rng=np.random.default_rng(0))
    assert [g.id for g in grasps] == list(range(len(grasps)))
    by = {(g.segment, g.source) for g in grasps}
    assert by == {(0, "oobb"), (0, "pca"), (1, "oobb"), (1, "pca")}
    assert all(g.segment != label["crumb"] for g in grasps)
    only_pca = extract_affordances(seg, box=BOX, extractors=("pca",))
    assert [g.source for g in only_pca] == ["pca", "pca"]
    with pytest.raises(InputError, match="at least one"):
        extract_affordances(seg, box=BOX, extractors=())


def test_extractor_config_is_keyword_only_validated_and_readable():
    """The config refuses positional arguments and bad values, and prints its fields."""
    with pytest.raises(TypeError):
        ExtractorConfig(0.03)  # type: ignore[misc]
    for bad in (
        {"interval": 0.0},
        {"interval": float("nan")},
        {"clearance": -0.01},
        {"min_points": 0},
        {"min_points": 2.5},
        {"max_tilt_deg": 90.0},
        {"equal_axes_tolerance": 1.0},
        {"clearance": 0.2},
    ):
        with pytest.raises(InputError, match="ExtractorConfig"):
            ExtractorConfig(**bad)
    assert "max_opening=0.12" in repr(ExtractorConfig())


def _taken(**changes: object) -> FeasibilityLabels:
    """Labels of a grasp the right arm takes, with some fields changed."""
    fields: dict[str, object] = {
        "reachable": True,
        "collision_free": True,
        "arm": "right",
        "arms": ("right",),
        "flipped": False,
        "tilt_deg": -15.0,
        "roll_deg": 0.0,
        "tcp_wxyz_xyz": (0.0, 1.0, 0.0, 0.0, 0.62, -0.1, 0.95),
        "q_grasp": (0.1234567891,) * 8,
        "q_prepose": (0.0,) * 8,
    }
    return FeasibilityLabels(**{**fields, **changes})  # type: ignore[arg-type]


def test_feasibility_labels_keep_the_json_format_and_read_it_back():
    """Labels write today's JSON keys (the chosen arm's six only with an arm), lists rounded to
    6 decimals, and read back equal; the grasp affordance carries them through its dict."""
    taken = _taken()
    d = taken.to_dict()
    assert list(d) == [
        "reachable", "collision_free", "arm", "arms", "reason",
        "flipped", "tilt_deg", "roll_deg", "yaw_deg", "tcp_wxyz_xyz", "q_grasp", "q_prepose",
    ]  # fmt: skip
    assert d["arms"] == ["right"] and d["q_grasp"] == [0.123457] * 8
    assert taken.feasible and taken.T_robot_tcp is not None
    np.testing.assert_array_equal(taken.T_robot_tcp.wxyz_xyz, d["tcp_wxyz_xyz"])
    refused = FeasibilityLabels(False, False, reason="right: no IK solution for the arm")
    assert not refused.feasible and refused.T_robot_tcp is None
    assert list(refused.to_dict()) == ["reachable", "collision_free", "arm", "arms", "reason"]
    for labels in (taken, refused):
        assert FeasibilityLabels.from_dict(json.loads(json.dumps(labels.to_dict()))) == labels
        a = GraspAffordance(SE3.identity(), 0.05, labels=labels)
        assert a.to_dict()["labels"] == labels.to_dict()
        assert GraspAffordance.from_dict(json.loads(json.dumps(a.to_dict()))).labels == labels
    assert "labels" not in GraspAffordance(SE3.identity(), 0.05).to_dict()


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"arm": "middle", "arms": ()}, "arm must be one of"),
        ({"arms": ("right", "right")}, "distinct arms"),
        ({"reachable": False}, "exactly when the grasp is reachable"),
        ({"arms": ()}, "arms must hold the chosen arm"),
        ({"arms": ("left",)}, "arms must hold the chosen arm"),
        ({"reason": "right: why not"}, "reason must say why"),
        ({"collision_free": False, "arms": ()}, "reason must say why"),
        ({"q_grasp": None}, "give all of them with an arm"),
        ({"q_grasp": (0.0,) * 7}, "q_grasp needs 8 finite numbers"),
        ({"q_prepose": (float("nan"),) * 8}, "q_prepose needs 8 finite numbers"),
        ({"tcp_wxyz_xyz": (0.0,) * 7}, "quaternion has zero norm"),
    ],
)
def test_feasibility_labels_refuse_inconsistent_fields(changes, match):
    """Each field is checked where the labels are built, and the message names it."""
    with pytest.raises(InputError, match=match):
        _taken(**changes)
    with pytest.raises(InputError, match="none without"):
        FeasibilityLabels(False, False, reason="no arm", tilt_deg=0.0)
    with pytest.raises(InputError, match="need"):
        FeasibilityLabels.from_dict({"reachable": True})


# --- step II: the manual line --------------------------------------------------------------


def test_points_under_line_match_the_distance_to_the_polyline():
    """A pixel is selected exactly when it lies within half the line width of the polyline."""
    v, u = np.mgrid[0:60, 0:80]
    pixels = np.stack([u.ravel(), v.ravel()], axis=1)
    cloud = PointCloud(np.zeros((len(pixels), 3)), pixels=pixels)
    line = np.array([[10.0, 10.0], [60.0, 30.0], [20.5, 50.0]])
    mask = points_under_line(cloud, line, line_width_px=5.0)

    def dist(p, a, b):
        s = np.clip(((p - a) @ (b - a)) / ((b - a) @ (b - a)), 0, 1)
        return np.linalg.norm(p - a - s[:, None] * (b - a), axis=1)

    d = np.minimum(dist(pixels, line[0], line[1]), dist(pixels, line[1], line[2]))
    np.testing.assert_array_equal(mask, d <= 2.5)
    far = points_under_line(cloud, np.array([[500.0, 500.0], [600.0, 500.0]]))
    assert not far.any()


@dataclass(frozen=True)
class _RenderedPipe:
    cloud_robot: PointCloud
    normals_robot: NDArray[np.float32]
    is_pipe: NDArray[np.bool_]
    pipe: Pipe
    line_along: NDArray[np.float64]
    intrinsics: object
    T_robot_camera: SE3


@pytest.fixture(scope="module")
def rendered_pipe() -> _RenderedPipe:
    """A pipe lying in a box, ray-cast by the head camera with Kinect noise."""
    box = BoxSpec(center=(0.62, 0.0, 0.91), size=(0.4, 0.56, 0.22))
    yaw = 0.5
    pipe = Pipe(
        center=(0.66, 0.02, box.floor_z + 0.03),  # clear of the near wall's shadow
        axis=tuple(_horizontal(yaw)),
        outer_radius=0.03,
        inner_radius=0.022,
        length=0.28,
    )
    intrinsics, T_robot_camera = head_camera(np.asarray(box.center))
    frame = render([*box_walls(box), pipe], intrinsics, T_robot_camera)
    frame = frame.with_depth(kinect_noise(frame.depth, np.random.default_rng(0)))
    cloud = frame_to_cloud(frame, intrinsics)
    points_robot = T_robot_camera.apply(cloud.points)
    labels = frame.labels[cloud.pixels[:, 1], cloud.pixels[:, 0]]
    normals_robot = frame.normals_camera[cloud.pixels[:, 1], cloud.pixels[:, 0]] @ (
        T_robot_camera.rotation().T
    )
    cloud_robot = PointCloud(points_robot, cloud.colors, cloud.pixels, frame="robot")
    top = np.asarray(pipe.center) + np.array([0, 0, 0.03])
    ends = np.stack([top - 0.08 * _horizontal(yaw), top + 0.08 * _horizontal(yaw)])
    line = intrinsics.project(T_robot_camera.inverse().apply(ends))
    return _RenderedPipe(
        cloud_robot, normals_robot.astype(np.float32), labels == 5, pipe, line, intrinsics,
        T_robot_camera,
    )  # fmt: skip


RENDER_BOX = BoxSpec(center=(0.62, 0.0, 0.91), size=(0.4, 0.56, 0.22))


def test_a_line_along_a_pipe_gives_a_grasp_across_it(rendered_pipe):
    """A line drawn along a ray-cast pipe yields a manual grasp closing across the pipe, centred
    on its surface, as wide as the pipe, approaching from above."""
    r = rendered_pipe
    g = manual_affordance(r.cloud_robot, r.line_along, line_width_px=6, box=RENDER_BOX)
    axis = np.asarray(r.pipe.axis)
    center = np.asarray(r.pipe.center)
    assert abs(g.closing @ axis) < np.sin(np.radians(5))
    radial_err, beyond_end = on_pipe_error(g.position, center, axis, 0.03, 0.28)
    assert radial_err < 0.015 and beyond_end < 0
    assert abs((g.position - center) @ axis) < 0.02  # at the middle of the line
    assert g.width - CFG.clearance == pytest.approx(0.06, abs=0.01)
    assert g.approach[2] < -0.96
    assert (g.source, g.segment) == ("manual", -1)
    assert 0 <= g.score <= 1


def test_extract_affordances_on_a_ray_cast_pipe_closes_across_it(rendered_pipe):
    """With the pipe's true labels as the segmentation, every candidate closes across the pipe
    and lies on its visible surface."""
    r = rendered_pipe
    keep = RENDER_BOX.contains(r.cloud_robot.points, margin=0.002) & (
        r.cloud_robot.points[:, 2] > RENDER_BOX.floor_z + 0.002
    )
    seg = Segmentation(
        cloud=r.cloud_robot.select(keep),
        labels=np.where(r.is_pipe[keep], 0, -1).astype(np.int32),
        normals=r.normals_robot[keep],
        curvature=np.zeros(int(keep.sum()), np.float32),
        camera_position=r.T_robot_camera.translation,
    )
    grasps = extract_affordances(seg, box=RENDER_BOX)
    assert len(grasps) >= 5
    axis = np.asarray(r.pipe.axis)
    visible = seg.cloud.points[seg.labels == 0]
    for g in grasps:
        assert abs(g.closing @ axis) < np.sin(np.radians(5))
        assert np.min(np.linalg.norm(visible - g.position, axis=1)) < 0.02
        assert g.width - CFG.clearance == pytest.approx(0.06, abs=0.01)


@dataclass(frozen=True)
class _RenderedCanal:
    cloud_robot: PointCloud
    segmentation: Segmentation
    line_along: NDArray[np.float64]
    floor_z: float
    rim_z: float
    centre_x: float
    width: float
    seen_floor_from: float


@pytest.fixture(scope="module")
def rendered_canal() -> _RenderedCanal:
    """A cable canal lying open side up in a box (a U profile: a floor strip and two walls,
    each its own segment as region growing parts them along the creases) with a pipe beside
    it, ray-cast by the head camera with Kinect noise; the segmentation is the true one."""
    box = RENDER_BOX
    cx, floor = 0.62, box.floor_z
    width, height, wall, length = 0.06, 0.035, 0.004, 0.24
    side = (width - wall) / 2
    canal = [
        Cuboid(center=(cx, 0.0, floor + wall / 2), size=(width, length, wall)),
        *(
            Cuboid(center=(cx + s, 0.0, floor + height / 2), size=(wall, length, height))
            for s in (-side, side)
        ),
    ]
    pipe = Pipe(
        center=(cx + 0.1, 0.0, floor + 0.025),
        axis=(0.0, 1.0, 0.0),
        outer_radius=0.025,
        inner_radius=0.019,
        length=0.24,
    )
    walls = box_walls(box)
    intrinsics, T_robot_camera = head_camera(np.asarray(box.center))
    frame = render([*walls, *canal, pipe], intrinsics, T_robot_camera)
    frame = frame.with_depth(kinect_noise(frame.depth, np.random.default_rng(1)))
    cloud = frame_to_cloud(frame, intrinsics)
    cloud_robot = PointCloud(
        T_robot_camera.apply(cloud.points), cloud.colors, cloud.pixels, frame="robot"
    )
    labels = frame.labels[cloud.pixels[:, 1], cloud.pixels[:, 0]] - len(walls)  # box: < 0
    keep = labels >= 0
    seg = Segmentation(
        cloud=cloud_robot.select(keep),
        labels=labels[keep].astype(np.int32),
        normals=np.tile(np.float32([0, 0, 1]), (int(keep.sum()), 1)),
        curvature=np.zeros(int(keep.sum()), np.float32),
        camera_position=T_robot_camera.translation,
    )
    ends = np.array([[cx, -0.06, floor + wall], [cx, 0.06, floor + wall]])
    line = intrinsics.project(T_robot_camera.inverse().apply(ends))
    floor_seen = seg.cloud.points[seg.labels == 0]
    return _RenderedCanal(
        cloud_robot, seg, line, floor, floor + height, cx, width, float(floor_seen[:, 0].min())
    )


def test_a_line_along_a_cable_canal_grasps_it_under_its_rims_not_on_its_floor(rendered_canal):
    """A line drawn down the middle of an open cable canal selects its floor, but the palm
    cannot pass the walls the fingers close around: the grasp comes straight down, around the
    whole profile, with its centre just under the rims' top, not down on the canal's floor."""
    r = rendered_canal
    g = manual_affordance(r.cloud_robot, r.line_along, box=RENDER_BOX)
    assert g.position[2] > r.rim_z - CFG.push_depth - 0.006
    assert g.position[2] > r.floor_z + 0.02
    assert g.approach[2] < -0.999
    assert abs(g.closing[0]) > 0.99  # across the canal
    # Around the floor and the far wall: the near wall is cut off by its shadow on the floor
    # (the slice's points must be connected), so the width is that of what is seen connected.
    far_wall = r.centre_x + r.width / 2
    assert g.position[0] + g.width / 2 > far_wall
    assert g.width - CFG.clearance == pytest.approx(far_wall - r.seen_floor_from, abs=0.01)


def test_a_manual_grasp_carries_the_segments_it_closes_around(rendered_canal):
    """With the look's segmentation, the grasp from a line carries the segments of the points
    it closes around (the canal's floor and the far wall; the near wall is cut off by its
    shadow), none of the pipe beside it; without it, the grasp has no segment."""
    r = rendered_canal
    g = manual_affordance(r.cloud_robot, r.line_along, box=RENDER_BOX, segmentation=r.segmentation)
    assert set(g.segments) == {0, 2}  # the floor (0) and the far wall (2); the pipe is 3
    assert g.segment in (0, 2)
    plain = manual_affordance(r.cloud_robot, r.line_along, box=RENDER_BOX)
    assert plain.segments == (-1,)
    with pytest.raises(InputError, match="min_share"):
        manual_affordance(r.cloud_robot, r.line_along, segmentation=r.segmentation, min_share=0)


@pytest.mark.parametrize(
    ("line", "match"),
    [
        (np.array([[10.0, 10.0]]), "at least 2 points"),
        (np.array([[10.0, 10.0], [np.nan, 20.0]]), "non-finite"),
        (np.array([1.0, 2.0, 3.0, 4.0]), "shape"),
        (np.array([[5.0, 5.0], [5.0, 5.0]]), "zero length"),
        (np.array([[2.0, 2.0], [20.0, 3.0]]), r"selects 0 point\(s\)"),
    ],
)
def test_malformed_or_empty_lines_raise_clear_errors(rendered_pipe, line, match):
    """A line with too few or non-finite vertices, or over no point, raises an InputError."""
    with pytest.raises(InputError, match=match):
        manual_affordance(rendered_pipe.cloud_robot, line, box=RENDER_BOX)


def test_manual_mode_needs_a_robot_frame_cloud_with_pixels(rendered_pipe):
    """A camera-frame cloud or one without pixels is refused with what to do about it."""
    r = rendered_pipe
    camera = PointCloud(r.cloud_robot.points, pixels=r.cloud_robot.pixels, frame="camera")
    with pytest.raises(InputError, match="robot frame"):
        manual_affordance(camera, r.line_along)
    no_pixels = PointCloud(r.cloud_robot.points, frame="robot")
    with pytest.raises(InputError, match="no pixel coordinates"):
        manual_affordance(no_pixels, r.line_along)
    with pytest.raises(InputError, match="line_width_px"):
        manual_affordance(r.cloud_robot, r.line_along, line_width_px=0)


def test_batched_builtin_extractors_match_per_segment_extraction():
    """The batched path of the built-in extractors gives exactly the per-segment candidates."""
    from affordgrasp.affordances import OobbExtractor, PcaExtractor
    from affordgrasp.perception import segment_frame
    from affordgrasp.testing import cluttered_box_scene, frame_to_cloud, kinect_noise, render

    class LoopOobb(OobbExtractor):  # a subclass is not batched: extracted segment by segment
        pass

    class LoopPca(PcaExtractor):
        pass

    sc = cluttered_box_scene(5)
    frame = render(sc.primitives, sc.intrinsics, sc.T_robot_camera)
    noisy = frame.with_depth(kinect_noise(frame.depth, np.random.default_rng(5)))
    seg = segment_frame(frame_to_cloud(noisy, sc.intrinsics), sc.T_robot_camera, sc.box)
    batched = extract_affordances(seg, box=sc.box, rng=np.random.default_rng(1))
    looped = extract_affordances(
        seg, box=sc.box, extractors=[LoopOobb(), LoopPca()], rng=np.random.default_rng(1)
    )
    assert len(batched) > 5
    assert [(a.segment, a.source) for a in batched] == [(a.segment, a.source) for a in looped]
    for a, b in zip(batched, looped, strict=True):
        np.testing.assert_allclose(a.T_robot_grasp.wxyz_xyz, b.T_robot_grasp.wxyz_xyz, atol=1e-9)
        assert a.width == pytest.approx(b.width) and a.score == pytest.approx(b.score)


def test_batched_bounding_boxes_equal_the_single_set_ones():
    """oriented_bounding_boxes gives exactly oriented_bounding_box for each set, degenerate
    sets (one point, a line) included."""
    from affordgrasp.affordances import oriented_bounding_boxes

    rng = np.random.default_rng(21)
    sets = [rng.normal(size=(n, 3)) * [0.1, 0.03, 0.02] for n in (5, 40, 300)]
    sets.append(np.array([[0.1, 0.2, 0.3]]))
    sets.append(np.column_stack([np.linspace(0, 1, 10), np.linspace(0, 1, 10), np.zeros(10)]))
    sets.append(rng.uniform(-0.05, 0.05, (200, 3)) @ np.diag([1.0, 1.0, 0.1]))
    for batched, p in zip(oriented_bounding_boxes(sets), sets, strict=True):
        single = oriented_bounding_box(p)
        np.testing.assert_allclose(batched.center, single.center, atol=1e-12)
        np.testing.assert_allclose(batched.R, single.R, atol=1e-12)
        np.testing.assert_allclose(batched.extent, single.extent, atol=1e-12)


def test_batched_principal_axes_equal_the_single_set_ones():
    """principal_axes_of_sets gives pca's mean, axes and variances for every set."""
    from affordgrasp.affordances._geometry import principal_axes_of_sets

    rng = np.random.default_rng(8)
    sets = [rng.normal(size=(n, 3)) * [0.2, 0.05, 0.01] for n in (3, 50, 400)]
    for batched, p in zip(principal_axes_of_sets(sets), sets, strict=True):
        single = pca(p)
        np.testing.assert_allclose(batched.mean, single.mean, atol=1e-12)
        np.testing.assert_allclose(batched.axes, single.axes, atol=1e-9)
        np.testing.assert_allclose(batched.variances, single.variances, atol=1e-12)


def test_batched_convex_hulls_equal_qhull_on_many_sets_at_once():
    """The batched hulls enclose every point and have qhull's area, set by set, on random,
    lattice (repeated and collinear points), one-point and nearly repeated sets."""
    from scipy.spatial import ConvexHull

    from affordgrasp.affordances._geometry import _convex_hulls

    rng = np.random.default_rng(3)
    sets = [rng.normal(size=(n, 2)) for n in (3, 10, 200)]
    sets += [rng.integers(0, 4, size=(n, 2)).astype(float) for n in (5, 30, 80)]
    sets.append(np.array([[0.5, 0.5]]))
    sets.append(np.array([[1.0, 1e-35], [1.0, 1.0], [0.0, 1.0], [1.0, 1.0], [1.0, 0.0]]))
    vertices, counts = _convex_hulls(np.concatenate(sets), np.array([len(s) for s in sets]))
    offsets = np.cumsum([0] + [len(s) for s in sets])
    per_set = np.split(vertices, np.cumsum(counts)[:-1])
    for k, (xy, hull) in enumerate(zip(sets, per_set, strict=True)):
        hull = hull - offsets[k]
        assert np.all((hull >= 0) & (hull < len(xy)))
        if len(hull) < 3:
            assert len(np.unique(xy, axis=0)) == 1
            continue
        h = xy[hull]
        edge = np.roll(h, -1, axis=0) - h
        cross = edge[:, 0] * (xy[:, None, 1] - h[:, 1]) - edge[:, 1] * (xy[:, None, 0] - h[:, 0])
        assert np.all(cross >= -1e-12)  # counterclockwise, every point inside or on it
        area = 0.5 * float(np.sum(h[:, 0] * np.roll(h[:, 1], -1) - h[:, 1] * np.roll(h[:, 0], -1)))
        assert area == pytest.approx(ConvexHull(xy).volume, rel=1e-9)
