"""The temporal filter: grasp candidates of the last frames, clustered, outliers dropped."""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from itertools import chain

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from affordgrasp.affordances._types import GraspAffordance
from affordgrasp.errors import InputError


@dataclass(frozen=True, kw_only=True)
class TemporalFilterConfig:
    """Settings of :class:`TemporalFilter` (paper: 10 frames, clusters of at least 5).

    Attributes:
        window: Number of most recent frames whose candidates are kept.
        min_support: Clusters with fewer members are dropped as noise. A cluster takes at most
            one candidate per frame, so this is the number of frames that saw the grasp.
        position_radius: Largest distance between a cluster's seed and its members, m.
        angle_tolerance_deg: Largest angle between the closing lines of a cluster's seed and
            its members, degrees, in (0, 90]; a grasp turned 180° about its approach is the
            same grasp.
        duplicate_radius: Other candidates this close to a cluster's seed (and within the
            angle tolerance) are the same grasp proposed twice in one frame, e.g. by two
            extractors; they join the cluster without counting as members, m.
    """

    window: int = 10
    min_support: int = 5
    position_radius: float = 0.03
    angle_tolerance_deg: float = 25.0
    duplicate_radius: float = 0.01

    def __post_init__(self) -> None:
        for name in ("window", "min_support"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise InputError(f"TemporalFilterConfig.{name} must be an integer >= 1, got {v!r}")
        if self.min_support > self.window:
            raise InputError(
                f"TemporalFilterConfig.min_support ({self.min_support}) cannot exceed the window "
                f"({self.window}): a cluster has at most one member per frame"
            )
        for name in ("position_radius", "duplicate_radius"):
            r = getattr(self, name)
            if not (isinstance(r, int | float) and math.isfinite(r) and r > 0):
                raise InputError(f"TemporalFilterConfig.{name} must be > 0 m, got {r!r}")
        if self.duplicate_radius > self.position_radius:
            raise InputError(
                f"TemporalFilterConfig.duplicate_radius ({self.duplicate_radius} m) cannot "
                f"exceed position_radius ({self.position_radius} m)"
            )
        a = self.angle_tolerance_deg
        if not (isinstance(a, int | float) and math.isfinite(a) and 0 < a <= 90):
            raise InputError(
                f"TemporalFilterConfig.angle_tolerance_deg must be in (0, 90] degrees, got {a!r}"
            )


@dataclass(frozen=True)
class TemporalCluster:
    """One cluster of the current window.

    Attributes:
        representative: The medoid member, as returned by :meth:`TemporalFilter.update`.
        members: The counted candidates as they were pushed, one per frame, seed first
            (duplicates absorbed within ``duplicate_radius`` are not listed).
    """

    representative: GraspAffordance
    members: tuple[GraspAffordance, ...]


@dataclass(frozen=True)
class _Frame:
    candidates: tuple[GraspAffordance, ...]
    positions: NDArray[np.float64]  # (n, 3), m
    closings: NDArray[np.float64]  # (n, 3), unit
    scores: NDArray[np.float64]  # (n,)
    widths: NDArray[np.float64]  # (n,), m
    whole: NDArray[np.bool_]  # (n,) closes around a whole object (GraspAffordance.whole)


def _frame(candidates: Sequence[GraspAffordance]) -> _Frame:
    for c in candidates:
        if not isinstance(c, GraspAffordance):
            raise InputError(
                f"TemporalFilter.update takes GraspAffordance candidates, got {type(c).__name__}"
            )
    if not candidates:
        empty = np.zeros((0, 3))
        return _Frame((), empty, empty, np.zeros(0), np.zeros(0), np.zeros(0, dtype=bool))
    v = np.stack([c.T_robot_grasp.wxyz_xyz for c in candidates])
    w, x, y, z = v[:, 0], v[:, 1], v[:, 2], v[:, 3]
    # First column of the rotation matrix of each (unit) quaternion: the closing direction.
    closing = np.stack([1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)], axis=1)
    scores = np.array([c.score for c in candidates], dtype=np.float64)
    widths = np.array([c.width for c in candidates], dtype=np.float64)
    whole = np.array([c.whole for c in candidates], dtype=bool)
    return _Frame(tuple(candidates), v[:, 4:].copy(), closing, scores, widths, whole)


def _stable_order(keys: NDArray[np.integer], bound: int) -> NDArray[np.intp]:
    """``np.argsort(keys, kind="stable")`` for integer keys in [0, ``bound``): on 16-bit keys
    numpy sorts by radix, several times faster than its merge sort."""
    small = keys.astype(np.int16) if bound <= 2**15 else keys
    out: NDArray[np.intp] = np.argsort(small, kind="stable")
    return out


