"""examples/custom_planner.py: a planner defined outside the package registers, flies
missions with the view feature it asks for, and validates its options like the shipped ones."""

from __future__ import annotations

import importlib.util
import re
import sys
from collections.abc import Iterator
from pathlib import Path
from types import ModuleType

import pytest

from ipp3d.errors import ConfigError
from ipp3d.mission import MissionConfig
from ipp3d.planners import available_planners, make_planner
from ipp3d.planners.base import unregister

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "custom_planner.py"


@pytest.fixture
def example() -> Iterator[ModuleType]:
    """The example module, its planner unregistered again afterwards (no leak into the
    tests that list every planner)."""
    spec = importlib.util.spec_from_file_location("custom_planner_example", EXAMPLE)
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    try:
        spec.loader.exec_module(module)
        yield module
    finally:
        unregister("view-greedy")
        sys.modules.pop(spec.name, None)


def test_the_planner_registers_and_checks_its_options(example: ModuleType) -> None:
    assert "view-greedy" in available_planners()
    planner = make_planner("view-greedy", {"view_weight": 2.5})
    assert planner.config.view_weight == 2.5
    assert planner.mission_config(MissionConfig()).graph.view_feature
    with pytest.raises(ConfigError, match="view_weight must be >= 0"):
        make_planner("view-greedy", {"view_weight": -1})


def test_main_prints_a_row_per_world_and_the_paired_difference(
    example: ModuleType, capsys: pytest.CaptureFixture[str]
) -> None:
    assert example.main(["--worlds", "2", "--budget", "1.5"]) == 0
    out = capsys.readouterr().out
    rows = re.findall(r"^\| (\d+) \| ([\d.]+) \| ([\d.]+) \|$", out, flags=re.MULTILINE)
    assert [int(r[0]) for r in rows] == [2000, 2001]
    for _, ours, greedy in rows:
        assert 0.0 <= float(ours) <= 100.0
        assert 0.0 <= float(greedy) <= 100.0
    diff = sum(float(o) - float(g) for _, o, g in rows) / 2
    printed = re.search(r"view-greedy - greedy: ([+-][\d.]+) ± ([\d.]+) points", out)
    assert printed is not None
    assert float(printed.group(1)) == pytest.approx(diff, abs=0.011)  # rows are rounded
    # the same seeds give the same missions
    assert example.main(["--worlds", "2", "--budget", "1.5"]) == 0
    assert capsys.readouterr().out == out


def test_bad_arguments_are_one_line_errors(
    example: ModuleType, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exc:
        example.main(["--worlds", "31"])
    assert exc.value.code == 2
    assert "--worlds must be in 1..30" in capsys.readouterr().err
