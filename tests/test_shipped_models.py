"""Every shipped model folder is complete: a model card, and weights or an ensemble that load."""

from __future__ import annotations

from pathlib import Path

import pytest

from ipp3d.planners import make_planner
from ipp3d.planners.rl import RLPlanner
from ipp3d.policy.checkpoint import load_policy
from ipp3d.policy.ppo import TrainConfig
from ipp3d.shipped import (
    SHIPPED_POLICY,
    ensemble_members,
    shipped_ensembles,
    shipped_models,
    shipped_policy_path,
)


@pytest.mark.parametrize("name", shipped_models())
def test_a_shipped_policy_has_its_card_config_and_loadable_weights(name: str) -> None:
    folder = shipped_policy_path(name).parent
    assert (folder / "README.md").read_text(encoding="utf-8").startswith("# Model card")
    config = TrainConfig.from_yaml(folder / "config.yaml")
    policy = load_policy(shipped_policy_path(name))
    # the weights were trained with the network the training config names
    assert policy.config.view_feature == config.policy.view_feature


@pytest.mark.parametrize("name", shipped_ensembles())
def test_a_shipped_ensemble_has_its_card_and_flies_its_members(name: str) -> None:
    folder = Path(shipped_policy_path(name)).parent
    assert (folder / "README.md").read_text(encoding="utf-8").startswith("# Model card")
    members = ensemble_members(name)
    planner = make_planner("rl", {"model": name})
    assert isinstance(planner, RLPlanner)
    assert len(planner.members) == len(members)


def test_the_default_model_is_shipped() -> None:
    assert SHIPPED_POLICY in shipped_models() + shipped_ensembles()
