"""SE3 and BoxSpec: Lie-group axioms and frame conventions on random samples."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.typing import NDArray

from affordgrasp.errors import InputError
from affordgrasp.geometry import (
    SE3,
    BoxSpec,
    matrix_from_quaternion,
    quaternion_from_matrix,
    transform_points,
)

finite = st.floats(-3, 3, allow_nan=False, allow_infinity=False)
quaternions = st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(
    lambda q: float(np.linalg.norm(q)) > 0.05
)
poses = st.builds(
    lambda q, t: SE3(np.concatenate([q, t])), quaternions, st.lists(finite, min_size=3, max_size=3)
)
point_sets = (
    st.integers(1, 20)
    .flatmap(lambda n: st.lists(st.lists(finite, min_size=3, max_size=3), min_size=n, max_size=n))
    .map(lambda rows: np.asarray(rows, dtype=np.float64))
)

EXAMPLES = settings(max_examples=80, deadline=None)


def homogeneous(points: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.c_[points, np.ones(len(points))]


@EXAMPLES
@given(T=poses)
def test_a_pose_times_its_inverse_is_the_identity(T: SE3) -> None:
    """T @ T.inverse() and T.inverse() @ T are the identity transform."""
    np.testing.assert_allclose((T @ T.inverse()).as_matrix(), np.eye(4), atol=1e-9)
    np.testing.assert_allclose((T.inverse() @ T).as_matrix(), np.eye(4), atol=1e-9)


@EXAMPLES
@given(T=poses, points=point_sets)
def test_apply_agrees_with_the_homogeneous_matrix(T: SE3, points: NDArray[np.float64]) -> None:
    """T.apply(p) equals the first three rows of as_matrix() @ [p; 1], for (N, 3) and (3,)."""
    expected = (homogeneous(points) @ T.as_matrix().T)[:, :3]
    np.testing.assert_allclose(T.apply(points), expected, atol=1e-9)
    np.testing.assert_allclose(T.apply(points[0]), expected[0], atol=1e-9)
    np.testing.assert_allclose(transform_points(T.as_matrix(), points), expected, atol=1e-9)


@EXAMPLES
@given(T1=poses, T2=poses, points=point_sets)
def test_composition_applies_the_right_transform_first(
    T1: SE3, T2: SE3, points: NDArray[np.float64]
) -> None:
    """(T1 @ T2).apply(p) == T1.apply(T2.apply(p)) and the matrix of T1 @ T2 is the product."""
    np.testing.assert_allclose((T1 @ T2).apply(points), T1.apply(T2.apply(points)), atol=1e-9)
    np.testing.assert_allclose((T1 @ T2).as_matrix(), T1.as_matrix() @ T2.as_matrix(), atol=1e-9)


@EXAMPLES
@given(T1=poses, T2=poses, T3=poses)
def test_composition_is_associative_and_inverts_in_reverse_order(T1: SE3, T2: SE3, T3: SE3) -> None:
    """(T1 T2) T3 == T1 (T2 T3), and (T1 T2)^-1 == T2^-1 T1^-1."""
    np.testing.assert_allclose(
        ((T1 @ T2) @ T3).as_matrix(), (T1 @ (T2 @ T3)).as_matrix(), atol=1e-9
    )
    np.testing.assert_allclose(
        (T1 @ T2).inverse().as_matrix(), (T2.inverse() @ T1.inverse()).as_matrix(), atol=1e-9
    )


@EXAMPLES
@given(T=poses, points=point_sets)
def test_a_rigid_transform_keeps_distances_and_its_rotation_is_proper(
    T: SE3, points: NDArray[np.float64]
) -> None:
    """Distances between points survive apply; rotation() is orthonormal with determinant 1."""
    R = T.rotation()
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)
    moved = T.apply(points)
    before = np.linalg.norm(points[:, None] - points[None], axis=-1)
    after = np.linalg.norm(moved[:, None] - moved[None], axis=-1)
    np.testing.assert_allclose(after, before, atol=1e-9)


@EXAMPLES
@given(T=poses)
def test_matrix_and_quaternion_round_trips_give_the_same_pose(T: SE3) -> None:
    """from_matrix(as_matrix()) is the same pose; the stored quaternion is a unit wxyz with
    w >= 0 and maps back to itself through the rotation matrix."""
    again = SE3.from_matrix(T.as_matrix())
    np.testing.assert_allclose(again.as_matrix(), T.as_matrix(), atol=1e-9)
    q = T.wxyz
    assert np.linalg.norm(q) == pytest.approx(1.0)
    assert q[0] >= 0
    q2 = quaternion_from_matrix(matrix_from_quaternion(q))
    assert min(np.abs(q2 - q).max(), np.abs(q2 + q).max()) < 1e-9


def test_quaternion_order_is_wxyz() -> None:
    """The quaternion (cos 45°, 0, 0, sin 45°) in wxyz order is a quarter turn about z."""
    T = SE3(np.array([np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4), 1.0, 2.0, 3.0]))
    np.testing.assert_allclose(T.apply(np.array([1.0, 0, 0])), [1.0, 3.0, 3.0], atol=1e-12)
    np.testing.assert_allclose(T.translation, [1.0, 2.0, 3.0])


@pytest.mark.parametrize(
    "bad",
    [
        np.diag([1.0, 1.0, -1.0, 1.0]),  # a reflection
        np.eye(4) * 2,  # a scaling
        np.full((4, 4), np.nan),
        np.eye(3),
    ],
    ids=["reflection", "scaling", "nan", "3x3"],
)
def test_from_matrix_rejects_what_is_not_a_rigid_transform(bad: NDArray[np.float64]) -> None:
    """A reflection, a scaling, NaNs or a wrong shape raise InputError."""
    with pytest.raises(InputError):
        SE3.from_matrix(bad)


def test_se3_rejects_a_zero_quaternion_and_non_finite_values() -> None:
    """A zero-norm quaternion or a NaN raises InputError."""
    with pytest.raises(InputError):
        SE3(np.zeros(7))
    with pytest.raises(InputError):
        SE3(np.array([1.0, 0, 0, 0, np.nan, 0, 0]))


boxes = st.builds(
    lambda c, s, yaw: BoxSpec(center=tuple(c), size=tuple(s), yaw=yaw),
    st.lists(finite, min_size=3, max_size=3),
    st.lists(st.floats(0.05, 1.0), min_size=3, max_size=3),
    st.floats(-np.pi, np.pi),
)


@EXAMPLES
@given(box=boxes, local=st.lists(st.floats(-0.99, 0.99), min_size=3, max_size=3))
def test_box_frame_round_trip_and_contains_match_the_yawed_box(
    box: BoxSpec, local: list[float]
) -> None:
    """A point given in box coordinates (inside when every |coordinate| < half the size) maps to
    the robot frame with the yaw, maps back exactly, and contains() agrees with its coordinates."""
    half = np.asarray(box.size) / 2
    p_box = np.asarray(local) * half * 1.2  # some inside, some outside
    c, s = np.cos(box.yaw), np.sin(box.yaw)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    p_robot = np.asarray(box.center) + R @ p_box
    np.testing.assert_allclose(box.to_box_frame(p_robot[None])[0], p_box, atol=1e-9)
    inside = bool(np.all(np.abs(p_box) <= half))
    if np.min(np.abs(np.abs(p_box) - half)) > 1e-9:
        assert bool(box.contains(p_robot[None])[0]) == inside
    margin = 0.01
    inside_margin = bool(np.all(np.abs(p_box) <= half - margin))
    if np.min(np.abs(np.abs(p_box) - (half - margin))) > 1e-9:
        assert bool(box.contains(p_robot[None], margin)[0]) == inside_margin
    expected_wall = np.min(half[:2] - np.abs(p_box[:2]))
    assert box.wall_distance(p_robot[None])[0] == pytest.approx(expected_wall, abs=1e-9)


def test_box_floor_and_top_heights() -> None:
    """floor_z and top_z are the inner volume's bottom and rim heights."""
    box = BoxSpec(center=(0.62, 0.0, 0.91), size=(0.4, 0.56, 0.22), yaw=0.3)
    assert box.floor_z == pytest.approx(0.80)
    assert box.top_z == pytest.approx(1.02)


