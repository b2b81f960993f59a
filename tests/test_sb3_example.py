"""examples/sb3_maskable_ppo.py: sb3-contrib's MaskablePPO trains on the Gymnasium env.

Skipped where the optional ``sb3`` extra (``pip install -e '.[sb3]'``) is not installed.
"""

from __future__ import annotations

import importlib.util
import re
import sys
from pathlib import Path
from types import ModuleType

import pytest

pytest.importorskip("sb3_contrib", reason="sb3-contrib not installed: pip install -e '.[sb3]'")

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "sb3_maskable_ppo.py"
TIMESTEPS = 256


def _example() -> ModuleType:
    spec = importlib.util.spec_from_file_location("sb3_maskable_ppo", EXAMPLE)
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def test_trains_evaluates_and_prints_a_table(tmp_path: Path, capsys) -> None:
    example = _example()
    model_path = tmp_path / "ppo.zip"
    argv = ["--total-timesteps", str(TIMESTEPS), "--eval-worlds", "2", "--eval-budget", "1.5"]
    assert example.main([*argv, "--save", str(model_path)]) == 0
    out = capsys.readouterr().out
    assert re.search(rf"steps\s+{TIMESTEPS}/{TIMESTEPS}", out)  # one progress line a rollout
    assert "| world | MaskablePPO % discovered | random % discovered |" in out
    rows = re.findall(r"^\| (\d+) \| ([\d.]+) \| ([\d.]+) \|$", out, flags=re.MULTILINE)
    assert [r[0] for r in rows] == ["1000", "1001"]
    assert all(0.0 <= float(v) <= 100.0 for r in rows for v in r[1:])
    assert "| mean |" in out
    # the saved model loads and acts on the env with its mask
    import gymnasium as gym
    from sb3_contrib import MaskablePPO

    model = MaskablePPO.load(model_path, device="cpu")
    env = gym.make(example.ENV_ID, scenario="random", world_seed=1000, budget_range=(1.0, 1.0))
    obs, _ = env.reset(seed=0)
    mask = env.unwrapped.action_masks()
    action, _ = model.predict(obs, action_masks=mask, deterministic=True)
    assert mask[int(action)]


def test_same_seed_same_table(capsys) -> None:
    example = _example()
    argv = ["--total-timesteps", "64", "--n-steps", "64", "--eval-worlds", "1"]
    argv += ["--eval-budget", "1"]
    tables = []
    for _ in range(2):
        assert example.main(argv) == 0
        out = capsys.readouterr().out
        tables.append(out[out.index("| world |") :])
    assert tables[0] == tables[1]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--total-timesteps", "0"], "--total-timesteps must be >= 1"),
        (["--n-steps", "100", "--batch-size", "64"], "multiple of --batch-size"),
        (["--eval-seed0", "5"], "test worlds are seeds 1000-1024"),
        (["--eval-worlds", "30"], "test worlds are seeds 1000-1024"),
        (["--eval-budget", "0"], "--eval-budget must be > 0"),
    ],
)
def test_bad_arguments_are_one_line_errors(args: list[str], message: str, capsys) -> None:
    assert _example().main(args) == 2
    err = capsys.readouterr().err
    assert message in err
    assert err.count("\n") == 1
