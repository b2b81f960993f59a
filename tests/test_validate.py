"""``ipp3d validate``: scores, selection rule, resumable log, seed guard, errors, world
family and planner options."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import pytest

from ipp3d.cli.main import main
from ipp3d.errors import ConfigError
from ipp3d.evaluation.runner import run_mission
from ipp3d.evaluation.validate import (
    LOG_DIR,
    MISSIONS_FILE,
    PROTOCOL_FILE,
    ScoreLog,
    Snapshot,
    SnapshotScores,
    ValidationProtocol,
    _tasks,
    candidates,
    check_seeds,
    every_nth,
    find_snapshots,
    select,
)
from ipp3d.mission.config import MissionConfig
from ipp3d.planners.base import make_planner
from ipp3d.policy.network import PolicyConfig
from ipp3d.training.ppo import PPOConfig, TrainConfig, train
from ipp3d.training.rollout import EpisodeConfig
from ipp3d.world import World, make_scenario, random_orchard

SHIPPED_RECORD = (
    Path(__file__).resolve().parents[1]
    / "src"
    / "ipp3d"
    / "models"
    / "dynamic-k20"
    / "validation.csv"
)
TINY_VALIDATION = ["--worlds", "2", "--confirm-worlds", "1", "--top", "1", "--budget", "1",
                   "--no-progress"]  # fmt: skip


def read_csv(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny training run with two snapshots (updates 1 and 2)."""
    mission = MissionConfig().to_dict()
    mission["graph"]["k"] = 4
    config = TrainConfig(
        seed=1,
        total_steps=1,
        episodes_per_update=1,
        workers=0,
        tensorboard=False,
        ppo=PPOConfig(epochs=1, minibatch=8),
        policy=PolicyConfig(embed_dim=16, n_heads=2, ff_dim=32),
        episode=EpisodeConfig(budget_low=0.4, budget_high=0.4, max_steps=8),
        mission=MissionConfig.from_dict(mission),
    )
    out = tmp_path_factory.mktemp("validate") / "run"
    first = train(config, out)
    train(config.replace(total_steps=first.env_steps + 1), out, resume=True)
    return out


def copy_run(run_dir: Path, tmp_path: Path) -> Path:
    target = tmp_path / "run"
    shutil.copytree(run_dir, target)
    return target


