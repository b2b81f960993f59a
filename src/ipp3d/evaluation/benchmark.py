"""Benchmark protocols: many missions, run locally or on a Ray cluster, resumable.

A protocol is a set of planners x test worlds x trials at one budget. World ``w`` of the
protocol is the scenario family's world with seed ``seed0 + w`` (1000 onwards by default,
never a training seed); trial ``t`` seeds the planner's own randomness and the graph
sampling through the mission seed ``(world_seed, t)``.

Each finished mission is appended to ``missions.csv`` as one line, flushed and synced, so
a run killed at any moment loses at most the missions in flight (a partial last line is
dropped on resume) and never duplicates one. Re-running in the same folder skips the
missions already there; a row that does not parse (edited by hand, say) is dropped with a
warning and its mission runs again. One benchmark at a time holds a folder: a second one
started in it fails at once.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import functools
import io
import json
import math
import os
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np

from ipp3d._parent_watch import exit_with_parent
from ipp3d.errors import ConfigError, OutputError
from ipp3d.io import atomic_write_text
from ipp3d.mission.config import MissionConfig
from ipp3d.planners.base import make_planner, planner_class
from ipp3d.ray_connect import connect_ray
from ipp3d.seeding import TEST_SEED0
from ipp3d.world.families import make_scenario

try:
    import fcntl
except ImportError:  # not POSIX: folders are not locked
    fcntl = None  # type: ignore[assignment]

CURVE_STEP = 0.25
"""Spacing of the budget grid of the discovery curves."""
MISSION_COLUMNS = (
    "planner",
    "world_seed",
    "trial",
    "discovered_pct",
    "targets_found",
    "targets_total",
    "budget_used",
    "steps",
    "collisions",
    "replan_ms_mean",
    "wall_s",
    "error",
    "curve",
)
TIMING_COLUMNS = ("replan_ms_mean", "wall_s")
"""Columns that legitimately differ between runs of the same mission."""
MAX_CRASHES = 2
"""A mission that kills its worker this many times is recorded as an error."""
PROTOCOL_FILE = "protocol.json"
MISSIONS_FILE = "missions.csv"
LOCK_FILE = ".lock"
"""Held (``flock``) by the benchmark running in a folder; released when it exits or dies."""
SHARED_FIELDS = ("scenario", "budget", "seed0", "config")
"""Protocol fields every ``protocol.json`` records besides ``planners``."""
_INT_COLUMNS = ("targets_found", "targets_total", "steps", "collisions")
_FLOAT_COLUMNS = ("discovered_pct", "budget_used", "replan_ms_mean", "wall_s")


@dataclasses.dataclass(frozen=True)
class MissionSpec:
    """One mission of a protocol: everything a worker needs to run it."""

    planner: str
    world_seed: int
    trial: int
    scenario: str
    budget: float
    config: dict[str, Any]
    planner_options: dict[str, Any]

    @property
    def key(self) -> tuple[str, int, int]:
        """Identity of the mission inside a benchmark folder."""
        return (self.planner, self.world_seed, self.trial)


@dataclasses.dataclass(frozen=True)
class Protocol:
    """What a benchmark folder measures; fixed once its first mission is written."""

    planners: tuple[str, ...]
    scenario: str
    worlds: int
    trials: int
    budget: float
    seed0: int = TEST_SEED0
    config: MissionConfig = dataclasses.field(default_factory=MissionConfig)
    planner_options: dict[str, dict[str, Any]] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.planners:
            raise ConfigError("--planners: give at least one planner name")
        if len(set(self.planners)) != len(self.planners):
            raise ConfigError("--planners: a planner is listed twice")
        for name in self.planners:
            planner_class(name)  # unknown names raise ConfigError listing the known ones
        for name in self.planner_options:
            if name not in self.planners:
                raise ConfigError(f"planner option for {name!r}, which is not benchmarked")
        if self.worlds < 1 or self.trials < 1:
            raise ConfigError("--worlds and --trials must be >= 1")
        if not (math.isfinite(self.budget) and self.budget > 0):
            raise ConfigError(f"--budget must be a finite number > 0, got {self.budget}")
        if self.seed0 < 0:
            raise ConfigError("--seed0 must be >= 0")
        self.config.world_config(self.scenario)  # an unknown or misconfigured family fails now

    def validate_planners(self) -> None:
        """Build each planner once so bad options fail before any mission runs."""
        for name in self.planners:
            make_planner(name, self.planner_options.get(name, {}))

    def fingerprint(self) -> dict[str, Any]:
        """What a folder records: shared fields must match on resume; planners may be added.

        ``planners`` maps each planner ever run in the folder to its options, so a
        planner's missions are never mixed across different settings.
        """
        return {
            "scenario": self.scenario,
            "budget": self.budget,
            "seed0": self.seed0,
            "config": self.config.replace(budget=self.budget).to_dict(),
            "planners": {name: dict(self.planner_options.get(name, {})) for name in self.planners},
        }

    def specs(self) -> Iterator[MissionSpec]:
        """All missions, world-major so early results cover every planner."""
        cfg = self.config.replace(budget=self.budget).to_dict()
        for w in range(self.worlds):
            for t in range(self.trials):
                for name in self.planners:
                    yield MissionSpec(
                        name,
                        self.seed0 + w,
                        t,
                        self.scenario,
                        self.budget,
                        cfg,
                        dict(self.planner_options.get(name, {})),
                    )

    def curve_grid(self) -> np.ndarray:
        """Budget values at which discovery curves are sampled."""
        return curve_grid(self.budget)


def curve_grid(budget: float) -> np.ndarray:
    """Budget values at which discovery curves are sampled: every CURVE_STEP, and the end."""
    n = math.floor(budget / CURVE_STEP + 1e-9)
    grid = np.arange(n + 1) * CURVE_STEP
    return grid if math.isclose(grid[-1], budget) else np.append(grid, budget)


# -- one mission (runs in a worker) -------------------------------------------------------
@functools.lru_cache(maxsize=8)
def _cached_planner(name: str, options_json: str):
    """Planners are built once per worker process (a policy loads its weights once)."""
    return make_planner(name, json.loads(options_json))


def discovery_curve(trajectory: list[dict[str, float]], grid: np.ndarray) -> list[float]:
    """% discovered after spending each budget value of ``grid`` (a step function)."""
    spent = np.array([row["budget_used"] for row in trajectory])
    pct = np.array([row["discovered_pct"] for row in trajectory])
    idx = np.searchsorted(spent, grid + 1e-9, side="right") - 1
    return [round(float(pct[max(i, 0)]), 4) for i in idx]


def run_spec(spec: MissionSpec, grid: tuple[float, ...]) -> dict[str, Any]:
    """Run one mission; failures become a row with an ``error`` field, never an exception."""
    from ipp3d.evaluation.runner import run_mission
    from ipp3d.world.world import World

    row: dict[str, Any] = {
        "planner": spec.planner,
        "world_seed": spec.world_seed,
        "trial": spec.trial,
    }
    t0 = time.perf_counter()
    try:
        config = MissionConfig.from_dict(spec.config)
        scenario = make_scenario(spec.scenario, spec.world_seed, config.world_config(spec.scenario))
        world = World(scenario)
        planner = _cached_planner(spec.planner, json.dumps(spec.planner_options, sort_keys=True))
        result = run_mission(world, planner, config, seed=(spec.world_seed, spec.trial))
        s = result.summary()
        row.update(
            discovered_pct=s["discovered_pct"],
            targets_found=s["targets_found"],
            targets_total=s["targets_total"],
            budget_used=s["budget_used"],
            steps=s["steps"],
            collisions=s["collisions"],
            replan_ms_mean=s["replan_ms_mean"],
            error="",
            curve=";".join(f"{v:g}" for v in discovery_curve(result.trajectory, np.array(grid))),
        )
    except Exception as exc:  # a failing mission is reported, the benchmark goes on
        row.update({k: "" for k in MISSION_COLUMNS if k not in row})
        row["error"] = f"{type(exc).__name__}: {exc}".replace("\n", " ")
    row["wall_s"] = round(time.perf_counter() - t0, 4)
    return row


def _worker_init(in_pool: bool = True) -> None:
    """Keep each worker on one core and load the compiled kernels before timing anything.

    ``in_pool``: this is a local pool worker, which exits if the benchmark process dies.
    """
    if in_pool:
        exit_with_parent()
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # torch is optional for non-learned planners
        pass
    warm_up()


@functools.lru_cache(maxsize=1)
def warm_up() -> None:
    """Run one step of a small mission so JIT loading never counts as replanning time."""
    from ipp3d.mission.mission import Mission
    from ipp3d.world.generate import OrchardConfig, random_orchard
    from ipp3d.world.world import World

    tiny = OrchardConfig(n_trees=2, targets_range=(4, 4))
    mission = Mission(World(random_orchard(0, tiny)), MissionConfig(budget=1.0), seed=0)
    mission.step(int(np.flatnonzero(mission.graph.legal)[0]))


# -- the folder format -------------------------------------------------------------------
def read_protocol_file(path: Path) -> dict[str, Any]:
    """A folder's ``protocol.json``, checked for the fields every benchmark records."""
    try:
        stored = json.loads(path.read_text())
        dict(stored["planners"])
        missing = [k for k in SHARED_FIELDS if k not in stored]
        if not missing:
            float(stored["budget"])
    except (json.JSONDecodeError, KeyError, TypeError, ValueError, UnicodeDecodeError):
        raise ConfigError(f"{path}: corrupt protocol file") from None
    if missing:
        raise ConfigError(f"{path}: corrupt protocol file (no {', '.join(missing)})")
    return stored


