"""The compiled graph loops (perception._kernels) against the SciPy computations they replace,
and the small-region merge against known answers."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.sparse.csgraph import connected_components

from affordgrasp.errors import InputError
from affordgrasp.perception import RadiusGraph, _kernels


def _clouds() -> list[np.ndarray]:
    rng = np.random.default_rng(7)
    grid = np.stack(np.meshgrid(*[np.arange(12) * 0.009] * 3), -1).reshape(-1, 3)
    return [
        rng.random((500, 3)) * 0.1,  # dense: many pairs per point
        rng.random((800, 3)) * [0.5, 0.5, 0.02],  # a noisy sheet, like a box floor
        grid,  # points exactly one radius apart, on the cells' borders
        np.repeat(rng.random((50, 3)) * 0.05, 3, axis=0),  # duplicates: distance 0
        rng.random((2, 3)),
    ]


@pytest.mark.parametrize("k", range(5))
def test_grid_pairs_are_exactly_the_kdtree_pairs(k: int) -> None:
    points = _clouds()[k]
    grid = RadiusGraph.build(points, 0.009)
    tree = RadiusGraph.build_kdtree(points, 0.009)
    np.testing.assert_array_equal(grid.i, tree.i)
    np.testing.assert_array_equal(grid.j, tree.j)
    assert np.all(grid.i < grid.j)


def test_a_cloud_too_wide_for_the_grid_goes_through_the_kdtree() -> None:
    """A 50 m wide cloud would need ~10^13 grid cells at 9 mm: the kd-tree finds its pairs."""
    rng = np.random.default_rng(1)
    near = rng.random((200, 3)) * 0.02
    points = np.vstack([near, near[:50] + np.full(3, 50.0)])
    shape = _kernels.grid_shape(points, 0.009)
    assert float(np.prod(np.asarray(shape, dtype=np.float64))) > _kernels.MAX_GRID_CELLS
    graph = RadiusGraph.build(points, 0.009)
    tree = RadiusGraph.build_kdtree(points, 0.009)
    np.testing.assert_array_equal(graph.i, tree.i)
    np.testing.assert_array_equal(graph.j, tree.j)


@pytest.mark.parametrize("share", [1.0, 0.5, 0.1, 0.0])
def test_components_match_scipy_labels_and_numbering(share: float) -> None:
    rng = np.random.default_rng(3)
    graph = RadiusGraph.build(rng.random((600, 3)) * 0.15, 0.012)
    edges = rng.random(len(graph.i)) < share
    _, expected = connected_components(graph.adjacency(edges), directed=False)
    np.testing.assert_array_equal(graph.components(edges), expected)
    if share == 1.0:
        np.testing.assert_array_equal(graph.components(), expected)


def test_ring_sums_match_the_sparse_matrix_products() -> None:
    rng = np.random.default_rng(4)
    graph = RadiusGraph.build(rng.random((400, 3)) * 0.1, 0.012)
    values = rng.normal(size=(400, 10))
    A = graph.adjacency()
    expected = values
    for _ in range(3):
        expected = expected + A @ expected + A.T @ expected
    np.testing.assert_allclose(graph.neighbourhood_sum(values, 3), expected, rtol=1e-12)


def _chain(labels: list[int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points 0..n-1 on a line, each joined to the next; ``labels`` per point."""
    n = len(labels)
    return np.array(labels, dtype=np.int64), np.arange(n - 1), np.arange(1, n)


def test_a_small_region_joins_the_big_neighbour_it_shares_most_edges_with() -> None:
    # region 2 (2 points) touches region 0 by one edge and region 1 by ... one edge as well:
    # the tie goes to the lower label. Region 3 (1 point, isolated by -1) disappears.
    lab, i, j = _chain([0, 0, 0, 2, 2, 1, 1, 1, -1, 3])
    out = _kernels.merge_small_regions(lab, i, j, 3)
    np.testing.assert_array_equal(out, [0, 0, 0, 0, 0, 1, 1, 1, -1, -1])
    # An extra edge from region 2 to region 1 decides for region 1.
    out = _kernels.merge_small_regions(lab, np.r_[i, 3], np.r_[j, 6], 3)
    np.testing.assert_array_equal(out, [0, 0, 0, 1, 1, 1, 1, 1, -1, -1])


def test_a_small_region_reaches_a_big_one_through_another_small_one() -> None:
    # 4 -> 2 merges in the first round (2 touches big region 0), then 4 follows in the second.
    lab, i, j = _chain([0, 0, 0, 2, 4])
    out = _kernels.merge_small_regions(lab, i, j, 3)
    np.testing.assert_array_equal(out, [0, 0, 0, 0, 0])
    # Without any big region, small regions stay small and become -1.
    lab, i, j = _chain([1, 1, 2, 2])
    np.testing.assert_array_equal(_kernels.merge_small_regions(lab, i, j, 3), [-1] * 4)


def test_box_crop_keeps_what_is_inside_and_drops_nan_inf_and_zero_depth() -> None:
    A = np.eye(3, dtype=np.float32)
    b = np.zeros(3, dtype=np.float32)
    lim = np.array([0.1, 0.1, -0.1, 0.1], dtype=np.float32)  # |x|, |y| <= 0.1, -0.1 < z < 0.1
    pts = np.array(
        [
            [0.0, 0.0, 0.05],  # inside
            [0.1, -0.1, 0.05],  # on the side limits: kept
            [0.0, 0.0, 0.1],  # on the top limit: dropped (strict)
            [0.2, 0.0, 0.05],  # outside in x
            [np.nan, 0.0, 0.05],
            [0.0, np.inf, 0.05],
            [0.0, 0.0, 0.0],  # zero depth
            [0.0, 0.0, -0.05],  # inside the box but behind the camera
        ],
        dtype=np.float32,
    )
    np.testing.assert_array_equal(_kernels.box_crop(pts, A, b, lim), [0, 1])


def test_graph_building_refuses_nan_points_and_a_bad_radius_by_name() -> None:
    points = np.random.default_rng(0).random((50, 3))
    points[7, 1] = np.nan
    with pytest.raises(InputError, match="finite"):
        RadiusGraph.build(points, 0.01)
    with pytest.raises(InputError, match="radius"):
        RadiusGraph.build(np.zeros((5, 3)), 0.0)