class TemporalFilter:
    """Keeps the candidates of the last ``window`` frames and returns stable representatives.

    Two candidates of different frames are neighbours when their centres are within
    ``position_radius`` and their closing lines within ``angle_tolerance_deg`` (sign-free).
    Clusters grow greedily around the candidates with the most neighbours: the seed takes, from
    every other frame, its nearest unclustered neighbour (pose distance below), plus any other
    candidate within ``duplicate_radius`` as a duplicate. One member per frame keeps slices a
    few centimetres apart along a long object from merging (as connected components or DBSCAN
    would chain them) and makes a cluster's size the number of frames that saw the grasp. A
    cluster with at least ``min_support`` members is kept; its representative is the member
    that minimises the summed pose distance to the others (the spatial medoid; pose distance =
    centre distance + angle between closing lines scaled so that ``angle_tolerance_deg``
    counts as ``position_radius``). Grasps around a whole object (``GraspAffordance.whole``)
    only cluster with their like. The representative has ``support`` = cluster size, the
    members' mean score and median width, ``source="filtered"`` and ids by descending height.

    Args:
        config: Window and cluster settings; the paper's defaults if None.
    """

    def __init__(self, config: TemporalFilterConfig | None = None) -> None:
        self.config = config if config is not None else TemporalFilterConfig()
        self._frames: deque[_Frame] = deque(maxlen=self.config.window)
        self._clusters: list[TemporalCluster] = []

    def __repr__(self) -> str:
        return (
            f"TemporalFilter({self.config!r}, frames={len(self._frames)}, "
            f"representatives={len(self._clusters)})"
        )

    @property
    def n_frames(self) -> int:
        """Number of frames currently in the window."""
        return len(self._frames)

    def reset(self) -> None:
        """Forget every frame (after the scene changed, e.g. after a grasp)."""
        self._frames.clear()
        self._clusters = []

    def representatives(self) -> list[GraspAffordance]:
        """The representatives after the last update, ids 0.. by descending height."""
        return [c.representative for c in self._clusters]

    def clusters(self) -> list[TemporalCluster]:
        """The kept clusters after the last update, in the order of :meth:`representatives`."""
        return list(self._clusters)

    def update(self, candidates: Sequence[GraspAffordance]) -> list[GraspAffordance]:
        """Push one frame's candidates (possibly none) and return the current representatives.

        The frame pushes the oldest one out once ``window`` frames are held.
        """
        self._frames.append(_frame(candidates))
        self._clusters = self._cluster()
        return self.representatives()

    def _cluster(self) -> list[TemporalCluster]:
        cfg = self.config
        frames = [f for f in self._frames if f.candidates]
        if not frames:
            return []
        positions = np.concatenate([f.positions for f in frames])
        closings = np.concatenate([f.closings for f in frames])
        frame_of = np.concatenate([np.full(len(f.candidates), k) for k, f in enumerate(frames)])
        every = [c for f in frames for c in f.candidates]
        m = len(positions)
        angle_scale = cfg.position_radius / math.radians(cfg.angle_tolerance_deg)

        # Neighbour pairs with their pose distance.
        pairs = cKDTree(positions).query_pairs(cfg.position_radius, output_type="ndarray")
        a, b = pairs.reshape(-1, 2).T
        dots = np.abs(np.einsum("ij,ij->i", closings[a], closings[b]))
        close = dots >= math.cos(math.radians(cfg.angle_tolerance_deg))
        # A grasp around a whole object and one on a single segment of it may sit at the same
        # spot with the same closing line: they are different grasps, never one cluster.
        whole = np.concatenate([f.whole for f in frames])
        close &= whole[a] == whole[b]
        a, b, dots = a[close], b[close], dots[close]
        d = positions[a] - positions[b]
        gap = np.sqrt(np.einsum("ij,ij->i", d, d))
        dist = gap + angle_scale * np.arccos(np.minimum(dots, 1.0))

        # Each candidate's nearest neighbour in every other frame (the first of equally near
        # ones), grouped by candidate: pairs sorted by (candidate, frame of the neighbour).
        cross = frame_of[a] != frame_of[b]
        ci = np.concatenate([a[cross], b[cross]])
        cj = np.concatenate([b[cross], a[cross]])
        cd = np.tile(dist[cross], 2)
        group = ci * len(frames) + frame_of[cj]
        order = _stable_order(group, m * len(frames))
        group, cd = group[order], cd[order]
        start = np.flatnonzero(np.r_[True, group[1:] != group[:-1]]) if len(group) else group
        if len(start):
            nearest = np.minimum.reduceat(cd, start)
            at_min = np.flatnonzero(cd == np.repeat(nearest, np.diff(np.r_[start, len(cd)])))
            order = order[at_min[np.r_[True, group[at_min][1:] != group[at_min][:-1]]]]
        bj = cj[order] if len(start) else cj[:0]
        best_ptr = np.searchsorted(ci[order] if len(start) else ci[:0], np.arange(m + 1))
        degree = np.diff(best_ptr)  # number of other frames with a neighbour
        dup = gap <= cfg.duplicate_radius
        di = np.concatenate([a[dup], b[dup]])
        dj = np.concatenate([b[dup], a[dup]])
        dup_order = _stable_order(di, m)
        dj = dj[dup_order]
        dup_ptr = np.searchsorted(di[dup_order], np.arange(m + 1))

        # Seeds by most frames seen, then height, then arrival, so the result is repeatable.
        seeds = np.lexsort((np.arange(m), -positions[:, 2], -degree))
        seeds = seeds[degree[seeds] + 1 >= cfg.min_support]
        # The greedy pass is sequential and works on a few indices at a time: plain Python
        # lists are several times faster than numpy here.
        best, best_at = bj.tolist(), best_ptr.tolist()
        dups, dups_at = dj.tolist(), dup_ptr.tolist()
        assigned = [False] * m
        kept: list[list[int]] = []
        for s in seeds.tolist():
            if assigned[s]:
                continue
            members = [s, *(x for x in best[best_at[s] : best_at[s + 1]] if not assigned[x])]
            if len(members) < cfg.min_support:
                continue
            for x in members:
                assigned[x] = True
            for x in dups[dups_at[s] : dups_at[s + 1]]:
                assigned[x] = True
            kept.append(members)
        if not kept:
            return []
        return self._representatives(kept, frames, positions, closings, every, angle_scale)

    @staticmethod
    def _representatives(
        kept: list[list[int]],
        frames: list[_Frame],
        positions: NDArray[np.float64],
        closings: NDArray[np.float64],
        every: list[GraspAffordance],
        angle_scale: float,
    ) -> list[TemporalCluster]:
        # Clusters padded to (C, W): at most one member per frame, so W <= window.
        sizes = np.array([len(k) for k in kept])
        flat = np.fromiter(chain.from_iterable(kept), dtype=np.intp, count=int(sizes.sum()))
        slot = np.arange(len(flat)) - np.repeat(np.cumsum(sizes) - sizes, sizes)
        index = np.zeros((len(kept), int(sizes.max())), dtype=np.intp)
        valid = np.zeros(index.shape, dtype=bool)
        index[np.repeat(np.arange(len(kept)), sizes), slot] = flat
        valid[np.repeat(np.arange(len(kept)), sizes), slot] = True
        p, c = positions[index], closings[index]
        d = p[:, :, None] - p[:, None]
        gap = np.sqrt(np.einsum("cabk,cabk->cab", d, d))
        dots = np.abs(c @ c.transpose(0, 2, 1))
        cost = gap + angle_scale * np.arccos(np.clip(dots, 0.0, 1.0))
        cost = np.where(valid[:, None, :], cost, 0.0).sum(axis=2)
        medoid = index[np.arange(len(kept)), np.argmin(np.where(valid, cost, np.inf), axis=1)]
        scores = np.concatenate([f.scores for f in frames])[index]
        widths = np.where(valid, np.concatenate([f.widths for f in frames])[index], np.inf)
        widths.sort(axis=1)  # padding (inf) last; the median of the first ``size`` values
        rows = np.arange(len(kept))
        median_width = (widths[rows, (sizes - 1) // 2] + widths[rows, sizes // 2]) / 2
        mean_score = np.where(valid, scores, 0.0).sum(axis=1) / sizes
        top = positions[medoid]
        order = np.lexsort((top[:, 1], top[:, 0], -top[:, 2]))  # highest first
        out = []
        medoids, widths_l = medoid.tolist(), median_width.tolist()
        scores_l, sizes_l = mean_score.tolist(), sizes.tolist()
        for rank, k in enumerate(order.tolist()):
            g = every[medoids[k]]
            rep = GraspAffordance(
                g.T_robot_grasp,
                width=widths_l[k],
                segment=g.segment,
                source="filtered",
                score=scores_l[k],
                support=sizes_l[k],
                id=rank,
                labels=g.labels,
                parts=g.parts,
            )
            out.append(TemporalCluster(rep, tuple(map(every.__getitem__, kept[k]))))
        return out
