"""``ipp3d train --ray-address`` with nothing listening fails within seconds."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from ipp3d.cli.main import main


@pytest.mark.ray
def test_train_with_an_unreachable_ray_address_fails_fast(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["train", "--out", str(tmp_path / "run"), "--total-steps", "3",
            "--ray-address", "127.0.0.1:1", "--set", "imitation.episodes=0",
            "--set", "episodes_per_update=1", "--set", "policy.embed_dim=16",
            "--set", "policy.n_heads=2", "--set", "policy.ff_dim=32",
            "--set", "mission.graph.k=4"]  # fmt: skip
    t0 = time.monotonic()
    assert main(args) == 2
    assert time.monotonic() - t0 < 60
    err = capsys.readouterr().err
    assert "cannot connect to Ray" in err
    assert "Traceback" not in err
