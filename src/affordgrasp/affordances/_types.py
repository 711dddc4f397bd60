from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from affordgrasp.affordances._labels import FeasibilityLabels
from affordgrasp.geometry import SE3
from affordgrasp.geometry._se3 import quaternions_from_matrices

AffordanceSource = Literal["oobb", "ridge", "pca", "whole", "manual", "filtered"]


@dataclass(frozen=True)
class GraspAffordance:
    """A grasp affordance: a full hand pose at the grasp centre, plus where it came from.

    The grasp frame ``T_robot_grasp`` has its origin at the grasp centre (the point between the
    fingers where the object is held, on or inside the object), its z axis along the approach
    direction (from the palm towards the object, usually pointing down) and its x axis along the
    closing direction of the fingers. y = z × x.

    Attributes:
        T_robot_grasp: Grasp pose in the robot frame.
        width: Opening width the object needs between the fingers, m.
        segment: Label of the segment it came from (-1 for a manual affordance).
        source: Which extractor made it.
        score: Extractor's confidence in [0, 1]; higher is better.
        support: Number of frames' candidates behind it (1 before temporal filtering).
        id: Stable index in the list it belongs to (-1 before it is assigned).
        labels: Feasibility labels, added by ``affordgrasp.execution.label_affordances``.
        parts: For a grasp that closes around a whole object seen as several segments (a
            cable canal's floor and walls, a bracket's two legs): every segment it closes
            around, ``segment`` among them. Empty for a grasp on one segment.
    """

    T_robot_grasp: SE3
    width: float
    segment: int = -1
    source: AffordanceSource = "oobb"
    score: float = 0.0
    support: int = 1
    id: int = -1
    labels: FeasibilityLabels | None = None
    parts: tuple[int, ...] = ()

    @property
    def segments(self) -> tuple[int, ...]:
        """The segments the hand closes around: ``parts``, or just ``segment``."""
        return self.parts if self.parts else (self.segment,)

    @property
    def whole(self) -> bool:
        """The grasp closes around a whole object seen as several segments."""
        return len(self.parts) > 1

    @property
    def position(self) -> NDArray[np.float64]:
        """Grasp centre, (3,), m, robot frame."""
        return self.T_robot_grasp.translation

    @property
    def approach(self) -> NDArray[np.float64]:
        """Unit approach direction (grasp z axis), (3,), robot frame."""
        return self.T_robot_grasp.rotation()[:, 2]

    @property
    def closing(self) -> NDArray[np.float64]:
        """Unit closing direction (grasp x axis), (3,), robot frame."""
        return self.T_robot_grasp.rotation()[:, 0]

    def with_(self, **changes: Any) -> GraspAffordance:
        """A copy with some fields changed."""
        return replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {
            "id": self.id,
            "position": [round(float(v), 6) for v in self.position],
            "quaternion_wxyz": [round(float(v), 6) for v in self.T_robot_grasp.wxyz],
            "approach": [round(float(v), 6) for v in self.approach],
            "closing": [round(float(v), 6) for v in self.closing],
            "width": round(float(self.width), 6),
            "segment": int(self.segment),
            "source": self.source,
            "support": int(self.support),
            "score": round(float(self.score), 6),
        }
        if self.parts:
            d["parts"] = [int(k) for k in self.parts]
        if self.labels is not None:
            d["labels"] = self.labels.to_dict()
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> GraspAffordance:
        T = SE3(np.concatenate([np.asarray(d["quaternion_wxyz"], float), d["position"]]))
        return cls(
            T,
            float(d["width"]),
            int(d.get("segment", -1)),
            d.get("source", "filtered"),
            float(d.get("score", 0.0)),
            int(d.get("support", 1)),
            int(d.get("id", -1)),
            None if d.get("labels") is None else FeasibilityLabels.from_dict(d["labels"]),
            tuple(int(k) for k in d.get("parts", ())),
        )


def grasp_poses(
    positions: NDArray[np.float64], approaches: NDArray[np.float64], closings: NDArray[np.float64]
) -> NDArray[np.float64]:
    """:func:`grasp_frame` for (K, 3) arrays at once, as (K, 7) ``wxyz_xyz`` rows."""
    z = approaches / np.linalg.norm(approaches, axis=1, keepdims=True)
    x = closings - np.einsum("ij,ij->i", closings, z)[:, None] * z
    nx = np.linalg.norm(x, axis=1)
    bad = nx < 1e-9  # closing parallel to approach: the single-pose path picks a direction
    x = x / np.where(bad, 1.0, nx)[:, None]
    y = np.cross(z, x)
    out = np.empty((len(z), 7))
    out[:, :4] = quaternions_from_matrices(np.stack([x, y, z], axis=2))
    out[:, 4:] = positions
    for k in np.flatnonzero(bad):
        out[k] = grasp_frame(positions[k], approaches[k], closings[k]).wxyz_xyz
    return out


def grasp_frames(
    positions: NDArray[np.float64], approaches: NDArray[np.float64], closings: NDArray[np.float64]
) -> list[SE3]:
    """:func:`grasp_frame` for (K, 3) arrays at once: the same poses, built in one pass."""
    return [SE3._from_valid(v) for v in grasp_poses(positions, approaches, closings)]


def _cross(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    # np.cross costs ~15 µs of overhead for two 3-vectors; this runs per candidate.
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


def grasp_frame(
    position: NDArray[np.floating], approach: NDArray[np.floating], closing: NDArray[np.floating]
) -> SE3:
    """Grasp pose from a centre (3,), an approach direction and a closing direction (robot frame).

    ``closing`` is made orthogonal to ``approach`` (Gram-Schmidt); both are normalised.
    """
    z = np.asarray(approach, dtype=np.float64)
    z = z / np.sqrt(z @ z)
    c = np.asarray(closing, dtype=np.float64)
    x = c - (c @ z) * z
    nx = float(np.sqrt(x @ x))
    if nx < 1e-9:  # closing parallel to approach: pick any orthogonal direction
        x = _cross(z, np.array([1.0, 0, 0]) if abs(z[0]) < 0.9 else np.array([0, 1.0, 0]))
        nx = float(np.sqrt(x @ x))
    x = x / nx
    y = _cross(z, x)
    return SE3.from_rotation_and_translation(np.stack([x, y, z], axis=1), position)
