"""Point-cloud readers: PLY, PCD, NPZ and 16-bit depth PNG, each into one :class:`PointCloud`.

Every reader keeps only valid points (finite, not at zero depth), fills ``pixels`` for organised
data, and reports a bad file as ``PointCloudFileError(path, what is wrong)``.
"""

from __future__ import annotations

import os
import pickle
import zipfile
import zlib
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from PIL import Image

from affordgrasp.errors import EmptyCloudError, InputError, PointCloudFileError
from affordgrasp.io._scene import SceneSpec
from affordgrasp.io._types import CameraIntrinsics, PointCloud

PathLike = str | os.PathLike[str]

# Names that carry colour, in the order tried; the first complete triple wins.
_COLOR_TRIPLES = (
    ("red", "green", "blue"),
    ("r", "g", "b"),
    ("diffuse_red", "diffuse_green", "diffuse_blue"),
)
_PACKED_COLOR = ("rgb", "rgba")
# Written by write_ply / write_pcd so pixels survive a round trip; other readers skip them.
_PIXEL_FIELDS = ("pixel_u", "pixel_v")


def _read_bytes(path: Path) -> bytes:
    try:
        return path.read_bytes()
    except FileNotFoundError:
        raise PointCloudFileError(path, "file not found") from None
    except IsADirectoryError:
        raise PointCloudFileError(path, "is a directory, not a file") from None
    except OSError as e:
        raise PointCloudFileError(path, f"cannot read: {e.strerror}") from None


