"""Pull affordances: objects against a box wall get a drag away from it, others none."""

from __future__ import annotations

import numpy as np
import pytest

from affordgrasp.affordances import PullAffordance, PullConfig, pull_affordances
from affordgrasp.errors import InputError
from affordgrasp.geometry import BoxSpec
from affordgrasp.testing import segmentation_of

BOX = BoxSpec(center=(0.66, 0.0, 0.91), size=(0.56, 0.76, 0.22))
CAMERA = (0.2, 0.0, 1.7)  # the head camera, robot frame, m


def _top(lo: tuple[float, float], hi: tuple[float, float], z: float, n: int = 400) -> np.ndarray:
    """Points on a horizontal top face, robot frame."""
    rng = np.random.default_rng(int(1000 * (lo[0] + lo[1] + z)) % 2**32)
    xy = rng.uniform(lo, hi, (n, 2))
    return np.column_stack([xy, np.full(n, z)])


def test_an_object_against_the_right_wall_is_pulled_away_from_it() -> None:
    """A canal 1 cm from the box's -y wall gets two pulls, the fingertips' first: both along +y,
    dragged until the object would be ``target_wall_distance`` from the wall; the palm's centre
    far enough from the wall for the hand and wrist (8.5 cm), the fingertips on the top's
    middle. An object in the middle gets none."""
    wall = BOX.center[1] - BOX.size[1] / 2
    canal = _top((0.60, wall + 0.01), (0.85, wall + 0.11), 0.85)
    middle = _top((0.63, -0.05), (0.69, 0.05), 0.86)  # 25 cm or more from every wall
    tips, palm = pull_affordances(segmentation_of(canal, middle, camera_position=CAMERA), BOX)
    target = PullConfig().target_wall_distance
    assert (tips.tool, palm.tool) == ("fingertips", "palm")
    for pull in (palm, tips):
        assert pull.segment == 0
        np.testing.assert_allclose(pull.direction, [0.0, 1.0, 0.0], atol=1e-12)
        assert pull.wall_distance == pytest.approx(0.01, abs=0.002)
        assert pull.contact[2] == pytest.approx(0.85, abs=1e-6)
        assert pull.distance == pytest.approx(target - pull.wall_distance, abs=1e-9)
    assert palm.contact[1] - wall == pytest.approx(0.085, abs=1e-9)
    assert tips.contact[1] - wall == pytest.approx(0.06, abs=0.01)
    assert tips.contact[0] == pytest.approx(0.725, abs=0.01)
    d = tips.to_dict()
    assert set(d) == {"contact", "direction", "distance", "segment", "wall_distance", "tool"}
    assert d["tool"] == "fingertips"


def test_the_fingertips_press_on_the_crest_of_a_pipe_against_the_wall() -> None:
    """A pipe's points (a half cylinder seen from above, 3 cm across, touching the +x wall):
    the fingertips press within a few mm of its crest, the line along the wall where it is
    highest."""
    wall = BOX.center[0] + BOX.size[0] / 2
    rng = np.random.default_rng(3)
    r, floor = 0.015, BOX.center[2] - BOX.size[2] / 2
    a = rng.uniform(0, np.pi, 600)
    y = rng.uniform(-0.1, 0.1, 600)
    pipe = np.column_stack([wall - r - r * np.cos(a), y, floor + r + r * np.sin(a)])
    pulls = pull_affordances(segmentation_of(pipe, camera_position=CAMERA), BOX)
    assert [p.tool for p in pulls] == ["fingertips"]  # the palm does not fit beside it
    (tips,) = pulls
    np.testing.assert_allclose(tips.direction, [-1.0, 0.0, 0.0], atol=1e-12)
    assert tips.contact[0] == pytest.approx(wall - r, abs=0.004)
    assert tips.contact[2] == pytest.approx(floor + 2 * r, abs=0.002)


def test_an_unknown_pull_tool_is_refused() -> None:
    """Only the palm and the fingertips press; anything else is an InputError naming it."""
    with pytest.raises(InputError, match="'elbow'"):
        PullAffordance(np.zeros(3), np.array([1.0, 0, 0]), 0.1, 0, 0.01, "elbow")  # type: ignore[arg-type]


def test_a_yawed_box_pulls_along_its_own_wall_normal() -> None:
    """In a box turned 30° about z, the drag runs along the turned wall's inward normal."""
    box = BoxSpec(center=BOX.center, size=BOX.size, yaw=np.deg2rad(30.0))
    R = box.R_robot_box()
    local = _top((-0.1, -0.37), (0.1, -0.27), 0.0) + np.array([0.0, 0.0, -0.06])
    obj = local @ R.T + np.asarray(box.center)
    pulls = pull_affordances(segmentation_of(obj, camera_position=CAMERA), box)
    assert [p.tool for p in pulls] == ["fingertips", "palm"]
    for pull in pulls:
        np.testing.assert_allclose(pull.direction, R @ [0.0, 1.0, 0.0], atol=1e-12)


def test_an_object_too_narrow_for_the_palm_beside_the_wall_gets_only_the_fingertips() -> None:
    """A 3 cm wide strip along the wall: where the palm fits (8.5 cm out) there is nothing to
    press on, so only the fingertips pull it."""
    wall = BOX.center[1] - BOX.size[1] / 2
    strip = _top((0.60, wall + 0.005), (0.85, wall + 0.035), 0.84)
    assert [
        p.tool for p in pull_affordances(segmentation_of(strip, camera_position=CAMERA), BOX)
    ] == ["fingertips"]


def test_bad_pull_settings_are_refused() -> None:
    """Non-positive distances and counts raise InputError naming the field."""
    with pytest.raises(InputError, match="near_wall"):
        PullConfig(near_wall=0.0)
    with pytest.raises(InputError, match="min_points"):
        PullConfig(min_points=0)


def test_a_pull_that_moved_nothing_is_not_repeated_but_one_that_moved_the_object_is() -> None:
    """The episode's rule: a pull repeats an earlier one (and is skipped) when it has the same
    tool and way and its contact lies within 2 cm of the earlier contact; the object moved 4
    cm, the other tool, or another wall make it a new pull."""
    from affordgrasp.loop._loop import repeats as _repeats

    earlier = PullAffordance(np.array([0.5, -0.3, 0.86]), np.array([0.0, 1.0, 0.0]), 0.1, 0, 0.01)
    done = {**earlier.to_dict(), "arm": "right", "outcome": "pulled"}
    same = PullAffordance(
        earlier.contact + np.array([0.005, 0.005, 0.0]), earlier.direction, 0.1, 2, 0.012
    )
    assert _repeats(same, done)
    moved = PullAffordance(
        earlier.contact + np.array([0.0, 0.04, 0.0]), earlier.direction, 0.1, 2, 0.05
    )
    assert not _repeats(moved, done)
    tips = PullAffordance(same.contact, same.direction, 0.1, 2, 0.012, "fingertips")
    assert not _repeats(tips, done)
    other_wall = PullAffordance(same.contact, np.array([1.0, 0.0, 0.0]), 0.1, 2, 0.012)
    assert not _repeats(other_wall, done)
