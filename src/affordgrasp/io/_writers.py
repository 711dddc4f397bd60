"""Point-cloud and depth-image writers; every file is written atomically.

Each writer fills a temporary file in the target's folder and renames it into place with
``os.replace``, so a crash leaves either the old file or the complete new one, never half a file.
"""

from __future__ import annotations

import contextlib
import itertools
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
from numpy.typing import NDArray
from PIL import Image

from affordgrasp.errors import InputError, PointCloudFileError
from affordgrasp.io._types import PointCloud

PathLike = str | os.PathLike[str]


def _atomic_write(path: PathLike, fill: Callable[[BinaryIO], None]) -> None:
    """Write a file through ``fill(file)`` into a temporary sibling, then rename it to ``path``."""
    p = Path(path)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=p.parent)
    except OSError as e:
        raise PointCloudFileError(p, f"cannot write: {e.strerror}") from None
    try:
        with os.fdopen(fd, "wb") as f:
            fill(f)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)  # mkstemp makes 0600 files; others read what we write
        os.replace(tmp, p)
    except BaseException as e:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if isinstance(e, OSError):
            raise PointCloudFileError(p, f"cannot write: {e.strerror or e}") from None
        raise


def _check_cloud(cloud: PointCloud) -> None:
    if not isinstance(cloud, PointCloud):
        raise InputError(f"expected a PointCloud, got {type(cloud).__name__}")


def _vertex_table(cloud: PointCloud, endian: str, color_type: str) -> NDArray[np.void]:
    """One structured record per point: x y z [colour channels] [pixel_u pixel_v]."""
    fields: list[tuple[str, str]] = [
        ("x", endian + "f4"),
        ("y", endian + "f4"),
        ("z", endian + "f4"),
    ]
    if cloud.colors is not None:
        if color_type == "packed":
            fields.append(("rgb", endian + "u4"))
        else:
            fields += [("red", "u1"), ("green", "u1"), ("blue", "u1")]
    if cloud.pixels is not None:
        fields += [("pixel_u", endian + "i4"), ("pixel_v", endian + "i4")]
    table = np.empty(len(cloud), dtype=fields)
    for k, n in enumerate("xyz"):
        table[n] = cloud.points[:, k]
    if cloud.colors is not None:
        c = cloud.colors
        if color_type == "packed":
            c32 = c.astype(np.uint32)
            table["rgb"] = (c32[:, 0] << 16) | (c32[:, 1] << 8) | c32[:, 2]
        else:
            table["red"], table["green"], table["blue"] = c[:, 0], c[:, 1], c[:, 2]
    if cloud.pixels is not None:
        table["pixel_u"], table["pixel_v"] = cloud.pixels[:, 0], cloud.pixels[:, 1]
    return table


def _ascii_rows(table: NDArray[np.void]) -> bytes:
    """Text rows of a structured table; floats with 9 significant digits (exact for float32)."""
    names = table.dtype.names or ()
    row = " ".join("%.9g" if table.dtype[n].kind == "f" else "%d" for n in names) + "\n"
    columns = [table[n].tolist() for n in names]
    # One C-level format of every value at once; ~20x faster than np.savetxt's row loop.
    values = tuple(itertools.chain.from_iterable(zip(*columns, strict=True)))
    return ((row * len(table)) % values).encode("ascii")


def write_ply(path: PathLike, cloud: PointCloud, *, binary: bool = True) -> None:
    """Write a PLY file: float ``x y z``, uchar ``red green blue`` if coloured, int ``pixel_u
    pixel_v`` if the cloud has pixels, and a ``comment frame NAME`` line.

    Args:
        path: Target file; replaced atomically.
        cloud: The points, m.
        binary: Binary little endian (compact, fast) or ASCII text.
    """
    _check_cloud(cloud)
    table = _vertex_table(cloud, "<", "channels")
    types = {"f": "float", "u": "uchar", "i": "int"}
    header = [
        "ply",
        f"format {'binary_little_endian' if binary else 'ascii'} 1.0",
        "comment written by affordgrasp",
        f"comment frame {cloud.frame}",
        f"element vertex {len(cloud)}",
        *(f"property {types[table.dtype[n].kind]} {n}" for n in table.dtype.names or ()),
        "end_header",
    ]
    head = ("\n".join(header) + "\n").encode("ascii")

    def fill(f: BinaryIO) -> None:
        f.write(head)
        f.write(table.tobytes() if binary else _ascii_rows(table))

    _atomic_write(path, fill)


