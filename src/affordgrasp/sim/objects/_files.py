"""User objects from mesh files (OBJ, STL, PLY, OFF, GLB) or URDF files that reference a mesh."""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from affordgrasp.errors import InputError
from affordgrasp.geometry import matrix_from_quaternion
from affordgrasp.sim.objects._kinds import MATERIALS
from affordgrasp.sim.objects._spec import MAX_MASS, MIN_MASS, MeshData, ObjectSpec, Part

MESH_SUFFIXES = (".obj", ".stl", ".ply", ".off", ".glb", ".gltf")

# A mesh whose volume fills this share of its convex hull is collided as that hull.
CONVEX_ENOUGH = 0.95

Decomposition = Literal["auto", "coacd", "hull"]


class ObjectFileError(InputError):
    """A user object file cannot be turned into an object; the message names the file."""

    def __init__(self, path: object, problem: str) -> None:
        self.path = str(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")


def load_object(
    path: str | os.PathLike[str],
    *,
    name: str | None = None,
    scale: float | tuple[float, float, float] = 1.0,
    material: str = "pvc",
    density: float | None = None,
    friction: float | None = None,
    color: tuple[float, float, float, float] | None = None,
    decomposition: Decomposition = "auto",
    max_hulls: int = 12,
    seed: int = 0,
) -> ObjectSpec:
    """An object from a mesh file or a URDF with a ``<mesh filename=... scale=...>``.

    Args:
        path: OBJ/STL/PLY/OFF/GLB mesh (units: m after ``scale``) or URDF file.
        name: Object name; default the file's stem.
        scale: Factor (or per-axis factors) applied to the vertices, e.g. 0.001 for a mesh in mm.
            Multiplies a URDF's own ``scale``.
        material: Key of ``MATERIALS``; gives density, friction and colour unless overridden.
        density: kg/m³; mass = volume × density, clamped to [0.05, 1] kg with a note.
        friction: Sliding friction; default the middle of the material's range.
        color: RGBA in [0, 1]; default the material's first colour.
        decomposition: "auto" collides a convex-enough mesh as its hull and decomposes the rest
            with CoACD; "coacd" always decomposes; "hull" always uses the hull (concave parts fill).
        max_hulls: Upper bound on the number of convex parts CoACD makes.
        seed: CoACD's seed; the same file and seed give the same parts.

    The rendered surface is always the file's own mesh; only collisions use the convex parts.
    """
    p = Path(path)
    if not p.is_file():
        raise ObjectFileError(p, "no such file")
    if material not in MATERIALS:
        raise ObjectFileError(p, f"unknown material {material!r}; known: {', '.join(MATERIALS)}")
    suffix = p.suffix.lower()
    if suffix == ".urdf":
        mesh_path, urdf_scale, T_object_mesh = _mesh_from_urdf(p)
    elif suffix in MESH_SUFFIXES:
        mesh_path, urdf_scale, T_object_mesh = p, np.ones(3), np.eye(4)
    else:
        raise ObjectFileError(
            p, f"unknown file type {suffix!r}; use a mesh ({', '.join(MESH_SUFFIXES)}) or a .urdf"
        )
    s = np.broadcast_to(np.asarray(scale, dtype=np.float64), (3,)) * urdf_scale
    if not np.all(np.isfinite(s)) or np.any(s <= 0):
        raise ObjectFileError(p, f"scale must be positive, got {tuple(s)}")
    vertices, faces = _read_mesh(mesh_path)
    vertices = (vertices * s) @ T_object_mesh[:3, :3].T + T_object_mesh[:3, 3]
    vertices -= 0.5 * (vertices.min(axis=0) + vertices.max(axis=0))
    extent = vertices.max(axis=0) - vertices.min(axis=0)
    if extent.min() < 1e-3:
        raise ObjectFileError(
            p, f"mesh is flat or tiny after scaling: extent {np.round(extent, 5).tolist()} m"
        )
    mat = MATERIALS[material]
    dens = mat.density if density is None else float(density)
    if not (np.isfinite(dens) and dens > 0):
        raise ObjectFileError(p, f"density must be positive kg/m³, got {density}")
    parts, volume, notes = _collision_parts(p, vertices, faces, decomposition, max_hulls, seed)
    mass = dens * volume
    if not MIN_MASS <= mass <= MAX_MASS:
        notes.append(f"mass {mass:.3f} kg (volume {volume:.2e} m³) clamped to [0.05, 1] kg")
        mass = float(np.clip(mass, MIN_MASS, MAX_MASS))
    rgb = mat.colors[0]
    return ObjectSpec(
        name=name or _safe_name(p.stem),
        kind="mesh",
        parts=tuple(parts),
        mass=float(mass),
        friction=float(np.mean(mat.friction)) if friction is None else float(friction),
        color=(rgb[0], rgb[1], rgb[2], 1.0) if color is None else color,
        source=str(p),
        material=material,
        visual=MeshData(vertices, faces),
        notes=tuple(notes),
    )


def _safe_name(stem: str) -> str:
    out = "".join(c if c.isalnum() or c in "-_." else "_" for c in stem)
    return out or "mesh"


def _read_mesh(path: Path) -> tuple[NDArray[np.float64], NDArray[np.int32]]:
    import trimesh

    if not path.is_file():
        raise ObjectFileError(path, "mesh file not found")
    try:
        loaded: Any = trimesh.load(str(path), force="mesh", process=True)
    except Exception as e:  # trimesh raises many types for malformed files
        raise ObjectFileError(path, f"cannot read mesh ({type(e).__name__}: {e})") from None
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise ObjectFileError(path, "file holds no triangles (corrupt or empty mesh)")
    v = np.asarray(loaded.vertices, dtype=np.float64)
    f = np.asarray(loaded.faces, dtype=np.int32)
    if len(v) < 4 or not np.all(np.isfinite(v)):
        raise ObjectFileError(path, f"mesh needs at least 4 finite vertices, got {len(v)}")
    return v, f


def _collision_parts(
    path: Path,
    vertices: NDArray[np.float64],
    faces: NDArray[np.int32],
    decomposition: Decomposition,
    max_hulls: int,
    seed: int,
) -> tuple[list[Part], float, list[str]]:
    """Convex parts, the volume (m³) the mass is computed from, and notes on what was done."""
    import trimesh

    mesh = trimesh.Trimesh(vertices, faces, process=False)
    try:
        hull = mesh.convex_hull
    except Exception as e:  # qhull fails on degenerate input
        raise ObjectFileError(path, f"mesh has no 3D convex hull ({e})") from None
    notes: list[str] = []
    if mesh.is_watertight and mesh.volume > 0:
        volume = float(mesh.volume)
    else:
        volume = float(hull.volume)
        notes.append("mesh is not watertight: mass uses its convex hull's volume")
    solidity = volume / float(hull.volume)
    if decomposition == "hull" or (decomposition == "auto" and solidity >= CONVEX_ENOUGH):
        if solidity < CONVEX_ENOUGH:
            notes.append(
                f"collision shape is the convex hull; it fills concave parts "
                f"(mesh is {solidity:.0%} of its hull)"
            )
        return [Part("mesh", mesh=MeshData(np.asarray(hull.vertices)))], volume, notes
    try:
        import coacd  # noqa: F401  (availability check; used in _cached_decomposition)
    except ImportError:
        notes.append(
            "coacd is not installed: collision shape is the convex hull, which fills concave "
            f"parts (mesh is {solidity:.0%} of its hull); pip install coacd to decompose"
        )
        return [Part("mesh", mesh=MeshData(np.asarray(hull.vertices)))], volume, notes
    hulls = _cached_decomposition(vertices, faces, max_hulls=max_hulls, seed=seed)
    parts = [
        Part("mesh", mesh=MeshData(v)) for v in hulls if len(v) >= 4 and _spans_3d(np.asarray(v))
    ]
    if not parts:
        raise ObjectFileError(path, "convex decomposition produced no solid part")
    notes.append(f"decomposed into {len(parts)} convex parts by CoACD (seed {seed})")
    return parts, volume, notes


def _cached_decomposition(
    vertices: NDArray[np.float64], faces: NDArray[np.int32], *, max_hulls: int, seed: int
) -> list[NDArray[np.float64]]:
    """CoACD's convex parts of a mesh, cached on disk: decomposing takes seconds, and the same
    user meshes come back in every scene of a campaign."""
    import hashlib

    import coacd

    from affordgrasp.sim.robot._urdf import cache_dir

    v = np.ascontiguousarray(vertices, dtype=np.float64)
    f = np.ascontiguousarray(faces, dtype=np.int64)
    settings = f"coacd-{getattr(coacd, '__version__', '?')}-t0.05-h{max_hulls}-v64-s{seed}"
    key = hashlib.sha256(v.tobytes() + f.tobytes() + settings.encode()).hexdigest()[:32]
    path = cache_dir() / "decompositions" / f"{key}.npz"
    if path.exists():
        try:
            with np.load(path) as z:
                return [z[k] for k in sorted(z.files, key=lambda k: int(k.split("_")[1]))]
        except (OSError, ValueError, KeyError):
            pass  # a damaged cache entry is recomputed and rewritten
    coacd.set_log_level("error")
    pieces = coacd.run_coacd(
        coacd.Mesh(v, f),
        threshold=0.05,
        max_convex_hull=max_hulls,
        max_ch_vertex=64,
        decimate=True,
        seed=seed,
    )
    hulls = [np.asarray(pv, dtype=np.float64) for pv, _ in pieces]
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez(tmp, *hulls)
    os.replace(tmp, path)
    return hulls


def _spans_3d(v: NDArray[np.float64]) -> bool:
    return bool(np.linalg.matrix_rank(v - v.mean(axis=0), tol=1e-6) == 3)


def _mesh_from_urdf(path: Path) -> tuple[Path, NDArray[np.float64], NDArray[np.float64]]:
    """Mesh file, its (3,) scale and the (4, 4) pose of the mesh in the link frame."""
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as e:
        raise ObjectFileError(path, f"not valid XML ({e})") from None
    if root.tag != "robot":
        raise ObjectFileError(path, f"top element is <{root.tag}>, a URDF needs <robot>")
    links = [link for link in root.iter("link") if link.find("./*/geometry/mesh") is not None]
    if not links:
        raise ObjectFileError(
            path, "URDF has no <mesh> geometry in any link; affordgrasp loads mesh URDFs only"
        )
    if len(links) > 1:
        raise ObjectFileError(path, f"URDF has {len(links)} links with meshes; give one rigid link")
    link = links[0]
    # Collide with what the URDF says it collides with; fall back to the visual.
    for tag in ("collision", "visual"):
        for elem in link.findall(tag):
            mesh = elem.find("geometry/mesh")
            if mesh is None:
                continue
            filename = mesh.get("filename")
            if not filename:
                raise ObjectFileError(path, f"<{tag}><mesh> has no filename attribute")
            return (
                _resolve(path, filename),
                _floats(path, mesh.get("scale", "1 1 1"), 3, "mesh scale"),
                _origin(path, elem.find("origin")),
            )
    raise AssertionError("unreachable: a link with a mesh was found")


def _resolve(urdf: Path, filename: str) -> Path:
    name = filename
    if name.startswith("file://"):
        name = name[len("file://") :]
    elif name.startswith("package://"):
        # package://pkg/rest: try rest next to the URDF and in its parent folders.
        rest = name[len("package://") :].split("/", 1)[-1]
        for base in (urdf.parent, *urdf.parent.parents):
            if (base / rest).is_file():
                return base / rest
        raise ObjectFileError(urdf, f"mesh {filename!r} not found beside the URDF or above it")
    p = Path(name)
    p = p if p.is_absolute() else urdf.parent / p
    if not p.is_file():
        raise ObjectFileError(urdf, f"mesh file {filename!r} not found (looked at {p})")
    return p


def _floats(path: Path, text: str, n: int, what: str) -> NDArray[np.float64]:
    try:
        v = np.array([float(t) for t in text.split()], dtype=np.float64)
    except ValueError:
        raise ObjectFileError(path, f"{what} must be {n} numbers, got {text!r}") from None
    if v.shape != (n,) or not np.all(np.isfinite(v)):
        raise ObjectFileError(path, f"{what} must be {n} finite numbers, got {text!r}")
    return v


def _origin(path: Path, elem: ET.Element | None) -> NDArray[np.float64]:
    T = np.eye(4)
    if elem is None:
        return T
    roll, pitch, yaw = _floats(path, elem.get("rpy", "0 0 0"), 3, "origin rpy")
    T[:3, 3] = _floats(path, elem.get("xyz", "0 0 0"), 3, "origin xyz")
    # URDF: R = Rz(yaw) Ry(pitch) Rx(roll).
    qx = np.array([np.cos(roll / 2), np.sin(roll / 2), 0, 0])
    qy = np.array([np.cos(pitch / 2), 0, np.sin(pitch / 2), 0])
    qz = np.array([np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)])
    T[:3, :3] = matrix_from_quaternion(qz) @ matrix_from_quaternion(qy) @ matrix_from_quaternion(qx)
    return T
