"""Model selection: score every policy snapshot of a training run on validation worlds.

The protocol (defaults, as recorded for the shipped policy): the ``rl`` planner with each
snapshot's weights flies random-layout worlds at budget 10, one trial per world, mission
seed ``(world_seed, trial)`` exactly as ``ipp3d benchmark`` does. Another world family
(``scenario``, e.g. ``orchard-block`` with its own budget and mission config) and ``rl``
planner options (``options``, e.g. ``budget_horizon``) may be given; every snapshot then
flies with them.

1. Every snapshot (``RUN_DIR/snapshots/update-NNNNN.safetensors`` and the last checkpoint)
   is scored on set A, worlds ``seed0 .. seed0 + worlds - 1`` (2000–2009).
2. The ``top`` best on A and the last snapshot are also scored on set B, the next
   ``confirm_worlds`` worlds (2010–2029).
3. Of those, the snapshot with the best mean over A and B (2000–2029) is selected
   (ties: the earlier update).

Validation worlds never overlap the test worlds 1000–1024: the seeds must lie in the
reserved block 2000–2029 or at 1,000,000 and above (:func:`check_seeds`).

Each scored mission is appended to ``RUN_DIR/validation/missions.csv`` as one line,
flushed and synced, keyed by the snapshot's content hash, world and trial; a rerun skips
what is there (a partial or unreadable line is dropped and rescored), so an interrupted
validation resumes and a grown run only scores its new snapshots. The summary
``RUN_DIR/validation.csv`` (one row per snapshot, the columns of the shipped model's
record) and ``RUN_DIR/validation.md`` are rewritten atomically at the end.
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import io
import json
import math
import os
import re
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from ipp3d.errors import ConfigError
from ipp3d.evaluation.benchmark import CRASH_ERROR, run_spec, worker_init
from ipp3d.evaluation.folder import MissionSpec, canonical_config, check_mission_count
from ipp3d.io import atomic_write_bytes, atomic_write_text, write_csv
from ipp3d.mission.config import MissionConfig
from ipp3d.parallel import run_tasks
from ipp3d.seeding import (
    HIGH_VALIDATION_SEED0,
    TEST_SEED0,
    TEST_WORLDS,
    VALIDATION_SEED0,
    VALIDATION_SEEDS,
)

VALIDATION_WORLDS = 10
"""Worlds of set A, scored on every snapshot."""
CONFIRM_WORLDS = 20
"""Worlds of set B (right after set A), scored on the candidates only."""
TOP_CANDIDATES = 5
"""Best snapshots on set A that are also scored on set B (with the last one)."""
VALIDATION_BUDGET = 10.0
"""Mission budget of the validation protocol (the test protocol's)."""
SCENARIO = "random"
"""Default world family: the random layout of the test worlds (training uses the grid)."""
LOG_DIR = "validation"
"""Run sub-folder of the per-mission log and its protocol."""
MISSIONS_FILE = "missions.csv"
PROTOCOL_FILE = "protocol.json"
SUMMARY_FILE = "validation.csv"
TABLE_FILE = "validation.md"
SNAPSHOT_PATTERN = re.compile(r"^update-(\d+)\.safetensors$")
LOG_COLUMNS = (
    "digest",
    "snapshot",
    "update",
    "env_steps",
    "world_seed",
    "trial",
    "discovered_pct",
    "targets_found",
    "targets_total",
    "steps",
    "collisions",
)
_NUMERIC_COLUMNS = LOG_COLUMNS[2:]
_HEADER_LEN_BYTES = 8
"""A safetensors file starts with the little-endian length of its JSON header."""
_DIGEST_CHARS = 16
"""Hex characters of the SHA-256 that identify a snapshot's content."""
SUMMARY_DIGITS = 3
"""Decimals of the means in ``validation.csv``."""

Key = tuple[str, int, int]
"""(snapshot digest, world seed, trial) of one scored mission."""


def check_seeds(first: int, count: int) -> None:
    """ConfigError unless worlds ``first .. first + count - 1`` are validation worlds."""
    last = first + count - 1
    if first >= HIGH_VALIDATION_SEED0 or (first in VALIDATION_SEEDS and last in VALIDATION_SEEDS):
        return
    test = f"{TEST_SEED0}–{TEST_SEED0 + TEST_WORLDS - 1}"
    reserved = f"{VALIDATION_SEEDS.start}–{VALIDATION_SEEDS.stop - 1}"
    raise ConfigError(
        f"validation worlds {first}–{last}: model selection uses worlds {reserved} or seeds "
        f">= {HIGH_VALIDATION_SEED0}, never the test worlds {test} (check --seed0, --worlds, "
        "--confirm-worlds)"
    )


def rl_options(options: Mapping[str, Any]) -> dict[str, Any]:
    """``options`` checked as ``rl`` planner options, each value as the planner's config
    holds it (``budget_horizon=125`` is 125.0), sorted by name; ConfigError for an unknown
    key, a bad value or ``checkpoint`` (each snapshot is the checkpoint)."""
    from ipp3d.planners.base import planner_class

    if "checkpoint" in options:
        raise ConfigError(
            "planner option 'checkpoint': ipp3d validate flies each snapshot of RUN_DIR as "
            "the checkpoint; give the training run folder instead"
        )
    config = planner_class("rl").config_class.from_dict(dict(options), prefix="rl.").to_dict()
    return {key: config[key] for key in sorted(options)}


def _describe(scenario: Any, options: Any) -> str:
    """``scenario 'random', no planner options`` as an error message names a protocol."""
    if isinstance(options, dict) and options:
        opts = "planner options " + ", ".join(f"{k}={json.dumps(v)}" for k, v in options.items())
    else:
        opts = "no planner options" if not options else f"planner options {options!r}"
    return f"scenario {scenario!r}, {opts}"


@dataclasses.dataclass(frozen=True)
class ValidationProtocol:
    """Which worlds, trials and budget score the snapshots, and how many go to set B."""

    worlds: int = VALIDATION_WORLDS
    confirm_worlds: int = CONFIRM_WORLDS
    top: int = TOP_CANDIDATES
    seed0: int = VALIDATION_SEED0
    trials: int = 1
    budget: float = VALIDATION_BUDGET
    config: MissionConfig = dataclasses.field(default_factory=MissionConfig)
    scenario: str = SCENARIO
    """World family of the validation worlds (:func:`ipp3d.world.available_families`)."""
    options: dict[str, Any] = dataclasses.field(default_factory=dict)
    """``rl`` planner options every snapshot flies with (:func:`rl_options`; the
    ``checkpoint`` is each snapshot's)."""

    def __post_init__(self) -> None:
        if self.worlds < 1 or self.trials < 1 or self.top < 1:
            raise ConfigError("--worlds, --trials and --top must be >= 1")
        if self.confirm_worlds < 0:
            raise ConfigError("--confirm-worlds must be >= 0")
        if not (math.isfinite(self.budget) and self.budget > 0):
            raise ConfigError(f"--budget must be a finite number > 0, got {self.budget}")
        check_mission_count(1, self.worlds + self.confirm_worlds, self.trials)
        check_seeds(self.seed0, self.worlds + self.confirm_worlds)
        self.config.world_config(self.scenario)  # an unknown or misconfigured family fails now
        object.__setattr__(self, "options", rl_options(self.options))

    @property
    def set_a(self) -> range:
        """World seeds scored on every snapshot."""
        return range(self.seed0, self.seed0 + self.worlds)

    @property
    def set_b(self) -> range:
        """World seeds scored on the candidates."""
        return range(self.set_a.stop, self.set_a.stop + self.confirm_worlds)

    def fingerprint(self) -> dict[str, Any]:
        """What scores in a log depend on besides snapshot, world and trial.

        ``options`` is there only when some are given, so that the log of a protocol
        without any (all logs written before options existed) keeps its fingerprint.
        """
        out: dict[str, Any] = {
            "scenario": self.scenario,
            "budget": self.budget,
            "config": self.config.replace(budget=self.budget).to_dict(),
        }
        if self.options:
            out["options"] = dict(self.options)
        return out

    def column(self, worlds: range, name: str) -> str:
        """Summary column of a world set, e.g. ``val_a_2000_2009``."""
        return f"val_{name}_{worlds.start}_{worlds.stop - 1}"


@dataclasses.dataclass(frozen=True)
class Snapshot:
    """One policy file of a run."""

    path: Path
    label: str
    """Path relative to the run folder."""
    update: int
    env_steps: int
    digest: str
    """Leading hex digits of the file's SHA-256."""


def content_digest(path: Path) -> str:
    """Identity of a policy file's content: the SHA-256 of its header with sorted keys
    (the metadata order of a safetensors file varies between writes) and its tensor data."""
    data = Path(path).read_bytes()
    header_len = int.from_bytes(data[:_HEADER_LEN_BYTES], "little")
    header = json.loads(data[_HEADER_LEN_BYTES : _HEADER_LEN_BYTES + header_len])
    digest = hashlib.sha256(json.dumps(header, sort_keys=True).encode())
    digest.update(data[_HEADER_LEN_BYTES + header_len :])
    return digest.hexdigest()[:_DIGEST_CHARS]


def find_snapshots(run_dir: Path) -> list[Snapshot]:
    """Every snapshot of ``run_dir`` and its last checkpoint (once if they are the same
    file), sorted by update; each is checked as a policy file first."""
    from ipp3d.policy.checkpoint import POLICY_FILE, checkpoint_dir, read_policy_metadata
    from ipp3d.training.ppo import CHECKPOINT_DIR, SNAPSHOT_DIR

    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise ConfigError(f"{run_dir}: no such run folder")
    snap_dir = run_dir / SNAPSHOT_DIR
    paths = sorted(p for p in snap_dir.glob("update-*") if SNAPSHOT_PATTERN.match(p.name))
    last = checkpoint_dir(run_dir / CHECKPOINT_DIR) / POLICY_FILE
    if last.is_file():
        paths.append(last)
    if not paths:
        raise ConfigError(
            f"{run_dir}: no policy snapshots in {SNAPSHOT_DIR}/ and no {CHECKPOINT_DIR}/ "
            "(is it a training run folder?)"
        )
    found: dict[str, Snapshot] = {}
    for path in paths:
        _, counters = read_policy_metadata(path)
        digest = content_digest(path)
        match = SNAPSHOT_PATTERN.match(path.name)
        update = int(counters.get("update", match.group(1) if match else -1))
        label = path.relative_to(run_dir).as_posix()
        found.setdefault(
            digest, Snapshot(path, label, update, int(counters.get("env_steps", 0)), digest)
        )
    return sorted(found.values(), key=lambda s: (s.update, s.label))


# -- the per-mission log -----------------------------------------------------------------
class ScoreLog:
    """Append-only ``missions.csv`` of scored missions that survives being killed."""

    def __init__(self, folder: Path, protocol: ValidationProtocol) -> None:
        folder.mkdir(parents=True, exist_ok=True)
        self.path = folder / MISSIONS_FILE
        proto_path = folder / PROTOCOL_FILE
        fingerprint = json.loads(json.dumps(protocol.fingerprint()))
        if proto_path.exists():
            try:
                stored = json.loads(proto_path.read_text())
            except (json.JSONDecodeError, UnicodeDecodeError):
                raise ConfigError(f"{proto_path}: corrupt protocol file") from None
            if not isinstance(stored, dict):
                raise ConfigError(f"{proto_path}: corrupt protocol file")
            if "config" in stored:
                stored["config"] = canonical_config(stored["config"], proto_path)
            # both ways: a key only the log has (its options) differs as well
            keys = set(fingerprint) | set(stored)
            diff = sorted(k for k in keys if stored.get(k) != fingerprint.get(k))
            if diff:
                there = _describe(stored.get("scenario"), stored.get("options", {}))
                here = _describe(protocol.scenario, protocol.options)
                detail = f"; it was scored with {there}, not {here}" if there != here else ""
                raise ConfigError(
                    f"{folder} holds scores of another protocol ({', '.join(diff)} differ)"
                    f"{detail}; move it away to validate with these settings"
                )
        else:
            atomic_write_text(proto_path, json.dumps(fingerprint, indent=2) + "\n")
        self.rows: dict[Key, dict[str, str]] = {}
        if self.path.exists():
            self._recover()
        else:
            atomic_write_text(self.path, ",".join(LOG_COLUMNS) + "\n")

    def _recover(self) -> None:
        lines = self.path.read_bytes().split(b"\n")
        complete, tail = lines[:-1], lines[-1]  # text after the last newline is partial
        if not complete or complete[0] != ",".join(LOG_COLUMNS).encode():
            raise ConfigError(f"{self.path}: not a validation log written by ipp3d validate")
        good = [complete[0].decode()]
        for data in complete[1:]:
            try:  # a damaged byte costs its row (scored again), not the log
                line = data.decode("utf-8")
            except UnicodeDecodeError:
                continue
            fields = next(csv.reader([line]), None)
            if not fields or len(fields) != len(LOG_COLUMNS):
                continue
            row = dict(zip(LOG_COLUMNS, fields, strict=True))
            try:
                for name in _NUMERIC_COLUMNS:
                    float(row[name])
                key = (row["digest"], int(row["world_seed"]), int(row["trial"]))
            except ValueError:
                continue
            if key not in self.rows:
                self.rows[key] = row
                good.append(line)
        if tail or len(good) != len(complete):
            atomic_write_text(self.path, "\n".join(good) + "\n")

    def append(self, row: dict[str, Any]) -> None:
        """Write one scored mission durably."""
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow([row[k] for k in LOG_COLUMNS])
        with self.path.open("a") as fh:
            fh.write(buf.getvalue())
            fh.flush()
            os.fsync(fh.fileno())
        record = {k: str(row[k]) for k in LOG_COLUMNS}
        self.rows[(record["digest"], int(record["world_seed"]), int(record["trial"]))] = record

    def scores(self, snapshot: Snapshot, worlds: range, trials: int) -> list[float] | None:
        """% discovered of every mission of ``snapshot`` on ``worlds`` (None if incomplete)."""
        out = []
        for w in worlds:
            for t in range(trials):
                row = self.rows.get((snapshot.digest, w, t))
                if row is None:
                    return None
                out.append(float(row["discovered_pct"]))
        return out


# -- running missions --------------------------------------------------------------------
Task = tuple[Snapshot, MissionSpec]


def _tasks(
    snapshots: Sequence[Snapshot], worlds: range, protocol: ValidationProtocol, log: ScoreLog
) -> list[Task]:
    config = protocol.config.replace(budget=protocol.budget).to_dict()
    tasks = []
    for snap in snapshots:
        options = {**protocol.options, "checkpoint": str(snap.path.resolve())}
        for w in worlds:
            for t in range(protocol.trials):
                if (snap.digest, w, t) not in log.rows:
                    spec = MissionSpec(
                        "rl", w, t, protocol.scenario, protocol.budget, config, options
                    )
                    tasks.append((snap, spec))
    return tasks


def _score(task: Task) -> dict[str, Any]:
    """The row of one scored mission (a worker's task)."""
    return run_spec(task[1], (task[1].budget,))


def _run_tasks(
    tasks: Sequence[Task], workers: int, on_done: Callable[[Snapshot, dict[str, Any]], None]
) -> None:
    """Score ``tasks`` in this process (``workers <= 1``) or a local process pool
    (:func:`ipp3d.parallel.run_tasks`); a mission whose worker keeps dying is a failure."""
    run_tasks(
        _score,
        tasks,
        workers,
        on_result=lambda task, row: on_done(task[0], row),
        on_crash=lambda task: on_done(
            task[0], {"world_seed": task[1].world_seed, "error": CRASH_ERROR}
        ),
        initializer=worker_init,
    )


# -- selection ---------------------------------------------------------------------------
@dataclasses.dataclass
class SnapshotScores:
    """The validation scores of one snapshot (None: set not scored completely)."""

    snapshot: Snapshot
    a: list[float] | None
    b: list[float] | None = None

    @property
    def mean_a(self) -> float | None:
        """Mean % discovered on set A."""
        return _mean(self.a)

    @property
    def mean_b(self) -> float | None:
        """Mean % discovered on set B."""
        return _mean(self.b)

    @property
    def mean_all(self) -> float | None:
        """Mean % discovered over every mission of sets A and B."""
        return _mean((self.a or []) + (self.b or [])) if self.a is not None else None


def _mean(values: list[float] | None) -> float | None:
    return sum(values) / len(values) if values else None


def candidates(scores: Sequence[SnapshotScores], top: int) -> list[SnapshotScores]:
    """The ``top`` best snapshots on set A and the last one (by update), in update order."""
    by_a = sorted(scores, key=lambda s: (-(s.mean_a or 0.0), s.snapshot.update))
    chosen = {id(s) for s in by_a[:top]}
    last = max(scores, key=lambda s: (s.snapshot.update, s.snapshot.label))
    chosen.add(id(last))
    return [s for s in scores if id(s) in chosen]


def select(pool: Sequence[SnapshotScores]) -> SnapshotScores:
    """The best mean over sets A and B (ties: the earlier update)."""
    return min(pool, key=lambda s: (-(s.mean_all or 0.0), s.snapshot.update))


@dataclasses.dataclass
class ValidationResult:
    """Every snapshot's scores, the candidates scored on set B and the selected one."""

    protocol: ValidationProtocol
    scores: list[SnapshotScores]
    candidates: list[SnapshotScores]
    selected: SnapshotScores
    failures: list[str]
    """Error messages of missions that failed (not logged: a rerun retries them)."""


def every_nth(snapshots: Sequence[Snapshot], every: int) -> list[Snapshot]:
    """The first of every ``every`` snapshots (in update order) and the last one.

    Positions, not update numbers, so that a run's snapshots keep their picks while more
    of them arrive; a run checkpointed every few minutes can so be scored as it trains
    at a fraction of the cost."""
    if every < 1:
        raise ConfigError(f"every must be an integer >= 1, got {every}")
    picked = [s for i, s in enumerate(snapshots) if i % every == 0]
    if snapshots and snapshots[-1] is not picked[-1]:
        picked.append(snapshots[-1])
    return picked


def validate_run(
    run_dir: Path,
    protocol: ValidationProtocol,
    workers: int = 1,
    progress: bool = True,
    every: int = 1,
) -> ValidationResult:
    """Score ``run_dir``'s snapshots (resuming its log), select one, write the summary.

    ``every`` > 1 scores only every ``every``-th snapshot and the last (:func:`every_nth`);
    the selection is then among those."""
    from tqdm import tqdm

    run_dir = Path(run_dir)
    snapshots = every_nth(find_snapshots(run_dir), every)
    log = ScoreLog(run_dir / LOG_DIR, protocol)
    failures: list[str] = []

    def score(pending: Sequence[Snapshot], worlds: range, desc: str) -> None:
        tasks = _tasks(pending, worlds, protocol, log)
        total = len(pending) * len(worlds) * protocol.trials
        bar = tqdm(
            total=total, initial=total - len(tasks), desc=desc, unit="mission", disable=not progress
        )

        def on_done(snap: Snapshot, row: dict[str, Any]) -> None:
            bar.update(1)
            if row.get("error"):
                failures.append(f"{snap.label} world {row['world_seed']}: {row['error']}")
                bar.set_postfix(errors=len(failures), refresh=False)
                return
            log.append(
                {
                    **row,
                    "digest": snap.digest,
                    "snapshot": snap.label,
                    "update": snap.update,
                    "env_steps": snap.env_steps,
                }
            )

        try:
            _run_tasks(tasks, workers, on_done)
        finally:
            bar.close()

    a, b = protocol.set_a, protocol.set_b
    score(snapshots, a, f"val A {a.start}–{a.stop - 1}")
    scores = [SnapshotScores(s, log.scores(s, a, protocol.trials)) for s in snapshots]
    complete = [s for s in scores if s.a is not None]
    if not complete:
        raise RuntimeError(f"no snapshot could be scored: {failures[0]}")
    pool = candidates(complete, protocol.top) if len(b) else complete
    if len(b):
        score([s.snapshot for s in pool], b, f"val B {b.start}–{b.stop - 1}")
    for s in scores:
        s.b = log.scores(s.snapshot, b, protocol.trials) if len(b) else None
    scored = [s for s in pool if not len(b) or s.b is not None]
    result = ValidationResult(protocol, scores, pool, select(scored or complete), failures)
    write_summary(run_dir, result)
    return result


# -- outputs -----------------------------------------------------------------------------
def _csv_value(value: float | None) -> str:
    return "" if value is None else str(round(value, SUMMARY_DIGITS))


def _md_value(value: float | None) -> str:
    return "" if value is None else f"{value:.2f}"


def write_summary(run_dir: Path, result: ValidationResult) -> None:
    """``validation.csv`` (one row per snapshot) and ``validation.md`` (the table)."""
    p = result.protocol
    col_a = p.column(p.set_a, "a")
    col_b = p.column(p.set_b, "b") if len(p.set_b) else None
    columns = ["update", "env_steps", col_a] + ([col_b] if col_b else [])
    rows = []
    for s in result.scores:
        row: dict[str, int | str] = {"update": s.snapshot.update, "env_steps": s.snapshot.env_steps}
        row[col_a] = _csv_value(s.mean_a)
        if col_b:
            row[col_b] = _csv_value(s.mean_b)
        rows.append(row)
    write_csv(run_dir / SUMMARY_FILE, columns, rows)
    atomic_write_text(run_dir / TABLE_FILE, table_markdown(run_dir, result))


def _span(worlds: range) -> str:
    return f"{worlds.start}–{worlds.stop - 1}"


def table_markdown(run_dir: Path, result: ValidationResult) -> str:
    """The validation table of a run, the selected snapshot in bold."""
    p = result.protocol
    a, b = p.set_a, p.set_b
    everything = range(a.start, b.stop if len(b) else a.stop)
    head = ["snapshot", "update", "interactions", f"A {_span(a)}"]
    if len(b):
        head += [f"B {_span(b)}", f"all {_span(everything)}"]
    if p.options:
        given = ", ".join(f"`{k}={json.dumps(v)}`" for k, v in p.options.items())
        planner = f"the `rl` planner with each snapshot and the planner options {given}"
    else:
        planner = "the `rl` planner (argmax) with each snapshot"
    lines = [
        f"# Validation of `{run_dir.name}`",
        "",
        f"% targets discovered by {planner}: "
        f"`{p.scenario}` worlds, budget {p.budget:g}, {p.trials} trial(s) per world. "
        f"Every snapshot on A; the {p.top} best on A and the last also on B; selected: the "
        f"best mean over {_span(everything)}.",
        "",
        "| " + " | ".join(head) + " |",
        "|---|" + "---:|" * (len(head) - 1),
    ]
    for s in result.scores:
        cells = [f"`{s.snapshot.label}`", str(s.snapshot.update), f"{s.snapshot.env_steps:,}"]
        cells.append(_md_value(s.mean_a))
        if len(b):
            cells += [_md_value(s.mean_b), _md_value(s.mean_all) if s.b is not None else ""]
        if s is result.selected:
            cells = [f"**{c}**" if c else c for c in cells]
        lines.append("| " + " | ".join(cells) + " |")
    sel = result.selected
    lines += [
        "",
        f"Selected: `{sel.snapshot.label}` (update {sel.snapshot.update}, "
        f"{sel.snapshot.env_steps:,} interactions), {_md_value(sel.mean_all)} % over "
        f"worlds {_span(everything)}.",
    ]
    return "\n".join(lines) + "\n"


RUN_RECORD_FILES = (
    "config.yaml",
    "metrics.csv",
    "imitation.csv",
    "training-curve.png",
    "validation.csv",
    "validation.md",
)
"""Files of a run folder that travel with a selected policy (a shipped model's record)."""


def copy_selected(result: ValidationResult, folder: Path, run_dir: Path | None = None) -> Path:
    """Copy the selected snapshot to ``folder/policy.safetensors`` (atomically), and the
    run's record (:data:`RUN_RECORD_FILES` that exist in ``run_dir``) beside it."""
    from ipp3d.policy.checkpoint import POLICY_FILE

    target = Path(folder) / POLICY_FILE
    atomic_write_bytes(target, result.selected.snapshot.path.read_bytes())
    if run_dir is not None:
        for name in RUN_RECORD_FILES:
            source = Path(run_dir) / name
            if source.is_file():
                atomic_write_bytes(Path(folder) / name, source.read_bytes())
    return target
