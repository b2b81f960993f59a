"""Benchmark folders: bad rows on resume, one benchmark per folder, all-failed exit, Ray."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from ipp3d.cli.main import main
from ipp3d.errors import ConfigError, OutputError
from ipp3d.evaluation.folder import (
    LOCK_FILE,
    MISSION_COLUMNS,
    Protocol,
    curve_grid,
    folder_lock,
    read_missions,
)
from ipp3d.mission import mission
from ipp3d.planners.base import Planner, recorded_options, register, unregister
from ipp3d.ray_connect import connect_ray, split_host_port
from ipp3d.shipped import PAPER_POLICY, SHIPPED_POLICY

BUDGET = 0.6
RAY_FAIL_S = 20.0
"""A refused Ray address must be reported well within this (it used to hang for minutes)."""


def bench_argv(out: Path, *extra: str, planners: str = "random", trials: int = 2) -> list[str]:
    return [
        *("benchmark", "--planners", planners, "--worlds", "1", "--trials", str(trials)),
        *("--budget", str(BUDGET), "--workers", "1", "--no-progress", "--out", str(out)),
        *extra,
    ]


def read_rows(path: Path) -> list[dict[str, str]]:
    with path.open() as fh:
        return list(csv.DictReader(fh))


# -- rows that do not parse --------------------------------------------------------------
def _damage(csv_path: Path) -> None:
    """Cut the curve of row 1 by hand (newline kept) and garble row 2's world seed."""
    lines = csv_path.read_text().split("\n")
    first = lines[1].split(",")
    first[-1] = first[-1].rsplit(";", 3)[0]  # fewer curve values, still 13 fields
    lines[1] = ",".join(first)
    second = lines[2].split(",")
    second[1] = "10x1"
    lines[2] = ",".join(second)
    csv_path.write_text("\n".join(lines))


def test_unparsable_rows_are_dropped_with_a_warning_and_rerun(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "b"
    assert main(bench_argv(out)) == 0
    csv_path = out / "missions.csv"
    original = read_rows(csv_path)
    _damage(csv_path)
    capsys.readouterr()

    # ipp3d report skips the bad rows instead of crashing
    assert main(["report", str(out), "--out", str(tmp_path / "r")]) == 0
    err = capsys.readouterr().err
    assert "missions.csv: line 2 is not a valid mission row (curve is not" in err
    assert "line 3 is not a valid mission row (world_seed '10x1'" in err
    assert json.loads((tmp_path / "r" / "summary.json").read_text())["random"]["missions"] == 0

    # resuming drops them, says so, and runs both missions again
    assert main(bench_argv(out)) == 0
    err = capsys.readouterr().err
    assert "line 2 is not a valid mission row" in err
    assert "line 3 is not a valid mission row" in err
    assert "the mission runs again" in err
    rows = read_rows(csv_path)
    assert sorted((r["world_seed"], r["trial"]) for r in rows) == [("1000", "0"), ("1000", "1")]
    assert [r["discovered_pct"] for r in rows] == [r["discovered_pct"] for r in original]
    assert json.loads((out / "summary.json").read_text())["random"]["missions"] == 2
    # report and resume read the same rows again
    assert main(["report", str(out), "--out", str(tmp_path / "r")]) == 0
    assert "warning" not in capsys.readouterr().err
    assert json.loads((tmp_path / "r" / "summary.json").read_text())["random"]["missions"] == 2


def test_read_missions_keeps_first_rows_and_ignores_a_partial_tail(tmp_path: Path) -> None:
    points = len(curve_grid(BUDGET))
    good = dict.fromkeys(MISSION_COLUMNS, "1")
    good.update(planner="random", error="", curve=";".join(["2"] * points))
    failed = dict.fromkeys(MISSION_COLUMNS, "")
    failed.update(planner="random", world_seed="1000", trial="2", error="RuntimeError: x")
    path = tmp_path / "missions.csv"
    with path.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, MISSION_COLUMNS, lineterminator="\n")
        writer.writeheader()
        writer.writerows([good, good, failed, {**good, "steps": "many"}])
        fh.write("random,1000,3,12.5")  # a write cut by a kill
    found = read_missions(path, points)
    assert [r["trial"] for r in found.rows] == ["1", "2"]
    assert found.dropped == [(5, "steps 'many' is not an integer")]
    assert not found.clean
    assert len(found.lines) == 3  # header and the two usable rows


def test_read_missions_refuses_a_foreign_file(tmp_path: Path) -> None:
    path = tmp_path / "missions.csv"
    path.write_text("a,b\n1,2\n")
    with pytest.raises(ConfigError, match=r"not a missions\.csv"):
        read_missions(path, 3)


