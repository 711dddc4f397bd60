"""The episode campaign script: parallel seeded episodes, a Fig. 4 table, a complete JSON file."""

from __future__ import annotations

import io
import json
import sys
from pathlib import Path

import pytest
import trimesh

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))

import bench_episodes as bench


def test_a_small_campaign_reports_totals_that_are_the_sums_of_its_episodes(
    tmp_path: Path,
) -> None:
    """2 seeds x 2 policies of 2-object episodes on 2 workers: every episode lands in the JSON
    file, and the table's totals are the sums over those episodes, by object set and policy."""
    # One easy bar in every episode, so there are grasp executions to count.
    bar = tmp_path / "bar.stl"
    trimesh.creation.box([0.2, 0.045, 0.045]).export(bar)
    out = tmp_path / "episodes.json"
    tasks = bench.make_tasks(2, ["clearance", "highest"], 2, [str(bar)])
    log = io.StringIO()
    doc = bench.run_campaign(tasks, workers=2, out=out, meta={"seeds": [0, 1]}, log=log)

    on_disk = json.loads(out.read_text())
    assert on_disk["campaign"]["complete"] is True
    assert on_disk["errors"] == []
    assert {(r["policy"], r["seed"]) for r in on_disk["episodes"]} == {
        (p, s) for p in ("clearance", "highest") for s in (0, 1)
    }
    assert len(log.getvalue().splitlines()) == 4  # one progress line per episode

    summaries = bench.summarize(on_disk["episodes"])
    assert sum(s.grasp_executions for s in summaries.values()) > 0
    assert set(summaries) == {("full", "clearance"), ("full", "highest")}
    for (_, policy), s in summaries.items():
        rs = [r for r in on_disk["episodes"] if r["policy"] == policy]
        assert s.episodes == 2
        assert s.grasp_executions == sum(r["grasp_executions"] for r in rs)
        assert s.successful_grasps == sum(r["successful_grasps"] for r in rs)
        assert s.failed_grasps == sum(r["failed_grasps"] for r in rs)
        assert s.objects_cleared == sum(r["objects_cleared"] for r in rs)
        assert s.objects_total == sum(r["objects_total"] for r in rs)
        assert s.grasp_executions == s.successful_grasps + s.failed_grasps
        assert sum(s.failure_reasons.values()) == s.failed_grasps

    table = bench.format_report(doc)
    for (_, policy), s in summaries.items():
        row = next(ln for ln in table.splitlines() if ln.startswith(bench.POLICY_LABELS[policy]))
        cells = row.split("|")[0].split()
        assert [int(c) for c in cells[-7:-5]] == [s.grasp_executions, s.successful_grasps]
        assert cells[-2] == f"{s.objects_cleared}/{s.objects_total}"
    assert "paper autonomous" in table
    # Cleared (full set), successful executions, gave up, wall time.
    assert table.count("PASS") + table.count("FAIL") == 4


def test_an_episode_that_raises_is_recorded_and_the_campaign_goes_on(tmp_path: Path) -> None:
    """A missing object file makes one episode raise; it becomes an error record with its
    seed, policy and traceback, and the report lists it."""
    out = tmp_path / "episodes.json"
    bad = bench.Task("highest", 7, 1, (str(tmp_path / "no-such-mesh.stl"),))
    doc = bench.run_campaign([bad], workers=1, out=out, meta={}, log=io.StringIO())
    (err,) = json.loads(out.read_text())["errors"]
    assert (err["policy"], err["seed"]) == ("highest", 7)
    assert err["traceback"]
    assert "highest full seed 7" in bench.format_report(doc)


def test_first_seed_runs_held_out_seeds_and_bad_arguments_are_refused(tmp_path: Path) -> None:
    """``--first-seed 25 --seeds 2`` makes the tasks of seeds 25 and 26 for every policy, in
    seed-major order; a negative first seed is refused before anything runs."""
    tasks = bench.make_tasks(2, ["clearance", "highest"], 6, [], first_seed=25)
    assert [(t.seed, t.policy) for t in tasks] == [
        (25, "clearance"),
        (25, "highest"),
        (26, "clearance"),
        (26, "highest"),
    ]
    both = bench.make_tasks(1, ["highest"], 6, [], first_seed=3, object_sets=("full", "paper"))
    assert [(t.seed, t.object_set) for t in both] == [(3, "full"), (3, "paper")]
    with pytest.raises(SystemExit) as refused:
        bench.main(["--first-seed", "-1", "--out", str(tmp_path / "x.json")])
    assert refused.value.code == 2  # argparse's usage error
    assert not (tmp_path / "x.json").exists()


def test_a_stop_with_only_flat_parts_left_is_not_giving_up_and_the_report_names_what_was_left(
    tmp_path: Path,
) -> None:
    """An episode that ran the single-plate scene of ``test_episode`` stops with only flat parts
    in view: the campaign does not count it as giving up, and the report lists the referee's
    kinds of what was left beside it."""
    from affordgrasp.experiments import ONLY_FLAT_PARTS

    assert bench.ONLY_FLAT_PARTS == ONLY_FLAT_PARTS  # the copy the script matches on
    plate = tmp_path / "plate.stl"
    trimesh.creation.box([0.25, 0.12, 0.008]).export(plate)
    out = tmp_path / "episodes.json"
    task = bench.Task("clearance", 2, 1, (str(plate),))
    doc = bench.run_campaign([task], workers=1, out=out, meta={}, log=io.StringIO())
    (episode,) = doc["episodes"]
    assert episode["canceled"] == ONLY_FLAT_PARTS
    (s,) = bench.summarize(doc["episodes"]).values()
    assert s.gave_up == 0 and s.flat_left == {"plate": 1}
    assert "left as flat parts beyond the hand (the referee's kinds): plate 1" in (
        bench.format_report(doc)
    )