def _to_uint8(path: Path, name: str, values: NDArray) -> NDArray[np.uint8]:
    """A colour channel as uint8: bytes as they are, 16-bit scaled, floats in [0, 1] scaled."""
    v = np.asarray(values)
    if v.dtype.kind == "f":
        finite = np.where(np.isfinite(v), v, 0.0)
        if finite.size and finite.max() <= 1.0:
            finite = finite * 255.0
        return np.clip(np.rint(finite), 0, 255).astype(np.uint8)
    if v.dtype == np.uint8:
        return v
    if v.dtype.kind in "iu":
        if v.dtype.itemsize == 2 and v.size and v.max() > 255:
            return (v.astype(np.uint32) // 257).astype(np.uint8)
        return np.clip(v, 0, 255).astype(np.uint8)
    raise PointCloudFileError(path, f"colour field '{name}' has non-numeric type {v.dtype}")


def _unpack_rgb(values: NDArray) -> NDArray[np.uint8]:
    """(N, 3) uint8 from packed 0x00RRGGBB values stored in any 4-byte type (PCL's float rgb)."""
    packed = np.ascontiguousarray(values).view(np.uint32)
    return np.stack([(packed >> 16) & 0xFF, (packed >> 8) & 0xFF, packed & 0xFF], axis=1).astype(
        np.uint8
    )


def _colors_from(path: Path, columns: dict[str, NDArray]) -> NDArray[np.uint8] | None:
    for triple in _COLOR_TRIPLES:
        if all(n in columns for n in triple):
            return np.stack([_to_uint8(path, n, columns[n]) for n in triple], axis=1)
    for name in _PACKED_COLOR:
        if name in columns:
            v = columns[name]
            if v.dtype.itemsize != 4:
                raise PointCloudFileError(
                    path, f"packed colour field '{name}' must have 4 bytes, has {v.dtype.itemsize}"
                )
            return _unpack_rgb(v)
    return None


def _finish(
    path: Path,
    points: NDArray,
    colors: NDArray[np.uint8] | None,
    pixels: NDArray[np.integer] | None,
    frame: str,
    meta: dict[str, object] | None = None,
) -> PointCloud:
    """Drop invalid points and build the cloud; raise EmptyCloudError if none is left."""
    p = np.asarray(points, dtype=np.float32)
    x, y, z = p[:, 0], p[:, 1], p[:, 2]
    # Column by column: reductions along a short axis (.all(axis=1)) are ~10x slower.
    valid = np.isfinite(x) & np.isfinite(y) & np.isfinite(z)
    if frame == "camera":
        valid &= z != 0
    else:
        valid &= (x != 0) | (y != 0) | (z != 0)
    if not valid.any():
        raise EmptyCloudError(
            f"{path}: no valid point among {len(p)} (all NaN, infinite or at zero depth)"
        )
    if not valid.all():
        p = p[valid]
        colors = None if colors is None else colors[valid]
        pixels = None if pixels is None else pixels[valid]
    return PointCloud(
        points=np.ascontiguousarray(p),
        colors=None if colors is None else np.ascontiguousarray(colors),
        pixels=None if pixels is None else np.ascontiguousarray(pixels, dtype=np.int32),
        frame=frame,
        meta=dict(meta or {}, source=str(path)),
    )


def _grid_pixels(width: int, height: int) -> NDArray[np.int32]:
    """(W*H, 2) (u, v) of a row-major organised cloud."""
    v, u = np.divmod(np.arange(width * height, dtype=np.int64), width)
    return np.stack([u, v], axis=1).astype(np.int32)


def _cloud_from_columns(
    path: Path,
    columns: dict[str, NDArray],
    frame: str,
    *,
    organised: tuple[int, int] | None = None,
    where: str = "",
    meta: dict[str, object] | None = None,
) -> PointCloud:
    missing = [n for n in "xyz" if n not in columns]
    if missing:
        raise PointCloudFileError(
            path,
            f"no {', '.join(missing)} field{where} (has: {', '.join(columns) or 'nothing'}); "
            "a point cloud needs x, y and z",
        )
    for n in "xyz":
        if columns[n].dtype.kind not in "fiu" or columns[n].ndim != 1:
            raise PointCloudFileError(path, f"field '{n}' must be one number per point")
    points = np.empty((len(columns["x"]), 3), dtype=np.float32)
    for k, n in enumerate("xyz"):
        points[:, k] = columns[n]
    colors = _colors_from(path, columns)
    pixels: NDArray[np.integer] | None = None
    if organised is not None:
        pixels = _grid_pixels(*organised)
    elif all(n in columns for n in _PIXEL_FIELDS):
        pixels = np.stack([columns[n] for n in _PIXEL_FIELDS], axis=1).astype(np.int32)
    return _finish(path, points, colors, pixels, frame, meta)


def _frame_from_comments(comments: list[str], frame: str | None) -> str:
    if frame is not None:
        return frame
    for c in comments:
        words = c.split()
        if len(words) == 2 and words[0] == "frame":
            return words[1]
    return "camera"


def _parse_ascii(path: Path, lines: list[bytes], ncols: int, what: str) -> NDArray[np.float64]:
    """(len(lines), ncols) numbers of whitespace-separated text lines; errors name the line."""
    tokens = b" ".join(lines).split()
    if len(tokens) != len(lines) * ncols:
        for i, line in enumerate(lines):
            if len(line.split()) != ncols:
                raise PointCloudFileError(
                    path, f"{what} {i + 1} has {len(line.split())} values, expected {ncols}"
                )
    try:
        values = np.array(tokens, dtype=np.float64)
    except ValueError:
        for i, line in enumerate(lines):
            try:
                np.array(line.split(), dtype=np.float64)
            except ValueError:
                text = line.decode("latin-1")[:60]
                raise PointCloudFileError(
                    path, f"{what} {i + 1} is not numeric: {text!r}"
                ) from None
        raise
    return values.reshape(len(lines), ncols)


# ---------------------------------------------------------------------------------------- PLY

_PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}  # fmt: skip


class _PlyElement:
    def __init__(self, name: str, count: int) -> None:
        self.name = name
        self.count = count
        self.properties: list[tuple[str, str]] = []  # (name, numpy code)
        self.lists: list[tuple[str, str, str]] = []  # (name, count code, item code)
        self.order: list[str] = []  # property names as declared, lists included

    def dtype(self, endian: str) -> np.dtype:
        return np.dtype([(n, endian + c) for n, c in self.properties])


