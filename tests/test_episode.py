"""Episodes of the paper's protocol in the simulated cell, end to end."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
import trimesh

from affordgrasp.cli import main
from affordgrasp.errors import InputError
from affordgrasp.experiments import ONLY_FLAT_PARTS, EpisodeConfig, judge, run_episode

RESULT_FIELDS = {
    "mode",
    "seed",
    "policy",
    "objects_total",
    "objects_cleared",
    "grasp_executions",
    "successful_grasps",
    "failed_grasps",
    "sim_time_s",
    "wall_time_s",
    "canceled",
    "grasps",
}


@pytest.fixture
def easy_object(tmp_path: Path) -> str:
    """A 20 cm bar, 4.5 cm square: the easiest thing to pick out of a box."""
    path = tmp_path / "bar.stl"
    trimesh.creation.box([0.2, 0.045, 0.045]).export(path)
    return str(path)


def test_an_episode_with_one_easy_object_clears_it(tmp_path: Path, easy_object: str) -> None:
    """`affordgrasp run` with a single easy object places it in the target box and writes a
    complete RESULT.json."""
    out = tmp_path / "result.json"
    code = main(
        ["run", "--seed", "3", "--objects", easy_object, "--n-objects", "1", "--out", str(out)]
    )
    assert code == 0
    doc = json.loads(out.read_text())
    assert set(doc) >= RESULT_FIELDS
    assert doc["objects_total"] == 1
    assert doc["objects_cleared"] == 1
    assert doc["canceled"] is None
    assert doc["successful_grasps"] >= 1
    assert doc["grasps"][-1]["outcome"] == "success"
    assert doc["grasp_executions"] == doc["successful_grasps"] + doc["failed_grasps"]


def test_unknown_mode_and_policy_are_refused() -> None:
    """A mode or policy that does not exist raises InputError naming the choices."""
    with pytest.raises(InputError, match="mode"):
        run_episode(seed=0, mode="telepathic")
    with pytest.raises(InputError, match="highest"):
        run_episode(seed=0, policy="nope")


def test_episode_rules_are_validated() -> None:
    """Nonsense episode rules are rejected where they are built."""
    with pytest.raises(InputError):
        EpisodeConfig(n_objects=0)
    with pytest.raises(InputError):
        EpisodeConfig(max_sim_time_s=-1)
    with pytest.raises(InputError, match="max_pulls"):
        EpisodeConfig(max_pulls=-1)
    with pytest.raises(InputError, match="frames_per_look"):
        EpisodeConfig(frames_per_look=0)


def test_the_referee_counts_only_objects_that_reach_the_target_box() -> None:
    """Success iff an object newly arrived in the target box; an object left in neither box is
    'dropped outside'; otherwise the robot's own reason stands."""
    import numpy as np

    from affordgrasp.sim.cell import ObjectState

    def state(name: str, com: tuple[float, float, float], box: bool, target: bool) -> ObjectState:
        c = np.array(com)
        return ObjectState(
            name, "pipe", c, np.array([1.0, 0, 0, 0]), c, c - 0.01, c + 0.01, box, target, 0.0
        )

    before = [state("a", (0.6, 0, 0.85), True, False)]
    placed = [state("a", (0.45, -0.6, 0.82), False, True)]
    dropped = [state("a", (0.3, 0.3, 0.02), False, False)]
    still = [state("a", (0.6, 0, 0.85), True, False)]
    assert judge(before, placed, robot_reason=None).success
    assert judge(before, dropped, robot_reason=None).reason == "dropped outside"
    assert judge(before, still, robot_reason="missed").reason == "missed"
    assert judge(before, still, robot_reason=None).reason == "slipped"


def _run_with_a_plate(tmp_path: Path, size: tuple[float, float, float]) -> dict[str, Any]:
    """RESULT.json of ``affordgrasp run`` (seed 2) with one box-shaped plate of ``size``, m."""
    plate = tmp_path / "plate.stl"
    trimesh.creation.box(size).export(plate)
    out = tmp_path / "result.json"
    code = main(["run", "--seed", "2", "--objects", str(plate), "--n-objects", "1",
                 "--out", str(out)])  # fmt: skip
    assert code == 0
    doc: dict[str, Any] = json.loads(out.read_text())
    return doc


