"""``ipp3d report``: merging benchmark folders of the same protocol, refusing the rest."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from ipp3d.cli.main import main
from ipp3d.errors import ConfigError
from ipp3d.evaluation.benchmark import run_benchmark
from ipp3d.evaluation.combine import combine
from ipp3d.evaluation.folder import Protocol
from ipp3d.mission import MissionConfig

BUDGET = 0.8


@pytest.fixture(scope="module")
def folders(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("combine")
    runs = {
        "a": Protocol(("random",), "random", worlds=2, trials=2, budget=BUDGET),
        "b": Protocol(("greedy",), "random", worlds=2, trials=1, budget=BUDGET),
        "other_budget": Protocol(("greedy",), "random", worlds=1, trials=1, budget=0.6),
    }
    for name, protocol in runs.items():
        run_benchmark(protocol, root / name, workers=1, progress=False)
    return {name: root / name for name in runs}


def _wide_greedy(out: Path) -> None:
    """A greedy benchmark with a non-default option, on folder ``b``'s worlds."""
    wide = Protocol(
        ("greedy",), "random", worlds=2, trials=1, budget=BUDGET,
        planner_options={"greedy": {"ucb_beta": 3.0}},
    )  # fmt: skip
    run_benchmark(wide, out, workers=1, progress=False)


def test_combined_report_has_every_planner(folders: dict[str, Path], tmp_path: Path) -> None:
    summary = combine([folders["a"], folders["b"]], tmp_path / "out")
    assert set(summary) == {"random", "greedy"}
    assert summary["random"]["missions"] == 4
    assert summary["random"]["trials_per_world"] == 2
    assert summary["greedy"]["missions"] == 2
    assert summary["greedy"]["trials_per_world"] == 1
    means = [s["discovered_pct_mean"] for s in summary.values()]
    assert means == sorted(means, reverse=True)  # best first
    # the per-folder numbers are unchanged by combining
    alone = json.loads((folders["a"] / "summary.json").read_text())["random"]
    assert summary["random"]["discovered_pct_mean"] == alone["discovered_pct_mean"]
    table = (tmp_path / "out" / "table.md").read_text()
    assert "| random | 2 × 2 |" in table
    assert "| greedy | 2 × 1 |" in table
    assert (tmp_path / "out" / "curves.png").read_bytes()[:4] == b"\x89PNG"
    curve_planners = {
        line.split(",")[0] for line in (tmp_path / "out" / "curves.csv").read_text().split()[1:]
    }
    assert curve_planners == {"random", "greedy"}


def test_different_protocols_are_refused(folders: dict[str, Path], tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"different protocols \(budget, config differ\)"):
        combine([folders["a"], folders["other_budget"]], tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_a_planner_in_two_folders_is_refused(folders: dict[str, Path], tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"planner 'random' is in both .* the same options"):
        combine([folders["a"], folders["a"]], tmp_path / "out")


def test_one_planner_with_other_options_is_one_row_per_setting(
    folders: dict[str, Path], tmp_path: Path
) -> None:
    _wide_greedy(tmp_path / "wide")
    summary = combine([folders["b"], tmp_path / "wide"], tmp_path / "out")
    assert set(summary) == {"greedy", "greedy (ucb_beta=3.0)"}
    assert summary["greedy (ucb_beta=3.0)"]["options"] == {"ucb_beta": 3.0}
    alone = json.loads((tmp_path / "wide" / "summary.json").read_text())["greedy"]
    combined = summary["greedy (ucb_beta=3.0)"]
    assert combined["discovered_pct_mean"] == alone["discovered_pct_mean"]
    table = (tmp_path / "out" / "table.md").read_text()
    assert "| greedy (ucb_beta=3.0) | 2 × 1 |" in table
    assert "| greedy | 2 × 1 |" in table


def test_bad_folders_are_clear_errors(
    folders: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["report", str(tmp_path), "--out", str(tmp_path / "out")]) == 2
    assert "not a benchmark folder" in capsys.readouterr().err
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "protocol.json").write_text("{not json")
    (broken / "missions.csv").write_text((folders["a"] / "missions.csv").read_text())
    assert main(["report", str(broken), "--out", str(tmp_path / "out")]) == 2
    assert "corrupt protocol file" in capsys.readouterr().err