def write_pcd(path: PathLike, cloud: PointCloud, *, binary: bool = True) -> None:
    """Write a PCD v0.7 file: ``x y z``, PCL's packed ``rgb`` if coloured, ``pixel_u pixel_v``
    if the cloud has pixels; unorganised (HEIGHT 1), with a ``# frame NAME`` comment.

    The packed ``rgb`` is ``TYPE U SIZE 4`` (0x00RRGGBB), as Open3D writes it: the same bits as
    PCL's float ``rgb``, but unambiguous as ASCII text.

    Args:
        path: Target file; replaced atomically.
        cloud: The points, m.
        binary: ``DATA binary`` or ``DATA ascii``.
    """
    _check_cloud(cloud)
    table = _vertex_table(cloud, "<", "packed")
    names = table.dtype.names or ()
    types = [table.dtype[n].kind.upper() for n in names]
    header = [
        "# .PCD v0.7 - Point Cloud Data file format",
        f"# frame {cloud.frame}",
        "VERSION 0.7",
        "FIELDS " + " ".join(names),
        "SIZE " + " ".join(str(table.dtype[n].itemsize) for n in names),
        "TYPE " + " ".join(types),
        "COUNT " + " ".join("1" for _ in names),
        f"WIDTH {len(cloud)}",
        "HEIGHT 1",
        "VIEWPOINT 0 0 0 1 0 0 0",
        f"POINTS {len(cloud)}",
        f"DATA {'binary' if binary else 'ascii'}",
    ]
    head = ("\n".join(header) + "\n").encode("ascii")

    def fill(f: BinaryIO) -> None:
        f.write(head)
        f.write(table.tobytes() if binary else _ascii_rows(table))

    _atomic_write(path, fill)


def write_npz(path: PathLike, cloud: PointCloud, *, compressed: bool = False) -> None:
    """Write a ``.npz`` with ``points`` (N, 3) float32, ``colors``, ``pixels`` and ``frame``.

    Args:
        path: Target file; replaced atomically. Name it ``*.npz`` (NumPy adds nothing here).
        cloud: The points, m.
        compressed: Deflate the arrays (smaller, slower).
    """
    _check_cloud(cloud)
    arrays: dict[str, Any] = {"points": cloud.points, "frame": np.array(cloud.frame)}
    if cloud.colors is not None:
        arrays["colors"] = cloud.colors
    if cloud.pixels is not None:
        arrays["pixels"] = cloud.pixels
    save = np.savez_compressed if compressed else np.savez

    def fill(f: BinaryIO) -> None:
        save(f, **arrays)

    _atomic_write(path, fill)


def write_depth_png(path: PathLike, depth_m: NDArray[np.floating], depth_scale: float) -> None:
    """Write a depth image as a 16-bit PNG: value = round(depth / depth_scale), 0 = no return.

    Args:
        path: Target file; replaced atomically.
        depth_m: (H, W) depth, m; NaN, inf and 0 mean no return.
        depth_scale: Metres per unit (0.0001 gives 0.1 mm steps up to 6.5535 m).

    Raises:
        InputError: Negative depth, a non-2D array, or depth too far for 16 bits at this scale.
    """
    z = np.asarray(depth_m, dtype=np.float64)
    if z.ndim != 2:
        raise InputError(f"depth image must have shape (H, W), got {z.shape}")
    if not np.isfinite(depth_scale) or depth_scale <= 0:
        raise InputError(f"depth_scale must be positive (m per unit), got {depth_scale}")
    z = np.where(np.isfinite(z), z, 0.0)
    if np.any(z < 0):
        raise InputError(f"depth must be >= 0 m, got a minimum of {z.min():.4g} m")
    units = np.rint(z / depth_scale)
    if units.max(initial=0) > 65535:
        raise InputError(
            f"depth up to {z.max():.3f} m does not fit 16 bits at depth_scale {depth_scale} "
            f"(max {65535 * depth_scale:.3f} m); use a larger depth_scale"
        )
    image = Image.fromarray(units.astype(np.uint16))

    def fill(f: BinaryIO) -> None:
        image.save(f, format="PNG")

    _atomic_write(path, fill)


def save_cloud(path: PathLike, cloud: PointCloud, *, binary: bool = True) -> None:
    """Write a cloud in the format its extension names: ``.ply``, ``.pcd`` or ``.npz``."""
    ext = Path(path).suffix.lower()
    if ext == ".ply":
        write_ply(path, cloud, binary=binary)
    elif ext == ".pcd":
        write_pcd(path, cloud, binary=binary)
    elif ext == ".npz":
        write_npz(path, cloud)
    else:
        raise PointCloudFileError(
            path,
            f"cannot write point clouds as {ext or '(no extension)'!r}; use .ply, .pcd or .npz",
        )