def test_a_plate_too_thin_for_the_hand_is_left_with_that_reason(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """An 8 mm plate lying flat: the robot sees it, spends no grasp on it, and RESULT.json's
    ``left`` names the segment as a flat part too thin for the hand; the run prints it."""
    doc = _run_with_a_plate(tmp_path, (0.25, 0.12, 0.008))
    assert doc["objects_cleared"] == 0 and doc["grasp_executions"] == 0
    assert doc["canceled"] == ONLY_FLAT_PARTS
    assert doc["pulls"] == []
    assert doc["left"], "the plate was not seen"
    biggest = doc["left"][0]
    assert biggest["height_over_floor"] < 0.012
    assert biggest["candidates"] >= 1
    assert all(k.startswith("policy: flat part too thin") for k in biggest["refusals"])
    assert "flat part too thin for the hand" in capsys.readouterr().out


def test_a_thick_plate_wider_than_the_hand_opens_is_left_with_that_reason(tmp_path: Path) -> None:
    """A 15 mm plate 25 x 16 cm lying flat: thick enough, but too wide to close around and
    held by no edge grasp. The robot spends no grasp and no pull on it and stops, naming it a
    flat part wider than the hand opens."""
    doc = _run_with_a_plate(tmp_path, (0.25, 0.16, 0.015))
    assert doc["grasp_executions"] == 0 and doc["pulls"] == []
    assert doc["canceled"] == ONLY_FLAT_PARTS
    biggest = doc["left"][0]
    assert 0.012 < biggest["height_over_floor"] < 0.022
    assert biggest["refusals"]
    assert all(k.startswith("policy: flat part wider than the hand") for k in biggest["refusals"])


def test_a_cable_canal_lying_open_side_up_is_lifted_by_a_grasp_around_all_of_it(
    tmp_path: Path,
) -> None:
    """A PVC-like U profile 7 cm wide, its walls 2.4 cm high: every grasp on one wall or on its
    floor is too low for the fingers, so the robot takes it by a grasp around the whole canal
    (the segments of its floor and walls as parts) and places it."""
    t, width, height, length = 0.004, 0.07, 0.024, 0.26
    parts = [trimesh.creation.box([width, length, t]).apply_translation([0, 0, t / 2])]
    parts += [
        trimesh.creation.box([t, length, height]).apply_translation(
            [sx * (width - t) / 2, 0, height / 2]
        )
        for sx in (-1, 1)
    ]
    canal = tmp_path / "canal.stl"
    trimesh.util.concatenate(parts).export(canal)
    out = tmp_path / "result.json"
    code = main(["run", "--seed", "2", "--objects", str(canal), "--n-objects", "1",
                 "--out", str(out)])  # fmt: skip
    assert code == 0
    doc = json.loads(out.read_text())
    assert doc["objects_cleared"] == 1
    placed = doc["grasps"][-1]
    assert placed["outcome"] == "success"
    assert len(placed["affordance"]["parts"]) >= 2


def test_an_episode_watched_in_colour_decides_as_one_nobody_watches(easy_object: str) -> None:
    """With ``on_look`` each look carries the camera's colour image; without, the robot draws
    no colour (perception measures depth only), and the episode grasps exactly the same."""
    images: list[object] = []
    config = EpisodeConfig(n_objects=2)
    watched = run_episode(
        seed=5, objects=[easy_object], config=config, on_look=lambda look: images.append(look.rgb)
    )
    unwatched = run_episode(seed=5, objects=[easy_object], config=config)
    assert images and all(image is not None for image in images)
    assert watched.grasp_executions >= 1
    assert [g.to_dict() for g in watched.grasps] == [g.to_dict() for g in unwatched.grasps]
    assert watched.sim_time_s == unwatched.sim_time_s
    assert watched.objects == unwatched.objects


def test_an_emptied_box_leaves_nothing_to_explain(tmp_path: Path, easy_object: str) -> None:
    """When the referee finds the box empty, ``left`` is empty."""
    result = run_episode(seed=3, objects=[easy_object], config=EpisodeConfig(n_objects=1))
    assert result.objects_cleared == 1
    assert result.left == [] and result.pull_note is None


def test_the_idle_arm_parked_for_a_left_grasp_comes_back_without_touching_the_target_box(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Seed 5: the first grasp is the left arm's, and the right arm parks out of its way, then
    comes back home past the target box. It never presses on the target box or its table
    (with the servos' lag the way home cut into the box's wall at 584 N)."""
    import mujoco
    import numpy as np

    from affordgrasp.sim import sim_robot

    seen: dict[str, float] = {"force": 0.0, "parked": np.inf}
    init = sim_robot.SimRobot.__init__

    def observed(self: Any, *args: Any, **kwargs: Any) -> None:
        init(self, *args, **kwargs)
        m = self.model
        body = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, int(b)) or "" for b in m.geom_bodyid]
        geom = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or "" for g in range(m.ngeom)]
        target = np.array([g.startswith("cell/target_box") for g in geom])
        robot = np.array([b.startswith("armar6/") for b in body])
        f6 = np.zeros(6)

        def watch(r: Any) -> None:  # ground truth, for the test's eyes only
            seen["parked"] = min(
                seen["parked"], float(np.max(np.abs(r.arm_joint_positions("right"))))
            )
            d = r.data
            for i in range(d.ncon):
                g1, g2 = d.contact[i].geom1, d.contact[i].geom2
                if (robot[g1] and target[g2]) or (robot[g2] and target[g1]):
                    mujoco.mj_contactForce(m, d, i, f6)
                    seen["force"] = max(seen["force"], abs(float(f6[0])))

        self.add_tick_callback(watch)

    monkeypatch.setattr(sim_robot.SimRobot, "__init__", observed)
    result = run_episode(seed=5, config=EpisodeConfig(max_failures=1))
    assert result.grasps[0].arm == "left"
    assert seen["parked"] < 0.05, "the right arm should have parked for the left grasp"
    assert seen["force"] < 50.0, f"the robot pressed on the target box with {seen['force']:.0f} N"
