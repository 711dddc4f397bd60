"""How well extraction covers a scene, judged against ground truth (evaluation only).

The same measure as the team's scoring tool: an object inside the box with enough visible pixels
is covered when at least one affordance lies within ``tol`` of its visible surface and nearer to
it than to any other object; precision is the share of affordances within ``tol`` of some object.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from PIL import Image
from scipy.spatial import cKDTree

from affordgrasp.affordances import GraspAffordance
from affordgrasp.errors import SceneFileError


@dataclass(frozen=True)
class Coverage:
    """Coverage of one or more scenes.

    Attributes:
        objects_total: Visible in-box objects (at least ``min_pixels`` pixels).
        objects_covered: Of those, the ones with an affordance on them.
        affordances_total: Affordances scored.
        affordances_on_objects: Of those, the ones within ``tol`` of an object.
    """

    objects_total: int
    objects_covered: int
    affordances_total: int
    affordances_on_objects: int

    @property
    def coverage(self) -> float:
        return self.objects_covered / max(self.objects_total, 1)

    @property
    def precision(self) -> float:
        return self.affordances_on_objects / max(self.affordances_total, 1)

    def __add__(self, other: Coverage) -> Coverage:
        return Coverage(
            self.objects_total + other.objects_total,
            self.objects_covered + other.objects_covered,
            self.affordances_total + other.affordances_total,
            self.affordances_on_objects + other.affordances_on_objects,
        )

    def __str__(self) -> str:
        return (
            f"coverage {self.coverage:.1%} ({self.objects_covered}/{self.objects_total} objects), "
            f"precision {self.precision:.1%} "
            f"({self.affordances_on_objects}/{self.affordances_total} affordances)"
        )


def visible_object_points(
    scene_dir: str | Path, *, min_pixels: int = 300
) -> dict[int, NDArray[np.float64]]:
    """Ground-truth visible surface points (robot frame) of each in-box object of a scene folder
    (``depth.png``, ``labels.npy``, ``scene.json`` as ``affordgrasp scene`` writes them)."""
    d = Path(scene_dir)
    try:
        meta = json.loads((d / "scene.json").read_text())
        z = np.asarray(Image.open(d / "depth.png"), np.float64) * float(meta["depth_scale"])
        lab = np.load(d / "labels.npy")
        it = meta["intrinsics"]
        T = np.asarray(meta["world_from_camera"], dtype=np.float64)
    except (OSError, KeyError, ValueError) as e:
        raise SceneFileError(d, f"not a scene folder with ground truth: {e}") from None
    v, u = np.mgrid[0 : it["height"], 0 : it["width"]]
    out = {}
    for i, o in enumerate(meta["objects"]):
        m = (lab == i) & (z > 0)
        if not o.get("in_box", True) or int(m.sum()) < min_pixels:
            continue
        x = (u[m] - it["cx"]) * z[m] / it["fx"]
        y = (v[m] - it["cy"]) * z[m] / it["fy"]
        p = np.stack([x, y, z[m]], 1)
        out[i] = p @ T[:3, :3].T + T[:3, 3]
    return out


def score_affordances(
    scene_dir: str | Path,
    affordances: Sequence[GraspAffordance],
    *,
    tol: float = 0.025,
    min_pixels: int = 300,
) -> Coverage:
    """Coverage and precision of ``affordances`` (robot frame) on one scene folder."""
    gt = visible_object_points(scene_dir, min_pixels=min_pixels)
    P = np.array([a.position for a in affordances], dtype=np.float64).reshape(-1, 3)
    ids = list(gt)
    if len(P) and ids:
        dist = np.stack([cKDTree(gt[i]).query(P)[0] for i in ids], 1)
        ok = dist.min(1) < tol
        covered = {ids[j] for j in dist.argmin(1)[ok]}
    else:
        ok, covered = np.zeros(len(P), dtype=bool), set()
    return Coverage(len(ids), len(covered), len(P), int(ok.sum()))
