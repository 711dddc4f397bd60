"""The manual mode's bound (bench/bench_manual_bound.py) on one seed: both operators run the
same scene in the manual mode, and the table is what the episodes written out say."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))

import bench_manual_bound as bound

pytestmark = pytest.mark.sim


def test_one_seed_runs_both_operators_on_the_same_scene_and_the_table_sums_them(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "bound.json"
    assert (
        bound.main(["--seeds", "1", "--first-seed", "3", "--workers", "2", "--out", str(out)]) == 0
    )
    table = capsys.readouterr().out
    doc = json.loads(out.read_text())
    assert set(doc) == set(bound.OPERATORS)
    for name in bound.OPERATORS:
        (r,) = doc[name]
        assert r["seed"] == 3 and r["mode"] == "manual"
        assert all(g["by"] == "line" for g in r["grasps"] if g["affordance"]["source"] == "manual")
        row = next(ln for ln in table.splitlines() if ln.startswith(name))
        assert f"{r['objects_cleared']}/{r['objects_total']}" in row
        assert row.split()[len(name.split())] == str(r["grasp_executions"])
    # The same generated scene for both: the same objects in the box.
    kinds = [sorted(o["name"] for o in doc[name][0]["objects"]) for name in bound.OPERATORS]
    assert kinds[0] == kinds[1]


def test_bad_arguments_are_refused() -> None:
    with pytest.raises(SystemExit):
        bound.main(["--seeds", "0"])
    with pytest.raises(SystemExit):
        bound.main(["--first-seed", "-1"])
