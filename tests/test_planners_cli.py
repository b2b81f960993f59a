"""``ipp3d planners``: every registered planner and option is listed and documented."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from ipp3d.cli.main import main
from ipp3d.cli.planners_cmd import planner_options
from ipp3d.config import field_docs
from ipp3d.planners import available_planners, planner_class

DOC = Path(__file__).parents[1] / "docs" / "planners.md"


@pytest.mark.parametrize("name", available_planners())
def test_every_option_has_a_doc(name: str) -> None:
    cfg_cls = planner_class(name).config_class
    docs = field_docs(cfg_cls)
    assert list(docs) == [f.name for f in dataclasses.fields(cfg_cls)]
    undocumented = [k for k, v in docs.items() if not v]
    assert not undocumented, f"{name}: undocumented options {undocumented}"


def test_listing_names_every_planner_and_option(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["planners"]) == 0
    text = capsys.readouterr().out
    for name in available_planners():
        assert f"\n{name}: " in f"\n{text}"
        for field, *_ in planner_options(name):
            assert f"{name}.{field} (" in text


def test_inherited_option_docs_come_from_the_base_class() -> None:
    options = {field: doc for field, _, _, doc in planner_options("mcts")}
    assert options["max_iterations"].startswith("Search iterations per decision")
    assert options["step_time"].startswith("Seconds of search per decision")


def test_unknown_planner_is_a_clear_error(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["planners", "nope"]) == 2
    assert "unknown planner 'nope' (available: " in capsys.readouterr().err


def test_docs_page_is_up_to_date(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["planners", "--markdown"]) == 0
    assert DOC.read_text() == capsys.readouterr().out, (
        "docs/planners.md is stale: run `ipp3d planners --markdown > docs/planners.md`"
    )
