from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from affordgrasp.errors import InputError


def matrix_from_quaternion(wxyz: ArrayLike) -> NDArray[np.float64]:
    """Rotation matrix of a quaternion.

    Args:
        wxyz: Quaternion, shape (4,), ``wxyz`` order; normalised here.

    Returns:
        (3, 3) float64 rotation matrix.
    """
    q = np.asarray(wxyz, dtype=np.float64)
    n = np.linalg.norm(q)
    if q.shape != (4,) or not np.isfinite(n) or n < 1e-12:
        raise InputError(f"quaternion must be 4 finite numbers with non-zero norm, got {q!r}")
    w, x, y, z = q / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def quaternion_from_matrix(R: ArrayLike) -> NDArray[np.float64]:
    """Unit quaternion (``wxyz``, ``w >= 0``) of a rotation matrix, shape (3, 3)."""
    m = np.asarray(R, dtype=np.float64)
    if m.shape != (3, 3):
        raise InputError(f"rotation matrix must have shape (3, 3), got {m.shape}")
    # Shepperd's method: pick the largest diagonal term for numerical stability.
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0:
        s = np.sqrt(tr + 1.0) * 2
        q = np.array(
            [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
        )
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2]) * 2
        q = np.array(
            [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
        )
    elif m[1, 1] > m[2, 2]:
        s = np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2]) * 2
        q = np.array(
            [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
        )
    else:
        s = np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1]) * 2
        q = np.array(
            [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
        )
    q /= np.linalg.norm(q)
    return q if q[0] >= 0 else -q


@dataclass(frozen=True)
class SE3:
    """A rigid transform, stored as one array ``wxyz_xyz`` (quaternion then translation in m).

    ``T_a_b.apply(points_b)`` gives the points in frame ``a``.
    """

    wxyz_xyz: NDArray[np.float64] = field(default_factory=lambda: np.array([1.0, 0, 0, 0, 0, 0, 0]))

    def __post_init__(self) -> None:
        v = np.asarray(self.wxyz_xyz, dtype=np.float64).reshape(-1)
        if v.shape != (7,) or not np.all(np.isfinite(v)):
            raise InputError(f"SE3 needs 7 finite numbers (wxyz, xyz), got {self.wxyz_xyz!r}")
        n = np.linalg.norm(v[:4])
        if n < 1e-12:
            raise InputError("SE3 quaternion has zero norm")
        v = v.copy()
        v[:4] /= n
        if v[0] < 0:
            v[:4] = -v[:4]
        v.setflags(write=False)
        object.__setattr__(self, "wxyz_xyz", v)

    @classmethod
    def identity(cls) -> SE3:
        return cls()

    @classmethod
    def _from_valid(cls, wxyz_xyz: NDArray[np.float64]) -> SE3:
        """Wrap an array already known to be a unit quaternion (w >= 0) and a translation,
        skipping the checks: for poses made in bulk by :func:`quaternions_from_matrices`."""
        out = object.__new__(cls)
        v = np.array(wxyz_xyz, dtype=np.float64)
        v.setflags(write=False)
        object.__setattr__(out, "wxyz_xyz", v)
        return out

    @classmethod
    def from_rotation_and_translation(cls, R: ArrayLike, t: ArrayLike) -> SE3:
        """From a (3, 3) rotation matrix and a (3,) translation in m."""
        return cls(np.concatenate([quaternion_from_matrix(R), np.asarray(t, float).reshape(3)]))

    @classmethod
    def from_matrix(cls, T: ArrayLike) -> SE3:
        """From a (4, 4) homogeneous matrix; the rotation block must be orthonormal."""
        m = np.asarray(T, dtype=np.float64)
        if m.shape != (4, 4) or not np.all(np.isfinite(m)):
            raise InputError(f"transform must be a finite 4x4 matrix, got shape {m.shape}")
        R = m[:3, :3]
        if not np.allclose(R @ R.T, np.eye(3), atol=1e-4) or np.linalg.det(R) < 0:
            raise InputError("transform's rotation block is not a proper rotation (R R^T != I)")
        if not np.allclose(m[3], [0, 0, 0, 1], atol=1e-9):
            raise InputError("transform's last row must be [0, 0, 0, 1]")
        return cls.from_rotation_and_translation(R, m[:3, 3])

    @property
    def wxyz(self) -> NDArray[np.float64]:
        return self.wxyz_xyz[:4]

    @property
    def translation(self) -> NDArray[np.float64]:
        return self.wxyz_xyz[4:]

    def rotation(self) -> NDArray[np.float64]:
        """(3, 3) rotation matrix."""
        return matrix_from_quaternion(self.wxyz)

    def as_matrix(self) -> NDArray[np.float64]:
        """(4, 4) homogeneous matrix."""
        T = np.eye(4)
        T[:3, :3] = self.rotation()
        T[:3, 3] = self.translation
        return T

    def inverse(self) -> SE3:
        R = self.rotation()
        return SE3.from_rotation_and_translation(R.T, -R.T @ self.translation)

    def __matmul__(self, other: SE3) -> SE3:
        R1, R2 = self.rotation(), other.rotation()
        return SE3.from_rotation_and_translation(R1 @ R2, R1 @ other.translation + self.translation)

    def apply(self, points: ArrayLike) -> NDArray[np.float64]:
        """Transform points of shape (N, 3) or (3,)."""
        return transform_points(self.as_matrix(), points)

    def __repr__(self) -> str:
        q = ", ".join(f"{v:.4f}" for v in self.wxyz)
        t = ", ".join(f"{v:.4f}" for v in self.translation)
        return f"SE3(wxyz=[{q}], xyz=[{t}])"


def quaternions_from_matrices(R: NDArray[np.float64]) -> NDArray[np.float64]:
    """Unit quaternions (K, 4), ``wxyz`` with ``w >= 0``, of rotation matrices (K, 3, 3).

    The vectorised form of :func:`quaternion_from_matrix` (the same branch per matrix).
    """
    m = np.asarray(R, dtype=np.float64)
    K = len(m)
    q = np.empty((K, 4))
    tr = m[:, 0, 0] + m[:, 1, 1] + m[:, 2, 2]
    c0 = tr > 0
    c1 = ~c0 & (m[:, 0, 0] > m[:, 1, 1]) & (m[:, 0, 0] > m[:, 2, 2])
    c2 = ~c0 & ~c1 & (m[:, 1, 1] > m[:, 2, 2])
    c3 = ~(c0 | c1 | c2)
    if c0.any():
        a = m[c0]
        s = np.sqrt(tr[c0] + 1.0) * 2
        q[c0] = np.stack(
            [
                0.25 * s,
                (a[:, 2, 1] - a[:, 1, 2]) / s,
                (a[:, 0, 2] - a[:, 2, 0]) / s,
                (a[:, 1, 0] - a[:, 0, 1]) / s,
            ],
            1,
        )
    if c1.any():
        a = m[c1]
        s = np.sqrt(1.0 + a[:, 0, 0] - a[:, 1, 1] - a[:, 2, 2]) * 2
        q[c1] = np.stack(
            [
                (a[:, 2, 1] - a[:, 1, 2]) / s,
                0.25 * s,
                (a[:, 0, 1] + a[:, 1, 0]) / s,
                (a[:, 0, 2] + a[:, 2, 0]) / s,
            ],
            1,
        )
    if c2.any():
        a = m[c2]
        s = np.sqrt(1.0 + a[:, 1, 1] - a[:, 0, 0] - a[:, 2, 2]) * 2
        q[c2] = np.stack(
            [
                (a[:, 0, 2] - a[:, 2, 0]) / s,
                (a[:, 0, 1] + a[:, 1, 0]) / s,
                0.25 * s,
                (a[:, 1, 2] + a[:, 2, 1]) / s,
            ],
            1,
        )
    if c3.any():
        a = m[c3]
        s = np.sqrt(1.0 + a[:, 2, 2] - a[:, 0, 0] - a[:, 1, 1]) * 2
        q[c3] = np.stack(
            [
                (a[:, 1, 0] - a[:, 0, 1]) / s,
                (a[:, 0, 2] + a[:, 2, 0]) / s,
                (a[:, 1, 2] + a[:, 2, 1]) / s,
                0.25 * s,
            ],
            1,
        )
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[q[:, 0] < 0] *= -1
    return q


def transform_points(T_a_b: ArrayLike, points_b: ArrayLike) -> NDArray[np.float64]:
    """Apply a (4, 4) transform to points of shape (N, 3) or (3,); returns float64 in frame a."""
    T = np.asarray(T_a_b, dtype=np.float64)
    p = np.asarray(points_b, dtype=np.float64)
    out: NDArray[np.float64] = p @ T[:3, :3].T + T[:3, 3]
    return out
