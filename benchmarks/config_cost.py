"""What pydantic v2 models would cost against our configuration dataclasses, in one run.

Measures the three costs that decide between ``ipp3d.config`` (frozen dataclasses with
``require()`` validators) and pydantic v2 models (``extra="forbid"``, strict types,
``Field(gt=0)``, ``allow_inf_nan=False``, attribute docstrings):

1. import time, ``python -X importtime`` summed over what one import statement loads, in a
   fresh interpreter: ``ipp3d.config`` alone, ``ipp3d.config`` + ``ipp3d.mission``, and
   ``pydantic.BaseModel`` (plus defining the sketch models below, which builds their
   validators when the classes are created);
2. construction: ``MissionConfig()`` and ``MissionConfig.from_dict`` of
   ``configs/mission.yaml`` against an equivalent nested pydantic sketch (the top-level
   fields and the ``gp``, ``graph`` and ``sensor`` sections with the same validators),
   section by section and for the whole document;
3. attribute access in a hot loop, as the per-step path reads config fields.

pydantic is measured only when it is installed (it is not a dependency of ipp3d).

    .venv/bin/python benchmarks/config_cost.py [--repeat 5]
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import statistics
import subprocess
import sys
import textwrap
import timeit
from pathlib import Path
from typing import Any

import yaml

from ipp3d.belief.gp import GPConfig
from ipp3d.graph.dynamic_graph import GraphConfig
from ipp3d.mission import MissionConfig
from ipp3d.sensing.camera import SensorConfig

ROOT = Path(__file__).resolve().parents[1]
MISSION_YAML = ROOT / "configs" / "mission.yaml"
HAVE_PYDANTIC = importlib.util.find_spec("pydantic") is not None

# The pydantic sketch: source text, so that defining it can be timed in a fresh process.
PYDANTIC_SKETCH = textwrap.dedent(
    '''
    import math
    from typing import Annotated, Literal

    from pydantic import BaseModel, ConfigDict, Field, model_validator

    STRICT = ConfigDict(
        extra="forbid",
        strict=True,
        frozen=True,
        allow_inf_nan=False,
        use_attribute_docstrings=True,
    )
    # YAML gives lists: strict mode would refuse them for tuple fields
    FloatTuple = Annotated[tuple[float, ...], Field(strict=False)]


    class PGP(BaseModel):
        model_config = STRICT
        length_scale: float = Field(0.5, gt=0)
        """Kernel length scale in workspace units."""
        nu: Literal[0.5, 1.5, 2.5] = 0.5
        """Matern smoothness."""
        prior_var: float = Field(1.0, gt=0)
        """Prior variance sigma^2 of the utility."""
        noise_var: float = Field(1e-4, gt=0)
        """Observation noise variance sigma_n^2."""
        yaw_scale: float = Field(1.0 / math.sqrt(2.0), gt=0)
        """Radius of the (cos, sin) yaw embedding."""
        initial_capacity: int = Field(256, ge=1, le=4096)
        """Preallocated number of training points."""


    class PGraph(BaseModel):
        model_config = STRICT
        k: int = Field(20, ge=1)
        """Number of sampled candidate positions K."""
        radius_min: float = Field(0.1, ge=0)
        """Inner radius of the sampling annulus."""
        radius_max: float = 0.3
        """Outer radius of the sampling annulus."""
        yaws: FloatTuple = (0.0, math.pi / 2, math.pi, 3 * math.pi / 2)
        """Yaw set D in radians."""
        yaw_cost: float = Field(0.05, ge=0)
        """Cost added to an edge that changes yaw."""
        margin_voxels: int = Field(1, ge=0)
        """Clearance from known obstacles, in voxels."""
        max_sample_tries: int = 400
        """Sample budget per step."""
        sample_batch: int = Field(40, ge=1, le=65536)
        """Positions drawn per vectorised batch."""

        @model_validator(mode="after")
        def _check(self):
            if not self.radius_min < self.radius_max:
                raise ValueError("radius_min must satisfy 0 <= radius_min < radius_max")
            if not self.yaws:
                raise ValueError("yaws must not be empty")
            if (self.k + 1) * len(self.yaws) > 4096:
                raise ValueError("(k + 1) * len(yaws) graph nodes, at most 4096 allowed")
            if not all(0 <= y < 2 * math.pi for y in self.yaws):
                raise ValueError("yaws must lie in [0, 2*pi) radians")
            for i, a in enumerate(self.yaws):
                for b in self.yaws[i + 1 :]:
                    d = abs(math.remainder(a - b, 2 * math.pi))
                    if d < 1e-9:
                        raise ValueError("yaws must be distinct directions")
            if self.max_sample_tries < self.k:
                raise ValueError("max_sample_tries must be >= k")
            return self


    class PSensor(BaseModel):
        model_config = STRICT
        model: Literal["camera", "pyramid"] = "camera"
        """Sensor model."""
        fov_h_deg: float = Field(90.0, gt=0, lt=180)
        """Horizontal field of view in degrees."""
        fov_v_deg: float = Field(90.0, gt=0, lt=180)
        """Vertical field of view in degrees."""
        max_range: float = Field(0.24, gt=0, le=2.0)
        """Detection range in workspace units."""
        rays_per_axis: Annotated[int, Field(ge=2, le=512)] | None = None
        """Rays per image axis; None derives it from the resolution."""
        occlusion: bool = True
        """Rays stop at the first occupied voxel."""


    class PMission(BaseModel):
        model_config = STRICT
        budget: float = Field(10.0, gt=0)
        """Path budget B."""
        max_steps: int = Field(256, ge=1)
        """Truncation after this many actions."""
        obs_interval: float = Field(0.2, gt=0)
        """Travel distance between observations."""
        arrival_shot: bool = True
        """Observe on arrival at every action."""
        initial_scan: bool = True
        """One observation in every yaw at the start."""
        sensor: PSensor = Field(default_factory=PSensor)
        gp: PGP = Field(default_factory=PGP)
        graph: PGraph = Field(default_factory=PGraph)
    '''
)
SECTIONS = ("sensor", "gp", "graph")
"""The nested sections the sketch covers."""
TOP_LEVEL = ("budget", "max_steps", "obs_interval", "arrival_shot", "initial_scan")


def import_ms(statement: str, repeat: int) -> float:
    """Median over fresh interpreters of the ``-X importtime`` cumulative time of what
    ``statement`` imports (the top-level entries printed after it starts), in ms."""
    code = f"import sys; sys.stderr.write('@@start\\n'); sys.stderr.flush()\n{statement}"
    totals = []
    for _ in range(repeat):
        run = subprocess.run(
            [sys.executable, "-X", "importtime", "-c", code],
            capture_output=True,
            text=True,
            check=True,
            cwd=ROOT,
        )
        lines = run.stderr.split("@@start\n", 1)[1].splitlines()
        total_us = 0
        for line in lines:
            if not line.startswith("import time:") or "cumulative" in line:
                continue
            _, cumulative, name = line.split("|", 2)
            if not name.startswith("  "):  # a top-level entry (nested ones are indented)
                total_us += int(cumulative)
        totals.append(total_us / 1000.0)
    return statistics.median(totals)


def define_ms(repeat: int) -> float:
    """Median wall time of defining the sketch models (pydantic already imported), in ms."""
    code = (
        "import time, pydantic\nfrom pydantic import BaseModel\nt = time.perf_counter()\n"
        f"exec({PYDANTIC_SKETCH!r}, {{}})\nprint(1000 * (time.perf_counter() - t))"
    )
    times = [
        float(
            subprocess.run(
                [sys.executable, "-c", code], capture_output=True, text=True, check=True
            ).stdout
        )
        for _ in range(repeat)
    ]
    return statistics.median(times)


def per_call_us(fn: Any, repeat: int) -> float:
    """Best of ``repeat`` timings of ``fn()``, in microseconds per call."""
    timer = timeit.Timer(fn)
    n, _ = timer.autorange()
    return min(timer.repeat(repeat=repeat, number=n)) / n * 1e6


def loop_reads(config: Any, n: int) -> float:
    """The per-step reads of a mission step (graph.yaw_cost, obs_interval, graph.yaws,
    gp.noise_var, sensor.max_range), ``n`` times."""
    acc = 0.0
    for _ in range(n):
        acc += config.graph.yaw_cost + config.obs_interval + config.gp.noise_var
        acc += config.sensor.max_range + len(config.graph.yaws)
    return acc


def row(label: str, ours: float, theirs: float | None, unit: str) -> str:
    if theirs is None:
        return f"  {label:<50} {ours:>10.2f} {unit:<3} {'-':>10}"
    return f"  {label:<50} {ours:>10.2f} {unit:<3} {theirs:>10.2f} {unit:<3} {theirs / ours:>7.2f}x"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5, help="timing repeats (default 5)")
    args = parser.parse_args()
    r = args.repeat
    data = yaml.safe_load(MISSION_YAML.read_text(encoding="utf-8"))
    subset = {k: data[k] for k in (*TOP_LEVEL, *SECTIONS)}

    if HAVE_PYDANTIC:
        namespace: dict[str, Any] = {}
        # dont_inherit: the sketch must not see this module's ``from __future__`` import
        exec(compile(PYDANTIC_SKETCH, "<sketch>", "exec", dont_inherit=True), namespace)
        pm, pgp, pgraph, psensor = (namespace[n] for n in ("PMission", "PGP", "PGraph", "PSensor"))
        # the sketch must accept what ours accepts and refuse what ours refuses
        assert pm.model_validate(subset).graph.yaws == MissionConfig.from_dict(data).graph.yaws
        for bad in ({"budget": 0}, {"gp": {"length_scale": math.nan}}, {"gp": {"k": 1}}):
            try:
                pm.model_validate(bad)
            except ValueError:
                continue
            raise AssertionError(f"the sketch accepted {bad}")
    print(f"pydantic: {'installed' if HAVE_PYDANTIC else 'not installed (ours only)'}")
    print(f"  {'':<50} {'ours':>14} {'pydantic':>14} {'ratio':>8}")

    print("import (python -X importtime, fresh interpreter, median)")
    config_ms = import_ms("import ipp3d.config", r)
    mission_ms = import_ms("import ipp3d.config, ipp3d.mission", r)
    pyd_ms = import_ms("from pydantic import BaseModel", r) if HAVE_PYDANTIC else None
    print(row("ipp3d.config vs pydantic.BaseModel", config_ms, pyd_ms, "ms"))
    print(row("ipp3d.config + ipp3d.mission vs pydantic", mission_ms, pyd_ms, "ms"))
    if HAVE_PYDANTIC:
        define = define_ms(r)
        print(f"  {'defining the sketch (4 model classes)':<50} {'-':>14} {define:>10.2f} ms")
        print(row("ipp3d.config + mission vs pydantic + sketch", mission_ms, pyd_ms + define, "ms"))

    print("construction (best of repeats, per call)")
    cases = [
        ("MissionConfig() / PMission()", MissionConfig, lambda: pm()),
        (
            "from_dict(mission.yaml) / model_validate(subset)",
            lambda: MissionConfig.from_dict(data),
            lambda: pm.model_validate(subset),
        ),
        (
            "from_dict(subset) / model_validate(subset)",
            lambda: MissionConfig.from_dict(subset),
            lambda: pm.model_validate(subset),
        ),
        (
            "gp section",
            lambda: GPConfig.from_dict(data["gp"]),
            lambda: pgp.model_validate(data["gp"]),
        ),
        (
            "graph section",
            lambda: GraphConfig.from_dict(data["graph"]),
            lambda: pgraph.model_validate(data["graph"]),
        ),
        (
            "sensor section",
            lambda: SensorConfig.from_dict(data["sensor"]),
            lambda: psensor.model_validate(data["sensor"]),
        ),
    ]
    for label, ours_fn, theirs_fn in cases:
        ours = per_call_us(ours_fn, r)
        theirs = per_call_us(theirs_fn, r) if HAVE_PYDANTIC else None
        print(row(label, ours, theirs, "us"))

    print("attribute access (5 nested reads per step, per step)")
    n = 200_000
    ours_cfg = MissionConfig.from_dict(data)
    ours = per_call_us(lambda: loop_reads(ours_cfg, n), r) * 1000 / n
    theirs = None
    if HAVE_PYDANTIC:
        theirs_cfg = pm.model_validate(subset)
        theirs = per_call_us(lambda: loop_reads(theirs_cfg, n), r) * 1000 / n
    print(row("hot-loop reads", ours, theirs, "ns"))


if __name__ == "__main__":
    main()
