"""Strict config loading, dotted overrides and the YAML round trip; hostile config and
path-file input: non-finite floats, huge sizes, bad bytes, bad YAML."""

from __future__ import annotations

import dataclasses
import importlib
import json
import math
import pkgutil
import typing

import pytest
import yaml

import ipp3d
from ipp3d.belief.gp import MAX_INITIAL_CAPACITY, GPConfig, IncrementalGP
from ipp3d.config import ALLOW_INF, Config, parse_yaml
from ipp3d.errors import ConfigError, PathFileError
from ipp3d.graph import GraphConfig
from ipp3d.graph.dynamic_graph import MAX_NODES, MAX_SAMPLE_BATCH
from ipp3d.mission import MissionConfig
from ipp3d.mission.reward import MAX_WORKSPACE_ACTIONS, MAX_WORKSPACE_GRID, RewardConfig
from ipp3d.planners.base import SearchConfig
from ipp3d.planners.waypoints import load_waypoints
from ipp3d.sensing import SensorConfig


@pytest.mark.parametrize(
    ("data", "field"),
    [
        ({"sensor": {"max_range": "far"}}, "sensor.max_range"),
        ({"sensor": {"occlusion": "yes"}}, "sensor.occlusion"),
        ({"sensor": {"rays_per_axis": 4.5}}, "sensor.rays_per_axis"),
        ({"sensor": 0.3}, "sensor"),
        ({"budget": "ten"}, "budget"),
        ({"budget": None}, "budget"),
        ({"budget": True}, "budget"),
        ({"max_steps": "many"}, "max_steps"),
        ({"initial_scan": 1}, "initial_scan"),
        ({"graph": {"yaws": 0.5}}, "graph.yaws"),
        ({"graph": {"yaws": [0.0, "east"]}}, "graph.yaws[1]"),
        ({"graph": {"k": "twenty"}}, "graph.k"),
        ({"gp": {"nu": [0.5]}}, "gp.nu"),
        ({"orchard": {"height_range": [0.2]}}, "orchard.height_range"),
        ({"orchard": {"targets_range": [200, "250"]}}, "orchard.targets_range[1]"),
        ({"reward": {"trace_set": "everywhere"}}, "reward.trace_set"),
        ({"reward": {"alpha": [1.0]}}, "reward.alpha"),
    ],
)
def test_wrong_type_names_field(data, field):
    with pytest.raises(ConfigError) as info:
        MissionConfig.from_dict(data)
    assert str(info.value).startswith(f"{field}:"), str(info.value)


@pytest.mark.parametrize(
    ("data", "field"),
    [
        ({"bugdet": 3.0}, "bugdet"),
        ({"sensor": {"range": 0.3}}, "sensor.range"),
        ({"graph": {"kk": 3}}, "graph.kk"),
        ({"reward": {"gamma": 1.0}}, "reward.gamma"),
    ],
)
def test_unknown_key_names_field(data, field):
    with pytest.raises(ConfigError, match="unknown config key") as info:
        MissionConfig.from_dict(data)
    assert str(info.value).startswith(f"{field}:")


@pytest.mark.parametrize(
    ("data", "prefix", "field"),
    [
        ({"sensor": {"max_range": -1.0}}, "sensor.", "max_range"),
        ({"graph": {"radius_min": 0.5}}, "graph.", "radius_min"),
        ({"graph": {"yaws": [0.0, 0.0]}}, "graph.", "yaws"),
        ({"gp": {"nu": 1.0}}, "gp.", "nu"),
        ({"budget": 0.0}, "", "budget"),
        ({"obs_interval": -0.2}, "", "obs_interval"),
    ],
)
def test_range_validation_through_from_dict(data, prefix, field):
    with pytest.raises(ConfigError) as info:
        MissionConfig.from_dict(data)
    message = str(info.value)
    assert message.startswith(prefix), message
    assert field in message, message


def test_from_dict_top_level_must_be_mapping():
    with pytest.raises(ConfigError, match="mapping"):
        MissionConfig.from_dict([("budget", 3.0)])


def test_numbers_are_coerced_losslessly():
    cfg = MissionConfig.from_dict(
        {"budget": 8, "max_steps": 12.0, "graph": {"yaws": [0, 1, 2]}, "sensor": {}}
    )
    assert cfg.budget == 8.0
    assert isinstance(cfg.budget, float)
    assert cfg.max_steps == 12
    assert isinstance(cfg.max_steps, int)
    assert cfg.graph.yaws == (0.0, 1.0, 2.0)
    assert cfg.sensor == SensorConfig()