def _is_int(text: str) -> bool:
    try:
        int(text)
    except ValueError:
        return False
    return True


def _is_finite(text: str) -> bool:
    try:
        return math.isfinite(float(text))
    except ValueError:
        return False


def row_problem(row: dict[str, str], curve_points: int) -> str | None:
    """Why ``row`` of ``missions.csv`` is unusable, or None if every field parses.

    A failed mission (non-empty ``error``) only needs its identity; a finished one needs
    its numbers and a discovery curve of ``curve_points`` values.
    """
    if not row["planner"]:
        return "no planner"
    for col in ("world_seed", "trial"):
        if not _is_int(row[col]) or int(row[col]) < 0:
            return f"{col} {row[col]!r} is not an integer >= 0"
    if row["error"]:
        return None
    for col in _INT_COLUMNS:
        if not _is_int(row[col]):
            return f"{col} {row[col]!r} is not an integer"
    for col in _FLOAT_COLUMNS:
        if not _is_finite(row[col]):
            return f"{col} {row[col]!r} is not a number"
    curve = row["curve"].split(";")
    if len(curve) != curve_points or not all(_is_finite(v) for v in curve):
        return f"curve is not {curve_points} numbers"
    return None


@dataclasses.dataclass(frozen=True)
class MissionRows:
    """What :func:`read_missions` found in a ``missions.csv``."""

    rows: list[dict[str, str]]
    """The usable rows, first occurrence of each mission, in file order."""
    lines: list[str]
    """The header and the lines of ``rows``, as in the file."""
    dropped: list[tuple[int, str]]
    """Line number (the header is line 1) and reason of each unusable row."""
    clean: bool
    """The file holds exactly ``lines``: no partial last line, bad row or duplicate."""


