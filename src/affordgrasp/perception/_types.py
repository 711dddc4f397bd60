from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from affordgrasp.io import PointCloud


@dataclass(frozen=True)
class Segmentation:
    """A preprocessed cloud in the robot frame with one label per point.

    Attributes:
        cloud: The cropped, cleaned cloud, robot frame (z up), m.
        labels: (N,) int32 segment label per point, 0..n_segments-1, or -1 for unassigned.
        normals: (N, 3) float32 unit normals, oriented towards the camera.
        curvature: (N,) float32 surface variation λ0/(λ0+λ1+λ2) of each point's neighbourhood.
        camera_position: (3,) float64 camera centre in the robot frame, m.
        clusters: (N,) int32 Euclidean cluster of each point, 0..K-1 (-1 where the cluster
            was dropped), or None when unknown. Region growing splits a cluster into segments
            along creases, so one object (a cable canal's floor and walls) is often several
            segments of one cluster.
    """

    cloud: PointCloud
    labels: NDArray[np.int32]
    normals: NDArray[np.float32]
    curvature: NDArray[np.float32]
    camera_position: NDArray[np.float64]
    clusters: NDArray[np.int32] | None = None

    @property
    def n_segments(self) -> int:
        return int(self.labels.max()) + 1 if len(self.labels) else 0

    def segment_indices(self) -> list[NDArray[np.intp]]:
        """One index array into ``cloud`` per segment label 0..n_segments-1."""
        if not len(self.labels):
            return []
        # On 16-bit keys numpy's stable sort is a radix sort, several times faster.
        small = self.n_segments < 2**15
        order = np.argsort(self.labels.astype(np.int16) if small else self.labels, kind="stable")
        sorted_labels = self.labels[order]
        starts = np.searchsorted(sorted_labels, np.arange(self.n_segments + 1))
        return [order[starts[k] : starts[k + 1]] for k in range(self.n_segments)]