def test_validate_scores_every_snapshot_selects_and_resumes(
    run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = copy_run(run_dir, tmp_path)
    select_to = tmp_path / "shipped"
    assert main(["validate", str(run), *TINY_VALIDATION, "--workers", "2",
                 "--select-to", str(select_to)]) == 0  # fmt: skip
    out = capsys.readouterr().out
    summary = read_csv(run / "validation.csv")
    assert list(summary[0]) == ["update", "env_steps", "val_a_2000_2001", "val_b_2002_2002"]
    assert [r["update"] for r in summary] == ["1", "2"]  # the last checkpoint is update 2
    log = read_csv(run / LOG_DIR / MISSIONS_FILE)
    for row in summary:
        mine = [r for r in log if r["update"] == row["update"]]
        a = [float(r["discovered_pct"]) for r in mine if int(r["world_seed"]) < 2002]
        assert float(row["val_a_2000_2001"]) == pytest.approx(sum(a) / 2, abs=1e-3)

    # top 1 on A plus the last: the selected one has B scores and the best mean over A+B
    def mean_all(update: str) -> float:
        return sum(float(r["discovered_pct"]) for r in log if r["update"] == update) / 3

    with_b = [r["update"] for r in summary if r["val_b_2002_2002"]]
    best = max(with_b, key=lambda u: (mean_all(u), -int(u)))
    chosen = run / "snapshots" / f"update-{int(best):05d}.safetensors"
    assert f"selected: {chosen}" in out
    assert (select_to / "policy.safetensors").read_bytes() == chosen.read_bytes()
    # the run's record travels with the weights
    for name in ("config.yaml", "metrics.csv", "validation.md", "validation.csv"):
        assert (select_to / name).read_bytes() == (run / name).read_bytes(), name
    assert "**`snapshots/" in (run / "validation.md").read_text()

    # a mission scores exactly as `ipp3d benchmark` flies it: mission seed (world, trial)
    planner = make_planner("rl", {"checkpoint": str(chosen)})
    mission = run_mission(
        World(random_orchard(2001)), planner, MissionConfig(budget=1.0), (2001, 0)
    )
    row = next(r for r in log if r["update"] == best and r["world_seed"] == "2001")
    assert float(row["discovered_pct"]) == pytest.approx(mission.mission.discovered_pct, abs=1e-5)

    # a rerun scores nothing again; a partial or damaged line is rescored
    log_path = run / LOG_DIR / MISSIONS_FILE
    text = log_path.read_text()
    assert main(["validate", str(run), *TINY_VALIDATION, "--workers", "1"]) == 0
    assert log_path.read_text() == text
    lines = text.splitlines()
    damaged = lines[-1].split(",")
    damaged[6] = "x"  # discovered_pct
    log_path.write_text("\n".join([*lines[:-1], ",".join(damaged)]) + "\nabc,12")
    assert main(["validate", str(run), *TINY_VALIDATION, "--workers", "1"]) == 0
    assert sorted(log_path.read_text().splitlines()) == sorted(lines)
    assert read_csv(run / "validation.csv") == summary


def test_validation_worlds_never_touch_the_test_worlds(
    run_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    check_seeds(2000, 30)
    check_seeds(1_000_000, 50)
    for first, count in [(1000, 10), (990, 20), (1990, 20), (2020, 20), (0, 10), (999_990, 20)]:
        with pytest.raises(ConfigError, match="never the test worlds 1000–1024"):
            check_seeds(first, count)
    assert main(["validate", str(run_dir), "--seed0", "1000", "--no-progress"]) == 2
    assert "never the test worlds" in capsys.readouterr().err
    assert not (run_dir / LOG_DIR).exists()


def _scores(update: int, a: float, b: float | None) -> SnapshotScores:
    snap = Snapshot(Path(f"update-{update:05d}"), f"update-{update:05d}", update, 0, str(update))
    return SnapshotScores(snap, [a] * 10, None if b is None else [b] * 20)


def test_selection_rule_reproduces_the_shipped_choice() -> None:
    record = read_csv(SHIPPED_RECORD)
    assert list(record[0]) == ["update", "env_steps", "val_a_2000_2009", "val_b_2010_2029"]
    scores = [
        _scores(int(r["update"]), float(r["val_a_2000_2009"]),
                float(r["val_b_2010_2029"]) if r["val_b_2010_2029"] else None)
        for r in record
    ]  # fmt: skip
    pool = candidates(scores, 5)
    assert sorted(s.snapshot.update for s in pool) == [102, 349, 370, 414, 495, 578]
    assert all(s.b is not None for s in pool)
    chosen = select(pool)
    assert chosen.snapshot.update == 370  # the shipped weights
    assert chosen.mean_all == pytest.approx(58.25, abs=0.01)


def test_validate_errors_are_one_line(
    run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["validate", str(tmp_path / "none"), "--no-progress"]) == 2
    assert "no such run folder" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    assert main(["validate", str(tmp_path / "empty"), "--no-progress"]) == 2
    assert "no policy snapshots" in capsys.readouterr().err

    run = copy_run(run_dir, tmp_path)
    (run / "snapshots" / "update-00099.safetensors").write_bytes(b"\x08" + b"\x00" * 7 + b"{}")
    assert main(["validate", str(run), *TINY_VALIDATION, "--workers", "1"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("ipp3d validate: error: ")
    assert "update-00099" in err
    (run / "snapshots" / "update-00099.safetensors").unlink()

    (run / LOG_DIR).mkdir()
    (run / LOG_DIR / "protocol.json").write_text('{"scenario": "random", "budget": 2.0}')
    assert main(["validate", str(run), *TINY_VALIDATION, "--workers", "1"]) == 2
    assert "another protocol (budget, config differ)" in capsys.readouterr().err


# -- world family and planner options ----------------------------------------------------
ONE_WORLD = ["--worlds", "1", "--confirm-worlds", "0", "--budget", "1", "--workers", "1",
             "--no-progress"]  # fmt: skip


def test_a_default_protocol_keeps_the_fingerprint_of_earlier_logs(tmp_path: Path) -> None:
    # the protocol.json of every log written before --scenario/--planner-option existed
    earlier = {"scenario": "random", "budget": 10.0, "config": MissionConfig(budget=10.0).to_dict()}
    for protocol in (ValidationProtocol(), ValidationProtocol(scenario="random", options={})):
        assert protocol.fingerprint() == earlier
        assert json.dumps(protocol.fingerprint()) == json.dumps(earlier)  # same keys, order
    (tmp_path / PROTOCOL_FILE).write_text(json.dumps(earlier, indent=2) + "\n")
    ScoreLog(tmp_path, ValidationProtocol())  # resumes
    # options enter the fingerprint only when given, as the rl config holds them
    fp = ValidationProtocol(options={"view_bonus": 0.5, "budget_horizon": 125}).fingerprint()
    assert fp == {**earlier, "options": {"budget_horizon": 125.0, "view_bonus": 0.5}}
    assert ValidationProtocol(scenario="clustered").fingerprint()["scenario"] == "clustered"


def test_scenario_and_options_reach_every_mission(
    run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    protocol = ValidationProtocol(
        worlds=1, confirm_worlds=0, budget=1.0, scenario="clustered", options={"view_bonus": 0.5}
    )
    snapshots = find_snapshots(run_dir)
    tasks = _tasks(snapshots, protocol.set_a, protocol, ScoreLog(tmp_path / LOG_DIR, protocol))
    assert len(tasks) == len(snapshots)
    for snap, spec in tasks:
        assert (spec.planner, spec.scenario, spec.budget) == ("rl", "clustered", 1.0)
        assert spec.planner_options == {"view_bonus": 0.5, "checkpoint": str(snap.path.resolve())}

    run = copy_run(run_dir, tmp_path)
    argv = ["validate", str(run), *ONE_WORLD, "--scenario", "clustered",
            "--planner-option", "view_bonus=0.5"]  # fmt: skip
    assert main(argv) == 0
    capsys.readouterr()
    stored = json.loads((run / LOG_DIR / PROTOCOL_FILE).read_text())
    assert (stored["scenario"], stored["options"]) == ("clustered", {"view_bonus": 0.5})
    table = (run / "validation.md").read_text()
    assert "`clustered` worlds" in table
    assert "planner options `view_bonus=0.5`" in table
    # the logged score is that of the mission flown on the clustered world with the option
    row = read_csv(run / LOG_DIR / MISSIONS_FILE)[-1]
    options = {"checkpoint": str(run / row["snapshot"]), "view_bonus": 0.5}
    config = MissionConfig(budget=1.0)
    world = World(make_scenario("clustered", 2000, config.world_config("clustered")))
    mission = run_mission(world, make_planner("rl", options), config, (2000, 0))
    assert float(row["discovered_pct"]) == pytest.approx(mission.mission.discovered_pct, abs=1e-5)

    # a log of another family or other options is refused before any mission
    log = (run / LOG_DIR / MISSIONS_FILE).read_bytes()
    for args, differ in [
        ([], "options, scenario differ"),
        (["--scenario", "clustered"], "options differ"),
        (["--planner-option", "view_bonus=0.5"], "scenario differ"),
        (["--scenario", "clustered", "--planner-option", "view_bonus=0.25"], "options differ"),
    ]:
        assert main(["validate", str(run), *ONE_WORLD, *args]) == 2
        err = capsys.readouterr().err
        assert f"holds scores of another protocol ({differ})" in err, err
        assert "scored with scenario 'clustered', planner options view_bonus=0.5" in err
        assert len(err.strip().splitlines()) == 1
    assert (run / LOG_DIR / MISSIONS_FILE).read_bytes() == log


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--planner-option", "checkpoint=x"], "planner option 'checkpoint'"),
        (["--planner-option", "nope=1"], "rl.nope: unknown config key"),
        (["--planner-option", "view_bonus=-1"], "view_bonus must be a finite number >= 0"),
        (["--planner-option", "view_bonus"], "expected KEY=VALUE"),
        (["--scenario", "moon"], "invalid choice"),
    ],
)
def test_bad_scenario_or_planner_option_exits_2(
    args: list[str], message: str, run_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exc:
        raise SystemExit(main(["validate", str(run_dir), *ONE_WORLD, *args]))
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert message in err
    assert len(err.splitlines()) == 1
    assert not (run_dir / LOG_DIR).exists()


def test_every_nth_keeps_the_first_of_each_stride_and_the_last(tmp_path: Path) -> None:
    snaps = [Snapshot(tmp_path / f"u{i}", f"u{i}", i, i * 10, f"d{i}") for i in range(7)]
    assert [s.update for s in every_nth(snaps, 1)] == list(range(7))
    assert [s.update for s in every_nth(snaps, 3)] == [0, 3, 6]
    assert [s.update for s in every_nth(snaps, 4)] == [0, 4, 6]
    assert [s.update for s in every_nth(snaps[:1], 5)] == [0]
    # the picks stay put as more snapshots arrive
    assert [s.update for s in every_nth(snaps[:5], 3)] == [0, 3, 4]
    with pytest.raises(ConfigError, match="every"):
        every_nth(snaps, 0)


def test_validate_every_scores_a_subset(
    run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = copy_run(run_dir, tmp_path)
    assert main(["validate", str(run), *TINY_VALIDATION, "--workers", "1", "--every", "5"]) == 0
    capsys.readouterr()
    # two snapshots (updates 1, 2): the first and the last are both kept
    assert [r["update"] for r in read_csv(run / "validation.csv")] == ["1", "2"]
