"""``ipp3d mission`` / ``ipp3d world`` end to end: outputs, reproducibility, error paths."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from ipp3d.cli.main import main
from ipp3d.evaluation.runner import TRAJECTORY_COLUMNS
from ipp3d.shipped import PAPER_POLICY, SHIPPED_POLICY

SUMMARY_KEYS = {
    "planner", "scenario", "seed", "budget", "budget_used", "targets_total", "targets_found",
    "discovered_pct", "steps", "collisions", "replan_ms_mean", "replan_ms_median",
}  # fmt: skip
TIMING_KEYS = {"replan_ms_mean", "replan_ms_median", "wall_s"}


def run_cli(argv: list[str]) -> int:
    with pytest.raises(SystemExit) as exc:
        raise SystemExit(main(argv))
    return int(exc.value.code or 0)


def test_mission_writes_outputs(tmp_path: Path) -> None:
    out = tmp_path / "out"
    code = run_cli(["mission", "--planner", "greedy", "--seed", "1", "--budget", "2",
                    "--out", str(out), "--gif"])  # fmt: skip
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary) >= SUMMARY_KEYS
    assert summary["planner"] == "greedy"
    assert summary["budget_used"] <= 2.0
    assert summary["collisions"] == 0
    with (out / "trajectory.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert tuple(rows[0]) == TRAJECTORY_COLUMNS
    assert rows[0]["step"] == "0"
    assert len(rows) == summary["steps"] + 1
    assert int(rows[-1]["targets_found"]) == summary["targets_found"]
    for name in ("mission.png", "mission.gif", "scenario.json", "config.yaml"):
        assert (out / name).stat().st_size > 0
    assert not [p for p in out.iterdir() if p.name.endswith(".tmp")]


def test_same_seed_same_summary(tmp_path: Path) -> None:
    summaries = []
    for name in ("a", "b"):
        out = tmp_path / name
        assert run_cli(["mission", "--planner", "random", "--seed", "7", "--budget", "1.5",
                        "--out", str(out)]) == 0  # fmt: skip
        s = json.loads((out / "summary.json").read_text())
        summaries.append({k: v for k, v in s.items() if k not in TIMING_KEYS})
    assert summaries[0] == summaries[1]


def test_scenario_file_round_trip_via_world_command(tmp_path: Path) -> None:
    world = tmp_path / "w.yaml"
    assert run_cli(["world", "--scenario", "grid", "--seed", "2", "--out", str(world)]) == 0
    out = tmp_path / "out"
    assert run_cli(["mission", "--scenario-file", str(world), "--budget", "1",
                    "--out", str(out)]) == 0  # fmt: skip
    assert json.loads((out / "summary.json").read_text())["scenario"] == f"file:{world}"


def test_waypoints_planner_counts_collisions(tmp_path: Path) -> None:
    scenario = {
        "resolution": 50, "expected_targets": 10, "start": [0.1, 0.5, 0.3, 0.0],
        "obstacles": [{"min": [0.4, 0.0, 0.0], "max": [0.44, 1.0, 1.0]}],
        "targets": [[0.39, 0.5, 0.3]],
    }  # fmt: skip
    sfile = tmp_path / "wall.json"
    sfile.write_text(json.dumps(scenario))
    path = tmp_path / "path.csv"
    path.write_text("x,y,z,yaw\n0.3,0.5,0.3,0\n0.8,0.5,0.3,0\n")
    out = tmp_path / "out"
    assert run_cli(["mission", "--planner", "waypoints", "--scenario-file", str(sfile),
                    "--path", str(path), "--out", str(out)]) == 0  # fmt: skip
    s = json.loads((out / "summary.json").read_text())
    assert s["collisions"] == 1
    assert s["targets_found"] == 1
    assert s["steps"] == 2


def _write(tmp_path: Path, name: str, text: str) -> str:
    p = tmp_path / name
    p.write_text(text)
    return str(p)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--budget", "0"], "must be a finite number > 0"),
        (["--budget", "abc"], "expected a number"),
        (["--seed", "-3"], "must be >= 0"),
        (["--planner", "nope"], "unknown planner 'nope'"),
        (["--scenario", "moon"], "invalid choice"),
        (["--planner", "waypoints"], "needs a path file"),
        (["--path", "x.csv"], "only used by --planner waypoints"),
        (["--set", "graph.k=0"], "k must be >= 1"),
        (["--set", "sensor.max_range=far"], "sensor.max_range: expected a number"),
        (["--set", "nonsense=1"], "unknown config key"),
        (["--planner-option", "ucb_beta=-2"], "ucb_beta must be >= 0"),
        (["--scenario-file", "@missing.json"], "cannot read scenario file"),
        (["--scenario-file", "@bad.json"], "not valid JSON"),
        (["--scenario-file", "@inside.json"], "inside an obstacle"),
        (["--scenario-file", "@notree.json"], "trees[0]: missing key 'height'"),
        (["--planner", "waypoints", "--path", "@badpath.csv"], "header x,y,z,yaw"),
        (["--planner", "waypoints", "--path", "@outside.json"], "outside [0, 1]^3"),
        (["--config", "@bad.yaml"], "not valid YAML"),
    ],
)
def test_mission_errors_exit_2_one_line_nothing_written(
    argv: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    files = {
        "missing.json": None,
        "bad.json": '{"resolution": 50,',
        "inside.json": json.dumps({"resolution": 50, "expected_targets": 1,
                                   "start": [0.3, 0.3, 0.1, 0.0],
                                   "obstacles": [{"min": [0.2, 0.2, 0.0],
                                                  "max": [0.4, 0.4, 0.5]}]}),
        "notree.json": json.dumps({"resolution": 50, "expected_targets": 1,
                                   "start": [0, 0, 0, 0], "trees": [{"center": [0.5, 0.5],
                                                                     "width": 0.06}]}),
        "badpath.csv": "a,b\n1,2\n",
        "outside.json": "[[0.5, 0.5, 1.5, 0.0]]",
        "bad.yaml": "budget: [1,\n",
    }  # fmt: skip
    resolved = []
    for a in argv:
        if a.startswith("@"):
            name = a[1:]
            text = files[name]
            resolved.append(
                _write(tmp_path, name, text) if text is not None else str(tmp_path / name)
            )
        else:
            resolved.append(a)
    out = tmp_path / "out"
    code = run_cli(["mission", *resolved, "--out", str(out)])
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert message in err
    assert len(err.splitlines()) == 1
    assert not out.exists()


@pytest.mark.parametrize(
    ("extra", "model"),
    [([], SHIPPED_POLICY), (["--planner-option", f"model={PAPER_POLICY}"], PAPER_POLICY)],
)
def test_an_rl_mission_records_the_policy_it_flew(
    tmp_path: Path, extra: list[str], model: str
) -> None:
    out = tmp_path / "out"
    code = run_cli(["mission", "--planner", "rl", "--seed", "0", "--budget", "1",
                    "--out", str(out), *extra])  # fmt: skip
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["planner_options"] == {"model": model}
    assert summary["collisions"] == 0
    assert summary["targets_found"] > 0