def _parse_ply_header(path: Path, data: bytes) -> tuple[str, list[_PlyElement], list[str], int]:
    """(format, elements, comments, offset of the body) of a PLY file."""
    if not (data.startswith(b"ply\n") or data.startswith(b"ply\r\n")):
        raise PointCloudFileError(path, "not a PLY file (does not start with the line 'ply')")
    end = data.find(b"end_header")
    if end < 0:
        raise PointCloudFileError(path, "PLY header has no 'end_header' line (truncated file?)")
    body = data.find(b"\n", end)
    if body < 0:
        raise PointCloudFileError(path, "PLY header has no line break after 'end_header'")
    header = data[:end].decode("latin-1").splitlines()
    fmt: str | None = None
    elements: list[_PlyElement] = []
    comments: list[str] = []
    for lineno, raw in enumerate(header[1:], start=2):
        words = raw.split()
        if not words:
            continue
        key = words[0]
        bad = f"bad PLY header line {lineno}: {raw.strip()!r}"
        if key in ("comment", "obj_info"):
            comments.append(raw.strip()[len(key) :].strip())
        elif key == "format":
            if len(words) != 3:
                raise PointCloudFileError(path, bad)
            fmt = words[1]
            if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
                raise PointCloudFileError(
                    path,
                    f"unsupported PLY format {fmt!r} "
                    "(expected ascii, binary_little_endian or binary_big_endian)",
                )
        elif key == "element":
            if len(words) != 3 or not words[2].isdigit():
                raise PointCloudFileError(path, bad)
            elements.append(_PlyElement(words[1], int(words[2])))
        elif key == "property":
            if not elements:
                raise PointCloudFileError(path, f"{bad} (property before any element)")
            el = elements[-1]
            if len(words) == 5 and words[1] == "list":
                codes = [_PLY_TYPES.get(w) for w in words[2:4]]
                if codes[0] is None or codes[1] is None:
                    raise PointCloudFileError(
                        path, f"list property {words[4]!r} has an unsupported type in {raw!r}"
                    )
                el.lists.append((words[4], codes[0], codes[1]))
                el.order.append(words[4])
            elif len(words) == 3:
                code = _PLY_TYPES.get(words[1])
                if code is None:
                    raise PointCloudFileError(
                        path,
                        f"property {words[2]!r} of element {el.name!r} has unsupported type "
                        f"{words[1]!r}",
                    )
                el.properties.append((words[2], code))
                el.order.append(words[2])
            else:
                raise PointCloudFileError(path, bad)
        else:
            raise PointCloudFileError(path, bad)
    if fmt is None:
        raise PointCloudFileError(path, "PLY header has no 'format' line")
    return fmt, elements, comments, body + 1


def _skip_binary_element(path: Path, data: bytes, offset: int, el: _PlyElement, e: str) -> int:
    """Offset just after a binary element that comes before the vertices (rare; slow if lists)."""
    if not el.lists:
        return offset + el.count * el.dtype(e).itemsize
    sizes = {n: np.dtype(c).itemsize for n, c in el.properties}
    lists = {n: (np.dtype(e + c), np.dtype(c).itemsize) for n, c, _ in el.lists}
    items = {n: np.dtype(ic).itemsize for n, _, ic in el.lists}
    for _ in range(el.count):
        for name in el.order:
            if name in sizes:
                offset += sizes[name]
                continue
            count_dtype, count_size = lists[name]
            if offset + count_size > len(data):
                raise PointCloudFileError(path, f"truncated inside element {el.name!r}")
            n = int(np.frombuffer(data, count_dtype, 1, offset)[0])
            offset += count_size + n * items[name]
    return offset


