"""The Gymnasium env refuses a bad ``scenario_file`` with the scenario's one-line error."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import pytest

import ipp3d.mission.gym_env  # noqa: F401  (registers the env)
from ipp3d.errors import ScenarioError


def test_non_utf8_scenario_file(tmp_path: Path) -> None:
    bad = tmp_path / "bad.json"
    bad.write_bytes(b'{"resolution": 50, "name": "\xff\xfe"}')
    with pytest.raises(ScenarioError, match="not UTF-8"):
        gym.make("ipp3d/DynamicGraphIPP-v0", scenario_file=str(bad))


def test_huge_integer_in_scenario_file(tmp_path: Path) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text('{"resolution": 50, "expected_targets": 1' + "0" * 400 + "}")
    with pytest.raises(ScenarioError):
        gym.make("ipp3d/DynamicGraphIPP-v0", scenario_file=str(bad))
