"""benchmarks/compute_sweep.py end to end on one world: its folders, labels and figure."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

from ipp3d.shipped import PAPER_POLICY, SHIPPED_POLICY

SCRIPT = Path(__file__).parents[1] / "benchmarks" / "compute_sweep.py"


def test_the_sweep_labels_each_learned_point_with_its_recorded_model(tmp_path: Path) -> None:
    out = tmp_path / "sweep"
    argv = [sys.executable, str(SCRIPT), "--out", str(out), "--worlds", "1", "--trials", "1",
            "--step-times", "0.01", "--planners", "rig-tree", "--no-progress"]  # fmt: skip
    subprocess.run(argv, check=True, capture_output=True, timeout=600)
    with (out / "sweep.csv").open() as fh:
        rows = {r["planner"]: r for r in csv.DictReader(fh)}
    assert set(rows) == {
        f"rl (model={PAPER_POLICY})",
        f"rl (model={SHIPPED_POLICY})",
        "greedy",
        "rig-tree",
    }
    assert rows["rig-tree"]["step_time"] == "0.01"
    assert rows["greedy"]["step_time"] == ""
    assert all(int(r["missions"]) == 1 for r in rows.values())
    assert (out / "sweep.png").stat().st_size > 0
    assert (out / "learned-default" / "protocol.json").is_file()