def test_defaults_follow_the_spec():
    cfg = MissionConfig()
    assert cfg.sensor.max_range == 0.24
    assert cfg.sensor.fov_h_deg == cfg.sensor.fov_v_deg == 90.0
    assert cfg.sensor.occlusion is True
    assert cfg.graph.k == 20
    assert (cfg.graph.radius_min, cfg.graph.radius_max) == (0.1, 0.3)
    assert cfg.graph.yaw_cost == 0.05
    assert cfg.graph.yaws == pytest.approx((0, math.pi / 2, math.pi, 3 * math.pi / 2))
    assert cfg.obs_interval == 0.2
    assert cfg.gp.nu == 0.5
    assert (cfg.reward.alpha, cfg.reward.delta) == (1.0, 0.01)


def test_with_overrides():
    base = MissionConfig()
    cfg = base.with_overrides(["sensor.max_range=0.3"])
    assert cfg.sensor.max_range == 0.3
    assert base.sensor.max_range == 0.24  # the original is unchanged
    assert cfg.replace(sensor=base.sensor) == base  # nothing else changed

    cfg = base.with_overrides(
        [
            "budget=7",
            "sensor.occlusion=false",
            "graph.yaws=[0, 1.5707963, 3.14159265]",
            "reward.trace_set=workspace",
            "gp.nu=1.5",
        ]
    )
    assert cfg.budget == 7.0
    assert cfg.sensor.occlusion is False
    assert cfg.graph.yaws == (0.0, 1.5707963, 3.14159265)
    assert cfg.graph.n_nodes == 21 * 3
    assert cfg.reward.trace_set == "workspace"
    assert cfg.gp.nu == 1.5
    # later overrides win
    assert base.with_overrides(["budget=3", "budget=4"]).budget == 4.0
    assert base.with_overrides([]) == base


@pytest.mark.parametrize(
    ("override", "needle"),
    [
        ("sensor.max_range", "key.sub=value"),
        ("=3", "key.sub=value"),
        ("sensor.max_rang=0.3", "unknown config key"),
        ("sensors.max_range=0.3", "not a config section"),
        ("budget.value=3", "not a config section"),
        ("sensor.max_range=far", "sensor.max_range"),
        ("sensor.max_range=-1", "max_range"),
        ("graph.k=0", "k must"),
        ("graph.yaws=[0, 0]", "distinct"),
        ("reward.trace_set=all", "reward.trace_set"),
        ("sensor=0.3", "sensor"),
    ],
)
def test_bad_overrides(override, needle):
    with pytest.raises(ConfigError, match=needle):
        MissionConfig().with_overrides([override])


def test_yaml_round_trip(tmp_path):
    cfg = MissionConfig().with_overrides(
        [
            "budget=8.5",
            "sensor.max_range=0.3",
            "sensor.occlusion=false",
            "graph.yaws=[0.0, 0.785398, 1.570796]",
            "graph.k=12",
            "orchard.targets_range=[10, 20]",
            "reward.trace_set=workspace",
            "gp.noise_var=0.001",
        ]
    )
    path = tmp_path / "mission.yaml"
    path.write_text(yaml.safe_dump(cfg.to_dict()))
    loaded = MissionConfig.from_yaml(path)
    assert loaded == cfg
    assert loaded != MissionConfig()
    assert loaded.to_dict() == cfg.to_dict()
    assert isinstance(loaded.graph.yaws, tuple)
    # to_dict is plain data
    text = yaml.safe_dump(MissionConfig().to_dict())
    assert MissionConfig.from_dict(yaml.safe_load(text)) == MissionConfig()


def test_partial_yaml_uses_defaults(tmp_path):
    path = tmp_path / "partial.yaml"
    path.write_text("graph:\n  k: 5\nsensor:\n  max_range: 0.2\n")
    cfg = MissionConfig.from_yaml(path)
    assert cfg.graph.k == 5
    assert cfg.sensor.max_range == 0.2
    assert cfg.graph.radius_max == 0.3
    empty = tmp_path / "empty.yaml"
    empty.write_text("")
    assert MissionConfig.from_yaml(empty) == MissionConfig()