def read_ply(path: PathLike, *, frame: str | None = None) -> PointCloud:
    """Read a PLY point cloud (ASCII, binary little or big endian).

    Reads the ``vertex`` element's ``x y z`` and, if present, ``red green blue`` (any integer or
    float type), a packed ``rgb``, and the ``pixel_u pixel_v`` that :func:`write_ply` writes.
    Other properties and elements (faces, normals, ...) are skipped.

    Args:
        path: The file.
        frame: Frame of the points; None takes it from a ``comment frame NAME`` line, else
            ``"camera"``. In the camera frame, points at z == 0 are dropped as no return.

    Returns:
        The valid points (finite, non-zero depth), float32 m.

    Raises:
        PointCloudFileError: The file is missing, truncated, or not a readable PLY file.
        EmptyCloudError: No valid point.
    """
    p = Path(path)
    data = _read_bytes(p)
    fmt, elements, comments, offset = _parse_ply_header(p, data)
    names = [el.name for el in elements]
    if "vertex" not in names:
        raise PointCloudFileError(p, f"PLY file has no 'vertex' element (has: {names or 'none'})")
    k = names.index("vertex")
    vertex = elements[k]
    if vertex.lists:
        raise PointCloudFileError(
            p, f"vertex property {vertex.lists[0][0]!r} is a list; only scalar vertex data is read"
        )
    frame = _frame_from_comments(comments, frame)
    if fmt == "ascii":
        lines = [line for line in data[offset:].split(b"\n") if line.strip()]
        start = sum(el.count for el in elements[:k])
        body = lines[start : start + vertex.count]
        if len(body) < vertex.count:
            raise PointCloudFileError(
                p,
                f"truncated: header declares {vertex.count} vertices, "
                f"only {len(body)} lines follow",
            )
        if k == len(elements) - 1 and len(lines) > start + vertex.count:
            raise PointCloudFileError(
                p,
                f"header declares {vertex.count} vertices but {len(lines) - start} lines follow; "
                "the vertex count is wrong",
            )
        table = _parse_ascii(p, body, len(vertex.properties), "vertex line")
        columns = {
            n: table[:, i].astype(code) if code[0] != "f" else table[:, i]
            for i, (n, code) in enumerate(vertex.properties)
        }
    else:
        e = "<" if fmt == "binary_little_endian" else ">"
        for el in elements[:k]:
            offset = _skip_binary_element(p, data, offset, el, e)
        dtype = vertex.dtype(e)
        need = vertex.count * dtype.itemsize
        have = len(data) - offset
        if have < need:
            raise PointCloudFileError(
                p,
                f"truncated: header declares {vertex.count} vertices ({need} bytes) but only "
                f"{max(have, 0)} bytes follow",
            )
        if k == len(elements) - 1 and have - need >= dtype.itemsize:
            raise PointCloudFileError(
                p,
                f"header declares {vertex.count} vertices ({need} bytes) but {have} bytes "
                f"follow; the vertex count is wrong",
            )
        rec = np.frombuffer(data, dtype=dtype, count=vertex.count, offset=offset)
        columns = {n: rec[n] for n in dtype.names or ()}
    return _cloud_from_columns(p, columns, frame, where=" in the PLY vertex element")


# ---------------------------------------------------------------------------------------- PCD

_PCD_KEYS = ("VERSION", "FIELDS", "SIZE", "TYPE", "COUNT", "WIDTH", "HEIGHT", "VIEWPOINT", "POINTS")
_PCD_TYPES = {
    ("F", 4): "f4", ("F", 8): "f8",
    ("I", 1): "i1", ("I", 2): "i2", ("I", 4): "i4", ("I", 8): "i8",
    ("U", 1): "u1", ("U", 2): "u2", ("U", 4): "u4", ("U", 8): "u8",
}  # fmt: skip


def lzf_decompress(data: bytes, expected_size: int) -> bytes:
    """Decode LZF (liblzf's format, used by PCD ``binary_compressed``) into ``expected_size`` bytes.

    Raises:
        ValueError: The stream is corrupt or does not decode to ``expected_size`` bytes.
    """
    out = bytearray(expected_size)
    i, o, n = 0, 0, len(data)
    while i < n:
        ctrl = data[i]
        i += 1
        if ctrl < 32:  # literal run of ctrl + 1 bytes
            run = ctrl + 1
            if i + run > n or o + run > expected_size:
                raise ValueError(f"literal run of {run} bytes overflows at input byte {i}")
            out[o : o + run] = data[i : i + run]
            i += run
            o += run
            continue
        length = ctrl >> 5
        if length == 7:
            if i >= n:
                raise ValueError("stream ends inside a back reference")
            length += data[i]
            i += 1
        length += 2
        if i >= n:
            raise ValueError("stream ends inside a back reference")
        ref = o - ((ctrl & 0x1F) << 8) - data[i] - 1
        i += 1
        if ref < 0 or o + length > expected_size:
            raise ValueError(f"back reference out of range at input byte {i}")
        if ref + length <= o:
            out[o : o + length] = out[ref : ref + length]
        else:  # overlapping copy repeats the last (o - ref) bytes
            for j in range(length):
                out[o + j] = out[ref + j]
        o += length
    if o != expected_size:
        raise ValueError(f"decodes to {o} bytes, header says {expected_size}")
    return bytes(out)


