"""Point-cloud files: round trips, foreign layouts, organised clouds, and every kind of bad file."""

from __future__ import annotations

import os
import re
import struct
import zipfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from PIL import Image

from affordgrasp.errors import EmptyCloudError, InputError, PointCloudFileError
from affordgrasp.geometry import SE3
from affordgrasp.io import (
    CameraIntrinsics,
    PointCloud,
    SceneSpec,
    load_cloud,
    lzf_decompress,
    read_depth_png,
    read_npz,
    read_pcd,
    read_ply,
    save_cloud,
    write_depth_png,
    write_npz,
    write_pcd,
    write_ply,
)
from affordgrasp.io._writers import _atomic_write
from affordgrasp.testing import DEFAULT_BOX, cluttered_box_scene, frame_to_cloud

INTRINSICS = CameraIntrinsics(width=8, height=6, fx=10.0, fy=11.0, cx=3.5, cy=2.5)
SCENE = SceneSpec(T_robot_camera=SE3.identity(), box=DEFAULT_BOX, intrinsics=INTRINSICS,
                  depth_scale=0.0001)  # fmt: skip


# ------------------------------------------------------------------------------------ helpers


def lzf_compress(data: bytes) -> bytes:
    """Greedy LZF encoder (liblzf's stream format) so tests can make binary_compressed PCDs."""
    out = bytearray()
    literals = bytearray()
    table: dict[bytes, int] = {}

    def flush() -> None:
        while literals:
            chunk = literals[:32]
            out.append(len(chunk) - 1)
            out.extend(chunk)
            del literals[:32]

    i, n = 0, len(data)
    while i < n:
        if i + 2 < n:
            key = data[i : i + 3]
            ref = table.get(key)
            table[key] = i
            if ref is not None and i - ref - 1 < 8192:
                length = 3
                while i + length < n and length < 264 and data[ref + length] == data[i + length]:
                    length += 1
                flush()
                off, code = i - ref - 1, length - 2
                if code < 7:
                    out.append((code << 5) | (off >> 8))
                else:
                    out += bytes([(7 << 5) | (off >> 8), code - 7])
                out.append(off & 0xFF)
                i += length
                continue
        literals.append(data[i])
        i += 1
    flush()
    return bytes(out)


def pcd_header(
    fields: str, size: str, typ: str, width: int, height: int, data: str, count: str | None = None
) -> bytes:
    lines = [
        "# .PCD v0.7 - Point Cloud Data file format",
        "VERSION 0.7",
        f"FIELDS {fields}",
        f"SIZE {size}",
        f"TYPE {typ}",
        f"COUNT {count or ' '.join('1' for _ in fields.split())}",
        f"WIDTH {width}",
        f"HEIGHT {height}",
        "VIEWPOINT 0 0 0 1 0 0 0",
        f"POINTS {width * height}",
        f"DATA {data}",
    ]
    return ("\n".join(lines) + "\n").encode()


def random_cloud(rng: np.random.Generator, n: int = 50, *, pixels: bool = True) -> PointCloud:
    pts = rng.normal(0, 1, (n, 3)).astype(np.float32)
    pts[:, 2] = rng.uniform(0.3, 3.0, n)
    return PointCloud(
        points=pts,
        colors=rng.integers(0, 256, (n, 3)).astype(np.uint8),
        pixels=rng.integers(0, 640, (n, 2)).astype(np.int32) if pixels else None,
    )


def assert_same(a: PointCloud, b: PointCloud) -> None:
    np.testing.assert_array_equal(a.points, b.points)
    for name in ("colors", "pixels"):
        x, y = getattr(a, name), getattr(b, name)
        assert (x is None) == (y is None), name
        if x is not None:
            np.testing.assert_array_equal(x, y)
    assert a.frame == b.frame


# --------------------------------------------------------------------------------- round trips

clouds = st.builds(
    lambda pts, colors, pixels, frame: PointCloud(
        points=pts,
        colors=None if colors is None else colors[: len(pts)],
        pixels=None if pixels is None else pixels[: len(pts)],
        frame=frame,
    ),
    hnp.arrays(
        np.float32,
        st.tuples(st.integers(1, 40), st.just(3)),
        elements=st.floats(-1e6, 1e6, width=32, allow_nan=False),
    ),
    st.none() | hnp.arrays(np.uint8, (40, 3)),
    st.none() | hnp.arrays(np.int32, (40, 2), elements=st.integers(-(2**31), 2**31 - 1)),
    st.sampled_from(["camera", "robot"]),
)