def test_bad_yaml_files(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        MissionConfig.from_yaml(tmp_path / "missing.yaml")
    broken = tmp_path / "broken.yaml"
    broken.write_text("graph: [k: 5\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        MissionConfig.from_yaml(broken)
    typo = tmp_path / "typo.yaml"
    typo.write_text("graph:\n  kay: 5\n")
    with pytest.raises(ConfigError, match=r"graph\.kay"):
        MissionConfig.from_yaml(typo)
    listy = tmp_path / "list.yaml"
    listy.write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="mapping"):
        MissionConfig.from_yaml(listy)


def test_replace_validates():
    cfg = GraphConfig().replace(k=7)
    assert cfg.k == 7
    with pytest.raises(ConfigError, match="k must"):
        GraphConfig().replace(k=0)
    with pytest.raises(ConfigError, match="unknown"):
        GraphConfig().replace(kk=3)


def test_configs_are_frozen():
    cfg = MissionConfig()
    with pytest.raises(AttributeError):
        cfg.budget = 3.0  # type: ignore[misc]


def test_config_file_names_are_unique_across_the_product_and_the_experiments():
    from collections import Counter
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    files = [*(root / "configs").rglob("*.yaml"), *(root / "experiments/configs").rglob("*.yaml")]
    assert len(files) > 20
    counts = Counter(p.stem for p in files)
    assert [name for name, n in counts.items() if n > 1] == []
    # a model's recipe carries the model's name: the 150k K = 20 ablation is dynamic-k20-150k
    assert (root / "experiments/configs/ablation/dynamic-k20-150k.yaml").is_file()
    for name in ("dynamic-k20-view-prior-finetune", "dynamic-k20-view-prior"):
        assert (root / "configs" / f"{name}.yaml").is_file()  # the default's recipes on top


# == hostile config and path-file input ====================================================

NON_FINITE = (math.inf, -math.inf, math.nan)
HUGE_INT = 10**400
"""An integer far beyond the float range (``1`` followed by 400 zeros)."""


def _all_config_classes() -> list[type[Config]]:
    """Every Config subclass the package defines (all its modules imported first)."""
    for module in pkgutil.walk_packages(ipp3d.__path__, "ipp3d."):
        importlib.import_module(module.name)
    found: set[type[Config]] = set()
    todo = [Config]
    while todo:
        for sub in todo.pop().__subclasses__():
            if sub not in found:
                found.add(sub)
                todo.append(sub)
    return sorted(
        (c for c in found if c.__module__.startswith("ipp3d.")),
        key=lambda c: (c.__module__, c.__qualname__),
    )


def _holds_float(tp: typing.Any) -> bool:
    """Whether the annotation ``tp`` is float or contains float (unions, tuples)."""
    return tp is float or any(_holds_float(arg) for arg in typing.get_args(tp))


def _float_fields() -> list[tuple[type[Config], str]]:
    out = []
    for cls in _all_config_classes():
        hints = typing.get_type_hints(cls)
        out += [(cls, f.name) for f in dataclasses.fields(cls) if _holds_float(hints[f.name])]
    return out


FLOAT_FIELDS = _float_fields()


def _with_value(cls: type[Config], name: str, value: float) -> typing.Any:
    """The field's value with ``value`` put in (as the first element of a tuple field)."""
    if typing.get_origin(typing.get_type_hints(cls)[name]) is not tuple:
        return value
    default = getattr(cls(), name)
    return [value, *list(default)[1:]] if default else [value]


def test_discovery_covers_the_known_configs():
    pairs = {(c.__name__, n) for c, n in FLOAT_FIELDS}
    expected = {
        ("GPConfig", "length_scale"),
        ("GPConfig", "noise_var"),
        ("GraphConfig", "radius_max"),
        ("GraphConfig", "yaws"),
        ("RewardConfig", "mu_th"),
        ("MissionConfig", "obs_interval"),
        ("SearchConfig", "step_time"),
        ("MCTSConfig", "step_time"),
        ("PPOConfig", "lr"),
    }
    assert expected <= pairs


@pytest.mark.parametrize("value", NON_FINITE, ids=["inf", "-inf", "nan"])
@pytest.mark.parametrize(
    ("cls", "name"), FLOAT_FIELDS, ids=[f"{c.__name__}.{n}" for c, n in FLOAT_FIELDS]
)
def test_every_float_field_refuses_non_finite(cls, name, value):
    data = {name: _with_value(cls, name, value)}
    with pytest.raises(ConfigError, match="must be a finite number") as info:
        cls.from_dict(data, prefix="sec.")
    message = str(info.value)
    assert message.startswith(f"sec.{name}:") or message.startswith(f"sec.{name}["), message
    with pytest.raises(ConfigError, match="must be a finite number"):
        cls(**{name: _with_value(cls, name, value)})


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"gp": {"length_scale": math.inf}}, "gp.length_scale: must be a finite number, got inf"),
        ({"gp": {"prior_var": math.inf}}, "gp.prior_var: must be a finite number, got inf"),
        ({"gp": {"noise_var": math.inf}}, "gp.noise_var: must be a finite number, got inf"),
        ({"graph": {"radius_max": math.inf}}, "graph.radius_max: must be a finite number"),
        ({"graph": {"yaw_cost": math.inf}}, "graph.yaw_cost: must be a finite number"),
        ({"graph": {"yaws": [0.0, math.nan]}}, "graph.yaws[1]: must be a finite number, got nan"),
        ({"reward": {"alpha": math.inf}}, "reward.alpha: must be a finite number"),
        ({"reward": {"mu_th": math.nan}}, "reward.mu_th: must be a finite number, got nan"),
        ({"obs_interval": math.inf}, "obs_interval: must be a finite number"),
        ({"budget": -math.inf}, "budget: must be a finite number, got -inf"),
        ({"budget": HUGE_INT}, "budget: must be a finite number"),
    ],
)
def test_mission_config_names_the_non_finite_field(data, message):
    with pytest.raises(ConfigError) as info:
        MissionConfig.from_dict(data)
    assert str(info.value).startswith(message), str(info.value)