def _parse_pcd_header(path: Path, data: bytes) -> tuple[dict[str, list[str]], list[str], int]:
    """(header fields, comments, offset of the body) of a PCD file."""
    head = data[: 1 << 16]
    lines: list[str] = []
    comments: list[str] = []
    pos = 0
    data_kind: list[str] | None = None
    header: dict[str, list[str]] = {}
    while pos < len(head):
        nl = head.find(b"\n", pos)
        if nl < 0:
            break
        raw = head[pos:nl].decode("latin-1").strip()
        pos = nl + 1
        lines.append(raw)
        if not raw:
            continue
        if raw.startswith("#"):
            comments.append(raw[1:].strip())
            continue
        words = raw.split()
        key = words[0].upper()
        if key == "DATA":
            data_kind = words[1:]
            break
        if key not in _PCD_KEYS:
            if not header:
                raise PointCloudFileError(
                    path, "not a PCD file (header does not start with VERSION or FIELDS)"
                )
            raise PointCloudFileError(path, f"bad PCD header line {len(lines)}: {raw!r}")
        header[key] = words[1:]
    if data_kind is None:
        if not header:
            raise PointCloudFileError(path, "not a PCD file (no PCD header found)")
        raise PointCloudFileError(path, "PCD header has no DATA line (truncated file?)")
    if len(data_kind) != 1:
        raise PointCloudFileError(path, f"bad PCD DATA line: {' '.join(['DATA', *data_kind])!r}")
    header["DATA"] = data_kind
    return header, comments, pos


def _pcd_int(path: Path, header: dict[str, list[str]], key: str, default: int | None) -> int:
    if key not in header:
        if default is None:
            raise PointCloudFileError(path, f"PCD header has no {key} line")
        return default
    vals = header[key]
    if len(vals) != 1 or not vals[0].isdigit():
        raise PointCloudFileError(path, f"PCD {key} must be one non-negative integer, got {vals}")
    return int(vals[0])


