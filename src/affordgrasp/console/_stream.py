"""Point clouds for thin links: cropped to the work cell, downsampled on a voxel grid,
quantised, and sent only when the scene changed.

A cloud travels as one binary websocket message, announced by a ``CloudMessage``: ``n`` points
as (n, 3) little-endian int16 millimetres (robot frame; ±32.7 m is far beyond the cell), then
(n, 3) uint8 RGB. Nine bytes a point, a third of float32 positions with float colours. The
format stays this simple on purpose: the crop and the change rule below already cut what is
sent to a few clouds of the boxes per episode, and millimetre positions need no origin or
scale in the announcement that a tighter packing (voxel indices in a byte each) would.

What is sent, and why:

- **The crop** (:class:`CropRegion`): the camera sees the room's floor, the table and walls,
  which the operator does not choose from. Only the known boxes are kept (the source box,
  whose content is what the operator selects in, and the target box, where the objects go),
  each with a margin around its walls, so its rim shows, and a height above the rim, so an
  object standing up or held over it shows.
- **Sent only when it changed** (:class:`CloudStream`): every look's cloud has fresh sensor
  noise, so its bytes never repeat. The rule compares occupancy instead: the set of voxels
  the new downsampled cloud occupies against the set of the last cloud sent. A voxel of
  either set counts as differing when no voxel of the other set lies within ``tolerance``
  voxels of it (Chebyshev distance: noise moves a surface's points by less than one cell,
  into a neighbouring cell at worst); the cloud is sent when the differing voxels are more
  than ``threshold`` of both sets' voxels together. An object taken out, moved or fallen
  leaves its old surface and uncovers what was below it, so it differs by about twice its
  footprint.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from affordgrasp.console._messages import CloudMessage
from affordgrasp.errors import InputError
from affordgrasp.geometry import BoxSpec

GREY = 170  # the colour of points the camera gave none
_BITS = 21  # per axis in a voxel's key: ±2^20 cells, ±10 km on a 1 cm grid
_OFFSET = 1 << (_BITS - 1)


@dataclass(frozen=True)
class CropRegion:
    """The part of the camera's view the console sends: around each of ``boxes``.

    A point is kept when, in some box's frame, it lies within the box's inner footprint grown
    by ``margin`` on every side, and between ``margin`` below the inner floor and ``above``
    over the rim.

    Attributes:
        boxes: The known boxes (robot frame), the source box first by convention.
        margin: Around the walls and below the floor, m (the walls and rim show).
        above: Over the rim, m (objects standing up, the hand lifting one).
    """

    boxes: tuple[BoxSpec, ...]
    margin: float = 0.05
    above: float = 0.30

    def __post_init__(self) -> None:
        boxes = tuple(self.boxes)
        if not boxes:
            raise InputError("a crop region needs at least one box; pass None for no crop")
        if not all(isinstance(b, BoxSpec) for b in boxes):
            raise InputError("a crop region's boxes must be BoxSpec instances")
        if not (np.isfinite(self.margin) and self.margin >= 0):
            raise InputError(f"the crop margin must be 0 m or more, got {self.margin}")
        if not (np.isfinite(self.above) and self.above >= 0):
            raise InputError(f"the height kept over the rims must be >= 0 m, got {self.above}")
        object.__setattr__(self, "boxes", boxes)

    def mask(self, points_robot: NDArray[np.floating]) -> NDArray[np.bool_]:
        """(N,) which of the (N, 3) robot-frame points are kept."""
        p = np.asarray(points_robot, dtype=np.float64).reshape(-1, 3)
        keep = np.zeros(len(p), dtype=bool)
        for box in self.boxes:
            q = box.to_box_frame(p)
            half = np.asarray(box.size) / 2
            inside = np.all(np.abs(q[:, :2]) <= half[:2] + self.margin, axis=1)
            inside &= q[:, 2] >= -half[2] - self.margin
            inside &= q[:, 2] <= half[2] + self.above
            keep |= inside
        return keep


def _downsample(
    points_robot: NDArray[np.floating], colors: NDArray[np.uint8] | None, voxel: float
) -> tuple[NDArray[np.float64], NDArray[np.uint8], NDArray[np.int64]]:
    """The first point of each occupied voxel (in the camera's order), its colour, and the
    voxels' integer coordinates."""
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
    return points[first], rgb[first], cells[first]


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
    points, rgb, _ = _downsample(points_robot, colors, voxel)
    return _pack(points, rgb), len(points)


def _pack(points: NDArray[np.float64], rgb: NDArray[np.uint8]) -> bytes:
    mm = np.clip(np.round(points * 1000.0), -32767, 32767).astype("<i2")
    return mm.tobytes() + rgb.tobytes()


def decode_cloud(data: bytes, n: int) -> tuple[NDArray[np.float32], NDArray[np.uint8]]:
    """The (n, 3) points (m) and (n, 3) colours of an encoded cloud (the page does the same)."""
    if len(data) != 9 * n:
        raise InputError(f"an encoded cloud of {n} points has {9 * n} bytes, got {len(data)}")
    mm = np.frombuffer(data, dtype="<i2", count=3 * n).reshape(n, 3)
    rgb = np.frombuffer(data, dtype=np.uint8, offset=6 * n).reshape(n, 3)
    return (mm.astype(np.float32) / 1000.0), rgb.copy()


def voxel_keys(cells: NDArray[np.int64]) -> NDArray[np.int64]:
    """Sorted unique int64 keys of (M, 3) integer voxel coordinates."""
    c = np.asarray(cells, dtype=np.int64).reshape(-1, 3) + _OFFSET
    if len(c) and (c.min() < 0 or c.max() >= 1 << _BITS):
        raise InputError(f"voxel coordinates beyond ±{_OFFSET} cells: points far off the grid")
    keys = (c[:, 0] << (2 * _BITS)) | (c[:, 1] << _BITS) | c[:, 2]
    return np.unique(keys)


def _far_from(a: NDArray[np.int64], b: NDArray[np.int64], tolerance: int) -> int:
    """How many voxels of key set ``a`` have none of ``b`` within ``tolerance`` cells."""
    if len(b) == 0:
        return len(a)
    r = range(-tolerance, tolerance + 1)
    shifts = np.array(
        [(dx << (2 * _BITS)) + (dy << _BITS) + dz for dx in r for dy in r for dz in r], np.int64
    )
    near = np.zeros(len(a), dtype=bool)
    for s in shifts:
        near |= np.isin(a + s, b, assume_unique=False)
    return int((~near).sum())


def occupancy_change(a: NDArray[np.int64], b: NDArray[np.int64], *, tolerance: int = 1) -> float:
    """The fraction of the voxels of key sets ``a`` and ``b`` (from :func:`voxel_keys`) with
    no voxel of the other set within ``tolerance`` cells: 0 for the same scene, 1 for two
    scenes with nothing in common (or one empty)."""
    total = len(a) + len(b)
    if total == 0:
        return 0.0
    return (_far_from(a, b, tolerance) + _far_from(b, a, tolerance)) / total


class CloudStream:
    """The latest cloud sent, and whether a new one differs from it enough to be sent.

    Args:
        voxel: Downsampling grid, m (see ``encode_cloud``).
        crop: The region sent (see :class:`CropRegion`); None: the whole view.
        threshold: Fraction of differing voxels above which a cloud is sent again (see the
            module's docstring for the rule).
        tolerance: Cells a voxel may be off and still count as the same surface.

    Attributes:
        latest: The last announcement and bytes sent (for a client that connects later).
        change: The last cloud's differing fraction against the one sent before it (None
            before the second cloud).
    """

    def __init__(
        self,
        *,
        voxel: float = 0.01,
        crop: CropRegion | None = None,
        threshold: float = 0.002,
        tolerance: int = 1,
    ) -> None:
        if not voxel > 0:
            raise InputError(f"the voxel edge must be positive, got {voxel} m")
        if not 0 <= threshold < 1:
            raise InputError(f"the change threshold is a fraction in [0, 1), got {threshold}")
        if tolerance < 0:
            raise InputError(f"the tolerance is 0 cells or more, got {tolerance}")
        if crop is not None and not isinstance(crop, CropRegion):
            raise InputError(f"crop must be a CropRegion or None, got {type(crop).__name__}")
        self.voxel, self.crop = voxel, crop
        self.threshold, self.tolerance = threshold, tolerance
        self.latest: tuple[CloudMessage, bytes] | None = None
        self.change: float | None = None
        self._sent: NDArray[np.int64] | None = None

    def __repr__(self) -> str:
        return (
            f"CloudStream(voxel={self.voxel}, crop={self.crop is not None}, "
            f"threshold={self.threshold})"
        )

    def update(
        self, points_robot: NDArray[np.floating], colors: NDArray[np.uint8] | None, *, look: int
    ) -> tuple[CloudMessage, bytes] | None:
        """The announcement and bytes to send for look ``look``'s cloud, or None when its
        occupancy is the same, within the threshold, as the last one sent."""
        points = np.asarray(points_robot, dtype=np.float64).reshape(-1, 3)
        if colors is not None and len(colors) != len(points):
            raise InputError(f"{len(colors)} colours for {len(points)} points")
        if self.crop is not None:
            keep = self.crop.mask(points)
            points = points[keep]
            if colors is not None:
                colors = np.asarray(colors, dtype=np.uint8).reshape(-1, 3)[keep]
        kept, rgb, cells = _downsample(points, colors, self.voxel)
        keys = voxel_keys(cells)
        if self._sent is not None:
            self.change = occupancy_change(keys, self._sent, tolerance=self.tolerance)
            if self.change <= self.threshold:
                return None
        self._sent = keys
        data = _pack(kept, rgb)
        message = CloudMessage(look=look, points=len(kept), voxel=self.voxel, bytes=len(data))
        self.latest = (message, data)
        return self.latest
