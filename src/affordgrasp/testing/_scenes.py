from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from affordgrasp.errors import InputError
from affordgrasp.geometry import SE3, BoxSpec
from affordgrasp.io import CameraIntrinsics, SceneSpec
from affordgrasp.testing._primitives import (
    Cuboid,
    Cylinder,
    Pipe,
    Primitive,
    Table,
    _vec3,
    box_walls,
)
from affordgrasp.testing._render import RenderedFrame, head_camera, kinect_noise, render

ObjectKind = Literal["cuboid", "cylinder", "pipe"]

#: The dev scenes' box: inner volume 0.4 x 0.56 x 0.22 m with its floor at 0.80 m.
DEFAULT_BOX = BoxSpec(center=(0.62, 0.0, 0.91), size=(0.4, 0.56, 0.22), yaw=0.0)

# Saturated, well separated colours, so a colour image tells objects apart at a glance.
_OBJECT_COLORS: tuple[tuple[int, int, int], ...] = (
    (220, 60, 50),
    (60, 160, 70),
    (50, 90, 210),
    (230, 190, 40),
    (160, 70, 190),
    (40, 180, 190),
    (240, 130, 40),
    (200, 200, 200),
    (120, 200, 60),
    (220, 90, 150),
)


@dataclass(frozen=True)
class SyntheticScene:
    """A box on a table with objects in it, a head camera, and what is where.

    Attributes:
        primitives: Everything to render: table, box floor and walls, then the objects.
        box: The box's inner volume, robot frame.
        intrinsics: Camera model.
        T_robot_camera: Camera pose, OpenCV axes.
        object_indices: Indices into ``primitives`` of the objects (labels of object pixels).
        objects: One description per object (``kind``, ``center``, dimensions), for scene.json.
    """

    primitives: tuple[Primitive, ...]
    box: BoxSpec
    intrinsics: CameraIntrinsics
    T_robot_camera: SE3
    object_indices: tuple[int, ...]
    objects: tuple[dict[str, Any], ...] = field(default=(), compare=False)

    def render(
        self, *, noise_rng: np.random.Generator | None = None, dropout: float = 0.01
    ) -> RenderedFrame:
        """Render the scene; with ``noise_rng``, add Kinect-like depth noise and dropout."""
        frame = render(self.primitives, self.intrinsics, self.T_robot_camera)
        if noise_rng is None:
            return frame
        return frame.with_depth(kinect_noise(frame.depth, noise_rng, dropout=dropout))

    def scene_spec(self, *, depth_scale: float = 0.0001) -> SceneSpec:
        """The scene as ``extract --scene`` reads it (objects kept under ``extra['objects']``)."""
        return SceneSpec(
            T_robot_camera=self.T_robot_camera,
            box=self.box,
            intrinsics=self.intrinsics,
            depth_scale=depth_scale,
            extra={"objects": [dict(o) for o in self.objects]},
        )


def _footprint(center_xy: NDArray[np.float64], half: NDArray[np.float64], yaw: float) -> NDArray:
    """(4, 2) corners of a rectangle of half extents ``half`` rotated by ``yaw``."""
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.array([[c, -s], [s, c]])
    signs = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], dtype=np.float64)
    out: NDArray[np.float64] = center_xy + (signs * half) @ R.T
    return out


def _overlap(a: NDArray[np.float64], b: NDArray[np.float64], tol: float = 1e-6) -> bool:
    """Whether two convex quadrilaterals (4, 2) overlap by more than ``tol`` m (separating axes)."""
    for poly in (a, b):
        edges = np.roll(poly, -1, axis=0) - poly
        for ex, ey in edges:
            axis = np.array([-ey, ex]) / np.hypot(ex, ey)
            pa, pb = a @ axis, b @ axis
            if pa.max() <= pb.min() + tol or pb.max() <= pa.min() + tol:
                return False
    return True


@dataclass
class _Placed:
    kind: ObjectKind
    center: NDArray[np.float64]  # box frame, m
    yaw: float  # box frame, rad
    half: NDArray[np.float64]  # footprint half extents along the object's own x, y, m
    height: float
    dims: dict[str, float]

    def footprint(self) -> NDArray[np.float64]:
        return _footprint(self.center[:2], self.half, self.yaw)


def _sample_shape(
    rng: np.random.Generator, kind: ObjectKind
) -> tuple[NDArray[np.float64], float, dict[str, float]]:
    """Footprint half extents (along the object's x = its long axis, y), height, dimensions."""
    if kind == "cuboid":
        sx, sy = np.sort(rng.uniform([0.05, 0.03], [0.16, 0.10]))[::-1]
        sz = rng.uniform(0.02, 0.07)
        return np.array([sx, sy]) / 2, float(sz), {"sx": sx, "sy": sy, "sz": sz}
    length = rng.uniform(0.08, 0.20)
    if kind == "cylinder":
        r = rng.uniform(0.018, 0.04)
        return np.array([length / 2, r]), 2 * r, {"radius": r, "length": length}
    r_out = rng.uniform(0.025, 0.045)
    r_in = r_out - rng.uniform(0.004, 0.01)
    dims = {"outer_radius": r_out, "inner_radius": r_in, "length": length}
    return np.array([length / 2, r_out]), 2 * r_out, dims


