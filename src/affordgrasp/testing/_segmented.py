"""Hand-made segmentations: labelled point sets, as the pipeline would have segmented them."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from affordgrasp.io import PointCloud
from affordgrasp.perception import Segmentation


def segmentation_of(
    *parts: ArrayLike, camera_position: ArrayLike = (0.1, 0.0, 1.7)
) -> Segmentation:
    """A ``Segmentation`` whose segment k is ``parts[k]`` ((N_k, 3) points, robot frame, m), with
    upward normals, no curvature and the camera at ``camera_position``."""
    arrays = [np.asarray(p, dtype=np.float32).reshape(-1, 3) for p in parts]
    points = np.concatenate(arrays) if arrays else np.zeros((0, 3), np.float32)
    labels = (
        np.concatenate([np.full(len(p), k, np.int32) for k, p in enumerate(arrays)])
        if arrays
        else np.zeros(0, np.int32)
    )
    return Segmentation(
        PointCloud(points, frame="robot"),
        labels.astype(np.int32),
        np.tile(np.array([0.0, 0.0, 1.0], dtype=np.float32), (len(points), 1)),
        np.zeros(len(points), np.float32),
        np.asarray(camera_position, dtype=np.float64),
    )
