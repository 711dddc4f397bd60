"""The hand-capability benchmark: what the floating hand holds lying on a floor."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

pytest.importorskip("mujoco")

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))

import bench_hand as bench

pytestmark = pytest.mark.sim


def test_the_hand_holds_a_15mm_plate_lying_flat_and_no_4mm_one() -> None:
    """Turned -15°, its TCP 3 cm over the floor, the hand lifts a 15 mm steel plate lying
    flat; a 4 mm one it lifts at no tilt and height of a small grid (nothing gets under it)."""
    assert bench.holds(bench.plate(0.015), 0.03, -15.0, 0.0)
    thin = bench.plate(0.004)
    for tilt in (-30.0, -15.0, 0.0):
        for height in (0.01, 0.03, 0.05):
            assert not bench.holds(thin, height, tilt, 0.0), (tilt, height)


def test_a_15mm_plate_wider_than_the_hand_is_not_held_by_its_edge() -> None:
    """The 15 mm plate the hand lifts when it is 6 cm across is not lifted when it is 20 cm
    across and taken at its edge, with the fingers beyond the edge or the thumb, TCP on the
    edge at the floor or 1 cm up, at -15°."""
    for fingers_out in (True, False):
        wide = bench.wide_plate(0.015, 0.0, fingers_out)
        (part,) = wide.parts
        ends = sorted(part.pos[0] + k * part.size[0] for k in (-1, 1))
        assert ends == pytest.approx([-0.2, 0.0] if fingers_out else [0.0, 0.2])  # under the TCP
        for height in (0.0, 0.01):
            assert not bench.holds(wide, height, -15.0, 0.0), (fingers_out, height)


def test_the_table_names_the_thinnest_plate_held() -> None:
    """A two-plate table: the thinnest plate held is the 15 mm one, not the 4 mm one."""
    table = bench.hold_table(
        [bench.plate(0.004), bench.plate(0.015)],
        heights=(0.03,),
        tilts_deg=(-15.0,),
        offsets=(0.0,),
    )
    assert table == {"plate_4mm": {(-15.0, 0.03): 0}, "plate_15mm": {(-15.0, 0.03): 1}}
    assert bench.thinnest_plate_held(table) == pytest.approx(0.015)


def test_a_hand_rolled_thumb_side_down_holds_a_pipe_and_rolled_up_drops_it() -> None:
    """Rolled 45° about its closing axis with the thumb side down, as the labels roll it, each
    hand lifts a 3 cm pipe lying on the floor; rolled 50° the other way it does not."""
    pipe = bench.pipe(0.03)
    for side in ("right", "left"):
        assert bench.holds(pipe, 0.03, -15.0, 0.0, side=side, roll_deg=45.0), side
        assert not bench.holds(pipe, 0.03, -15.0, 0.0, side=side, roll_deg=-50.0), side


def test_a_hand_turned_40_degrees_about_the_vertical_holds_a_pipe_and_a_canal() -> None:
    """Turned 40° about the vertical, as the labels turn a grasp whose forearm meets a wall, the
    hand lifts a 3 cm pipe and a cable canal lying on the floor (the fingers turn them square);
    turned 90°, closing along the pipe's length, it does not."""
    pipe, canal = bench.pipe(0.03), bench.canal(0.023)
    for obj in (pipe, canal):
        assert bench.holds(obj, 0.03, -15.0, 0.0, yaw_deg=40.0), obj.name
    assert not bench.holds(pipe, 0.03, -15.0, 0.0, yaw_deg=90.0)