def test_direct_construction_is_checked():
    with pytest.raises(ConfigError, match="length_scale: must be a finite number, got inf"):
        GPConfig(length_scale=math.inf)
    with pytest.raises(ConfigError, match="step_time: must be a finite number, got inf"):
        SearchConfig(step_time=math.inf)
    with pytest.raises(ConfigError, match="mu_th"):
        RewardConfig(mu_th=math.nan)
    with pytest.raises(ConfigError, match="yaw_cost"):
        dataclasses.replace(GraphConfig(), yaw_cost=math.inf)


def test_search_step_time_inf_refused_for_every_search_planner():
    search = [c for c in _all_config_classes() if issubclass(c, SearchConfig)]
    assert {c.__name__ for c in search} >= {"SearchConfig", "MCTSConfig"}
    for cls in search:
        with pytest.raises(ConfigError, match="step_time: must be a finite number"):
            cls.from_dict({"step_time": math.inf})


def test_ppo_lr_inf_refused_through_the_train_config():
    from ipp3d.training.ppo import TrainConfig

    with pytest.raises(ConfigError, match=r"ppo\.lr: must be a finite number, got inf"):
        TrainConfig.from_dict({"ppo": {"lr": math.inf}})


def test_yaml_inf_refused(tmp_path):
    path = tmp_path / "mission.yaml"
    path.write_text("gp:\n  length_scale: .inf\n")
    with pytest.raises(ConfigError, match=r"gp\.length_scale: must be a finite number, got inf"):
        MissionConfig.from_yaml(path)


@dataclasses.dataclass(frozen=True)
class _Bounds(Config):
    """A config with an explicitly unbounded field and no ``__post_init__`` of its own."""

    low: float = 0.0
    high: float = dataclasses.field(default=math.inf, metadata={ALLOW_INF: True})
    steps: tuple[float, ...] = dataclasses.field(default=(1.0,), metadata={ALLOW_INF: True})


@dataclasses.dataclass(frozen=True)
class _CheckedBounds(_Bounds):
    """A subclass with its own validation that does not call the base's."""

    def __post_init__(self) -> None:
        if not self.low <= self.high:
            raise ConfigError("low must be <= high")


@pytest.mark.parametrize("cls", [_Bounds, _CheckedBounds])
def test_allow_inf_opt_out(cls):
    cfg = cls(low=-1.0, high=math.inf, steps=(math.inf, -math.inf))
    assert (cfg.high, cfg.steps) == (math.inf, (math.inf, -math.inf))
    assert cls.from_dict({"high": math.inf}).high == math.inf
    with pytest.raises(ConfigError, match="high: must be a number or \\+-inf, got nan"):
        cls(high=math.nan)
    with pytest.raises(ConfigError, match=r"steps\[1\]: must be a number or \+-inf, got nan"):
        cls.from_dict({"steps": [math.inf, math.nan]})
    with pytest.raises(ConfigError, match="low: must be a finite number, got -inf"):
        cls(low=-math.inf)


