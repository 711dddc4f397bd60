from __future__ import annotations

import abc
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from affordgrasp.errors import InputError
from affordgrasp.geometry import BoxSpec

Color = tuple[int, int, int]

# Hits closer than this along a ray (in units of camera depth, m) are ignored, so a ray never
# re-hits the surface it starts on.
_T_MIN = 1e-9


def _vec3(value: ArrayLike, name: str) -> tuple[float, float, float]:
    v = np.asarray(value, dtype=np.float64).reshape(-1)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise InputError(f"{name} needs 3 finite numbers, got {value!r}")
    return (float(v[0]), float(v[1]), float(v[2]))


def _color(value: ArrayLike) -> Color:
    c = np.asarray(value).reshape(-1)
    if c.shape != (3,) or not np.all((c >= 0) & (c <= 255)):
        raise InputError(f"color needs 3 values in 0..255 (RGB), got {value!r}")
    return (int(c[0]), int(c[1]), int(c[2]))


def _positive(value: float, name: str) -> float:
    v = float(value)
    if not np.isfinite(v) or v <= 0:
        raise InputError(f"{name} must be a positive length in m, got {value!r}")
    return v


def _frame_from_axis(axis: tuple[float, float, float]) -> NDArray[np.float64]:
    """A rotation whose z column is ``axis`` (unit); the other two columns are arbitrary."""
    z = np.asarray(axis)
    helper = np.array([1.0, 0, 0]) if abs(z[0]) < 0.9 else np.array([0, 1.0, 0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z], axis=1)


