from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from affordgrasp.errors import BoxEmptyError, EmptyCloudError, InputError
from affordgrasp.geometry import SE3, BoxSpec
from affordgrasp.io import PointCloud
from affordgrasp.perception import _kernels
from affordgrasp.perception._graph import RadiusGraph


def _is_number(v: object) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


@dataclass(frozen=True, kw_only=True)
class PreprocessConfig:
    """How a camera frame becomes a clean cloud of the box's content (step I, first half).

    The defaults suit a Kinect-class sensor about 1 m from the box: depth noise there is about
    2 mm (1 sigma), so the floor margin is four sigma and the voxel is close to the pixel footprint.

    Attributes:
        voxel_size: Edge of the downsampling voxel, m; 0 keeps every point.
        wall_margin: Points closer than this to an inner side wall are dropped, m. Covers the
            wall's own depth noise and a small error in the box pose.
        floor_margin: Points lower than this above the inner floor are dropped, m.
        above_rim: Points up to this height above the rim (inside the walls' footprint) are
            kept, m, so objects that stick out of the box are not cut off.
        outlier_radius: Radius of the radius outlier filter, m.
        min_neighbors: Radius filter (PCL's ``RadiusOutlierRemoval``): a point needs at least
            this many other points within ``outlier_radius``; 0 disables it. On a surface
            sampled at the voxel size a point has about 20 such neighbours (5 at a corner);
            flying pixels and stray returns have fewer.
        statistical_neighbors: Statistical filter (PCL's ``StatisticalOutlierRemoval``): the k
            of its mean distance to the k nearest neighbours; 0 (the default) disables it. The
            radius filter removes the same stray points here and needs no k-nearest search.
        statistical_std_ratio: A point goes when its mean k-nearest distance exceeds the
            cloud's mean of it by this many standard deviations.
    """

    voxel_size: float = 0.004
    wall_margin: float = 0.01
    floor_margin: float = 0.005
    above_rim: float = 0.10
    outlier_radius: float = 0.009
    min_neighbors: int = 5
    statistical_neighbors: int = 0
    statistical_std_ratio: float = 2.0

    def __post_init__(self) -> None:
        for name in ("voxel_size", "wall_margin", "floor_margin", "above_rim"):
            v = getattr(self, name)
            if not _is_number(v) or not np.isfinite(v) or v < 0:
                raise InputError(f"PreprocessConfig.{name} must be a finite number >= 0, got {v!r}")
        for name in ("outlier_radius", "statistical_std_ratio"):
            v = getattr(self, name)
            if not _is_number(v) or not np.isfinite(v) or v <= 0:
                raise InputError(f"PreprocessConfig.{name} must be a positive number, got {v!r}")
        for name in ("min_neighbors", "statistical_neighbors"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise InputError(f"PreprocessConfig.{name} must be an integer >= 0, got {v!r}")


def crop_to_box(
    cloud_camera: PointCloud, T_robot_camera: SE3, box: BoxSpec, *, config: PreprocessConfig
) -> PointCloud:
    """The points inside the box's inner volume, without walls and floor, in the robot frame.

    One compiled pass over the frame tests each point in the box frame (its height first);
    only the few that survive (floor and table are most of a frame) go into the robot frame.

    Args:
        cloud_camera: Cloud in the camera frame (OpenCV axes), m; may hold NaN, inf or zero-depth
            points, which are dropped.
        T_robot_camera: Camera frame to robot frame.
        box: Inner volume of the box, robot frame.
        config: Margins; see :class:`PreprocessConfig`.

    Returns:
        The cropped cloud in the robot frame (frame ``"robot"``), colours and pixels kept.

    Raises:
        EmptyCloudError: The cloud has no finite point with positive depth.
        BoxEmptyError: No point lies inside the box.
    """
    pts = cloud_camera.points
    if len(pts) == 0:
        raise EmptyCloudError("the point cloud is empty; the camera frame holds no point")
    R_robot_camera = T_robot_camera.rotation()
    t_robot_camera = T_robot_camera.translation
    R_robot_box = box.R_robot_box()
    # Affine map camera -> box frame: p_box = A p_camera + b.
    A = (R_robot_box.T @ R_robot_camera).astype(np.float32)
    b = R_robot_box.T @ (t_robot_camera - np.asarray(box.center))
    half = np.asarray(box.size) / 2
    lim = np.array(
        [
            half[0] - config.wall_margin,
            half[1] - config.wall_margin,
            -half[2] + config.floor_margin,
            half[2] + config.above_rim,
        ],
        dtype=np.float32,
    )
    p32 = np.ascontiguousarray(pts, dtype=np.float32)
    idx = _kernels.box_crop(p32, A, b.astype(np.float32), lim)
    sub = np.take(pts, idx, axis=0)
    if len(idx) == 0:
        if not np.any(np.isfinite(pts).all(axis=1) & (pts[:, 2] > 0)):
            raise EmptyCloudError(
                f"the point cloud has {len(pts)} points but none is finite with positive depth"
            )
        c = ", ".join(f"{v:.3f}" for v in box.center)
        s = ", ".join(f"{v:.3f}" for v in box.size)
        raise BoxEmptyError(
            f"no points inside the box at center [{c}] size [{s}] yaw {box.yaw:.3f} rad "
            f"(of {len(pts)} input points, with wall margin {config.wall_margin} m and floor "
            f"margin {config.floor_margin} m); check world_from_camera and the box pose, "
            "or the box is empty"
        )
    R32, t32 = R_robot_camera.astype(np.float32), t_robot_camera.astype(np.float32)
    points_robot = _matmul_rows(sub, R32.T) + t32
    return _take(cloud_camera, idx, points=points_robot, frame="robot")


# OpenBLAS computes a product of a (rows, 3) matrix on the calling thread below 3072 rows.
_BLAS_ROWS = 3000


def _matmul_rows(points: NDArray[np.float32], m: NDArray[np.float32]) -> NDArray[np.float32]:
    """``points @ m`` for points (N, 3) and m (3,) or (3, K), float32, in blocks of rows.

    OpenBLAS hands a longer product to its thread pool, whose spinning workers cost far more
    than they save when the cores are shared: on a loaded 2-core machine the crop took about
    8 ms per frame that way instead of 0.3 ms. Blocks below its threshold stay on this thread.
    """
    if len(points) <= _BLAS_ROWS:
        out: NDArray[np.float32] = points @ m
        return out
    blocks = [points[k : k + _BLAS_ROWS] @ m for k in range(0, len(points), _BLAS_ROWS)]
    return np.concatenate(blocks)


def _take(
    cloud: PointCloud,
    idx: NDArray[np.intp],
    *,
    points: NDArray[np.float32] | None = None,
    frame: str | None = None,
) -> PointCloud:
    """``cloud.select(idx)`` for an index array; ``np.take`` gathers rows several times faster
    than fancy indexing. ``points`` replaces the selected points (already gathered)."""
    return PointCloud(
        np.take(cloud.points, idx, axis=0) if points is None else points,
        None if cloud.colors is None else np.take(cloud.colors, idx, axis=0),
        None if cloud.pixels is None else np.take(cloud.pixels, idx, axis=0),
        cloud.frame if frame is None else frame,
        cloud.meta,
    )


def voxel_downsample(cloud: PointCloud, voxel_size: float) -> PointCloud:
    """One measured point per occupied voxel: the one nearest to the voxel's centre.

    Representatives are real points, so their ``pixels`` and ``colors`` stay exact (nothing is
    averaged), and picking the one nearest the centre keeps the spacing close to ``voxel_size``.
    The result keeps the input's point order.

    Args:
        cloud: Any cloud, m.
        voxel_size: Voxel edge, m; 0 returns the cloud unchanged.
    """
    if isinstance(voxel_size, bool) or not np.isfinite(voxel_size) or voxel_size < 0:
        raise InputError(f"voxel_size must be a finite distance >= 0 in m, got {voxel_size!r}")
    if voxel_size == 0 or len(cloud) < 2:
        return cloud
    p = cloud.points.astype(np.float64)
    q = (p - p.min(axis=0)) / voxel_size
    ijk = np.floor(q).astype(np.int64)
    dims = ijk.max(axis=0) + 1
    frac = q - ijk - 0.5
    rank = (np.einsum("nd,nd->n", frac, frac) * (1023 / 0.75)).astype(np.int64)  # 0..1023
    n = len(p)
    n_voxels = float(dims[0]) * float(dims[1]) * float(dims[2])
    if n_voxels < 2.0**52:
        key = ijk[:, 0] + dims[0] * (ijk[:, 1] + dims[1] * ijk[:, 2])
    else:  # too many voxels to pack (i, j, k) into one integer: number the occupied ones
        key = np.unique(ijk, axis=0, return_inverse=True)[1].reshape(-1)
        n_voxels = float(n)
    index_bits = max(int(n - 1).bit_length(), 1)
    if n_voxels * 2.0 ** (10 + index_bits) < 2.0**63:
        # One sort of (voxel, rank, index) packed in an int64 beats argsort and a gather.
        packed = np.sort(((key << 10 | rank) << index_bits) | np.arange(n))
        order = packed & ((1 << index_bits) - 1)
        key_sorted = packed >> (10 + index_bits)
    else:
        order = np.argsort(key * 1024 + rank)
        key_sorted = key[order]
    first = np.r_[True, key_sorted[1:] != key_sorted[:-1]]
    return _take(cloud, np.sort(order[first]))


def radius_outlier_mask(graph: RadiusGraph, min_neighbors: int) -> NDArray[np.bool_]:
    """(N,) inliers: points with at least ``min_neighbors`` others within the graph's radius."""
    mask: NDArray[np.bool_] = graph.degree() >= min_neighbors
    return mask


def statistical_outlier_mask(
    points: NDArray[np.floating], neighbors: int, std_ratio: float
) -> NDArray[np.bool_]:
    """(N,) inliers by PCL's statistical rule on points (N, 3), m.

    A point stays when its mean distance to its ``neighbors`` nearest points is at most
    ``mean + std_ratio * std`` of that distance over the cloud.
    """
    n = len(points)
    if neighbors <= 0 or n <= neighbors:
        return np.ones(n, dtype=bool)
    tree = cKDTree(points, balanced_tree=False, compact_nodes=False)
    dist, _ = tree.query(points, k=neighbors + 1, workers=1)
    mean_d = dist[:, 1:].mean(axis=1)
    mask: NDArray[np.bool_] = mean_d <= mean_d.mean() + std_ratio * mean_d.std()
    return mask


def _preprocess(
    cloud_camera: PointCloud, T_robot_camera: SE3, box: BoxSpec, cfg: PreprocessConfig
) -> tuple[PointCloud, RadiusGraph | None]:
    cloud = crop_to_box(cloud_camera, T_robot_camera, box, config=cfg)
    cloud = voxel_downsample(cloud, cfg.voxel_size)
    graph = None
    if cfg.statistical_neighbors > 0:
        keep = statistical_outlier_mask(
            cloud.points, cfg.statistical_neighbors, cfg.statistical_std_ratio
        )
        cloud = _take(cloud, np.flatnonzero(keep))
    if cfg.min_neighbors > 0:
        graph = RadiusGraph.build(cloud.points, cfg.outlier_radius)
        keep = radius_outlier_mask(graph, cfg.min_neighbors)
        if not keep.all():
            cloud, graph = _take(cloud, np.flatnonzero(keep)), graph.subgraph(keep)
    if len(cloud) == 0:
        c = ", ".join(f"{v:.3f}" for v in box.center)
        raise BoxEmptyError(
            f"no points inside the box at center [{c}] survive outlier removal; "
            "the box looks empty (or only noise is inside it); check world_from_camera"
        )
    return cloud, graph


def preprocess(
    cloud_camera: PointCloud,
    T_robot_camera: SE3,
    box: BoxSpec,
    *,
    config: PreprocessConfig | None = None,
) -> PointCloud:
    """Step I, first half: the visible parts of the objects in the box, robot frame.

    Drops non-finite and zero-depth points, crops to the box's inner volume (yaw included) less
    the wall and floor margins, transforms into the robot frame, voxel-downsamples (one measured
    point per voxel, its pixel and colour kept) and removes outliers (radius filter; the
    statistical one too when ``statistical_neighbors`` > 0).

    Args:
        cloud_camera: Cloud in the camera frame (OpenCV axes: x right, y down, z forward), m.
        T_robot_camera: Camera frame to robot frame (``world_from_camera`` of scene.json).
        box: Inner volume of the box, robot frame.
        config: Parameters; defaults to ``PreprocessConfig()``.

    Returns:
        Cloud in the robot frame (``frame == "robot"``), float32, m.

    Raises:
        EmptyCloudError: The input holds no finite point with positive depth.
        BoxEmptyError: Nothing is left inside the box.
    """
    cfg = PreprocessConfig() if config is None else config
    return _preprocess(cloud_camera, T_robot_camera, box, cfg)[0]
