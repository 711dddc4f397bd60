"""Via-Point Movement Primitives: reproduction, via-points, generalisation."""

from __future__ import annotations

import numpy as np
import pytest

from affordgrasp.errors import InputError
from affordgrasp.execution import VMP


def _demo(n: int = 200) -> np.ndarray:
    """A lift-carry-lower placing motion: up, across, down (m)."""
    s = np.linspace(0, 1, n)
    x = 0.6 - 0.5 * (10 * s**3 - 15 * s**4 + 6 * s**5)
    y = -0.3 * (10 * s**3 - 15 * s**4 + 6 * s**5)
    z = 0.95 + 0.25 * np.sin(np.pi * s)
    return np.stack([x, y, z], axis=1)


def test_reproduces_the_demonstration() -> None:
    """With the demonstration's own start and goal, the VMP retraces it within 2 mm."""
    demo = _demo()
    traj = VMP().fit(demo).generate(len(demo))
    assert np.max(np.linalg.norm(traj - demo, axis=1)) < 0.002


def test_passes_exactly_through_new_start_goal_and_via_point() -> None:
    """New start, goal and a via-point are hit exactly; the shape away from them stays close."""
    demo = _demo(201)
    vmp = VMP().fit(demo)
    start = demo[0] + [0.05, -0.04, 0.02]
    goal = demo[-1] + [-0.03, 0.06, 0.0]
    via = demo[100] + [0.0, 0.0, 0.08]
    traj = vmp.generate(201, start=start, goal=goal, via_points=[(0.5, via)])
    np.testing.assert_allclose(traj[0], start, atol=1e-9)
    np.testing.assert_allclose(traj[-1], goal, atol=1e-9)
    np.testing.assert_allclose(traj[100], via, atol=1e-9)
    # Away from the changed points the deviation from the demo stays bounded by the changes.
    assert np.max(np.linalg.norm(traj - demo, axis=1)) < 0.1
    # And the motion is smooth: no jumps between samples.
    assert np.max(np.linalg.norm(np.diff(traj, axis=0), axis=1)) < 0.02


def test_via_point_at_arbitrary_phase_is_hit_by_at() -> None:
    """A via-point off the sample grid is still passed exactly at its phase."""
    vmp = VMP().fit(_demo())
    via = np.array([0.4, -0.1, 1.3])
    y = vmp.at([0.3137], via_points=[(0.3137, via)])
    np.testing.assert_allclose(y[0], via, atol=1e-9)


def test_shape_is_kept_when_goal_moves() -> None:
    """Moving the goal keeps the demonstrated lift: the peak stays about 25 cm above the ends."""
    demo = _demo()
    traj = VMP().fit(demo).generate(200, goal=demo[-1] + [0.0, -0.2, 0.0])
    assert traj[:, 2].max() - max(traj[0, 2], traj[-1, 2]) > 0.2


def test_errors_are_clear() -> None:
    """Unfitted use, bad demos and bad via-point phases raise InputError."""
    with pytest.raises(InputError, match="not fitted"):
        VMP().generate(10)
    with pytest.raises(InputError, match="demonstration"):
        VMP().fit(np.full((10, 3), np.nan))
    vmp = VMP().fit(_demo())
    with pytest.raises(InputError, match="phase"):
        vmp.generate(10, via_points=[(1.5, [0, 0, 0])])