@pytest.mark.parametrize(
    ("center", "size"),
    [((0, 0), (1, 1, 1)), ((0, 0, 0), (1, 0, 1)), ((0, 0, np.nan), (1, 1, 1))],
    ids=["short-center", "zero-size", "nan-center"],
)
def test_box_rejects_malformed_specs(center: tuple[float, ...], size: tuple[float, ...]) -> None:
    """A box needs three finite centre values and three positive sizes."""
    with pytest.raises(InputError):
        BoxSpec(center=center, size=size)  # type: ignore[arg-type]


def test_vectorised_quaternions_match_the_single_matrix_conversion() -> None:
    """quaternions_from_matrices gives quaternion_from_matrix for every matrix, all four
    branches of Shepperd's method included."""
    from scipy.spatial.transform import Rotation

    from affordgrasp.geometry import quaternion_from_matrix
    from affordgrasp.geometry._se3 import quaternions_from_matrices

    R = Rotation.random(200, random_state=3).as_matrix()
    R = np.concatenate([R, np.diag([1.0, -1, -1])[None], np.diag([-1.0, 1, -1])[None],
                        np.diag([-1.0, -1, 1])[None]])  # fmt: skip
    batched = quaternions_from_matrices(R)
    for q, m in zip(batched, R, strict=True):
        np.testing.assert_allclose(q, quaternion_from_matrix(m), atol=1e-12)
