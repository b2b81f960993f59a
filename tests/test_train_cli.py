"""``ipp3d train`` end to end with a tiny budget: outputs, resume, errors."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from ipp3d.cli.main import main
from training_configs import TINY_TRAIN_ARGS

TINY = TINY_TRAIN_ARGS


def rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


def test_train_writes_run_and_resumes(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    assert main(["train", "--out", str(out), "--total-steps", "3", *TINY]) == 0
    assert (out / "checkpoint" / "policy.safetensors").is_file()
    assert (out / "checkpoint" / "trainer.pt").is_file()
    assert (out / "config.yaml").is_file()
    assert list((out / "tb").iterdir()), "no TensorBoard event file"
    first = rows(out / "metrics.csv")
    assert len(first) >= 1
    assert {"policy_loss", "approx_kl", "explained_variance", "lr"} <= set(first[0])

    steps = int(first[-1]["env_steps"])
    again = ["train", "--out", str(out), "--total-steps", str(steps + 1), *TINY]
    assert main(again) == 2, "an existing run needs --resume"
    assert "--resume" in capsys.readouterr().err
    assert main([*again, "--resume"]) == 0
    resumed = rows(out / "metrics.csv")
    assert len(resumed) == len(first) + 1
    assert int(resumed[-1]["update"]) == int(first[-1]["update"]) + 1


def test_resume_with_another_network_is_a_clear_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    assert main(["train", "--out", str(out), "--total-steps", "1", *TINY]) == 0
    again = ["train", "--out", str(out), "--total-steps", "50", "--resume", *TINY,
             "--set", "policy.embed_dim=32"]  # fmt: skip
    assert main(again) == 2  # the run's own config.yaml says 16
    err = capsys.readouterr().err
    assert "policy.embed_dim=16 in the run, 32 requested" in err
    # without config.yaml (--config then required) the checkpoint itself is checked
    (out / "config.yaml").unlink()
    assert main(again) == 2
    assert "config.yaml is missing; pass --config" in capsys.readouterr().err
    config = tmp_path / "other.yaml"
    config.write_text("policy: {embed_dim: 32, n_heads: 2, ff_dim: 32}\n")
    assert main([*again, "--config", str(config)]) == 2
    err = capsys.readouterr().err
    assert "does not match the configured network" in err
    assert "embed_dim=16 in the checkpoint, 32 configured" in err


def test_resume_without_checkpoint_is_an_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["train", "--out", str(tmp_path / "none"), "--resume", *TINY]) == 2
    assert "no checkpoint" in capsys.readouterr().err