def read_pcd(path: PathLike, *, frame: str | None = None) -> PointCloud:
    """Read a PCD point cloud (``DATA ascii``, ``binary`` or ``binary_compressed``).

    Reads ``x y z`` and, if present, a packed ``rgb``/``rgba`` (PCL's float or uint32 0x00RRGGBB),
    separate ``r g b`` or ``red green blue`` fields, and ``pixel_u pixel_v``. An organised cloud
    (HEIGHT > 1) gets ``pixels`` (u, v) = (column, row) of each point. VIEWPOINT is ignored.

    Args:
        path: The file.
        frame: Frame of the points; None takes it from a ``# frame NAME`` comment, else
            ``"camera"``. In the camera frame, points at z == 0 are dropped as no return.

    Returns:
        The valid points (finite, non-zero depth), float32 m.

    Raises:
        PointCloudFileError: The file is missing, truncated, or not a readable PCD file.
        EmptyCloudError: No valid point.
    """
    p = Path(path)
    data = _read_bytes(p)
    header, comments, offset = _parse_pcd_header(p, data)
    if "FIELDS" not in header:
        raise PointCloudFileError(p, "PCD header has no FIELDS line")
    fields = header["FIELDS"]
    n_fields = len(fields)
    sizes = header.get("SIZE")
    types = header.get("TYPE")
    counts = header.get("COUNT", ["1"] * n_fields)
    if sizes is None or types is None:
        raise PointCloudFileError(p, "PCD header needs SIZE and TYPE lines")
    for key, vals in (("SIZE", sizes), ("TYPE", types), ("COUNT", counts)):
        if len(vals) != n_fields:
            raise PointCloudFileError(
                p, f"PCD FIELDS has {n_fields} names but {key} has {len(vals)} values"
            )
    width = _pcd_int(p, header, "WIDTH", None)
    height = _pcd_int(p, header, "HEIGHT", 1)
    n_points = _pcd_int(p, header, "POINTS", width * height)
    if n_points != width * height:
        raise PointCloudFileError(
            p, f"PCD POINTS {n_points} does not match WIDTH x HEIGHT = {width} x {height}"
        )
    dtype_fields: list[tuple[str, str] | tuple[str, str, tuple[int]]] = []
    for k, (name, size, typ, count) in enumerate(zip(fields, sizes, types, counts, strict=True)):
        if not size.isdigit() or not count.isdigit() or int(count) < 1:
            raise PointCloudFileError(p, f"PCD field {name!r} has bad SIZE {size} or COUNT {count}")
        code = _PCD_TYPES.get((typ.upper(), int(size)))
        if code is None:
            raise PointCloudFileError(
                p, f"PCD field {name!r} has unsupported TYPE {typ} with SIZE {size}"
            )
        unique = name if name != "_" else f"_pad{k}"
        if int(count) == 1:
            dtype_fields.append((unique, "<" + code))
        else:
            dtype_fields.append((unique, "<" + code, (int(count),)))
    dtype = np.dtype(dtype_fields)
    kind = header["DATA"][0].lower()
    organised = (width, height) if height > 1 else None
    frame = _frame_from_comments(comments, frame)
    columns: dict[str, NDArray]
    if kind == "ascii":
        lines = [line for line in data[offset:].split(b"\n") if line.strip()]
        if len(lines) < n_points:
            raise PointCloudFileError(
                p, f"truncated: header declares {n_points} points, only {len(lines)} lines follow"
            )
        if len(lines) > n_points:
            raise PointCloudFileError(
                p, f"header declares {n_points} points but {len(lines)} lines follow"
            )
        ncols = sum(int(c) for c in counts)
        table = _parse_ascii(p, lines, ncols, "point line")
        columns = {}
        col = 0
        for (name, *_), typ, count in zip(dtype_fields, types, counts, strict=True):
            c = int(count)
            block = table[:, col : col + c]
            col += c
            code = dtype[name].base.str
            if name in _PACKED_COLOR and typ.upper() == "F":
                columns[name] = _ascii_packed_rgb(block[:, 0])
            elif c == 1:
                columns[name] = block[:, 0].astype(code)
            else:
                columns[name] = block.astype(code)
    elif kind in ("binary", "binary_compressed"):
        body = data[offset:]
        need = n_points * dtype.itemsize
        if kind == "binary_compressed":
            body = _pcd_decompress(p, body, need)
            # The decompressed body holds each field for all points in turn (structure of arrays).
            columns = {}
            start = 0
            for name in dtype.names or ():
                ft = dtype[name]
                n_values = n_points * int(np.prod(ft.shape, dtype=np.int64))
                block = np.frombuffer(body, ft.base, n_values, start)
                columns[name] = block.reshape((n_points, *ft.shape))
                start += n_values * ft.base.itemsize
        else:
            if len(body) < need:
                raise PointCloudFileError(
                    p,
                    f"truncated: header declares {n_points} points ({need} bytes) but only "
                    f"{len(body)} bytes follow",
                )
            if len(body) - need >= dtype.itemsize:
                raise PointCloudFileError(
                    p,
                    f"header declares {n_points} points ({need} bytes) but {len(body)} bytes "
                    "follow; POINTS is wrong",
                )
            rec = np.frombuffer(body, dtype=dtype, count=n_points)
            columns = {name: rec[name] for name in dtype.names or ()}
    else:
        raise PointCloudFileError(
            p, f"unsupported PCD DATA {kind!r} (expected ascii, binary or binary_compressed)"
        )
    columns = {n: v for n, v in columns.items() if not n.startswith("_pad")}
    meta: dict[str, object] = {"width": width, "height": height}
    return _cloud_from_columns(
        p, columns, frame, organised=organised, where=" in PCD FIELDS", meta=meta
    )


def _ascii_packed_rgb(values: NDArray[np.float64]) -> NDArray[np.uint32]:
    """Packed colours of an ASCII PCD's float ``rgb`` column, as uint32 0x00RRGGBB.

    Current PCL writes the integer 0x00RRGGBB; older writers the float with those bits, which
    for colours without alpha is below 1e-37. Integers >= 1 are taken as the former.
    """
    v = np.asarray(values, dtype=np.float64)
    as_int = (v >= 1) & (v < 2**32) & (v == np.floor(v))
    bits = np.where(as_int, 0.0, v).astype("<f4").view("<u4")
    out: NDArray[np.uint32] = np.where(as_int, v, bits).astype("<u4")
    return out


def _pcd_decompress(path: Path, body: bytes, need: int) -> bytes:
    if len(body) < 8:
        raise PointCloudFileError(path, "truncated: binary_compressed data has no size words")
    compressed, uncompressed = (int(v) for v in np.frombuffer(body, "<u4", 2))
    if uncompressed != need:
        raise PointCloudFileError(
            path,
            f"binary_compressed data unpacks to {uncompressed} bytes but the header's fields "
            f"need {need}",
        )
    if len(body) - 8 < compressed:
        raise PointCloudFileError(
            path,
            f"truncated: binary_compressed data declares {compressed} bytes, "
            f"only {len(body) - 8} follow",
        )
    try:
        return lzf_decompress(body[8 : 8 + compressed], uncompressed)
    except ValueError as e:
        raise PointCloudFileError(path, f"binary_compressed data is corrupt: {e}") from None


