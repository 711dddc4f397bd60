"""Poses, rotations and the box: the small frozen types every stage shares.

Rotation convention for the whole project: unit quaternions in ``wxyz`` order.
A transform named ``T_a_b`` maps coordinates in frame ``b`` to frame ``a``.
"""

from affordgrasp.geometry._box import BoxSpec
from affordgrasp.geometry._se3 import (
    SE3,
    matrix_from_quaternion,
    quaternion_from_matrix,
    transform_points,
)

__all__ = [
    "SE3",
    "BoxSpec",
    "matrix_from_quaternion",
    "quaternion_from_matrix",
    "transform_points",
]