class Primitive(abc.ABC):
    """A shape the ray caster can render: one ray-surface intersection and a bound.

    Subclasses are frozen dataclasses with a ``color`` (RGB, 0..255).
    """

    color: Color

    @abc.abstractmethod
    def intersect(
        self, origin_robot: NDArray[np.float64], directions_robot: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """First hit of rays ``origin + t * direction`` with the surface, for ``t > 0``.

        Args:
            origin_robot: Common ray origin, shape (3,), m, robot frame.
            directions_robot: Ray directions, shape (M, 3), robot frame; need not be unit.

        Returns:
            ``t`` (M,) float64, ray parameter of the first hit (``inf`` where missed), and the
            surface normals (M, 3) float64 at the hits, unit, robot frame, either orientation.
        """

    @abc.abstractmethod
    def corners_robot(self) -> NDArray[np.float64] | None:
        """(8, 3) corners of a box that encloses the shape, m, robot frame; None if unbounded."""


class _Solid(Primitive):
    """A bounded primitive described in a local frame (``R_robot_local``, ``center``)."""

    center: tuple[float, float, float]
    R_robot_local: NDArray[np.float64]

    def _half_extent(self) -> NDArray[np.float64]:
        raise NotImplementedError

    def _intersect_local(
        self, o: NDArray[np.float64], d: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        raise NotImplementedError

    def intersect(
        self, origin_robot: NDArray[np.float64], directions_robot: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        R = self.R_robot_local
        o = (np.asarray(origin_robot, np.float64) - np.asarray(self.center)) @ R
        d = np.asarray(directions_robot, np.float64) @ R
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            t, n_local = self._intersect_local(o, d)
        return t, n_local @ R.T

    def corners_robot(self) -> NDArray[np.float64]:
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        return (signs * self._half_extent()) @ self.R_robot_local.T + np.asarray(self.center)


@dataclass(frozen=True)
class Cuboid(_Solid):
    """A solid box.

    Attributes:
        center: Centre, (3,), m, robot frame.
        size: Full extent along the cuboid's own x, y, z axes, (3,), m.
        yaw_or_R: Orientation: a yaw about the robot's z axis in rad, or a (3, 3) rotation
            matrix whose columns are the cuboid's axes in the robot frame.
        color: RGB, 0..255.
    """

    center: tuple[float, float, float]
    size: tuple[float, float, float]
    yaw_or_R: float | tuple[tuple[float, ...], ...] = 0.0  # noqa: N815 (R names a matrix)
    color: Color = (180, 180, 180)
    R_robot_local: NDArray[np.float64] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _vec3(self.center, "cuboid center"))
        size = _vec3(self.size, "cuboid size")
        if min(size) <= 0:
            raise InputError(f"cuboid size must be positive along x, y and z, got {size}")
        object.__setattr__(self, "size", size)
        object.__setattr__(self, "color", _color(self.color))
        rot = np.asarray(self.yaw_or_R, dtype=np.float64)
        if rot.shape == () or rot.shape == (1,):
            yaw = float(rot.reshape(-1)[0])
            if not np.isfinite(yaw):
                raise InputError(f"cuboid yaw must be finite, got {yaw}")
            c, s = np.cos(yaw), np.sin(yaw)
            R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
            object.__setattr__(self, "yaw_or_R", yaw)
        elif rot.shape == (3, 3):
            if not np.allclose(rot @ rot.T, np.eye(3), atol=1e-6) or np.linalg.det(rot) < 0:
                raise InputError("cuboid rotation matrix is not a proper rotation (R R^T != I)")
            R = rot
            object.__setattr__(self, "yaw_or_R", tuple(tuple(float(v) for v in r) for r in rot))
        else:
            raise InputError(
                f"cuboid yaw_or_R must be a yaw (rad) or a 3x3 matrix, got {rot.shape}"
            )
        R.setflags(write=False)
        object.__setattr__(self, "R_robot_local", R)

    def _half_extent(self) -> NDArray[np.float64]:
        return np.asarray(self.size) / 2

    def _intersect_local(
        self, o: NDArray[np.float64], d: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        h = self._half_extent()
        t1 = (-h - o) / d
        t2 = (h - o) / d
        t_enter = np.minimum(t1, t2)
        t_near = t_enter.max(axis=1)
        t_far = np.maximum(t1, t2).min(axis=1)
        hit = (t_near <= t_far) & (t_near > _T_MIN)
        t = np.where(hit, t_near, np.inf)
        axis = t_enter.argmax(axis=1)
        rows = np.arange(len(d))
        n = np.zeros_like(d)
        n[rows, axis] = -np.sign(d[rows, axis])
        return t, n


def _tube_roots(
    o: NDArray[np.float64], d: NDArray[np.float64], radius: float, half_length: float
) -> list[NDArray[np.float64]]:
    """Both hits of rays with the side of a z-axis cylinder of ``radius``, within its length."""
    a = d[:, 0] ** 2 + d[:, 1] ** 2
    b = 2 * (o[0] * d[:, 0] + o[1] * d[:, 1])
    c = o[0] ** 2 + o[1] ** 2 - radius**2
    disc = b * b - 4 * a * c
    sq = np.sqrt(np.where(disc >= 0, disc, np.nan))
    roots = []
    for sign in (-1.0, 1.0):
        t = (-b + sign * sq) / (2 * a)
        z = o[2] + t * d[:, 2]
        ok = (t > _T_MIN) & (np.abs(z) <= half_length)
        roots.append(np.where(ok, t, np.inf))
    return roots


def _cap_hits(
    o: NDArray[np.float64], d: NDArray[np.float64], r_in: float, r_out: float, half_length: float
) -> list[NDArray[np.float64]]:
    """Hits with the end discs (or rings, for ``r_in > 0``) at z = ±half_length."""
    caps = []
    for z_cap in (-half_length, half_length):
        t = (z_cap - o[2]) / d[:, 2]
        x = o[0] + t * d[:, 0]
        y = o[1] + t * d[:, 1]
        r2 = x * x + y * y
        ok = (t > _T_MIN) & (r2 <= r_out**2) & (r2 >= r_in**2)
        caps.append(np.where(ok, t, np.inf))
    return caps


def _nearest_of(
    o: NDArray[np.float64], d: NDArray[np.float64], candidates: list[NDArray[np.float64]]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Nearest candidate hit; the last two candidates are the caps, the rest side hits."""
    stack = np.stack(candidates, axis=0)
    kind = stack.argmin(axis=0)
    t = np.take_along_axis(stack, kind[None], axis=0)[0]
    p = o + np.where(np.isfinite(t), t, 0.0)[:, None] * d
    n = np.zeros_like(d)
    is_cap = kind >= len(candidates) - 2
    radial = np.hypot(p[:, 0], p[:, 1])
    radial = np.where(radial > 0, radial, 1.0)
    n[:, 0] = np.where(is_cap, 0.0, p[:, 0] / radial)
    n[:, 1] = np.where(is_cap, 0.0, p[:, 1] / radial)
    n[:, 2] = np.where(is_cap, np.sign(p[:, 2]), 0.0)
    return t, n


@dataclass(frozen=True)
class Cylinder(_Solid):
    """A solid cylinder with flat caps.

    Attributes:
        center: Centre (midpoint of the axis), (3,), m, robot frame.
        axis: Direction of the axis, (3,), robot frame; normalised here.
        radius: Radius, m.
        length: Length along the axis, m.
        color: RGB, 0..255.
    """

    center: tuple[float, float, float]
    axis: tuple[float, float, float]
    radius: float
    length: float
    color: Color = (180, 180, 180)
    R_robot_local: NDArray[np.float64] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        _init_axial(self, "cylinder")
        object.__setattr__(self, "radius", _positive(self.radius, "cylinder radius"))
        object.__setattr__(self, "length", _positive(self.length, "cylinder length"))

    def _half_extent(self) -> NDArray[np.float64]:
        return np.array([self.radius, self.radius, self.length / 2])

    def _intersect_local(
        self, o: NDArray[np.float64], d: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        half = self.length / 2
        side = _tube_roots(o, d, self.radius, half)
        return _nearest_of(o, d, [*side, *_cap_hits(o, d, 0.0, self.radius, half)])


@dataclass(frozen=True)
class Pipe(_Solid):
    """A hollow tube: outer and inner cylindrical surfaces joined by two flat rings.

    Attributes:
        center: Centre (midpoint of the axis), (3,), m, robot frame.
        axis: Direction of the axis, (3,), robot frame; normalised here.
        outer_radius: Outer radius, m.
        inner_radius: Radius of the hole, m; ``0 < inner_radius < outer_radius``.
        length: Length along the axis, m.
        color: RGB, 0..255.
    """

    center: tuple[float, float, float]
    axis: tuple[float, float, float]
    outer_radius: float
    inner_radius: float
    length: float
    color: Color = (180, 180, 180)
    R_robot_local: NDArray[np.float64] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        _init_axial(self, "pipe")
        r_out = _positive(self.outer_radius, "pipe outer_radius")
        r_in = _positive(self.inner_radius, "pipe inner_radius")
        if r_in >= r_out:
            raise InputError(
                f"pipe inner_radius ({r_in} m) must be smaller than outer_radius ({r_out} m)"
            )
        object.__setattr__(self, "outer_radius", r_out)
        object.__setattr__(self, "inner_radius", r_in)
        object.__setattr__(self, "length", _positive(self.length, "pipe length"))

    def _half_extent(self) -> NDArray[np.float64]:
        return np.array([self.outer_radius, self.outer_radius, self.length / 2])

    def _intersect_local(
        self, o: NDArray[np.float64], d: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        half = self.length / 2
        outer = _tube_roots(o, d, self.outer_radius, half)
        inner = _tube_roots(o, d, self.inner_radius, half)
        caps = _cap_hits(o, d, self.inner_radius, self.outer_radius, half)
        return _nearest_of(o, d, [*outer, *inner, *caps])


def _init_axial(obj: Cylinder | Pipe, what: str) -> None:
    object.__setattr__(obj, "center", _vec3(obj.center, f"{what} center"))
    axis = np.asarray(_vec3(obj.axis, f"{what} axis"))
    norm = np.linalg.norm(axis)
    if norm < 1e-12:
        raise InputError(f"{what} axis must be a non-zero direction, got {obj.axis!r}")
    axis_t = _vec3(axis / norm, f"{what} axis")
    object.__setattr__(obj, "axis", axis_t)
    object.__setattr__(obj, "color", _color(obj.color))
    R = _frame_from_axis(axis_t)
    R.setflags(write=False)
    object.__setattr__(obj, "R_robot_local", R)


@dataclass(frozen=True)
class Table(Primitive):
    """An infinite horizontal plane (the table top), seen from either side.

    Attributes:
        height: z of the plane, m, robot frame.
        color: RGB, 0..255.
    """

    height: float
    color: Color = (120, 110, 100)

    def __post_init__(self) -> None:
        if not np.isfinite(self.height):
            raise InputError(f"table height must be finite, got {self.height!r}")
        object.__setattr__(self, "height", float(self.height))
        object.__setattr__(self, "color", _color(self.color))

    def intersect(
        self, origin_robot: NDArray[np.float64], directions_robot: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        d = np.asarray(directions_robot, np.float64)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (self.height - float(origin_robot[2])) / d[:, 2]
        t = np.where(t > _T_MIN, t, np.inf)
        n = np.zeros_like(d)
        n[:, 2] = 1.0
        return t, n

    def corners_robot(self) -> None:
        return None


def box_walls(
    box: BoxSpec, wall_thickness: float = 0.01, color: Color = (150, 110, 70)
) -> list[Cuboid]:
    """The floor and four walls of an open box whose inner volume is exactly ``box``.

    Args:
        box: Inner volume, robot frame.
        wall_thickness: Thickness of the floor and the walls, m.
        color: RGB of every part.

    Returns:
        Five cuboids: floor, wall at -x, wall at +x, wall at -y, wall at +y (box frame axes).
        The floor's top is at ``box.floor_z``; the walls reach up to ``box.top_z``.
    """
    t = _positive(wall_thickness, "wall_thickness")
    sx, sy, sz = box.size
    R = box.R_robot_box()
    c = np.asarray(box.center)
    bottom = -sz / 2 - t
    height = sz + t
    zc = bottom + height / 2
    parts_box = [
        ((0.0, 0.0, -sz / 2 - t / 2), (sx + 2 * t, sy + 2 * t, t)),
        ((-sx / 2 - t / 2, 0.0, zc), (t, sy + 2 * t, height)),
        ((sx / 2 + t / 2, 0.0, zc), (t, sy + 2 * t, height)),
        ((0.0, -sy / 2 - t / 2, zc), (sx, t, height)),
        ((0.0, sy / 2 + t / 2, zc), (sx, t, height)),
    ]
    return [
        Cuboid(
            center=_vec3(c + R @ np.asarray(p), "wall center"),
            size=s,
            yaw_or_R=box.yaw,
            color=color,
        )
        for p, s in parts_box
    ]