def test_own_post_init_still_runs():
    with pytest.raises(ConfigError, match="low must be <= high"):
        _CheckedBounds(low=2.0, high=1.0)


# -- sizes that would allocate gigabytes ------------------------------------------------


def test_gp_initial_capacity_bounded():
    with pytest.raises(ConfigError, match=r"gp\.initial_capacity must be <= 4096"):
        MissionConfig.from_dict({"gp": {"initial_capacity": 1_000_000_000}})
    with pytest.raises(ConfigError, match="initial_capacity"):
        GPConfig(initial_capacity=HUGE_INT)
    gp = IncrementalGP(GPConfig(initial_capacity=MAX_INITIAL_CAPACITY))
    assert gp.copy().n == 0


def test_graph_size_bounded():
    with pytest.raises(ConfigError, match=r"graph.k: \(k \+ 1\) \* len\(yaws\)"):
        MissionConfig.from_dict({"graph": {"k": 1_000_000_000, "max_sample_tries": 10**10}})
    assert GraphConfig(k=MAX_NODES // 4 - 1, max_sample_tries=MAX_NODES).n_nodes == MAX_NODES
    with pytest.raises(ConfigError, match="at most 4096"):
        GraphConfig(k=MAX_NODES // 4, max_sample_tries=MAX_NODES)
    many_yaws = [2 * math.pi * i / 2100 for i in range(2100)]
    with pytest.raises(ConfigError, match="graph nodes"):
        GraphConfig(k=1, yaws=tuple(many_yaws))
    with pytest.raises(ConfigError, match="sample_batch must be <= 65536"):
        GraphConfig(sample_batch=MAX_SAMPLE_BATCH + 1, max_sample_tries=10**9)


def test_workspace_grid_bounded():
    with pytest.raises(ConfigError, match=r"reward\.workspace_grid must be <= 32"):
        MissionConfig.from_dict({"reward": {"workspace_grid": 1000}})
    grid = {"trace_set": "workspace", "workspace_grid": MAX_WORKSPACE_GRID}
    assert MissionConfig.from_dict({"reward": grid}).reward.workspace_grid == MAX_WORKSPACE_GRID
    eight_yaws = [math.pi * i / 4 for i in range(8)]
    too_many = rf"reward\.workspace_grid: .* at most {MAX_WORKSPACE_ACTIONS}"
    with pytest.raises(ConfigError, match=too_many):
        MissionConfig.from_dict({"reward": grid, "graph": {"yaws": eight_yaws}})
    # the candidate trace set never builds the grid
    MissionConfig.from_dict({"reward": {"workspace_grid": 32}, "graph": {"yaws": eight_yaws}})


# -- bytes and syntax of config files and overrides -------------------------------------


def test_config_yaml_not_utf8(tmp_path):
    path = tmp_path / "mission.yaml"
    path.write_bytes(b"budget: 5\nname: \xff\xfe\n")
    with pytest.raises(ConfigError, match=r"mission.yaml: not UTF-8 text \(invalid start byte"):
        MissionConfig.from_yaml(path)


def test_config_yaml_with_byte_order_mark(tmp_path):
    path = tmp_path / "mission.yaml"
    path.write_bytes(b"\xef\xbb\xbfbudget: 5\n")
    assert MissionConfig.from_yaml(path).budget == 5.0


@pytest.mark.parametrize(
    ("text", "reason"),
    [
        ("gp:\n  initial_capacity: " + "1" * 5000 + "\n", "a number with too many digits"),
        ("budget: " + "[" * 5000 + "\n", "nested too deeply"),
    ],
)
def test_config_yaml_hostile_documents(tmp_path, text, reason):
    path = tmp_path / "mission.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=f"not valid YAML \\({reason}\\)"):
        MissionConfig.from_yaml(path)


def test_parse_yaml_hostile_text():
    assert parse_yaml("[1, .inf]") == [1, math.inf]
    with pytest.raises(ConfigError, match="a number with too many digits"):
        parse_yaml("1" * 5000)
    with pytest.raises(ConfigError, match="nested too deeply"):
        parse_yaml("[" * 5000)


@pytest.mark.parametrize("override", ["gp.length_scale=[1", "graph.yaws=[0, 1", "budget={"])
def test_unparsable_override_is_a_config_error(override):
    key = override.partition("=")[0]
    with pytest.raises(ConfigError) as info:
        MissionConfig().with_overrides([override])
    assert str(info.value).startswith(f"{key}:"), str(info.value)


@pytest.mark.parametrize(
    ("override", "needle"),
    [
        ("gp.initial_capacity=" + "1" * 5000, "gp.initial_capacity: cannot parse"),
        ("graph.yaws=" + "[" * 5000, "graph.yaws: cannot parse"),
        ("gp.noise_var=.nan", "gp.noise_var: must be a finite number, got nan"),
        ("budget=.inf", "budget: must be a finite number, got inf"),
    ],
)
def test_hostile_override_values(override, needle):
    with pytest.raises(ConfigError, match=needle):
        MissionConfig().with_overrides([override])


def test_shipped_configs_load():
    from pathlib import Path

    from ipp3d.training.ppo import TrainConfig, check_init_network, init_path

    root = Path(__file__).resolve().parents[1]
    assert MissionConfig.from_yaml(root / "configs/mission.yaml")
    assert TrainConfig.from_yaml(root / "configs/dynamic-k20.yaml")
    assert TrainConfig.from_yaml(root / "src/ipp3d/models/dynamic-k20/config.yaml")
    # every training recipe (the defaults', the ablations, the paper setting, beyond the
    # paper) and every model's own
    mission_configs = {
        "mission.yaml",
        "paper-setting.yaml",
        "orchard-block.yaml",
        "realistic-orchard-metric.yaml",
    }
    for name in sorted(mission_configs):
        assert MissionConfig.from_yaml(root / "configs" / name)
    noise = sorted((root / "experiments/configs/noise").glob("*.yaml"))  # mission configs
    assert noise
    for path in noise:
        assert MissionConfig.from_yaml(path)
    training = [
        *sorted(p for p in (root / "configs").glob("*.yaml") if p.name not in mission_configs),
        *sorted(p for p in (root / "experiments/configs").glob("*/*.yaml") if p not in noise),
        *sorted((root / "src/ipp3d/models").glob("*/config.yaml")),
        *sorted((root / "experiments/models").glob("*/config.yaml")),
    ]
    assert len(training) > 30
    for path in training:
        config = TrainConfig.from_yaml(path)
        if config.init_from is not None:  # a fine-tuning recipe: its weights fit its network
            check_init_network(init_path(config.init_from), config.policy)


# -- waypoint files ---------------------------------------------------------------------


@pytest.mark.parametrize("suffix", [".csv", ".json"])
def test_waypoints_not_utf8(tmp_path, suffix):
    path = tmp_path / f"path{suffix}"
    path.write_bytes(b"x,y,z,yaw\n0.5,0.5,0.5,0\xff\n")
    with pytest.raises(PathFileError, match=r"not UTF-8 text \(invalid start byte at byte 23\)"):
        load_waypoints(path)


def test_waypoints_csv_with_byte_order_mark(tmp_path):
    path = tmp_path / "path.csv"
    path.write_bytes(b"\xef\xbb\xbfx,y,z,yaw\n0.5,0.5,0.5,0\n")
    assert len(load_waypoints(path)) == 1


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("[[" + "1" + "0" * 400 + ", 0.5, 0.5, 0]]", "waypoint 1: values must be finite"),
        ("[[0.5, 0.5, 0.5, -" + "1" + "0" * 400 + "]]", "waypoint 1: values must be finite"),
        ("[[" + "1" * 5000 + ", 0.5, 0.5, 0]]", "not valid JSON \\(a number with too many digits"),
        ("[" * 100_000, "not valid JSON \\(nested too deeply"),
        ("[[true, 0.5, 0.5, 0]]", "waypoint 1: values must be numbers"),
    ],
)
def test_waypoints_hostile_json(tmp_path, text, needle):
    path = tmp_path / "path.json"
    path.write_text(text)
    with pytest.raises(PathFileError, match=needle):
        load_waypoints(path)


def test_waypoints_json_huge_integer_inside_mapping(tmp_path):
    path = tmp_path / "path.json"
    path.write_text(json.dumps({"waypoints": [[0.5, 0.5, 0.5, 0], [0.5, 0.5, 10**400, 0]]}))
    with pytest.raises(PathFileError, match="waypoint 2: values must be finite"):
        load_waypoints(path)


def test_waypoints_csv_field_too_large(tmp_path):
    path = tmp_path / "path.csv"
    path.write_text("x,y,z,yaw\n" + "1" * 200_000 + ",0.5,0.5,0\n")
    with pytest.raises(PathFileError, match="not valid CSV"):
        load_waypoints(path)
