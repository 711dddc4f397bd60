"""The temporal filter: stable grasps survive noisy frames, outliers and old frames do not."""

from __future__ import annotations

import numpy as np
import pytest

from affordgrasp.affordances import (
    GraspAffordance,
    TemporalFilter,
    TemporalFilterConfig,
    grasp_frame,
)
from affordgrasp.errors import InputError

LO, HI = np.array([0.4, -0.2, 0.0]), np.array([0.8, 0.2, 0.2])  # the box volume, m


def grasp(position, yaw: float, *, score: float = 0.5, width: float = 0.05, segment: int = 0):
    """A top-down grasp at ``position`` closing along the horizontal heading ``yaw`` (rad)."""
    T = grasp_frame(
        np.asarray(position, float), np.array([0, 0, -1.0]), np.array([np.cos(yaw), np.sin(yaw), 0])
    )
    return GraspAffordance(T, width, segment, "oobb", score)


def noisy(rng, position, yaw, sigma=0.003, yaw_sigma_deg=4.0, **kw):
    return grasp(
        np.asarray(position) + rng.normal(0, sigma, 3),
        yaw + np.radians(rng.normal(0, yaw_sigma_deg)),
        **kw,
    )


def random_noise(rng, n):
    return [grasp(rng.uniform(LO, HI), rng.uniform(0, np.pi)) for _ in range(n)]


def test_a_stable_grasp_in_ten_noisy_frames_survives_with_its_median_pose():
    """A grasp seen in 10 noisy frames among random outliers is the only representative left;
    its support is 10 and its position is within millimetres of the true one."""
    rng = np.random.default_rng(0)
    truth = np.array([0.6, 0.05, 0.08])
    f = TemporalFilter()
    for _ in range(10):
        reps = f.update([noisy(rng, truth, 0.3, sigma=0.002), *random_noise(rng, 20)])
    assert len(reps) == 1
    (rep,) = reps
    assert rep.support == 10
    assert np.linalg.norm(rep.position - truth) < 0.005
    assert abs(abs(rep.closing @ [np.cos(0.3), np.sin(0.3), 0]) - 1) < 1e-2
    assert (rep.source, rep.id) == ("filtered", 0)
    (cluster,) = f.clusters()
    assert len(cluster.members) == 10


def test_the_representative_is_the_members_spatial_medoid():
    """The representative is the member with the smallest summed distance to the others, with
    the mean score and the median width of the cluster."""
    rng = np.random.default_rng(1)
    f = TemporalFilter()
    for k in range(8):
        g = noisy(rng, [0.6, 0.0, 0.1], 1.0, yaw_sigma_deg=0.0, score=k / 10, width=0.04 + k / 1000)
        f.update([g])
    (cluster,) = f.clusters()
    p = np.stack([m.position for m in cluster.members])
    sums = np.linalg.norm(p[:, None] - p[None], axis=-1).sum(axis=1)
    medoid = cluster.members[int(np.argmin(sums))]
    np.testing.assert_allclose(cluster.representative.position, medoid.position)
    assert cluster.representative.score == pytest.approx(np.mean([k / 10 for k in range(8)]))
    assert cluster.representative.width == pytest.approx(0.04 + 3.5 / 1000)


def test_a_grasp_seen_in_only_two_frames_is_dropped():
    """A grasp from 2 of 10 frames is dropped, even when each of those frames proposes it 3
    times (6 candidates, but one member per frame)."""
    rng = np.random.default_rng(2)
    stable, brief = np.array([0.5, -0.1, 0.05]), np.array([0.7, 0.1, 0.05])
    f = TemporalFilter()
    for k in range(10):
        frame = [noisy(rng, stable, 0.0)]
        if k in (3, 4):
            frame += [noisy(rng, brief, 1.2, sigma=0.001) for _ in range(3)]
        reps = f.update(frame)
    assert len(reps) == 1
    np.testing.assert_allclose(reps[0].position, stable, atol=0.006)


def test_isolated_random_candidates_are_discarded_as_noise():
    """Ten frames of 30 uniformly random candidates leave no representative."""
    rng = np.random.default_rng(3)
    f = TemporalFilter()
    for _ in range(10):
        reps = f.update(random_noise(rng, 30))
    assert reps == []


def test_a_closing_sign_flip_does_not_split_a_cluster():
    """A grasp whose closing direction flips sign every other frame stays one cluster of 10."""
    rng = np.random.default_rng(4)
    f = TemporalFilter()
    for k in range(10):
        reps = f.update([noisy(rng, [0.6, 0.0, 0.05], 0.4 + np.pi * (k % 2))])
    assert len(reps) == 1 and reps[0].support == 10


