from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from affordgrasp.errors import InputError, SceneFileError
from affordgrasp.geometry import SE3, BoxSpec
from affordgrasp.io._types import CameraIntrinsics


@dataclass(frozen=True)
class SceneSpec:
    """What ``extract`` knows about a scene: camera pose, the box, and the camera model.

    Attributes:
        T_robot_camera: Camera frame (OpenCV axes) to robot frame (z up); ``world_from_camera``.
        box: The source box's inner volume in the robot frame.
        intrinsics: Pinhole model, needed for depth images and for manual lines on the image.
        depth_scale: Metres per unit of a 16-bit depth image.
        extra: Every other top-level field of scene.json, kept as read (e.g. ``objects``).
    """

    T_robot_camera: SE3
    box: BoxSpec
    intrinsics: CameraIntrinsics | None = None
    depth_scale: float = 0.001
    extra: dict[str, Any] = field(default_factory=dict, compare=False)

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = dict(self.extra)
        d["world_from_camera"] = self.T_robot_camera.as_matrix().tolist()
        d["box"] = self.box.to_dict()
        if self.intrinsics is not None:
            d["intrinsics"] = self.intrinsics.to_dict()
        d["depth_scale"] = self.depth_scale
        return d


def scene_from_dict(d: dict[str, Any], *, source: str = "<dict>") -> SceneSpec:
    """Build a :class:`SceneSpec` from a parsed scene.json; errors name ``source``."""
    if not isinstance(d, dict):
        raise SceneFileError(source, f"top level must be a JSON object, got {type(d).__name__}")
    try:
        if "world_from_camera" not in d:
            raise SceneFileError(source, "missing 'world_from_camera' (4x4 camera-to-robot matrix)")
        T = SE3.from_matrix(np.asarray(d["world_from_camera"], dtype=float))
        if "box" not in d:
            raise SceneFileError(source, "missing 'box' ({center, size, yaw} of the inner volume)")
        box = BoxSpec.from_dict(d["box"])
        intr = None
        if d.get("intrinsics") is not None:
            it = d["intrinsics"]
            intr = CameraIntrinsics(
                width=int(it["width"]),
                height=int(it["height"]),
                fx=float(it["fx"]),
                fy=float(it["fy"]),
                cx=float(it["cx"]),
                cy=float(it["cy"]),
            )
        scale = float(d.get("depth_scale", 0.001))
        if not np.isfinite(scale) or scale <= 0:
            raise SceneFileError(source, f"depth_scale must be positive, got {scale}")
    except SceneFileError:
        raise
    except KeyError as e:
        raise SceneFileError(source, f"missing field {e}") from None
    except (InputError, TypeError, ValueError) as e:
        raise SceneFileError(source, str(e)) from None
    known = {"world_from_camera", "box", "intrinsics", "depth_scale"}
    extra = {k: v for k, v in d.items() if k not in known}
    return SceneSpec(T, box, intr, scale, extra)


def load_scene(path: str | os.PathLike[str]) -> SceneSpec:
    """Read scene.json (schema in the README); raises :class:`SceneFileError` on bad input."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as e:
        raise SceneFileError(p, f"cannot read: {e.strerror}") from None
    try:
        d = json.loads(text)
    except json.JSONDecodeError as e:
        raise SceneFileError(p, f"not valid JSON ({e.msg} at line {e.lineno})") from None
    return scene_from_dict(d, source=str(p))


def save_scene(scene: SceneSpec, path: str | os.PathLike[str]) -> None:
    """Write scene.json atomically (a temporary file renamed into place)."""
    p = Path(path)
    tmp = p.with_suffix(p.suffix + ".tmp")
    tmp.write_text(json.dumps(scene.to_dict(), indent=1))
    os.replace(tmp, p)
