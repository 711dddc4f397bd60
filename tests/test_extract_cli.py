"""`affordgrasp extract`: the documented output, the picture, and clear errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from affordgrasp.cli import main
from affordgrasp.io import save_scene, write_ply
from affordgrasp.testing import cluttered_box_scene, frame_to_cloud, kinect_noise, render


@pytest.fixture
def frames(tmp_path: Path) -> tuple[list[str], Path]:
    sc = cluttered_box_scene(4)
    frame = render(sc.primitives, sc.intrinsics, sc.T_robot_camera)
    rng = np.random.default_rng(4)
    paths = []
    for k in range(10):
        p = tmp_path / f"frame_{k}.ply"
        write_ply(
            p, frame_to_cloud(frame.with_depth(kinect_noise(frame.depth, rng)), sc.intrinsics)
        )
        paths.append(str(p))
    scene = tmp_path / "scene.json"
    save_scene(sc.scene_spec(), scene)
    return paths, scene


def test_extract_writes_the_documented_document_and_a_picture(
    tmp_path: Path, frames: tuple[list[str], Path]
) -> None:
    """OUT.json has the robot frame, every documented affordance field and one timing per
    frame; the picture shows the camera view beside the top view, with hands drawn on it."""
    paths, scene = frames
    out, pic = tmp_path / "out.json", tmp_path / "aff.png"
    assert main(["extract", *paths, "--scene", str(scene), "--out", str(out),
                 "--picture", str(pic), "--quiet"]) == 0  # fmt: skip
    doc = json.loads(out.read_text())
    assert doc["frame"] == "robot"
    assert len(doc["timing"]["per_frame_ms"]) == 10
    assert doc["affordances"]
    for a in doc["affordances"]:
        assert {"id", "position", "quaternion_wxyz", "approach", "closing", "width", "segment",
                "support", "score"} <= set(a)  # fmt: skip
        assert a["support"] >= 5
        assert abs(np.linalg.norm(a["quaternion_wxyz"]) - 1) < 1e-5
        assert abs(np.dot(a["approach"], a["closing"])) < 1e-5
    img = np.asarray(Image.open(pic).convert("RGB"))
    assert img.shape[1] > 640 and img.shape[0] == 480  # camera view plus top view
    # Hand 0 is drawn over the camera view in the palette's first colour, which no rendered
    # surface has.
    camera_view = img[:, :640]
    assert np.all(camera_view == (31, 119, 180), axis=2).sum() > 30


def test_a_corrupt_frame_fails_before_anything_is_written(
    tmp_path: Path, frames: tuple[list[str], Path], capsys: pytest.CaptureFixture[str]
) -> None:
    """A truncated PLY among the frames gives exit code 2, names the file, writes no output."""
    paths, scene = frames
    bad = tmp_path / "bad.ply"
    bad.write_bytes(Path(paths[0]).read_bytes()[:500])
    out = tmp_path / "out.json"
    assert main(["extract", paths[0], str(bad), "--scene", str(scene), "--out", str(out)]) == 2
    assert "bad.ply" in capsys.readouterr().err
    assert not out.exists()