def _fix_z(cloud: PointCloud) -> PointCloud:
    # z == 0 means "no return" in the camera frame; keep the generated clouds fully valid.
    pts = cloud.points.copy()
    pts[pts[:, 2] == 0, 2] = 1.0
    return PointCloud(pts, cloud.colors, cloud.pixels, cloud.frame)


@pytest.mark.parametrize(
    "write, read, binary",
    [
        (write_ply, read_ply, True),
        (write_ply, read_ply, False),
        (write_pcd, read_pcd, True),
        (write_pcd, read_pcd, False),
        (write_npz, read_npz, True),
    ],
    ids=["ply-binary", "ply-ascii", "pcd-binary", "pcd-ascii", "npz"],
)
@settings(max_examples=40, deadline=None)
@given(cloud=clouds)
def test_every_format_round_trips_points_colours_pixels_and_frame_exactly(
    tmp_path_factory: pytest.TempPathFactory,
    write: Callable[..., None],
    read: Callable[..., PointCloud],
    binary: bool,
    cloud: PointCloud,
) -> None:
    """Writing then reading a cloud gives back the same float32 points, colours and pixels."""
    cloud = _fix_z(cloud)
    path = tmp_path_factory.mktemp("rt") / f"cloud.{read.__name__[5:]}"
    if write is write_npz:
        write(path, cloud)
    else:
        write(path, cloud, binary=binary)
    assert_same(read(path), cloud)


def test_save_cloud_and_load_cloud_choose_the_format_by_extension(tmp_path: Path) -> None:
    """save_cloud/load_cloud dispatch on .ply, .pcd and .npz (any case)."""
    cloud = random_cloud(np.random.default_rng(0))
    for name in ("a.ply", "b.pcd", "c.npz", "D.PLY"):
        save_cloud(tmp_path / name, cloud)
        assert_same(load_cloud(tmp_path / name), cloud)
    assert (tmp_path / "b.pcd").read_bytes().startswith(b"# .PCD v0.7")