def test_paired_comparison_matches_a_direct_computation(
    folders: dict[str, Path], tmp_path: Path
) -> None:
    combine([folders["a"], folders["b"]], tmp_path / "out", baseline="random")
    [paired] = json.loads((tmp_path / "out" / "paired.json").read_text())
    assert paired["planner"] == "greedy"
    assert paired["baseline"] == "random"
    rows = {}
    for name in ("a", "b"):
        for line in (folders[name] / "missions.csv").read_text().splitlines()[1:]:
            f = line.split(",")
            rows.setdefault((f[0], int(f[1])), []).append(float(f[3]))
    diffs = [
        sum(rows[("greedy", w)]) / len(rows[("greedy", w)])
        - sum(rows[("random", w)]) / len(rows[("random", w)])
        for w in sorted({w for _, w in rows})
    ]
    assert paired["worlds"] == 2
    assert paired["mean"] == pytest.approx(sum(diffs) / 2, abs=1e-4)
    assert paired["sem"] == pytest.approx(abs(diffs[0] - diffs[1]) / 2, abs=1e-4)
    assert paired["better"] + paired["equal"] + paired["worse"] == 2
    assert "| greedy | 2 |" in (tmp_path / "out" / "paired.md").read_text()


def test_unknown_baseline_is_refused(folders: dict[str, Path], tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"baseline 'oracle' is not a row.*'random'"):
        combine([folders["a"], folders["b"]], tmp_path / "out", baseline="oracle")
    assert not (tmp_path / "out").exists()


def test_paired_comparison_needs_common_worlds() -> None:
    from ipp3d.evaluation.paired import paired_difference

    rows = [
        {"planner": "a", "world_seed": "1", "discovered_pct": "10", "error": ""},
        {"planner": "b", "world_seed": "2", "discovered_pct": "20", "error": ""},
    ]
    with pytest.raises(ConfigError, match="share no world"):
        paired_difference(rows, "a", "b")


def test_report_cli_prints_the_paired_table(
    folders: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "cli"
    assert main(["report", str(folders["a"]), str(folders["b"]), "--out", str(out),
                 "--baseline", "random"]) == 0  # fmt: skip
    printed = capsys.readouterr().out
    assert "Paired against `random`" in printed
    assert (out / "paired.md").exists()


def test_baseline_may_be_given_as_the_table_shows_it(
    folders: dict[str, Path], tmp_path: Path
) -> None:
    _wide_greedy(tmp_path / "wide")
    combine([folders["a"], tmp_path / "wide"], tmp_path / "out", baseline="greedy (ucb_beta=3.0)")
    [paired] = json.loads((tmp_path / "out" / "paired.json").read_text())
    assert paired["planner"] == "random"
    assert paired["baseline"] == "greedy (ucb_beta=3.0)"


def _on_k5_graph(planner: str, out: Path) -> MissionConfig:
    """Benchmark ``planner`` on folder ``b``'s worlds with K = 5; the default config."""
    config = MissionConfig()
    small_k = config.replace(graph=dataclasses.replace(config.graph, k=5))
    other = Protocol((planner,), "random", worlds=2, trials=1, budget=BUDGET, config=small_k)
    run_benchmark(other, out, workers=1, progress=False)
    return config


def test_folders_on_other_graphs_are_one_row_per_graph(
    folders: dict[str, Path], tmp_path: Path
) -> None:
    """The graph is the planner's action space: folders differing only there combine."""
    config = _on_k5_graph("greedy", tmp_path / "k5")
    summary = combine(
        [folders["b"], tmp_path / "k5"],
        tmp_path / "out",
        baseline=f"greedy [graph.k={config.graph.k}]",
    )
    assert set(summary) == {f"greedy [graph.k={config.graph.k}]", "greedy [graph.k=5]"}
    table = (tmp_path / "out" / "table.md").read_text()
    assert "| greedy [graph.k=5] | 2 × 1 |" in table
    [paired] = json.loads((tmp_path / "out" / "paired.json").read_text())
    assert paired["planner"] == "greedy [graph.k=5]"
    assert paired["worlds"] == 2
    # anything else of the mission config still has to match
    noisy = config.replace(budget=BUDGET, arrival_shot=False)
    shot = Protocol(("greedy",), "random", worlds=2, trials=1, budget=BUDGET, config=noisy)
    run_benchmark(shot, tmp_path / "shot", workers=1, progress=False)
    with pytest.raises(ConfigError, match=r"config differ"):
        combine([folders["b"], tmp_path / "shot"], tmp_path / "out2")


def test_baseline_may_be_a_folder_of_one_planner(folders: dict[str, Path], tmp_path: Path) -> None:
    combine([folders["a"], folders["b"]], tmp_path / "out", baseline=str(folders["b"]))
    [paired] = json.loads((tmp_path / "out" / "paired.json").read_text())
    assert paired["baseline"] == "greedy"
    assert paired["planner"] == "random"


def test_baseline_may_be_a_planner_name_with_one_row(
    folders: dict[str, Path], tmp_path: Path
) -> None:
    """Rows tagged with their graph are still found by the planner's name when unique."""
    config = _on_k5_graph("random", tmp_path / "k5")
    combine([folders["b"], tmp_path / "k5"], tmp_path / "out", baseline="greedy")
    [paired] = json.loads((tmp_path / "out" / "paired.json").read_text())
    assert paired["baseline"] == f"greedy [graph.k={config.graph.k}]"
    assert paired["planner"] == "random [graph.k=5]"