def test_grasps_at_one_place_but_crossed_closing_are_two_clusters():
    """Two grasps at the same centre closing 90° apart are kept apart by the angle tolerance."""
    rng = np.random.default_rng(5)
    f = TemporalFilter()
    for _ in range(10):
        spot = [0.6, 0.0, 0.05]
        reps = f.update([noisy(rng, spot, 0.0), noisy(rng, spot, np.pi / 2)])
    assert len(reps) == 2
    assert sorted(round(abs(r.closing[0])) for r in reps) == [0, 1]


def test_candidates_along_a_pipe_do_not_chain_into_one_cluster():
    """Eight candidates 3.5 cm apart along a pipe, jittered per frame, give eight grasps."""
    rng = np.random.default_rng(6)
    axis = np.array([np.cos(0.5), np.sin(0.5), 0.0])
    along = (np.arange(8) - 3.5) * 0.035
    f = TemporalFilter()
    for _ in range(10):
        shift = rng.uniform(-0.01, 0.01)  # the slices move with the segment's noisy ends
        reps = f.update(
            [noisy(rng, [0.6, 0.0, 0.04] + (s + shift) * axis, 0.5 + np.pi / 2) for s in along]
        )
    assert len(reps) == 8
    got = np.sort([(r.position - [0.6, 0.0, 0.04]) @ axis for r in reps])
    np.testing.assert_allclose(got, along, atol=0.012)


def test_the_window_drops_frames_older_than_ten():
    """A grasp seen in 6 frames survives 5 empty frames (5 left in the window), not 6."""
    rng = np.random.default_rng(7)
    f = TemporalFilter()
    for _ in range(6):
        f.update([noisy(rng, [0.6, 0.0, 0.05], 0.0)])
    for k in range(1, 7):
        reps = f.update([])
        assert f.n_frames == min(10, 6 + k)
        if k <= 5:
            assert len(reps) == 1 and reps[0].support == min(6, 10 - k)
        else:
            assert reps == []


def test_ids_follow_descending_height_and_reset_forgets_everything():
    """Representatives are numbered from the highest down; reset empties the filter."""
    rng = np.random.default_rng(8)
    f = TemporalFilter()
    heights = [0.03, 0.12, 0.07]
    for _ in range(6):
        reps = f.update([noisy(rng, [0.5 + 0.1 * i, 0, z], 0.0) for i, z in enumerate(heights)])
    assert [r.id for r in reps] == [0, 1, 2]
    assert [round(float(r.position[2]), 2) for r in reps] == [0.12, 0.07, 0.03]
    assert f.representatives() == reps
    f.reset()
    assert f.representatives() == [] and f.n_frames == 0 and f.clusters() == []


def test_update_rejects_things_that_are_not_grasp_affordances():
    """Pushing anything but GraspAffordance objects raises an InputError naming the type."""
    with pytest.raises(InputError, match=r"GraspAffordance.*ndarray"):
        TemporalFilter().update([np.zeros(7)])  # type: ignore[list-item]


def test_config_is_validated_keyword_only_and_readable():
    """The config refuses bad values and positional arguments; both objects print their state."""
    for bad in (
        {"window": 0},
        {"min_support": 1.5},
        {"min_support": 11},
        {"duplicate_radius": 0.05},
        {"position_radius": 0.0},
        {"angle_tolerance_deg": 120.0},
        {"window": True},
    ):
        with pytest.raises(InputError, match="TemporalFilterConfig"):
            TemporalFilterConfig(**bad)
    with pytest.raises(TypeError):
        TemporalFilterConfig(10)  # type: ignore[misc]
    f = TemporalFilter(TemporalFilterConfig(window=4, min_support=3))
    assert "window=4" in repr(f) and "frames=0" in repr(f)


def test_a_smaller_window_and_support_follow_the_config():
    """With window 4 and support 3 a grasp is kept after 3 frames and gone 2 empty frames later."""
    rng = np.random.default_rng(9)
    f = TemporalFilter(TemporalFilterConfig(window=4, min_support=3))
    assert f.update([noisy(rng, [0.6, 0, 0.05], 0.0)]) == []
    assert f.update([noisy(rng, [0.6, 0, 0.05], 0.0)]) == []
    assert len(f.update([noisy(rng, [0.6, 0, 0.05], 0.0)])) == 1
    assert len(f.update([])) == 1
    assert f.update([]) == []


def test_hundreds_of_candidates_over_ten_frames_keep_the_stable_grasps():
    """200 candidates per frame (100 stable grasps, 100 outliers) over a full window of 10:
    the stable ones survive and the outliers go (the speed of this is bench_pipeline's job)."""
    rng = np.random.default_rng(10)
    spots = rng.uniform(LO, HI, (100, 3))
    yaws = rng.uniform(0, np.pi, 100)
    frames = [
        [noisy(rng, p, y) for p, y in zip(spots, yaws, strict=True)] + random_noise(rng, 100)
        for _ in range(12)
    ]
    f = TemporalFilter()
    for fr in frames:
        reps = f.update(fr)
    assert 80 <= len(reps) <= 110