def test_writes_are_atomic_and_leave_no_temporary_files(tmp_path: Path) -> None:
    """A failed write keeps the previous file whole; successful ones leave no temp file behind."""
    path = tmp_path / "frame.ply"
    first = random_cloud(np.random.default_rng(1))
    write_ply(path, first)
    before = path.read_bytes()

    def half_then_crash(f) -> None:  # type: ignore[no-untyped-def]
        f.write(before[: len(before) // 2])
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        _atomic_write(path, half_then_crash)
    assert path.read_bytes() == before
    write_ply(path, random_cloud(np.random.default_rng(2)))
    assert path.read_bytes() != before
    assert sorted(os.listdir(tmp_path)) == ["frame.ply"]
    assert oct(path.stat().st_mode & 0o777) == "0o644"
    with pytest.raises(PointCloudFileError, match="cannot write"):
        write_ply(tmp_path / "no-such-dir" / "x.ply", first)


# ------------------------------------------------------------------------------------------ PLY


def test_reads_a_ply_as_written_by_the_shared_frames_tool(tmp_path: Path) -> None:
    """The header layout of /work/shared/tools/frames.py (float xyz, uchar rgb) reads exactly."""
    rng = np.random.default_rng(3)
    xyz = rng.normal(0, 1, (1000, 3)).astype(np.float32)
    rgb = rng.integers(0, 256, (1000, 3)).astype(np.uint8)
    pts = np.zeros(len(xyz), dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"),
                                    ("red", "u1"), ("green", "u1"), ("blue", "u1")])  # fmt: skip
    pts["x"], pts["y"], pts["z"] = xyz.T
    pts["red"], pts["green"], pts["blue"] = rgb.T
    path = tmp_path / "frame_0.ply"
    with open(path, "wb") as f:
        f.write(b"ply\nformat binary_little_endian 1.0\nelement vertex %d\n" % len(xyz))
        f.write(b"property float x\nproperty float y\nproperty float z\n")
        f.write(b"property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n")
        f.write(pts.tobytes())
    cloud = read_ply(path)
    np.testing.assert_array_equal(cloud.points, xyz)
    np.testing.assert_array_equal(cloud.colors, rgb)  # type: ignore[arg-type]
    assert cloud.pixels is None and cloud.frame == "camera"


EXTRA_HEADER = """ply
format {fmt} 1.0
comment made by a mesh tool
obj_info scanner 3
element camera 1
property float view_x
property float view_y
element vertex 3
property double x
property double y
property double z
property float nx
property float ny
property float nz
property float red
property float green
property float blue
property double intensity
element face 2
property list uchar int vertex_indices
end_header
"""


def test_reads_ply_with_extra_properties_elements_and_faces(tmp_path: Path) -> None:
    """Double coordinates, normals, float colours, an element before and faces after are handled."""
    xyz = np.array([[0.1, 0.2, 0.3], [1.5, -2.0, 2.5], [3.0, 4.0, 5.0]])
    rgb01 = np.array([[1.0, 0.0, 0.5], [0.2, 0.4, 0.6], [0.0, 1.0, 0.0]])
    expected_rgb = np.rint(rgb01 * 255).astype(np.uint8)
    ascii_path = tmp_path / "mesh_ascii.ply"
    rows = [
        f"{x} {y} {z} 0 0 1 {r} {g} {b} 7.5"
        for (x, y, z), (r, g, b) in zip(xyz, rgb01, strict=True)
    ]
    ascii_path.write_text(
        EXTRA_HEADER.format(fmt="ascii") + "0.5 0.5\n" + "\n".join(rows) + "\n3 0 1 2\n3 2 1 0\n"
    )
    bin_path = tmp_path / "mesh_bin.ply"
    names = ["x", "y", "z", "nx", "ny", "nz", "r", "g", "b", "i"]
    vdt = np.dtype([(n, "<f8" if n in "xyzi" else "<f4") for n in names])
    v = np.zeros(3, vdt)
    v["x"], v["y"], v["z"] = xyz.T
    v["r"], v["g"], v["b"] = rgb01.T
    face = struct.pack("<Biii", 3, 0, 1, 2) * 2
    bin_path.write_bytes(
        EXTRA_HEADER.format(fmt="binary_little_endian").encode()
        + struct.pack("<ff", 0.5, 0.5)
        + v.tobytes()
        + face
    )
    for path in (ascii_path, bin_path):
        cloud = read_ply(path)
        np.testing.assert_allclose(cloud.points, xyz, rtol=1e-7)
        np.testing.assert_array_equal(cloud.colors, expected_rgb)  # type: ignore[arg-type]


def test_reads_big_endian_ply(tmp_path: Path) -> None:
    """binary_big_endian PLY with float coordinates and uchar colours reads like little endian."""
    rng = np.random.default_rng(4)
    xyz = rng.normal(0, 1, (100, 3)).astype(np.float32)
    dt = np.dtype([("x", ">f4"), ("y", ">f4"), ("z", ">f4"), ("red", "u1"), ("green", "u1"),
                   ("blue", "u1"), ("quality", ">u2")])  # fmt: skip
    v = np.zeros(100, dt)
    v["x"], v["y"], v["z"] = xyz.T
    v["red"] = np.arange(100)
    v["quality"] = 60000
    head = (
        "ply\nformat binary_big_endian 1.0\nelement vertex 100\nproperty float x\n"
        "property float y\nproperty float z\nproperty uchar red\nproperty uchar green\n"
        "property uchar blue\nproperty ushort quality\nend_header\n"
    )
    path = tmp_path / "be.ply"
    path.write_bytes(head.encode() + v.tobytes())
    cloud = read_ply(path)
    np.testing.assert_array_equal(cloud.points, xyz)
    np.testing.assert_array_equal(cloud.colors[:, 0], np.arange(100))  # type: ignore[index]


def test_nan_infinite_and_zero_depth_points_are_dropped(tmp_path: Path) -> None:
    """Rows with NaN, inf, or z == 0 (no return, camera frame) are dropped with their colours."""
    pts = np.array(
        [[0, 0, 1], [np.nan, 0, 1], [0, np.inf, 1], [0.5, 0.5, 0], [0, 0, 0], [1, 2, 3]],
        np.float32,
    )
    colors = np.arange(18, dtype=np.uint8).reshape(6, 3)
    pixels = np.arange(12, dtype=np.int32).reshape(6, 2)
    raw = PointCloud(pts, colors, pixels)  # as a sensor driver would hand it over
    keep = [0, 5]
    for name, write in (("a.ply", write_ply), ("b.pcd", write_pcd), ("c.npz", write_npz)):
        write(tmp_path / name, raw)
        cloud = load_cloud(tmp_path / name)
        np.testing.assert_array_equal(cloud.points, pts[keep])
        np.testing.assert_array_equal(cloud.colors, colors[keep])  # type: ignore[arg-type]
        np.testing.assert_array_equal(cloud.pixels, pixels[keep])  # type: ignore[arg-type]
    # In the robot frame z == 0 is a real height; only the all-zero point is dropped.
    robot = load_cloud(tmp_path / "a.ply", frame="robot")
    np.testing.assert_array_equal(robot.points, pts[[0, 3, 5]])


def test_a_cloud_without_any_valid_point_raises_empty_cloud_error_naming_the_file(
    tmp_path: Path,
) -> None:
    """All-NaN or all-zero-depth files raise EmptyCloudError that names the file."""
    path = tmp_path / "void.ply"
    path.write_bytes(
        b"ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\n"
        b"property float z\nend_header\nnan nan nan\n0 0 0\n"
    )
    with pytest.raises(EmptyCloudError, match=r"void\.ply"):
        read_ply(path)
    np.savez(tmp_path / "void.npz", points=np.full((4, 4, 3), np.nan))
    with pytest.raises(EmptyCloudError, match=r"void\.npz"):
        read_npz(tmp_path / "void.npz")


def test_a_300k_point_binary_ply_reads_back_whole(tmp_path: Path) -> None:
    """A 640x480 frame (307k points with colours) reads back point for point."""
    scene = cluttered_box_scene(0)
    cloud = frame_to_cloud(scene.render(), scene.intrinsics)
    path = tmp_path / "big.ply"
    write_ply(path, PointCloud(cloud.points, cloud.colors))
    read_ply(path)
    again = read_ply(path)
    assert len(again) == len(cloud) > 300_000
    np.testing.assert_array_equal(again.points, cloud.points)
    np.testing.assert_array_equal(again.colors, cloud.colors)


# ------------------------------------------------------------------------------------------ PCD


def test_organised_pcd_gives_pixels_of_the_valid_points(tmp_path: Path) -> None:
    """WIDTH x HEIGHT > 1 row: each point's pixel is (column, row); NaN points leave gaps."""
    W, H = 4, 3
    xyz = np.zeros((H * W, 3), np.float32)
    xyz[:, 0] = np.arange(H * W)
    xyz[:, 2] = 1.0
    xyz[[1, 6]] = np.nan
    rgb = np.array([0x00FF8001], "<u4").repeat(H * W).view("<f4")  # PCL's packed float rgb
    body = np.zeros(H * W, [("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("rgb", "<f4")])
    body["x"], body["y"], body["z"] = xyz.T
    body["rgb"] = rgb
    path = tmp_path / "organised.pcd"
    path.write_bytes(pcd_header("x y z rgb", "4 4 4 4", "F F F F", W, H, "binary") + body.tobytes())
    cloud = read_pcd(path)
    idx = np.array([i for i in range(H * W) if i not in (1, 6)])
    np.testing.assert_array_equal(cloud.points[:, 0], idx)
    np.testing.assert_array_equal(cloud.pixels, np.stack([idx % W, idx // W], axis=1))  # type: ignore[arg-type]
    np.testing.assert_array_equal(cloud.colors, [[255, 128, 1]] * len(idx))  # type: ignore[arg-type]
    assert cloud.meta["width"] == W and cloud.meta["height"] == H


def test_binary_compressed_pcd_decodes_lzf_in_field_major_order(tmp_path: Path) -> None:
    """binary_compressed bodies (LZF over one field after another) read like binary ones."""
    cloud = random_cloud(np.random.default_rng(5), 400, pixels=False)
    rgb = (cloud.colors.astype(np.uint32) << [16, 8, 0]).sum(axis=1).astype("<u4")  # type: ignore[union-attr]
    # Repeat some values so the encoder emits back references, overlapping ones included.
    points = cloud.points.copy()
    points[100:300, 1] = 0.25
    soa = b"".join(np.ascontiguousarray(points[:, k]).tobytes() for k in range(3)) + rgb.tobytes()
    packed = lzf_compress(soa)
    assert len(packed) < len(soa)
    assert lzf_decompress(packed, len(soa)) == soa
    path = tmp_path / "c.pcd"
    path.write_bytes(
        pcd_header("x y z rgb", "4 4 4 4", "F F F U", 400, 1, "binary_compressed")
        + struct.pack("<II", len(packed), len(soa))
        + packed
    )
    out = read_pcd(path)
    np.testing.assert_array_equal(out.points, points)
    np.testing.assert_array_equal(out.colors, cloud.colors)  # type: ignore[arg-type]


def test_lzf_overlapping_back_reference_repeats_the_last_bytes() -> None:
    """A back reference longer than its distance repeats the pattern (liblzf semantics)."""
    stream = bytes([1]) + b"ab" + bytes([4 << 5, 1])  # literal "ab", copy 6 from 2 back
    assert lzf_decompress(stream, 8) == b"abababab"
    with pytest.raises(ValueError, match="decodes to"):
        lzf_decompress(stream, 9)


def test_pcd_padding_and_multi_count_fields_are_skipped(tmp_path: Path) -> None:
    """Fields named '_' and fields with COUNT > 1 do not disturb x, y, z."""
    dt = np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("_", "u1", (4,)),
                   ("normal", "<f4", (3,)), ("label", "<u2")])  # fmt: skip
    body = np.zeros(5, dt)
    body["x"] = np.arange(5)
    body["z"] = 2.0
    body["normal"] = 7.0
    head = pcd_header("x y z _ normal label", "4 4 4 1 4 2", "F F F U F U", 5, 1, "binary",
                      count="1 1 1 4 3 1")  # fmt: skip
    (tmp_path / "pad.pcd").write_bytes(head + body.tobytes())
    text = "\n".join(f"{i} 0 2 0 0 0 0 7 7 7 3" for i in range(5)) + "\n"
    ascii_head = pcd_header("x y z _ normal label", "4 4 4 1 4 2", "F F F U F U", 5, 1, "ascii",
                            count="1 1 1 4 3 1")  # fmt: skip
    (tmp_path / "pad_ascii.pcd").write_bytes(ascii_head + text.encode())
    for name in ("pad.pcd", "pad_ascii.pcd"):
        cloud = read_pcd(tmp_path / name)
        np.testing.assert_array_equal(cloud.points, [[i, 0, 2] for i in range(5)])
        assert cloud.colors is None


def test_ascii_pcd_packed_float_rgb_reads_in_both_pcl_spellings(tmp_path: Path) -> None:
    """ASCII float rgb works as the float's text (old PCL) and as the uint32 (current PCL)."""
    packed = np.array([0x00102030, 0x00FFFFFF, 0x00000001], "<u4")
    as_float = packed.view("<f4")
    rows_float = [f"1 2 3 {v:.9g}" for v in as_float.astype(np.float64)]
    rows_int = [f"1 2 3 {v}" for v in packed]
    head = pcd_header("x y z rgb", "4 4 4 4", "F F F F", 3, 1, "ascii")
    expected = [[0x10, 0x20, 0x30], [255, 255, 255], [0, 0, 1]]
    for name, rows in (("f.pcd", rows_float), ("i.pcd", rows_int)):
        (tmp_path / name).write_bytes(head + ("\n".join(rows) + "\n").encode())
        np.testing.assert_array_equal(read_pcd(tmp_path / name).colors, expected)  # type: ignore[arg-type]


def test_reads_pcd_and_ply_files_written_by_open3d(tmp_path: Path) -> None:
    """Open3D's PLY and PCD files (ASCII, binary, binary_compressed) read to the same points."""
    o3d = pytest.importorskip(
        "open3d", reason="Open3D is the benchmark-only extra: `make bench` installs it"
    )
    cloud = random_cloud(np.random.default_rng(6), 2000, pixels=False)
    pc = o3d.geometry.PointCloud()
    pc.points = o3d.utility.Vector3dVector(cloud.points.astype(np.float64))
    pc.colors = o3d.utility.Vector3dVector(cloud.colors / 255.0)  # type: ignore[operator]
    variants = {
        "c.pcd": {"compressed": True},
        "b.pcd": {},
        "a.pcd": {"write_ascii": True},
        "b.ply": {},
        "a.ply": {"write_ascii": True},
    }
    for name, kwargs in variants.items():
        assert o3d.io.write_point_cloud(str(tmp_path / name), pc, **kwargs)
        out = load_cloud(tmp_path / name)
        np.testing.assert_allclose(out.points, cloud.points, atol=1e-5, err_msg=name)
        np.testing.assert_array_equal(out.colors, cloud.colors, err_msg=name)  # type: ignore[arg-type]


# ------------------------------------------------------------------------------------------ NPZ


def test_organised_npz_gives_pixels_and_colours(tmp_path: Path) -> None:
    """An (H, W, 3) points array is organised: pixels (u, v), zero-depth pixels dropped."""
    H, W = 3, 5
    pts = np.zeros((H, W, 3), np.float32)
    pts[..., 2] = 1.0
    pts[1, 2, 2] = 0.0
    colors = np.full((H, W, 3), 0.5)  # floats in [0, 1]
    np.savez(tmp_path / "o.npz", points=pts, colors=colors)
    cloud = read_npz(tmp_path / "o.npz")
    assert len(cloud) == H * W - 1
    assert [2, 1] not in cloud.pixels.tolist()  # type: ignore[union-attr]
    assert cloud.pixels[W].tolist() == [0, 1]  # type: ignore[index]
    np.testing.assert_array_equal(cloud.colors, 128)  # type: ignore[arg-type]


# ------------------------------------------------------------------------------------ depth PNG


def test_depth_png_round_trip_back_projects_with_pixels_and_colours(tmp_path: Path) -> None:
    """Depth written at 0.1 mm steps reads back within half a step, with pixels and colours."""
    rng = np.random.default_rng(7)
    depth = rng.uniform(0.5, 2.0, (6, 8))
    depth[0, 0] = 0.0
    depth[1, 1] = np.nan
    write_depth_png(tmp_path / "depth.png", depth, 0.0001)
    rgb = rng.integers(0, 256, (6, 8, 3)).astype(np.uint8)
    Image.fromarray(rgb).save(tmp_path / "rgb.png")
    cloud = read_depth_png(
        tmp_path / "depth.png",
        intrinsics=INTRINSICS,
        depth_scale=0.0001,
        color_path=tmp_path / "rgb.png",
    )
    assert len(cloud) == 46
    u, v = cloud.pixels.T  # type: ignore[union-attr]
    np.testing.assert_allclose(cloud.points[:, 2], depth[v, u], atol=0.00005 + 1e-7)
    np.testing.assert_allclose(INTRINSICS.project(cloud.points), cloud.pixels, atol=1e-3)  # type: ignore[arg-type]
    np.testing.assert_array_equal(cloud.colors, rgb[v, u])  # type: ignore[arg-type]
    from_scene = load_cloud(tmp_path / "depth.png", scene=SCENE, color_path=tmp_path / "rgb.png")
    assert_same(from_scene, cloud)


def test_rendered_depth_written_as_png_reads_back_as_the_rendered_cloud(tmp_path: Path) -> None:
    """A synthetic frame through write_depth_png/read_depth_png matches frame_to_cloud to 0.1 mm."""
    scene = cluttered_box_scene(1)
    frame = scene.render()
    write_depth_png(tmp_path / "depth.png", frame.depth, 0.0001)
    cloud = read_depth_png(tmp_path / "depth.png", intrinsics=scene.intrinsics, depth_scale=0.0001)
    direct = frame_to_cloud(frame, scene.intrinsics)
    np.testing.assert_array_equal(cloud.pixels, direct.pixels)  # type: ignore[arg-type]
    assert np.abs(cloud.points - direct.points).max() < 0.0001


def test_write_depth_png_refuses_depth_that_does_not_fit_16_bits(tmp_path: Path) -> None:
    """Too far for the scale, or negative depth, raises InputError and writes nothing."""
    with pytest.raises(InputError, match="larger depth_scale"):
        write_depth_png(tmp_path / "d.png", np.full((2, 2), 7.0), 0.0001)
    with pytest.raises(InputError, match=">= 0"):
        write_depth_png(tmp_path / "d.png", np.full((2, 2), -1.0), 0.001)
    assert not list(tmp_path.iterdir())


# ---------------------------------------------------------------------------------- bad files

PLY_OK = (
    b"ply\nformat binary_little_endian 1.0\nelement vertex 2\nproperty float x\n"
    b"property float y\nproperty float z\nend_header\n"
) + np.ones(6, "<f4").tobytes()
PLY_ASCII_OK = (
    b"ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\n"
    b"property float z\nend_header\n1 2 3\n4 5 6\n"
)
PCD_OK = pcd_header("x y z", "4 4 4", "F F F", 2, 1, "binary") + np.ones(6, "<f4").tobytes()
PCD_ASCII_OK = pcd_header("x y z", "4 4 4", "F F F", 2, 1, "ascii") + b"1 2 3\n4 5 6\n"


def _npz_bytes(**arrays: np.ndarray) -> bytes:
    import io

    buf = io.BytesIO()
    np.savez(buf, **arrays)  # type: ignore[arg-type]
    return buf.getvalue()


BAD_FILES: list[tuple[str, bytes | None, str]] = [
    ("missing.ply", None, "file not found"),
    ("empty.ply", b"", "not a PLY file"),
    ("magic.ply", b"PLY?\n" + PLY_OK[4:], "not a PLY file"),
    ("noheaderend.ply", PLY_OK[:60], "end_header"),
    ("format.ply", PLY_OK.replace(b"binary_little_endian", b"binary_middle_endian"), "format"),
    ("noformat.ply", PLY_OK.replace(b"format binary_little_endian 1.0\n", b""), "no 'format'"),
    ("count.ply", PLY_OK.replace(b"vertex 2", b"vertex two"), "header line 3"),
    ("type.ply", PLY_OK.replace(b"float x", b"float128 x"), "unsupported type 'float128'"),
    ("novertex.ply", PLY_OK.replace(b"element vertex", b"element point"), "no 'vertex' element"),
    ("noxyz.ply", PLY_OK.replace(b"float z", b"float w"), "no z field"),
    ("truncated.ply", PLY_OK[:-5], "truncated"),
    ("toomany.ply", PLY_OK + np.ones(3, "<f4").tobytes(), "vertex count is wrong"),
    ("asciishort.ply", PLY_ASCII_OK[:-6], "only 1 lines follow"),
    ("asciilong.ply", PLY_ASCII_OK + b"7 8 9\n", "vertex count is wrong"),
    ("asciicols.ply", PLY_ASCII_OK.replace(b"4 5 6", b"4 5"), "vertex line 2 has 2 values"),
    ("asciitext.ply", PLY_ASCII_OK.replace(b"4 5 6", b"4 five 6"), "vertex line 2 is not numeric"),
    ("listvertex.ply", PLY_OK.replace(b"float z\n", b"list uchar float z\n"), "is a list"),
    ("missing.pcd", None, "file not found"),
    ("magic.pcd", b"hello world\nthis is text\n", "not a PCD file"),
    ("nodata.pcd", PCD_OK.split(b"DATA")[0], "no DATA line"),
    ("sizes.pcd", PCD_OK.replace(b"SIZE 4 4 4", b"SIZE 4 4"), "SIZE has 2 values"),
    ("type.pcd", PCD_OK.replace(b"TYPE F F F", b"TYPE F F X"), "unsupported TYPE X"),
    ("points.pcd", PCD_OK.replace(b"POINTS 2", b"POINTS 3"), "does not match WIDTH x HEIGHT"),
    ("datakind.pcd", PCD_OK.replace(b"DATA binary", b"DATA zipped"), "unsupported PCD DATA"),
    ("truncated.pcd", PCD_OK[:-1], "truncated"),
    ("toomany.pcd", PCD_OK + np.ones(3, "<f4").tobytes(), "POINTS is wrong"),
    ("asciishort.pcd", PCD_ASCII_OK[:-6], "only 1 lines follow"),
    ("noxyz.pcd", PCD_OK.replace(b"FIELDS x y z", b"FIELDS x y w"), "no z field"),
    ("badline.pcd", PCD_OK.replace(b"VERSION 0.7", b"VERSION 0.7\nCOLOUR red"), "bad PCD header"),
    (
        "compressed.pcd",
        pcd_header("x y z", "4 4 4", "F F F", 2, 1, "binary_compressed")
        + struct.pack("<II", 4, 24)
        + bytes([0xE0, 0xFF, 0xFF, 0xFF]),
        "binary_compressed data is corrupt",
    ),
    (
        "compressedsize.pcd",
        pcd_header("x y z", "4 4 4", "F F F", 2, 1, "binary_compressed")
        + struct.pack("<II", 4, 99),
        "unpacks to 99 bytes",
    ),
    ("missing.npz", None, "file not found"),
    ("text.npz", b"not a zip file at all", "not an NPZ archive"),
    ("truncated.npz", _npz_bytes(points=np.ones((100, 3)))[:300], "corrupt or truncated"),
    ("nopoints.npz", _npz_bytes(xyz=np.ones((4, 3))), "no 'points' array (has: xyz)"),
    ("shape.npz", _npz_bytes(points=np.ones((4, 2))), "shape (N, 3) or (H, W, 3)"),
    ("colors.npz", _npz_bytes(points=np.ones((4, 3)), colors=np.ones((3, 3))), "'colors' must"),
    ("missing.png", None, "file not found"),
    ("text.png", b"\x89PNG but not really", "not a readable image"),
    ("cloud.xyz", b"1 2 3\n", "unknown point-cloud extension '.xyz'"),
]


def _png_bytes(array: np.ndarray) -> bytes:
    import io

    buf = io.BytesIO()
    Image.fromarray(array).save(buf, format="PNG")
    return buf.getvalue()


BAD_FILES += [
    ("rgb_as_depth.png", _png_bytes(np.zeros((6, 8, 3), np.uint8)), "not a 16-bit"),
    ("size.png", _png_bytes(np.ones((5, 8), np.uint16)), "image is 8x5 pixels"),
    (
        "truncated.png",
        _png_bytes(np.arange(48, dtype=np.uint16).reshape(6, 8) * 999)[:60],
        "not a readable image",
    ),
]


@pytest.mark.parametrize("name, content, message", BAD_FILES, ids=[b[0] for b in BAD_FILES])
def test_every_kind_of_bad_file_raises_point_cloud_file_error_naming_the_file(
    tmp_path: Path, name: str, content: bytes | None, message: str
) -> None:
    """Missing, truncated, malformed or unsupported files raise PointCloudFileError(path, why)."""
    path = tmp_path / name
    if content is not None:
        path.write_bytes(content)
    with pytest.raises(PointCloudFileError, match=re.escape(message)) as info:
        load_cloud(path, scene=SCENE)
    assert info.value.path == str(path)
    assert str(path) in str(info.value)


def test_a_depth_png_without_intrinsics_asks_for_a_scene(tmp_path: Path) -> None:
    """load_cloud on a depth PNG without a scene says what it needs."""
    path = tmp_path / "depth.png"
    write_depth_png(path, np.ones((6, 8)), 0.001)
    with pytest.raises(PointCloudFileError, match="needs camera intrinsics"):
        load_cloud(path)


def test_an_npz_that_needs_pickle_is_refused(tmp_path: Path) -> None:
    """Object arrays (pickles) in an NPZ are not loaded: reading data must not run code."""
    path = tmp_path / "pickle.npz"
    np.savez(path, points=np.array([{"x": 1}], dtype=object))
    with pytest.raises(PointCloudFileError, match="pickle"):
        read_npz(path)


def test_a_directory_is_not_a_cloud(tmp_path: Path) -> None:
    """Pointing a reader at a directory says so."""
    (tmp_path / "frames.ply").mkdir()
    with pytest.raises(PointCloudFileError, match="directory"):
        read_ply(tmp_path / "frames.ply")
    with zipfile.ZipFile(tmp_path / "empty.npz", "w"):
        pass
    with pytest.raises(PointCloudFileError, match="no 'points' array"):
        read_npz(tmp_path / "empty.npz")
