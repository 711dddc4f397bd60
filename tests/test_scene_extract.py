"""`affordgrasp scene` followed by `affordgrasp extract`: the simulated cell feeds perception."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import trimesh

from affordgrasp.affordances import GraspAffordance
from affordgrasp.cli import main
from affordgrasp.experiments import Coverage, score_affordances


def _scene_then_extract(out: Path, seed: int, objects: list[str] | None = None) -> Coverage:
    scene_dir = out / f"scene_{seed}"
    args = ["scene", "--seed", str(seed), "--out", str(scene_dir)]
    if objects:
        args += ["--objects", *objects]
    assert main(args) == 0
    frames = sorted(scene_dir.glob("frame_*.ply"))
    assert len(frames) == 10
    aff_json = out / f"affordances_{seed}.json"
    assert (
        main(
            [
                "extract",
                *map(str, frames),
                "--scene",
                str(scene_dir / "scene.json"),
                "--out",
                str(aff_json),
                "--quiet",
            ]
        )
        == 0
    )
    doc = json.loads(aff_json.read_text())
    affs = [GraspAffordance.from_dict(a) for a in doc["affordances"]]
    return score_affordances(scene_dir, affs)


def test_generated_objects_get_affordances_on_them(tmp_path: Path) -> None:
    """On two seeded cells with ARMAR-6, extraction covers the visible generated objects."""
    total = _scene_then_extract(tmp_path, 1) + _scene_then_extract(tmp_path, 2)
    assert total.objects_total >= 8
    assert total.coverage >= 0.9, str(total)
    assert total.precision >= 0.95, str(total)


@pytest.fixture
def user_meshes(tmp_path: Path) -> list[str]:
    """A hollow tube (OBJ), an L bracket (STL) and a URDF that points at the tube mesh."""
    d = tmp_path / "meshes"
    d.mkdir()
    trimesh.creation.annulus(r_min=0.02, r_max=0.03, height=0.2).export(d / "tube.obj")
    bracket = trimesh.util.concatenate(
        [
            trimesh.creation.box([0.16, 0.04, 0.008]),
            trimesh.creation.box([0.008, 0.04, 0.08]).apply_translation([0.076, 0, 0.04]),
        ]
    )
    bracket.export(d / "bracket.stl")
    (d / "widget.urdf").write_text(
        '<robot name="widget"><link name="base"><collision><geometry>'
        '<mesh filename="tube.obj" scale="1.2 1.2 1.0"/></geometry></collision></link></robot>'
    )
    return [str(d / "tube.obj"), str(d / "bracket.stl"), str(d / "widget.urdf")]


def test_user_objects_get_affordances_on_them(tmp_path: Path, user_meshes: list[str]) -> None:
    """User meshes (OBJ, STL, URDF) in the box are covered like generated objects."""
    cov = _scene_then_extract(tmp_path, 5, user_meshes)
    assert cov.objects_total >= 4
    assert cov.coverage >= 0.8, str(cov)
    assert cov.precision >= 0.95, str(cov)