# ---------------------------------------------------------------------------------------- NPZ


def read_npz(path: PathLike, *, frame: str | None = None) -> PointCloud:
    """Read a NumPy ``.npz`` point cloud.

    Arrays: ``points`` (N, 3) or organised (H, W, 3), m; optional ``colors`` of the same
    leading shape (uint8, or floats in [0, 1]); optional ``pixels`` (N, 2) (u, v) for an
    unorganised cloud; optional ``frame`` (a string). An organised cloud gets ``pixels``
    (u, v) = (column, row).

    Args:
        path: The file.
        frame: Frame of the points; None takes the file's ``frame`` array, else ``"camera"``.

    Raises:
        PointCloudFileError: The file is missing, not an NPZ archive, or its arrays are malformed.
        EmptyCloudError: No valid point.
    """
    p = Path(path)
    if not p.is_file():
        _read_bytes(p)  # raises the matching "not found" / "is a directory" error
    try:
        loaded = np.load(p, allow_pickle=False)
    except zipfile.BadZipFile as e:
        raise PointCloudFileError(p, f"NPZ archive is corrupt or truncated ({e})") from None
    except (ValueError, OSError, EOFError, pickle.UnpicklingError) as e:
        raise PointCloudFileError(p, f"not an NPZ archive ({e})") from None
    if not isinstance(loaded, np.lib.npyio.NpzFile):
        raise PointCloudFileError(p, "not an NPZ archive (a single .npy array?); use np.savez")
    try:
        with loaded as z:
            arrays = {k: z[k] for k in z.files}
    except (zipfile.BadZipFile, EOFError, zlib.error, OSError) as e:
        raise PointCloudFileError(p, f"NPZ archive is corrupt or truncated ({e})") from None
    except ValueError as e:  # object arrays need pickle, which is off on purpose
        raise PointCloudFileError(p, f"cannot load arrays: {e}") from None
    if "points" not in arrays:
        raise PointCloudFileError(
            p, f"NPZ has no 'points' array (has: {', '.join(arrays) or 'nothing'})"
        )
    pts = arrays["points"]
    if pts.dtype.kind not in "fiu":
        raise PointCloudFileError(p, f"'points' must be numeric, has dtype {pts.dtype}")
    organised: tuple[int, int] | None = None
    if pts.ndim == 3 and pts.shape[2] == 3:
        organised = (pts.shape[1], pts.shape[0])
    elif not (pts.ndim == 2 and pts.shape[1] == 3):
        raise PointCloudFileError(
            p, f"'points' must have shape (N, 3) or (H, W, 3), got {pts.shape}"
        )
    lead = pts.shape[:-1]
    points = pts.reshape(-1, 3)
    colors = None
    if "colors" in arrays:
        c = arrays["colors"]
        if c.shape != (*lead, 3):
            raise PointCloudFileError(
                p, f"'colors' must have shape {(*lead, 3)} like 'points', got {c.shape}"
            )
        c = c.reshape(-1, 3)
        colors = np.stack([_to_uint8(p, "colors", c[:, k]) for k in range(3)], axis=1)
    pixels = None
    if organised is not None:
        pixels = _grid_pixels(*organised)
    elif "pixels" in arrays:
        px = arrays["pixels"]
        if px.shape != (len(points), 2) or px.dtype.kind not in "iu":
            raise PointCloudFileError(
                p,
                f"'pixels' must be integers of shape {(len(points), 2)}, got {px.dtype} {px.shape}",
            )
        pixels = px.astype(np.int32)
    if frame is None:
        f = arrays.get("frame")
        frame = str(f) if f is not None and f.ndim == 0 and f.dtype.kind == "U" else "camera"
    return _finish(p, points, colors, pixels, frame)


# ---------------------------------------------------------------------------------- depth PNG