def read_missions(path: Path, curve_points: int) -> MissionRows:
    """Read and check ``missions.csv``; ``curve_points``: length of every discovery curve.

    Text after the last newline is a write in progress (or cut by a kill) and is ignored;
    a row that does not parse is listed in ``dropped``; a repeated mission keeps its
    first row.
    """
    try:
        text = path.read_text()
    except UnicodeDecodeError:
        raise ConfigError(f"{path}: not a missions.csv written by ipp3d benchmark") from None
    lines = text.split("\n")
    complete, tail = lines[:-1], lines[-1]
    if not complete or complete[0].split(",") != list(MISSION_COLUMNS):
        raise ConfigError(f"{path}: not a missions.csv written by ipp3d benchmark")
    rows: list[dict[str, str]] = []
    good = [complete[0]]
    dropped: list[tuple[int, str]] = []
    seen: set[tuple[str, int, int]] = set()
    for number, line in enumerate(complete[1:], start=2):
        try:
            parsed = next(csv.reader([line], strict=True), [])
        except csv.Error as exc:
            dropped.append((number, f"not CSV: {exc}"))
            continue
        if len(parsed) != len(MISSION_COLUMNS):
            dropped.append((number, f"{len(parsed)} fields instead of {len(MISSION_COLUMNS)}"))
            continue
        row = dict(zip(MISSION_COLUMNS, parsed, strict=True))
        problem = row_problem(row, curve_points)
        if problem is not None:
            dropped.append((number, problem))
            continue
        key = (row["planner"], int(row["world_seed"]), int(row["trial"]))
        if key in seen:
            continue
        seen.add(key)
        rows.append(row)
        good.append(line)
    return MissionRows(rows, good, dropped, clean=not tail and len(good) == len(complete))