def _touching_center(
    rng: np.random.Generator, other: _Placed, half: NDArray[np.float64], yaw: float
) -> NDArray[np.float64]:
    """xy centre next to ``other`` so the two footprints just touch, in a random direction."""
    phi = rng.uniform(0, 2 * np.pi)
    direction = np.array([np.cos(phi), np.sin(phi)])
    fixed = other.footprint()
    lo, hi = 0.0, float(np.linalg.norm(other.half) + np.linalg.norm(half)) + 0.01
    # The offsets at which two convex shapes overlap form an interval around 0: bisect its end.
    for _ in range(30):
        mid = (lo + hi) / 2
        if _overlap(fixed, _footprint(other.center[:2] + mid * direction, half, yaw), tol=0.0):
            lo = mid
        else:
            hi = mid
    out: NDArray[np.float64] = other.center[:2] + hi * direction
    return out


def cluttered_box_scene(
    seed: int,
    n_objects: int = 6,
    *,
    box: BoxSpec = DEFAULT_BOX,
    kinds: tuple[ObjectKind, ...] = ("cuboid", "cylinder", "pipe"),
    touch_probability: float = 0.4,
    wall_thickness: float = 0.01,
    camera_distance: float = 1.0,
    camera_elevation_deg: float = 55.0,
    width: int = 640,
    height: int = 480,
    max_attempts: int = 200,
) -> SyntheticScene:
    """A box on a table holding ``n_objects`` random cuboids, cylinders and pipes.

    Objects lie flat (cylinders and pipes on their side) on the floor or on top of the objects
    under their footprint, so their bounding boxes never interpenetrate; with probability
    ``touch_probability`` an object is pushed against an earlier one until their footprints
    touch. Everything stays inside the box's inner volume. Same seed, same scene.

    Args:
        seed: Seed of the random layout.
        n_objects: How many objects, >= 0.
        box: Inner volume of the box, robot frame.
        kinds: Object kinds to draw from, uniformly.
        touch_probability: Chance that an object is placed against an earlier one, in [0, 1].
        wall_thickness: Thickness of the box's floor and walls, m.
        camera_distance: Camera distance to the point 5 cm above the centre of the box floor, m
            (the dev scenes' camera looks there from about 1 m).
        camera_elevation_deg: Camera's downward tilt, degrees.
        width: Image width, pixels.
        height: Image height, pixels.
        max_attempts: Random placements tried per object before giving up.

    Returns:
        The scene; ``primitives`` are [table, box floor, 4 walls, objects...].
    """
    if n_objects < 0:
        raise InputError(f"n_objects must be >= 0, got {n_objects}")
    if not kinds or any(k not in ("cuboid", "cylinder", "pipe") for k in kinds):
        raise InputError(f"kinds must be a non-empty subset of cuboid, cylinder, pipe; got {kinds}")
    if not 0 <= touch_probability <= 1:
        raise InputError(f"touch_probability must be in [0, 1], got {touch_probability}")
    rng = np.random.default_rng(seed)
    inner_half = np.asarray(box.size) / 2
    placed: list[_Placed] = []
    for k in range(n_objects):
        for _ in range(max_attempts):
            kind: ObjectKind = kinds[int(rng.integers(len(kinds)))]
            half, obj_height, dims = _sample_shape(rng, kind)
            yaw = float(rng.uniform(-np.pi, np.pi))
            if placed and rng.random() < touch_probability:
                other = placed[int(rng.integers(len(placed)))]
                xy = _touching_center(rng, other, half, yaw)
            else:
                xy = rng.uniform(-inner_half[:2], inner_half[:2])
            fp = _footprint(xy, half, yaw)
            if np.any(np.abs(fp) > inner_half[:2] - 0.002):
                continue
            base = -inner_half[2]
            for other in placed:
                if _overlap(fp, other.footprint()):
                    base = max(base, other.center[2] + other.height / 2)
            if base + obj_height > inner_half[2] - 0.005:
                continue
            center = np.array([xy[0], xy[1], base + obj_height / 2])
            placed.append(_Placed(kind, center, yaw, half, obj_height, dims))
            break
        else:
            raise InputError(
                f"could not place object {k + 1} of {n_objects} in a box of inner size "
                f"{box.size} m after {max_attempts} attempts; ask for fewer objects"
            )

    R_robot_box = box.R_robot_box()
    primitives: list[Primitive] = [Table(height=box.floor_z - wall_thickness)]
    primitives += box_walls(box, wall_thickness)
    objects: list[dict[str, Any]] = []
    for i, p in enumerate(placed):
        center_robot = _vec3(np.asarray(box.center) + R_robot_box @ p.center, "object center")
        yaw = p.yaw + box.yaw
        color = _OBJECT_COLORS[i % len(_OBJECT_COLORS)]
        axis = (float(np.cos(yaw)), float(np.sin(yaw)), 0.0)
        d = p.dims
        prim: Primitive
        if p.kind == "cuboid":
            prim = Cuboid(center_robot, (d["sx"], d["sy"], d["sz"]), yaw, color)
        elif p.kind == "cylinder":
            prim = Cylinder(center_robot, axis, d["radius"], d["length"], color)
        else:
            prim = Pipe(
                center_robot, axis, d["outer_radius"], d["inner_radius"], d["length"], color
            )
        primitives.append(prim)
        objects.append(
            {
                "kind": p.kind,
                "center": list(center_robot),
                "yaw": yaw,
                **{k: float(v) for k, v in d.items()},
            }
        )
    look_at = (box.center[0], box.center[1], box.floor_z + 0.05)
    intrinsics, T_robot_camera = head_camera(
        look_at,
        distance=camera_distance,
        elevation_deg=camera_elevation_deg,
        azimuth_deg=float(np.degrees(box.yaw)),
        width=width,
        height=height,
    )
    n_fixed = len(primitives) - len(placed)
    return SyntheticScene(
        primitives=tuple(primitives),
        box=box,
        intrinsics=intrinsics,
        T_robot_camera=T_robot_camera,
        object_indices=tuple(range(n_fixed, len(primitives))),
        objects=tuple(objects),
    )
