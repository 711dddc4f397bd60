"""Compiled loops of the neighbour graph (numba): pair search, connected components, ring sums.

Each one replaces a chain of whole-array NumPy/SciPy calls whose fixed costs dominated at a few
thousand points (the size of one cropped, downsampled frame). The results are the same as the
SciPy versions they replace (pairs exactly; ring sums up to summation order); the tests check
them against each other. Compiled once per machine (``cache=True``, next to this file).
"""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import NDArray

# Largest grid (cells of the pair radius) the pair search allocates; a larger cloud extent
# goes through the kd-tree instead. 4M cells are 32 MB of row starts (a 1 m^3 box at 6 mm).
MAX_GRID_CELLS = 4_000_000


def grid_shape(points: NDArray[np.float64], radius: float) -> tuple[int, int, int]:
    """Cells of edge ``radius`` along x, y, z that cover ``points`` (N, 3)."""
    extent = points.max(axis=0) - points.min(axis=0)
    nx, ny, nz = (int(v) for v in np.floor(extent / radius).astype(np.int64) + 1)
    return nx, ny, nz


def radius_pairs(
    p: NDArray[np.float64], radius: float, shape: tuple[int, int, int]
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Every pair (i < j) of points ``p`` (N, 3) within ``radius``, sorted by i then j.

    Points are binned into cells of edge ``radius`` (``shape`` from ``grid_shape``); a point's
    neighbours lie in its own cell or one of the 26 around it, and each pair of cells is
    visited once (a cell and the 13 neighbours of its upper half-space).
    """
    i, j = _unsorted_pairs(p, radius, *shape)
    key = np.sort((i << 32) | j)  # one sort of a packed key beats argsort and a gather
    return key >> 32, key & 0xFFFFFFFF


@numba.njit(cache=True)
def _unsorted_pairs(
    p: NDArray[np.float64], radius: float, nx: int, ny: int, nz: int
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    n = p.shape[0]
    lo0, lo1, lo2 = p[0, 0], p[0, 1], p[0, 2]
    for k in range(n):
        lo0 = min(lo0, p[k, 0])
        lo1 = min(lo1, p[k, 1])
        lo2 = min(lo2, p[k, 2])
    cell = np.empty(n, np.int64)
    start = np.zeros(nx * ny * nz + 1, np.int64)
    for k in range(n):
        x = min(int((p[k, 0] - lo0) / radius), nx - 1)
        y = min(int((p[k, 1] - lo1) / radius), ny - 1)
        z = min(int((p[k, 2] - lo2) / radius), nz - 1)
        cell[k] = x + nx * (y + ny * z)
        start[cell[k] + 1] += 1
    for c in range(nx * ny * nz):
        start[c + 1] += start[c]
    members = np.empty(n, np.int64)  # point indices grouped by cell
    q = np.empty((n, 3))  # their coordinates in that order: the scan reads them in sequence
    fill = start.copy()
    for k in range(n):
        t = fill[cell[k]]
        members[t] = k
        q[t, 0], q[t, 1], q[t, 2] = p[k, 0], p[k, 1], p[k, 2]
        fill[cell[k]] += 1
    r2 = radius * radius
    cap = 16 * n + 64
    out_i = np.empty(cap, np.int64)
    out_j = np.empty(cap, np.int64)
    m = 0
    for c0 in range(nx * ny * nz):
        a0, a1 = start[c0], start[c0 + 1]
        if a0 == a1:
            continue
        x0, y0, z0 = c0 % nx, (c0 // nx) % ny, c0 // (nx * ny)
        for dz in range(0, 2):
            z = z0 + dz
            if z >= nz:
                continue
            for dy in range(-1, 2):
                y = y0 + dy
                if (dz == 0 and dy < 0) or y < 0 or y >= ny:
                    continue
                for dx in range(-1, 2):
                    x = x0 + dx
                    if (dz == 0 and dy == 0 and dx < 0) or x < 0 or x >= nx:
                        continue
                    c = x + nx * (y + ny * z)
                    b0, b1 = start[c], start[c + 1]
                    if m + (a1 - a0) * (b1 - b0) > cap:
                        cap = 2 * (m + (a1 - a0) * (b1 - b0))
                        grown_i = np.empty(cap, np.int64)
                        grown_j = np.empty(cap, np.int64)
                        grown_i[:m] = out_i[:m]
                        grown_j[:m] = out_j[:m]
                        out_i, out_j = grown_i, grown_j
                    for s in range(a0, a1):
                        xs, ys, zs = q[s, 0], q[s, 1], q[s, 2]
                        ms = members[s]
                        for t in range(s + 1 if c == c0 else b0, b1):
                            ex, ey, ez = xs - q[t, 0], ys - q[t, 1], zs - q[t, 2]
                            mt = members[t]
                            # branch-free: always write, keep when within the radius
                            out_i[m] = min(ms, mt)
                            out_j[m] = max(ms, mt)
                            m += ex * ex + ey * ey + ez * ez <= r2
    return out_i[:m].copy(), out_j[:m].copy()


@numba.njit(cache=True)
def components(
    n: int, i: NDArray[np.int64], j: NDArray[np.int64], use: NDArray[np.bool_]
) -> NDArray[np.int64]:
    """Connected-component labels (N,) over the edges (i, j) where ``use``, numbered in the
    order of each component's smallest node (as SciPy's ``connected_components`` numbers them).
    """
    parent = np.arange(n)
    for e in range(i.shape[0]):
        if not use[e]:
            continue
        a, b = i[e], j[e]
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        while parent[b] != b:
            parent[b] = parent[parent[b]]
            b = parent[b]
        if a != b:
            if a < b:
                parent[b] = a
            else:
                parent[a] = b
    label = np.full(n, -1, np.int64)
    out = np.empty(n, np.int64)
    next_label = 0
    for v in range(n):
        r = v
        while parent[r] != r:
            r = parent[r]
        parent[v] = r
        if label[r] < 0:
            label[r] = next_label
            next_label += 1
        out[v] = label[r]
    return out


@numba.njit(cache=True)
def ring_sums(
    values: NDArray[np.float64], i: NDArray[np.int64], j: NDArray[np.int64], rings: int
) -> NDArray[np.float64]:
    """``rings`` times: each point's value plus its neighbours' (edges (i, j), both ways)."""
    out = values.copy()
    n_cols = values.shape[1]
    for _ in range(rings):
        nxt = out.copy()
        for e in range(i.shape[0]):
            a, b = i[e], j[e]
            for c in range(n_cols):
                nxt[a, c] += out[b, c]
                nxt[b, c] += out[a, c]
        out = nxt
    return out


@numba.njit(cache=True)
def box_crop(
    pts: NDArray[np.float32],
    A: NDArray[np.float32],
    b: NDArray[np.float32],
    lim: NDArray[np.float32],
) -> NDArray[np.int64]:
    """Indices of the points (N, 3) whose box-frame coordinates ``A @ p + b`` lie within
    ``|x| <= lim[0]``, ``|y| <= lim[1]``, ``lim[2] < z < lim[3]``, with positive, finite camera
    depth; in input order. One pass over the frame, in single precision as it is stored."""
    n = pts.shape[0]
    out = np.empty(n, np.int64)
    m = 0
    for k in range(n):
        x, y, z = pts[k, 0], pts[k, 1], pts[k, 2]
        zb = A[2, 0] * x + A[2, 1] * y + A[2, 2] * z + b[2]
        if not (zb > lim[2] and zb < lim[3]):  # NaN fails both
            continue
        xb = A[0, 0] * x + A[0, 1] * y + A[0, 2] * z + b[0]
        yb = A[1, 0] * x + A[1, 1] * y + A[1, 2] * z + b[1]
        if abs(xb) <= lim[0] and abs(yb) <= lim[1] and z > 0 and np.isfinite(x) and np.isfinite(y):
            out[m] = k
            m += 1
    return out[:m].copy()


@numba.njit(cache=True)
def merge_small_regions(
    labels: NDArray[np.int64], i: NDArray[np.int64], j: NDArray[np.int64], min_size: int
) -> NDArray[np.int64]:
    """Regions (labels >= 0) below ``min_size`` points join the big neighbour region they share
    most edges with (ties: the lowest label); up to three rounds, so a small region beside
    another small one may reach a big one later; what stays small becomes -1."""
    lab = labels.copy()
    n = lab.shape[0]
    m = 0
    for v in range(n):
        m = max(m, lab[v] + 1)
    if m == 0:
        return lab
    counts = np.zeros(m, np.int64)
    for v in range(n):
        if lab[v] >= 0:
            counts[lab[v]] += 1
    small = counts < min_size
    # Merging only grows big regions, so only edges that start in a small region ever matter.
    src = np.empty(2 * i.shape[0], np.int64)
    dst = np.empty(2 * i.shape[0], np.int64)
    k = 0
    for e in range(i.shape[0]):
        a, b = i[e], j[e]
        if lab[a] >= 0 and small[lab[a]]:
            src[k], dst[k] = a, b
            k += 1
        if lab[b] >= 0 and small[lab[b]]:
            src[k], dst[k] = b, a
            k += 1
    mapping = np.arange(m)
    keys = np.empty(k, np.int64)
    for _ in range(3):
        c = 0
        for e in range(k):
            ls, ld = lab[src[e]], lab[dst[e]]
            if ls >= 0 and small[ls] and ld >= 0 and not small[ld]:
                keys[c] = ls * m + ld
                c += 1
        if c == 0:
            break
        key = np.sort(keys[:c])
        for v in range(m):
            mapping[v] = v
        t = 0
        while t < c:  # one source region at a time: its keys run by target, ascending
            ls = key[t] // m
            best_ld, best_n = -1, 0
            while t < c and key[t] // m == ls:
                u = t
                while t < c and key[t] == key[u]:
                    t += 1
                if t - u > best_n:
                    best_ld, best_n = key[u] % m, t - u
            mapping[ls] = best_ld
            small[ls] = False  # that label is gone
        for v in range(n):
            if lab[v] >= 0:
                lab[v] = mapping[lab[v]]
    counts[:] = 0
    for v in range(n):
        if lab[v] >= 0:
            counts[lab[v]] += 1
    for v in range(n):
        if lab[v] >= 0 and counts[lab[v]] < min_size:
            lab[v] = -1
    return lab


@numba.njit(cache=True)
def inside_spheres_by_window(
    points: NDArray[np.float32],
    index: NDArray[np.intp],
    centres: NDArray[np.float64],
    radii: NDArray[np.float64],
    windows: NDArray[np.int64],
) -> NDArray[np.bool_]:
    """(N,) points inside some sphere, each sphere ``k`` tested only against the points whose
    pixel lies in its image window ``windows[k] = (u0, u1, v0, v1)`` (inclusive; u0 > u1
    skips it). ``index`` (H, W) holds each pixel's point, -1 for none."""
    inside = np.zeros(len(points), dtype=np.bool_)
    for k in range(len(centres)):
        u0, u1, v0, v1 = windows[k, 0], windows[k, 1], windows[k, 2], windows[k, 3]
        cx, cy, cz = centres[k, 0], centres[k, 1], centres[k, 2]
        rr = radii[k] * radii[k]
        for v in range(v0, v1 + 1):
            for u in range(u0, u1 + 1):
                i = index[v, u]
                if i < 0 or inside[i]:
                    continue
                dx = points[i, 0] - cx
                dy = points[i, 1] - cy
                dz = points[i, 2] - cz
                if dx * dx + dy * dy + dz * dz <= rr:
                    inside[i] = True
    return inside