def warn_dropped(path: Path, found: MissionRows, consequence: str) -> None:
    """One warning line on stderr per unusable row of ``path``."""
    for number, reason in found.dropped:
        sys.stderr.write(
            f"warning: {path}: line {number} is not a valid mission row ({reason}); {consequence}\n"
        )


class MissionLog:
    """Append-only ``missions.csv`` that survives being killed mid-write."""

    def __init__(self, path: Path, curve_points: int) -> None:
        self.path = path
        self.curve_points = curve_points
        self.rows: list[dict[str, str]] = []
        if path.exists():
            self._recover()
        else:
            atomic_write_text(path, ",".join(MISSION_COLUMNS) + "\n")

    def _recover(self) -> None:
        """Keep the usable rows; rewrite the file without a partial line or bad rows."""
        found = read_missions(self.path, self.curve_points)
        warn_dropped(self.path, found, "dropped, the mission runs again")
        self.rows = found.rows
        if not found.clean:
            atomic_write_text(self.path, "\n".join(found.lines) + "\n")

    def done_keys(self) -> set[tuple[str, int, int]]:
        """Missions already recorded."""
        return {(r["planner"], int(r["world_seed"]), int(r["trial"])) for r in self.rows}

    def append(self, row: dict[str, Any]) -> None:
        """Write one row durably."""
        buf = io.StringIO()
        csv.DictWriter(buf, fieldnames=list(MISSION_COLUMNS), lineterminator="\n").writerow(
            {k: row.get(k, "") for k in MISSION_COLUMNS}
        )
        with self.path.open("a") as fh:
            fh.write(buf.getvalue())
            fh.flush()
            os.fsync(fh.fileno())
        self.rows.append({k: str(row.get(k, "")) for k in MISSION_COLUMNS})


@contextlib.contextmanager
def folder_lock(out: Path) -> Iterator[None]:
    """Hold ``out``'s lock file while the block runs; another holder is an OutputError.

    The lock is an ``flock`` on :data:`LOCK_FILE`, so the operating system releases it
    when the process exits, however it dies.
    """
    if fcntl is None:
        yield
        return
    fd = os.open(out / LOCK_FILE, os.O_RDWR | os.O_CREAT, 0o666)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise OutputError(
                f"another benchmark is running in {out}; wait for it or use another --out"
            ) from None
        yield
    finally:
        os.close(fd)


# -- execution backends ------------------------------------------------------------------
OnRow = Callable[[dict[str, Any]], None]


def run_local(
    specs: Sequence[MissionSpec], grid: tuple[float, ...], workers: int, on_row: OnRow
) -> None:
    """Run missions in a local process pool; a crashed worker is replaced."""
    crashes: dict[tuple[str, int, int], int] = {}
    pending = list(specs)
    if workers <= 1:
        _worker_init(in_pool=False)
        for spec in pending:
            on_row(run_spec(spec, grid))
        return
    ctx = get_context("spawn")
    while pending:
        in_flight: dict[Future, MissionSpec] = {}
        with ProcessPoolExecutor(workers, mp_context=ctx, initializer=_worker_init) as pool:
            queue = iter(list(pending))
            pending = []
            try:
                for spec in queue:
                    in_flight[pool.submit(run_spec, spec, grid)] = spec
                    if len(in_flight) >= 2 * workers:
                        break
                while in_flight:
                    done, _ = wait(in_flight, return_when=FIRST_COMPLETED)
                    for fut in done:
                        row = fut.result()  # raises BrokenProcessPool if a worker died
                        del in_flight[fut]
                        on_row(row)
                        nxt = next(queue, None)
                        if nxt is not None:
                            in_flight[pool.submit(run_spec, nxt, grid)] = nxt
            except BrokenProcessPool:
                for spec in in_flight.values():
                    crashes[spec.key] = crashes.get(spec.key, 0) + 1
                    if crashes[spec.key] >= MAX_CRASHES:
                        on_row(_crash_row(spec))
                    else:
                        pending.append(spec)
                pending.extend(queue)


def _crash_row(spec: MissionSpec) -> dict[str, Any]:
    row: dict[str, Any] = {k: "" for k in MISSION_COLUMNS}
    row.update(planner=spec.planner, world_seed=spec.world_seed, trial=spec.trial)
    row["error"] = "WorkerCrashed: the worker process died while running this mission"
    return row