# -- one benchmark per folder ------------------------------------------------------------
def test_second_benchmark_in_the_same_folder_fails_fast(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "b"
    long_run = [
        *("benchmark", "--planners", "random", "--worlds", "50", "--trials", "20"),
        *("--budget", "10", "--workers", "1", "--no-progress", "--out", str(out)),
    ]
    first = subprocess.Popen(
        [sys.executable, "-m", "ipp3d.cli.main", *long_run],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.monotonic() + 60
        while not (out / "protocol.json").exists():  # written once the lock is held
            assert first.poll() is None, "the first benchmark exited early"
            assert time.monotonic() < deadline
            time.sleep(0.05)
        t0 = time.monotonic()
        assert main(long_run) == 2
        assert time.monotonic() - t0 < 10.0
        err = capsys.readouterr().err.strip()
        assert err == (
            f"ipp3d benchmark: error: another benchmark is running in {out}; "
            "wait for it or use another --out"
        )
    finally:
        os.kill(first.pid, signal.SIGKILL)
        first.wait()
    with folder_lock(out):  # the dead process's lock is gone
        assert (out / LOCK_FILE).exists()


def test_folder_lock_is_exclusive(tmp_path: Path) -> None:
    with folder_lock(tmp_path):
        second = folder_lock(tmp_path)
        with pytest.raises(OutputError, match="another benchmark"):
            second.__enter__()
    with folder_lock(tmp_path):  # released on exit
        pass


# -- nothing succeeded -------------------------------------------------------------------
class _AlwaysFailing(Planner):
    """Raises on its first decision."""

    name = "test-always-failing"

    def plan(self, mission: mission.Mission) -> int:
        raise RuntimeError("no decision today")


@pytest.fixture
def always_failing() -> Iterator[str]:
    register(_AlwaysFailing)
    yield _AlwaysFailing.name
    unregister(_AlwaysFailing.name)


def test_benchmark_exits_1_when_every_mission_failed(
    always_failing: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "b"
    assert main(bench_argv(out, planners=always_failing)) == 1
    err = capsys.readouterr().err
    assert "every mission failed (2 of 2; first: RuntimeError: no decision today)" in err
    assert len(read_rows(out / "missions.csv")) == 2
    # one planner that works is enough for success
    assert main(bench_argv(tmp_path / "c", planners=f"{always_failing},random")) == 0


# -- Ray addresses -----------------------------------------------------------------------
@pytest.mark.parametrize(
    ("address", "expected"),
    [
        ("auto", None),
        ("ray://auto", None),
        ("127.0.0.1:6379", ("127.0.0.1", 6379)),
        ("ray://head.example:10001", ("head.example", 10001)),
        ("[::1]:6379", ("::1", 6379)),
    ],
)
def test_split_host_port(address: str, expected: tuple[str, int] | None) -> None:
    assert split_host_port(address) == expected


@pytest.mark.parametrize("address", ["127.0.0.1", "host:port", "127.0.0.1:0", ":6379"])
def test_malformed_ray_address(address: str) -> None:
    with pytest.raises(ConfigError, match="expected HOST:PORT"):
        split_host_port(address)


@pytest.mark.ray
@pytest.mark.parametrize("address", ["127.0.0.1:1", "auto"])
def test_unreachable_ray_address_fails_in_seconds(
    address: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    ray = pytest.importorskip("ray")
    if ray.is_initialized():
        pytest.skip("Ray is already initialised in this process")
    if address == "auto" and os.environ.get("RAY_ADDRESS"):
        pytest.skip("RAY_ADDRESS names a cluster")
    out = tmp_path / "b"
    t0 = time.monotonic()
    assert main(bench_argv(out, "--ray-address", address)) == 2
    assert time.monotonic() - t0 < RAY_FAIL_S
    err = capsys.readouterr().err.strip()
    assert err.startswith(
        f"ipp3d benchmark: error: --ray-address {address}: cannot connect to Ray ("
    )
    assert len(err.splitlines()) == 1
    assert not out.exists()  # nothing written for a cluster that is not there
    t0 = time.monotonic()
    with pytest.raises(ConfigError, match="cannot connect to Ray"):
        connect_ray(address)
    assert time.monotonic() - t0 < RAY_FAIL_S


# -- folders recorded by an older version -------------------------------------------------
def test_a_folder_recorded_before_new_config_fields_still_resumes(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "bench"
    assert main(bench_argv(out, trials=1)) == 0
    proto_path = out / "protocol.json"
    proto = json.loads(proto_path.read_text())
    for field in ("kind", "global_positions", "global_neighbours"):  # added later
        del proto["config"]["graph"][field]
    proto_path.write_text(json.dumps(proto))
    assert main(bench_argv(out, trials=2)) == 0  # same protocol: resumes, one more trial
    assert len(read_rows(out / "missions.csv")) == 2
    proto["config"]["graph"]["from_the_future"] = 1
    proto_path.write_text(json.dumps(proto))
    capsys.readouterr()
    assert main(bench_argv(out, trials=2)) == 2
    err = capsys.readouterr().err
    assert "protocol.json: recorded mission config not readable" in err
    assert "from_the_future" in err


def test_rl_folders_record_the_model_and_read_older_ones_as_the_papers(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The default model of rl changed: a folder records the model rl loads, and an rl
    recorded without one (older folders) ran the paper-faithful policy."""
    plain = Protocol(("rl",), "random", 1, 1, BUDGET).fingerprint()["planners"]["rl"]
    assert plain == {"model": SHIPPED_POLICY}
    given = {"checkpoint": "runs/x/checkpoint"}
    with_file = Protocol(("rl",), "random", 1, 1, BUDGET, planner_options={"rl": given})
    assert with_file.fingerprint()["planners"]["rl"] == given  # a file names no model
    for name in ("catnipp-g", "catnipp-ts"):  # their default model never changed
        assert recorded_options(name, {}) == {}
        assert recorded_options(name, {}, stored=True) == {}

    out = tmp_path / "bench"
    pin = ("--planner-option", f"rl.model={PAPER_POLICY}")
    assert main(bench_argv(out, *pin, planners="rl", trials=1)) == 0
    proto_path = out / "protocol.json"
    proto = json.loads(proto_path.read_text())
    assert proto["planners"]["rl"] == {"model": PAPER_POLICY}
    proto["planners"]["rl"] = {}  # as an older version recorded it
    proto_path.write_text(json.dumps(proto))
    assert main(bench_argv(out, *pin, planners="rl", trials=2)) == 0  # the same setting
    assert len(read_rows(out / "missions.csv")) == 2
    capsys.readouterr()
    assert main(bench_argv(out, planners="rl", trials=2)) == 2  # today's default is not
    assert "rl options differ" in capsys.readouterr().err