def read_depth_png(
    path: PathLike,
    *,
    intrinsics: CameraIntrinsics,
    depth_scale: float,
    color_path: PathLike | None = None,
) -> PointCloud:
    """Back-project a 16-bit depth PNG into a camera-frame cloud with pixels.

    Args:
        path: 16-bit single-channel PNG; depth in m = value x ``depth_scale``; 0 = no return.
        intrinsics: Pinhole model of the depth camera; its size must match the image.
        depth_scale: Metres per unit of the image (e.g. 0.001 for millimetres).
        color_path: Optional colour image (RGB or RGBA) of the same size, registered to the
            depth image, e.g. ``rgb.png`` next to ``depth.png``.

    Returns:
        Camera-frame points (OpenCV axes) of the pixels with depth, their (u, v) and colours.

    Raises:
        PointCloudFileError: A file is missing, unreadable, not 16-bit, or of the wrong size.
        EmptyCloudError: No pixel has depth.
    """
    p = Path(path)
    if not np.isfinite(depth_scale) or depth_scale <= 0:
        raise InputError(f"depth_scale must be positive (m per unit), got {depth_scale}")
    raw = _read_image(p)
    if raw.ndim != 2 or raw.dtype.kind not in "iu" or raw.dtype.itemsize < 2:
        raise PointCloudFileError(
            p, f"not a 16-bit single-channel depth image (got {raw.dtype} with shape {raw.shape})"
        )
    H, W = raw.shape
    if (intrinsics.width, intrinsics.height) != (W, H):
        raise PointCloudFileError(
            p,
            f"image is {W}x{H} pixels but the intrinsics are "
            f"{intrinsics.width}x{intrinsics.height}",
        )
    colors_img = None
    if color_path is not None:
        cp = Path(color_path)
        colors_img = _read_image(cp, mode="RGB")
        if colors_img.shape[:2] != (H, W):
            raise PointCloudFileError(
                cp,
                f"colour image is {colors_img.shape[1]}x{colors_img.shape[0]} pixels, "
                f"the depth image {W}x{H}",
            )
    v, u = np.nonzero(raw > 0)
    z = raw[v, u].astype(np.float64) * depth_scale
    points = np.stack(
        [(u - intrinsics.cx) * z / intrinsics.fx, (v - intrinsics.cy) * z / intrinsics.fy, z],
        axis=1,
    )
    colors = None if colors_img is None else colors_img[v, u]
    return _finish(p, points, colors, np.stack([u, v], axis=1), "camera")


def _read_image(path: Path, mode: str | None = None) -> NDArray:
    if not path.is_file():
        _read_bytes(path)
    try:
        with Image.open(path) as im:
            if mode is not None and im.mode != mode:
                return np.asarray(im.convert(mode)).copy()
            return np.asarray(im).copy()
    except OSError as e:  # Pillow's UnidentifiedImageError and truncation errors are OSErrors
        raise PointCloudFileError(path, f"not a readable image ({e})") from None


# --------------------------------------------------------------------------------- dispatcher


def load_cloud(
    path: PathLike,
    *,
    scene: SceneSpec | None = None,
    color_path: PathLike | None = None,
    frame: str | None = None,
) -> PointCloud:
    """Read any supported point-cloud file, chosen by its extension.

    ``.ply``, ``.pcd`` and ``.npz`` are point clouds; ``.png`` is a 16-bit depth image, which
    needs ``scene`` for the intrinsics and depth scale (and may take a colour image
    ``color_path``, e.g. the ``rgb.png`` next to it).

    Raises:
        PointCloudFileError: Unknown extension, a bad file, or a depth PNG without intrinsics.
        EmptyCloudError: No valid point.
    """
    p = Path(path)
    ext = p.suffix.lower()
    if ext == ".ply":
        return read_ply(p, frame=frame)
    if ext == ".pcd":
        return read_pcd(p, frame=frame)
    if ext == ".npz":
        return read_npz(p, frame=frame)
    if ext == ".png":
        if scene is None or scene.intrinsics is None:
            raise PointCloudFileError(
                p,
                "a depth PNG needs camera intrinsics and a depth scale: pass a scene whose "
                "scene.json has 'intrinsics'",
            )
        return read_depth_png(
            p, intrinsics=scene.intrinsics, depth_scale=scene.depth_scale, color_path=color_path
        )
    raise PointCloudFileError(
        p, f"unknown point-cloud extension {ext or '(none)'!r}; expected .ply, .pcd, .npz or .png"
    )