def run_ray(
    specs: Sequence[MissionSpec], grid: tuple[float, ...], address: str, on_row: OnRow
) -> None:
    """Run missions as Ray tasks on the cluster at ``address`` (or an initialised Ray)."""
    connect_ray(address)
    import ray

    remote = ray.remote(num_cpus=1)(_ray_task)
    refs = {remote.remote(spec, grid): spec for spec in specs}
    while refs:
        done, _ = ray.wait(list(refs), num_returns=1)
        for ref in done:
            spec = refs.pop(ref)
            try:
                on_row(ray.get(ref))
            except Exception as exc:  # the task's worker died
                row = _crash_row(spec)
                row["error"] = f"{type(exc).__name__}: {exc}".replace("\n", " ")[:500]
                on_row(row)


def _ray_task(spec: MissionSpec, grid: tuple[float, ...]) -> dict[str, Any]:
    _worker_init(in_pool=False)  # Ray owns its workers' lifetime
    return run_spec(spec, grid)


# -- the whole benchmark -----------------------------------------------------------------
def prepare_folder(protocol: Protocol, out: Path) -> MissionLog:
    """Reopen (or start) a benchmark folder, refusing a different protocol."""
    proto_path = out / PROTOCOL_FILE
    fingerprint = json.loads(json.dumps(protocol.fingerprint()))  # as stored: plain JSON
    if proto_path.exists():
        stored = read_protocol_file(proto_path)
        stored_planners = dict(stored["planners"])
        diff = sorted(k for k in fingerprint if k != "planners" and stored.get(k) != fingerprint[k])
        diff += [
            f"{name} options"
            for name, opts in fingerprint["planners"].items()
            if name in stored_planners and stored_planners[name] != opts
        ]
        if diff:
            raise ConfigError(
                f"{out} holds a benchmark with a different protocol ({', '.join(diff)} differ); "
                "use another --out folder"
            )
        if set(fingerprint["planners"]) - set(stored_planners):
            fingerprint["planners"] = {**stored_planners, **fingerprint["planners"]}
            atomic_write_text(proto_path, json.dumps(fingerprint, indent=2) + "\n")
    else:
        atomic_write_text(proto_path, json.dumps(fingerprint, indent=2) + "\n")
    return MissionLog(out / MISSIONS_FILE, len(protocol.curve_grid()))


def run_benchmark(
    protocol: Protocol,
    out: Path,
    workers: int = 1,
    ray_address: str | None = None,
    progress: bool = True,
) -> list[dict[str, str]]:
    """Run (or resume) the protocol in ``out``; returns the rows of the protocol.

    The folder is locked for the whole run: a second benchmark in it is an OutputError.
    """
    out.mkdir(parents=True, exist_ok=True)
    with folder_lock(out):
        return _run_locked(protocol, out, workers, ray_address, progress)


def _run_locked(
    protocol: Protocol, out: Path, workers: int, ray_address: str | None, progress: bool
) -> list[dict[str, str]]:
    from tqdm import tqdm

    from ipp3d.evaluation.report import write_reports

    log = prepare_folder(protocol, out)
    done = log.done_keys()
    todo = [s for s in protocol.specs() if s.key not in done]
    total = protocol.worlds * protocol.trials * len(protocol.planners)
    grid = tuple(float(v) for v in protocol.curve_grid())
    bar = tqdm(
        total=total,
        initial=total - len(todo),
        desc="missions",
        unit="mission",
        disable=not progress,
        smoothing=0.1,
    )
    errors = 0

    def on_row(row: dict[str, Any]) -> None:
        nonlocal errors
        log.append(row)
        errors += bool(row.get("error"))
        bar.update(1)
        if errors:
            bar.set_postfix(errors=errors, refresh=False)

    try:
        if ray_address:
            run_ray(todo, grid, ray_address, on_row)
        else:
            run_local(todo, grid, workers, on_row)
    finally:
        bar.close()
    rows = select_rows(log.rows, protocol)
    write_reports(protocol, rows, out)
    return rows


def select_rows(rows: list[dict[str, str]], protocol: Protocol) -> list[dict[str, str]]:
    """The rows of ``missions.csv`` that belong to this protocol's planners/worlds/trials."""
    wanted = {s.key for s in protocol.specs()}
    return [r for r in rows if (r["planner"], int(r["world_seed"]), int(r["trial"])) in wanted]
