from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from affordgrasp.errors import InputError
from affordgrasp.geometry import matrix_from_quaternion

Shape = Literal["box", "capsule", "cylinder", "sphere", "mesh"]

# Objects must weigh what a person drops into a box by hand (brief: 0.05-1 kg).
MIN_MASS = 0.05
MAX_MASS = 1.0


@dataclass(frozen=True, eq=False)
class MeshData:
    """A triangle mesh in the object frame.

    Attributes:
        vertices: (V, 3) float64, m, object frame.
        faces: (F, 3) int32 vertex indices, or an empty (0, 3) array for a convex part that MuJoCo
            hulls from its vertices alone.
    """

    vertices: NDArray[np.float64]
    faces: NDArray[np.int32] = field(default_factory=lambda: np.zeros((0, 3), np.int32))

    def __post_init__(self) -> None:
        v = np.array(self.vertices, dtype=np.float64)
        f = np.array(self.faces, dtype=np.int32).reshape(-1, 3)
        if v.ndim != 2 or v.shape[1] != 3 or len(v) < 4 or not np.all(np.isfinite(v)):
            raise InputError(f"a mesh needs at least 4 finite (x, y, z) vertices, got {v.shape}")
        if len(f) and (f.min() < 0 or f.max() >= len(v)):
            raise InputError(f"mesh faces index vertices 0..{len(v) - 1}, got {f.min()}..{f.max()}")
        v.setflags(write=False)
        f.setflags(write=False)
        object.__setattr__(self, "vertices", v)
        object.__setattr__(self, "faces", f)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, MeshData):
            return NotImplemented
        return np.array_equal(self.vertices, other.vertices) and np.array_equal(
            self.faces, other.faces
        )

    __hash__ = None  # type: ignore[assignment]  # arrays: equal by value, not hashable


@dataclass(frozen=True)
class Part:
    """One rigid piece of an object: a MuJoCo primitive or a convex mesh, in the object frame.

    Attributes:
        shape: MuJoCo geom type.
        size: MuJoCo size convention, m: box half-extents (x, y, z); capsule and cylinder
            (radius, half-length along local z, 0); sphere (radius, 0, 0); unused for meshes.
        pos: Centre of the part, (3,), m, object frame.
        quat: Orientation of the part, ``wxyz``, object frame.
        mesh: Vertices of a convex part (shape "mesh"); MuJoCo collides with their convex hull.
    """

    shape: Shape
    size: tuple[float, float, float] = (0.0, 0.0, 0.0)
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    quat: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    mesh: MeshData | None = None

    def __post_init__(self) -> None:
        size = tuple(float(v) for v in self.size)
        pos = tuple(float(v) for v in self.pos)
        quat = tuple(float(v) for v in self.quat)
        if len(size) != 3 or len(pos) != 3 or len(quat) != 4:
            raise InputError(f"part needs 3 size, 3 pos and 4 quat values, got {self!r}")
        if not np.all(np.isfinite(size + pos + quat)):
            raise InputError(f"part size, pos and quat must be finite, got {self!r}")
        needed = {"box": 3, "capsule": 2, "cylinder": 2, "sphere": 1, "mesh": 0}[self.shape]
        if min(size[:needed], default=1.0) <= 0:
            raise InputError(f"a {self.shape} part needs {needed} positive size values, got {size}")
        if (self.shape == "mesh") != (self.mesh is not None):
            raise InputError("a part has a mesh exactly when its shape is 'mesh'")
        object.__setattr__(self, "size", size)
        object.__setattr__(self, "pos", pos)
        object.__setattr__(self, "quat", quat)

    def R_object_part(self) -> NDArray[np.float64]:
        return matrix_from_quaternion(self.quat)

    def volume(self) -> float:
        """Volume, m³ (the convex hull's for a mesh part)."""
        a, b, c = self.size
        if self.shape == "box":
            return 8.0 * a * b * c
        if self.shape == "capsule":
            return float(np.pi * a * a * 2 * b + 4.0 / 3.0 * np.pi * a**3)
        if self.shape == "cylinder":
            return float(np.pi * a * a * 2 * b)
        if self.shape == "sphere":
            return float(4.0 / 3.0 * np.pi * a**3)
        assert self.mesh is not None
        return _hull_volume(self.mesh.vertices)

    def extreme_points(self) -> NDArray[np.float64]:
        """(K, 3) points, m, object frame, whose bounding box equals the part's in any rotation."""
        if self.shape == "mesh":
            assert self.mesh is not None
            return np.asarray(self.mesh.vertices)
        local = primitive_points(self.shape, self.size)
        out: NDArray[np.float64] = local @ self.R_object_part().T + np.asarray(self.pos)
        return out


