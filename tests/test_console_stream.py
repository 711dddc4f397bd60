"""The console's thin link: clouds cropped to the boxes, re-sent only when the scene changed
(not when only the sensor noise did), and (marked sim) the link's benchmark on a small episode
with the real server and a real websocket client."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from numpy.typing import NDArray

from affordgrasp.console import CloudStream, CropRegion, decode_cloud, encode_cloud
from affordgrasp.errors import InputError
from affordgrasp.geometry import BoxSpec

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))

BOX = BoxSpec(center=(0.6, 0.0, 0.85), size=(0.5, 0.4, 0.2))  # inner floor at 0.75 m
TARGET = BoxSpec(center=(0.4, -0.7, 0.82), size=(0.3, 0.3, 0.14))


def _plane(
    x: tuple[float, float], y: tuple[float, float], z: float, step: float = 0.002
) -> NDArray[np.float64]:
    """A horizontal surface sampled on a camera-like regular grid, m."""
    xs, ys = np.meshgrid(np.arange(*x, step), np.arange(*y, step), indexing="ij")
    return np.column_stack([xs.ravel(), ys.ravel(), np.full(xs.size, z)])


def _scene(
    rng: np.random.Generator, *, block_x: float = 0.55, sigma: float = 0.002
) -> tuple[NDArray[np.float64], NDArray[np.uint8], NDArray[np.bool_]]:
    """The box's floor with a 10 x 6 x 8 cm block standing on it (its top and the floor round
    it seen from above), the room's floor and the table beside the box: noisy points along z
    (``sigma``, m) with 2 % dropped, their colours, and which of them are the box's content."""
    x0, x1 = block_x - 0.05, block_x + 0.05  # surfaces 4 mm off the 1 cm grid: noise crosses it
    floor = _plane((0.36, 0.84), (-0.19, 0.19), BOX.floor_z + 0.004)
    under = (floor[:, 0] >= x0) & (floor[:, 0] < x1) & (np.abs(floor[:, 1]) < 0.03)
    block = _plane((x0, x1), (-0.03, 0.03), BOX.floor_z + 0.084)
    room = _plane((-1.0, 2.0), (-1.5, 1.5), 0.0, step=0.01)
    table = _plane((0.0, 0.3), (-0.4, 0.4), 0.72, step=0.005)
    content = np.vstack([floor[~under], block])
    points = np.vstack([content, room, table])
    points[:, 2] += rng.normal(0.0, sigma, len(points))
    inside = np.zeros(len(points), bool)
    inside[: len(content)] = True
    keep = rng.random(len(points)) > 0.02
    colors = rng.integers(0, 256, (len(points), 3), dtype=np.uint8)
    return points[keep], colors[keep], inside[keep]


def test_the_crop_keeps_the_box_content_and_drops_the_room() -> None:
    """Cropped to the boxes, the cloud sent holds the box's floor and the block on it, all of
    them, and nothing of the room's floor or the table away from the box."""
    rng = np.random.default_rng(0)
    points, colors, inside = _scene(rng)
    crop = CropRegion((BOX, TARGET))
    keep = crop.mask(points)
    assert keep[inside].all()
    assert not keep[~inside].any()
    stream = CloudStream(crop=crop)
    sent = stream.update(points, colors, look=0)
    assert sent is not None
    message, data = sent
    xyz, _ = decode_cloud(data, message.points)
    whole, n_whole = encode_cloud(points, colors)
    assert message.points < n_whole / 10 and len(data) < len(whole) / 10
    # What arrives is the box's content: above the room's floor, inside the box's footprint.
    assert (xyz[:, 2] > BOX.floor_z - 0.02).all()
    assert BOX.contains(xyz, margin=-0.01).all()
    # The block's top arrives: the operator sees the object, not only the box.
    assert (xyz[:, 2] > BOX.floor_z + 0.07).sum() >= 50


def test_new_noise_on_the_same_scene_is_not_sent_again_and_a_moved_object_is() -> None:
    """Two looks at the same scene differ in every byte (fresh noise and dropout) but occupy
    the same voxels within one: the second is not sent. The block moved by 5 cm, it is."""
    crop = CropRegion((BOX,))
    stream = CloudStream(crop=crop)
    first = _scene(np.random.default_rng(1))
    again = _scene(np.random.default_rng(2))
    moved = _scene(np.random.default_rng(3), block_x=0.6)
    assert stream.update(first[0], first[1], look=0) is not None
    # The hash of the bytes, the rule of before, would have sent it again.
    before = [encode_cloud(p[crop.mask(p)])[0] for p in (first[0], again[0])]
    assert before[0] != before[1]
    assert stream.update(again[0], again[1], look=1) is None
    assert stream.change is not None and stream.change <= stream.threshold
    sent = stream.update(moved[0], moved[1], look=2)
    assert sent is not None and sent[0].look == 2
    assert stream.change is not None and stream.change > stream.threshold
    # Compared with the last cloud sent: the same scene as the moved one is not sent again.
    assert stream.update(*_scene(np.random.default_rng(4), block_x=0.6)[:2], look=3) is None


def test_bad_crop_and_stream_arguments_are_refused_by_name() -> None:
    with pytest.raises(InputError, match="at least one box"):
        CropRegion(())
    with pytest.raises(InputError, match="margin"):
        CropRegion((BOX,), margin=-0.01)
    with pytest.raises(InputError, match="over the rims"):
        CropRegion((BOX,), above=float("nan"))
    with pytest.raises(InputError, match="threshold"):
        CloudStream(threshold=1.0)
    with pytest.raises(InputError, match="voxel"):
        CloudStream(voxel=0.0)
    with pytest.raises(InputError, match="CropRegion"):
        CloudStream(crop=(BOX,))  # type: ignore[arg-type]
    with pytest.raises(InputError, match="colours"):
        CloudStream().update(np.zeros((3, 3)), np.zeros((2, 3), np.uint8), look=0)


@pytest.mark.sim
def test_the_link_benchmark_on_one_object_gives_consistent_figures(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """The benchmark with the real server, sockets and client, on a one-object episode: the
    rate is the bytes over the duration, the choices have latencies, and the cropped,
    occupancy-compared stream sends less than the whole-view, hash-compared one would have."""
    import bench_console as bench

    f = bench.run(seed=1, n_objects=1)
    d = f.to_dict()
    assert f.duration_s > 0 and f.text_bytes > 0 and f.binary_bytes > 0
    assert d["total_bytes"] == f.text_bytes + f.binary_bytes
    assert d["bytes_per_s"] == pytest.approx(d["total_bytes"] / d["duration_s"])
    assert d["passes"] == (d["bytes_per_s"] < bench.TARGET_BPS)
    assert f.choices >= 1 and 1 <= len(f.latencies_s) <= f.choices
    assert all(0 < t < 60 for t in f.latencies_s)
    assert len(f.first_command_s) == len(f.latencies_s)
    assert 1 <= f.clouds <= d["looks"] == d["reference_clouds"]
    assert d["reference_bytes"] > d["total_bytes"]
    assert d["reference_cloud_bytes"] > f.cloud_bytes
    assert f.binary_bytes <= f.cloud_bytes  # every binary message is an announced cloud
    text = bench.report(f, seed=1, n_objects=1, object_set="paper", voxel=0.01)
    assert "kB/s" in text and "median" in text and "p95" in text
