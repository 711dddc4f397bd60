from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from affordgrasp.errors import InputError
from affordgrasp.io import PointCloud
from affordgrasp.perception import _kernels
from affordgrasp.perception._graph import RadiusGraph
from affordgrasp.perception._types import Segmentation


@dataclass(frozen=True, kw_only=True)
class SegmentationConfig:
    """Euclidean clustering followed by region growing (step I, second half), after PCL.

    Attributes:
        cluster_tolerance: Points closer than this are neighbours, m: they share a Euclidean
            cluster, and region growing looks across these pairs. About twice the voxel size.
        normal_rings: The PCA behind a point's normal and curvature uses its neighbours up to
            this many graph steps away (weighted by the number of paths), so its support is
            about ``normal_rings * cluster_tolerance`` (2.7 cm, weighted towards the centre).
            Surface variation of flat patches comes from ~2 mm depth noise and falls with the
            square of the support, while a crease keeps its value: three rings part creases
            of about 50 degrees and more between normals; shallower ones merge.
        min_cluster_size: Euclidean clusters with fewer points are dropped.
        max_cluster_size: Euclidean clusters with more points are dropped (PCL's rule); far
            above any object that fits the box at the default voxel size.
        smoothness_deg: Region growing joins neighbours whose normals differ by less than this,
            degrees. On a 5 cm cylinder the normals of points one voxel (4 mm) apart differ by
            about 9 degrees, so its side stays one region through its nearest pairs; smoothed
            normals turn gradually at a crease too, so it is mostly the curvature test below
            that stops growth there.
        curvature_threshold: Only points whose surface variation λ0/(λ0+λ1+λ2) is below this grow
            a region further (PCL's seeds); points on edges and corners join a region but stop it
            there.
        curvature_noise_factor: Depth noise alone gives flat surfaces a surface variation that
            grows with the distance to the camera (about 0.035 at 1 m, 0.08 at 1.6 m with the
            default neighbourhood). The seed threshold is raised to this many times the cloud's
            median surface variation (most points lie on smooth surfaces, so the median is that
            noise floor) when that is higher than ``curvature_threshold``; 0 disables it.
        min_region_size: Regions with fewer points merge into the neighbouring region they
            share most pairs with, or are dropped when they touch none.
        min_segment_size: Final segments with fewer points are dropped (label -1).
    """

    cluster_tolerance: float = 0.009
    normal_rings: int = 3
    min_cluster_size: int = 20
    max_cluster_size: int = 200_000
    smoothness_deg: float = 10.0
    curvature_threshold: float = 0.045
    curvature_noise_factor: float = 1.5
    min_region_size: int = 15
    min_segment_size: int = 25

    def __post_init__(self) -> None:
        v = self.cluster_tolerance
        if isinstance(v, bool) or not isinstance(v, int | float) or not np.isfinite(v) or v <= 0:
            raise InputError(
                f"SegmentationConfig.cluster_tolerance must be a positive distance in m, got {v!r}"
            )
        for name in (
            "normal_rings",
            "min_cluster_size",
            "max_cluster_size",
            "min_region_size",
            "min_segment_size",
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise InputError(f"SegmentationConfig.{name} must be an integer >= 1, got {v!r}")
        if self.max_cluster_size < self.min_cluster_size:
            raise InputError(
                f"SegmentationConfig.max_cluster_size ({self.max_cluster_size}) is below "
                f"min_cluster_size ({self.min_cluster_size})"
            )
        if not 0 < self.smoothness_deg < 90:
            raise InputError(
                "SegmentationConfig.smoothness_deg must lie in (0, 90) degrees, "
                f"got {self.smoothness_deg!r}"
            )
        f = self.curvature_noise_factor
        if isinstance(f, bool) or not isinstance(f, int | float) or not np.isfinite(f) or f < 0:
            raise InputError(
                f"SegmentationConfig.curvature_noise_factor must be a number >= 0, got {f!r}"
            )
        if not self.curvature_threshold > 0:
            raise InputError(
                "SegmentationConfig.curvature_threshold must be positive (surface variation lies "
                f"in [0, 1/3]), got {self.curvature_threshold!r}"
            )


def _smallest_eigen(
    cov: tuple[NDArray[np.float64], ...],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Unit eigenvector (N, 3) and surface variation (N,) of symmetric 3x3 matrices.

    ``cov`` holds the six distinct entries (xx, yy, zz, xy, yz, xz), each (N,). Closed form
    (trigonometric eigenvalues, eigenvector from cross products of rows): a batched LAPACK call
    costs ten times more for 3x3 matrices.
    """
    a, b, c, d, e, f = cov
    q = (a + b + c) / 3
    aq, bq, cq = a - q, b - q, c - q
    p = np.sqrt((aq * aq + bq * bq + cq * cq + 2 * (d * d + e * e + f * f)) / 6)
    ps = np.where(p > 0, p, 1.0)
    det = aq * (bq * cq - e * e) - d * (d * cq - e * f) + f * (d * e - bq * f)
    phi = np.arccos(np.clip(det / (2 * ps**3), -1.0, 1.0)) / 3
    lam0 = q + 2 * p * np.cos(phi + 2 * np.pi / 3)
    # Rows of C - lam0 I; the eigenvector is the longest cross product of two of them.
    ax, by, cz = a - lam0, b - lam0, c - lam0
    c01 = (d * e - f * by, f * d - ax * e, ax * by - d * d)  # row0 x row1
    c02 = (d * cz - f * e, f * f - ax * cz, ax * e - d * f)  # row0 x row2
    c12 = (by * cz - e * e, e * f - d * cz, d * e - by * f)  # row1 x row2
    n01, n02, n12 = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2] for v in (c01, c02, c12))
    use01 = (n01 >= n02) & (n01 >= n12)
    use02 = ~use01 & (n02 >= n12)
    normal = np.stack(
        [np.where(use01, u, np.where(use02, v, w)) for u, v, w in zip(c01, c02, c12, strict=True)],
        axis=1,
    )
    length = np.sqrt(np.where(use01, n01, np.where(use02, n02, n12)))
    ok = length > 0
    normal /= np.where(ok, length, 1.0)[:, None]
    if not ok.all():
        normal[~ok] = (0.0, 0.0, 1.0)  # isotropic or empty neighbourhood: no preferred direction
    total = 3 * q
    variation = np.where(total > 0, np.maximum(lam0, 0) / np.where(total > 0, total, 1.0), 1 / 3)
    return normal, variation


def _normals_from_graph(
    points: NDArray[np.float64], graph: RadiusGraph, rings: int
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """PCA normals and surface variation over each point's ``rings``-ring, via summed moments."""
    x = points - points.mean(axis=0)  # centred, so second moments keep their precision
    px, py, pz = x[:, 0], x[:, 1], x[:, 2]
    moments = np.stack(
        [np.ones(len(x)), px, py, pz, px * px, py * py, pz * pz, px * py, py * pz, px * pz], axis=1
    )
    s = graph.neighbourhood_sum(moments, rings)
    m = s[:, 1:4] / s[:, :1]
    cov = (
        s[:, 4] / s[:, 0] - m[:, 0] * m[:, 0],
        s[:, 5] / s[:, 0] - m[:, 1] * m[:, 1],
        s[:, 6] / s[:, 0] - m[:, 2] * m[:, 2],
        s[:, 7] / s[:, 0] - m[:, 0] * m[:, 1],
        s[:, 8] / s[:, 0] - m[:, 1] * m[:, 2],
        s[:, 9] / s[:, 0] - m[:, 0] * m[:, 2],
    )
    return _smallest_eigen(cov)


def estimate_normals(
    points: ArrayLike,
    *,
    camera_position: ArrayLike,
    radius: float = 0.009,
    rings: int = 2,
) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """Normals by PCA over each point's neighbourhood, oriented towards the camera.

    Args:
        points: (N, 3), m.
        camera_position: (3,) camera centre in the same frame, m.
        radius: Points closer than this are neighbours, m.
        rings: Neighbourhood depth in graph steps; the support is about ``rings * radius``.

    Returns:
        ``(normals, curvature)``: (N, 3) float32 unit normals with ``n · (camera - p) >= 0``, and
        (N,) float32 surface variation λ0/(λ0+λ1+λ2) in [0, 1/3].
    """
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise InputError(f"points must have shape (N, 3), got {p.shape}")
    if len(p) == 0:
        return np.zeros((0, 3), np.float32), np.zeros(0, np.float32)
    graph = RadiusGraph.build(p, radius)
    normals, curvature = _normals_from_graph(p, graph, rings)
    _orient(normals, p, np.asarray(camera_position, dtype=np.float64).reshape(3))
    return normals.astype(np.float32), curvature.astype(np.float32)


def _orient(
    normals: NDArray[np.float64], points: NDArray[np.float64], cam: NDArray[np.float64]
) -> None:
    flip = np.einsum("nd,nd->n", normals, cam - points) < 0
    normals[flip] *= -1


def _first_per_group(group: NDArray[np.intp], score: NDArray[np.float64]) -> NDArray[np.intp]:
    """Index of the highest ``score`` in [0, 1] among entries of each ``group`` value."""
    key = group.astype(np.int64) * (1 << 22) + ((1.0 - score) * ((1 << 22) - 1)).astype(np.int64)
    order = np.argsort(key)
    g = group[order]
    out: NDArray[np.intp] = order[np.r_[True, g[1:] != g[:-1]]]
    return out


def _relabel_by_size(labels: NDArray[np.int64], min_size: int) -> NDArray[np.int32]:
    """Labels 0..K-1 ordered by decreasing size; groups below ``min_size`` and -1 become -1."""
    out = np.full(len(labels), -1, dtype=np.int32)
    ok = labels >= 0
    if not ok.any():
        return out
    counts = np.bincount(labels[ok])
    order = np.argsort(-counts, kind="stable")
    rank = np.full(len(counts), -1, dtype=np.int64)
    big = counts[order] >= min_size
    rank[order[big]] = np.arange(int(big.sum()))
    out[ok] = rank[labels[ok]]
    return out


def _segment(
    cloud_robot: PointCloud,
    cam: NDArray[np.float64],
    cfg: SegmentationConfig,
    graph: RadiusGraph | None,
) -> Segmentation:
    p = cloud_robot.points.astype(np.float64)
    n = len(p)
    if n == 0:
        return Segmentation(
            cloud_robot, np.zeros(0, np.int32), np.zeros((0, 3), np.float32),
            np.zeros(0, np.float32), cam,
        )  # fmt: skip
    if graph is None or graph.radius != cfg.cluster_tolerance or graph.n != n:
        graph = RadiusGraph.build(p, cfg.cluster_tolerance)
    normals, curvature = _normals_from_graph(p, graph, cfg.normal_rings)
    _orient(normals, p, cam)

    # Euclidean clusters, with PCL's size limits.
    cluster = graph.components()
    csize = np.bincount(cluster)[cluster]
    in_cluster = (csize >= cfg.min_cluster_size) & (csize <= cfg.max_cluster_size)

    # Region growing on the same pairs: seeds (low curvature) joined by smooth pairs form regions.
    gi, gj = graph.i, graph.j
    dot = np.abs(np.einsum("nd,nd->n", np.take(normals, gi, axis=0), np.take(normals, gj, axis=0)))
    smooth = dot >= np.cos(np.deg2rad(cfg.smoothness_deg))
    seed_threshold = cfg.curvature_threshold
    if cfg.curvature_noise_factor > 0 and in_cluster.any():
        noise_floor = float(np.median(curvature[in_cluster]))
        seed_threshold = max(seed_threshold, cfg.curvature_noise_factor * noise_floor)
    seed = (curvature < seed_threshold) & in_cluster
    region = graph.components(smooth & seed[gi] & seed[gj])
    # A non-seed point takes the region of its smooth seed neighbour most parallel to it.
    link = np.flatnonzero(smooth & (seed[gi] != seed[gj]))
    seed_first = seed[gi[link]]
    leaf = np.where(seed_first, gj[link], gi[link])
    root = np.where(seed_first, gi[link], gj[link])
    if len(link):
        best = _first_per_group(leaf, dot[link])
        region[leaf[best]] = region[root[best]]
    region[~in_cluster] = -1
    region = _kernels.merge_small_regions(region, graph.i, graph.j, cfg.min_region_size)
    labels = _relabel_by_size(region, cfg.min_segment_size)
    clusters = np.full(n, -1, dtype=np.int32)
    clusters[in_cluster] = np.unique(cluster[in_cluster], return_inverse=True)[1]
    return Segmentation(
        cloud_robot,
        labels,
        normals.astype(np.float32),
        curvature.astype(np.float32),
        cam,
        clusters,
    )


def segment(
    cloud_robot: PointCloud,
    *,
    camera_position: ArrayLike,
    config: SegmentationConfig | None = None,
) -> Segmentation:
    """Euclidean clustering, then region growing inside each cluster (as PCL's ``RegionGrowing``).

    One radius graph (all pairs within ``cluster_tolerance``, from one kd-tree) serves the
    normals, the clusters and the growing. An edge is smooth when its normals differ by less
    than ``smoothness_deg``. Regions are the connected components of smooth edges between
    low-curvature points (PCL's seeds, which keep growing); a high-curvature point joins the
    region of the smooth seed neighbour most parallel to it (PCL adds it without growing from
    it); small leftover regions merge into their neighbour. Pairs never leave a Euclidean
    cluster, so regions never span two clusters.

    Args:
        cloud_robot: Preprocessed cloud, robot frame, m (see :func:`preprocess`).
        camera_position: (3,) camera centre in the robot frame, m; normals face it.
        config: Parameters; defaults to ``SegmentationConfig()``.

    Returns:
        The segmentation; labels are ordered by decreasing segment size, -1 for dropped points.
    """
    cfg = SegmentationConfig() if config is None else config
    cam = np.asarray(camera_position, dtype=np.float64).reshape(-1)
    if cam.shape != (3,) or not np.all(np.isfinite(cam)):
        raise InputError(f"camera_position must be 3 finite numbers (m, robot frame), got {cam!r}")
    return _segment(cloud_robot, cam, cfg, None)
