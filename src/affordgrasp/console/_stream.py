"""Point clouds for thin links: downsampled on a voxel grid, quantised, sent only when changed.

A cloud travels as one binary websocket message, announced by a ``CloudMessage``: ``n`` points
as (n, 3) little-endian int16 millimetres (robot frame; ±32.7 m is far beyond the cell), then
(n, 3) uint8 RGB. Nine bytes a point, a third of float32 positions with float colours.
"""

from __future__ import annotations

import hashlib

import numpy as np
from numpy.typing import NDArray

from affordgrasp.console._messages import CloudMessage
from affordgrasp.errors import InputError

GREY = 170  # the colour of points the camera gave none


def encode_cloud(
    points_robot: NDArray[np.floating],
    colors: NDArray[np.uint8] | None = None,
    *,
    voxel: float = 0.01,
) -> tuple[bytes, int]:
    """A cloud as the console sends it, and its number of points.

    Args:
        points_robot: (N, 3) points, robot frame, m.
        colors: (N, 3) uint8 RGB, or None (grey).
        voxel: Edge of the downsampling grid's cells, m: one point (the first) per cell.
    """
    points = np.asarray(points_robot, dtype=np.float64).reshape(-1, 3)
    if not voxel > 0:
        raise InputError(f"the voxel edge must be positive, got {voxel} m")
    if colors is not None and len(colors) != len(points):
        raise InputError(f"{len(colors)} colours for {len(points)} points")
    keep = np.isfinite(points).all(axis=1)
    points = points[keep]
    rgb = (
        np.full((len(points), 3), GREY, np.uint8)
        if colors is None
        else np.asarray(colors, dtype=np.uint8).reshape(-1, 3)[keep]
    )
    cells = np.floor(points / voxel).astype(np.int64)
    _, first = np.unique(cells, axis=0, return_index=True)
    first.sort()  # the camera's order, so that equal clouds give equal bytes
    mm = np.clip(np.round(points[first] * 1000.0), -32767, 32767).astype("<i2")
    return mm.tobytes() + rgb[first].tobytes(), len(first)


def decode_cloud(data: bytes, n: int) -> tuple[NDArray[np.float32], NDArray[np.uint8]]:
    """The (n, 3) points (m) and (n, 3) colours of an encoded cloud (the page does the same)."""
    if len(data) != 9 * n:
        raise InputError(f"an encoded cloud of {n} points has {9 * n} bytes, got {len(data)}")
    mm = np.frombuffer(data, dtype="<i2", count=3 * n).reshape(n, 3)
    rgb = np.frombuffer(data, dtype=np.uint8, offset=6 * n).reshape(n, 3)
    return (mm.astype(np.float32) / 1000.0), rgb.copy()


class CloudStream:
    """The latest encoded cloud, and whether a new one differs from it.

    Args:
        voxel: Downsampling grid, m (see ``encode_cloud``).
    """

    def __init__(self, *, voxel: float = 0.01) -> None:
        self.voxel = voxel
        self.latest: tuple[CloudMessage, bytes] | None = None
        self._digest: bytes | None = None

    def __repr__(self) -> str:
        return f"CloudStream(voxel={self.voxel})"

    def update(
        self, points_robot: NDArray[np.floating], colors: NDArray[np.uint8] | None, *, look: int
    ) -> tuple[CloudMessage, bytes] | None:
        """The announcement and bytes to send for look ``look``'s cloud, or None when it is the
        same as the last one sent."""
        data, n = encode_cloud(points_robot, colors, voxel=self.voxel)
        digest = hashlib.blake2b(data, digest_size=16).digest()
        if digest == self._digest:
            return None
        self._digest = digest
        message = CloudMessage(look=look, points=n, voxel=self.voxel, bytes=len(data))
        self.latest = (message, data)
        return self.latest