@dataclass(frozen=True)
class ObjectSpec:
    """An object to drop into the box: geometry, mass, surface and where it came from.

    Attributes:
        name: Unique name in a scene (MuJoCo body name ``obj/<name>``).
        kind: Generator kind ("pipe", "elbow", ...) or "mesh" for user files.
        parts: Collision pieces in the object frame; also rendered unless ``visual`` is set.
        mass: Total mass, kg, spread over the parts by volume.
        friction: Sliding friction coefficient (MuJoCo's first friction value).
        color: RGBA, each in [0, 1].
        source: Generator kind, or the path of the mesh/URDF file it was loaded from.
        material: Name of the material its density came from.
        visual: The true (possibly concave) surface to render, when ``parts`` only approximate it.
        notes: Human-readable remarks, e.g. how a concave mesh was decomposed.
    """

    name: str
    kind: str
    parts: tuple[Part, ...]
    mass: float
    friction: float
    color: tuple[float, float, float, float]
    source: str
    material: str = "pvc"
    visual: MeshData | None = None
    notes: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if not self.name or any(c in self.name for c in "/ \t\n"):
            raise InputError(
                f"object name must be non-empty without '/' or spaces, got {self.name!r}"
            )
        if not self.parts:
            raise InputError(f"object {self.name!r} has no parts")
        if not (np.isfinite(self.mass) and self.mass > 0):
            raise InputError(f"object {self.name!r}: mass must be positive kg, got {self.mass}")
        if not (np.isfinite(self.friction) and 0 < self.friction <= 3):
            raise InputError(
                f"object {self.name!r}: friction must be in (0, 3], got {self.friction}"
            )
        color = tuple(float(c) for c in self.color)
        if len(color) != 4 or not all(0.0 <= c <= 1.0 for c in color):
            raise InputError(f"object {self.name!r}: color must be RGBA in [0, 1], got {color}")
        object.__setattr__(self, "parts", tuple(self.parts))
        object.__setattr__(self, "color", color)
        object.__setattr__(self, "notes", tuple(self.notes))

    def extreme_points(self) -> NDArray[np.float64]:
        """(K, 3) points, m, object frame, spanning the object's bounding box in any rotation."""
        pts = [p.extreme_points() for p in self.parts]
        if self.visual is not None:
            pts.append(np.asarray(self.visual.vertices))
        return np.vstack(pts)

    def extent(self) -> NDArray[np.float64]:
        """Size of the axis-aligned bounding box in the object frame, (3,), m."""
        p = self.extreme_points()
        out: NDArray[np.float64] = p.max(axis=0) - p.min(axis=0)
        return out

    def bounding_radius(self) -> float:
        """Radius, m, of a sphere about the object origin that holds the whole object."""
        return float(np.max(np.linalg.norm(self.extreme_points(), axis=1)))

    def volume(self) -> float:
        """Sum of the part volumes, m³ (overlaps count twice; good to a few per cent)."""
        return float(sum(p.volume() for p in self.parts))

    def renamed(self, name: str) -> ObjectSpec:
        """The same object under another name."""
        return replace(self, name=name)


def primitive_points(shape: str, size: ArrayLike) -> NDArray[np.float64]:
    """(K, 3) points in a primitive's own frame whose bounding box, under any rotation, is the
    primitive's (to 1 % for round shapes). ``size`` in MuJoCo's convention, m."""
    a, b, c = (float(v) for v in np.asarray(size, dtype=np.float64).reshape(3))
    if shape == "box":
        signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
        out: NDArray[np.float64] = signs * np.array([a, b, c])
        return out
    if shape == "sphere":
        return np.vstack([np.eye(3) * a, -np.eye(3) * a])
    if shape in ("capsule", "cylinder"):
        # A ring of points around each end, radius a; capsules add their two tips.
        ang = np.linspace(0, 2 * np.pi, 24, endpoint=False)
        ring = np.c_[a * np.cos(ang), a * np.sin(ang), np.zeros_like(ang)]
        axis = np.array([0.0, 0.0, b])
        pts = np.vstack([ring + axis, ring - axis])
        if shape == "capsule":
            pts = np.vstack([pts, [[0, 0, b + a], [0, 0, -b - a]]])
        return pts
    raise InputError(f"no extreme points for shape {shape!r}")


def _hull_volume(vertices: ArrayLike) -> float:
    from scipy.spatial import ConvexHull, QhullError

    try:
        return float(ConvexHull(np.asarray(vertices, dtype=np.float64)).volume)
    except (QhullError, ValueError):
        return 0.0
