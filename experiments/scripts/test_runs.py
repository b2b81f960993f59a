"""List every test-protocol run ever committed: date, planner and model, figure.

    .venv/bin/python experiments/scripts/test_runs.py [--out experiments/results/test-runs]

Scans every benchmark folder (a ``protocol.json`` beside a ``missions.csv``) and every
noise-levels folder (``benchmarks/noise_levels.py``: a ``noise_levels.md`` beside a
``missions.csv`` with a ``level`` column; each planner and level is one run) under the
given roots and keeps those measured on evaluation worlds (first world seed below
100,000 and outside the selection range 2000-2029). For each version of each folder's
``missions.csv`` in the git history (a folder re-run and committed again counts once per
version), it reports the commit date, the planner with its options (an ``rl`` recorded
without a model flew the default of that day, read from that commit's code), worlds x
trials and the mean % discovered with its standard error over worlds. Writes
``test-runs.csv`` and ``test-runs.md``.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import re
import subprocess
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DEFAULT_ROOTS = ("experiments/results",)
SELECTION_SEEDS = range(2000, 2030)
"""World seeds used for selection; runs there are validation, not test."""
EVALUATION_LIMIT = 100_000
"""World seeds at or above this are training or selection worlds."""
CODE_WITH_DEFAULT = (
    "src/ipp3d/shipped.py",
    "src/ipp3d/policy/checkpoint.py",
    "src/ipp3d/planners/rl.py",
)
"""Files that have held ``SHIPPED_POLICY``, the default model of ``rl``, over time."""
COLUMNS = (
    "date",
    "commit",
    "folder",
    "scenario",
    "planner",
    "options",
    "worlds",
    "trials",
    "missions",
    "discovered_pct",
    "sem_over_worlds",
)


def git(*args: str) -> str:
    return subprocess.run(
        ["git", *args], cwd=ROOT, check=True, capture_output=True, text=True
    ).stdout


def default_model(commit: str) -> str:
    """The default model of ``rl`` in the code of ``commit`` (or ``?`` if not found)."""
    for path in (
        "src/ipp3d/shipped.py",
        "src/ipp3d/policy/checkpoint.py",
        "src/ipp3d/planners/rl.py",
    ):
        try:
            text = git("show", f"{commit}:{path}")
        except subprocess.CalledProcessError:
            continue
        m = re.search(r'^SHIPPED_POLICY\s*=\s*"([^"]+)"', text, flags=re.MULTILINE)
        if m:
            return m.group(1)
    return "?"


def versions(csv_path: Path) -> list[tuple[str, str, str]]:
    """(commit, date, path at that commit) of every committed version, oldest first."""
    out = git(
        "log", "--follow", "--name-only", "--format=@%H %ad", "--date=short", "--", str(csv_path)
    )
    found, commit, date = [], "", ""
    for line in out.splitlines():
        if line.startswith("@"):
            commit, date = line[1:].split()
        elif line.strip():
            found.append((commit, date, line.strip()))
    return found[::-1]


def rows_at(commit: str, path: str) -> list[dict[str, str]]:
    try:
        text = git("show", f"{commit}:{path}")
    except subprocess.CalledProcessError:
        return []
    return list(csv.DictReader(io.StringIO(text)))


def protocol_at(commit: str, path: str) -> dict | None:
    try:
        return json.loads(git("show", f"{commit}:{path}"))
    except (subprocess.CalledProcessError, json.JSONDecodeError):
        return None


def is_test(seed0: int) -> bool:
    return seed0 < EVALUATION_LIMIT and seed0 not in SELECTION_SEEDS


def summary(per_world: dict[int, list[float]]) -> tuple[int, int, float, float]:
    """Worlds, trials per world, mean over worlds and its standard error."""
    means = [sum(v) / len(v) for v in per_world.values()]
    n = len(means)
    mean = sum(means) / n
    sem = math.sqrt(sum((m - mean) ** 2 for m in means) / (n - 1) / n) if n > 1 else math.nan
    return n, max(len(v) for v in per_world.values()), mean, sem


NOISE_TITLE = re.compile(r"^# Noise levels \(([^,]+),")
"""The scenario in the first line of a ``noise_levels.md``."""


def noise_records(roots: list[Path]) -> list[dict[str, object]]:
    """The runs of every committed version of every noise-levels folder."""
    out: list[dict[str, object]] = []
    for root in roots:
        for md in sorted(root.rglob("noise_levels.md")):
            folder = md.parent
            if not (folder / "missions.csv").is_file():
                continue
            for commit, date, path in versions((folder / "missions.csv").relative_to(ROOT)):
                try:
                    title = git("show", f"{commit}:{Path(path).parent / 'noise_levels.md'}")
                except subprocess.CalledProcessError:
                    continue
                m = NOISE_TITLE.match(title)
                scenario = m.group(1) if m else "?"
                groups: dict[tuple[str, str], dict[int, list[float]]] = defaultdict(
                    lambda: defaultdict(list)
                )
                for r in rows_at(commit, path):
                    groups[(r["planner"], r["level"])][int(r["world"])].append(
                        float(r["discovered_pct"])
                    )
                for (spec, level), per_world in groups.items():
                    if not is_test(min(per_world)):
                        continue
                    name, _, rest = spec.partition("[")
                    opts = rest.removesuffix("]").replace(";", ", ")
                    if name == "rl" and "model=" not in opts:
                        opts = ", ".join(
                            o for o in (opts, f"model={default_model(commit)} (default then)") if o
                        )
                    n, trials, mean, sem = summary(per_world)
                    out.append(
                        {
                            "date": date,
                            "commit": commit[:7],
                            "folder": str(folder.relative_to(ROOT)),
                            "scenario": f"{scenario} ({level} camera noise)"
                            if level != "voxel"
                            else f"{scenario} (voxel camera)",
                            "planner": name,
                            "options": opts,
                            "worlds": n,
                            "trials": trials,
                            "missions": sum(len(v) for v in per_world.values()),
                            "discovered_pct": round(mean, 2),
                            "sem_over_worlds": round(sem, 2),
                        }
                    )
    return out


def records(roots: list[Path]) -> list[dict[str, object]]:
    out: list[dict[str, object]] = noise_records(roots)
    for root in roots:
        for proto_file in sorted(root.rglob("protocol.json")):
            folder = proto_file.parent
            if not (folder / "missions.csv").is_file():
                continue
            for commit, date, path in versions((folder / "missions.csv").relative_to(ROOT)):
                proto = protocol_at(commit, str(Path(path).parent / "protocol.json"))
                if proto is None or not is_test(int(proto["seed0"])):
                    continue
                rows = rows_at(commit, path)
                by_planner: dict[str, list[dict[str, str]]] = defaultdict(list)
                for r in rows:
                    if not r.get("error"):
                        by_planner[r["planner"]].append(r)
                planners = proto.get("planners", {})
                if isinstance(planners, list):
                    planners = {p: {} for p in planners}
                for name, ok in by_planner.items():
                    opts = dict(planners.get(name) or {})
                    if name == "rl" and "model" not in opts:
                        opts["model"] = f"{default_model(commit)} (default then)"
                    per_world: dict[int, list[float]] = defaultdict(list)
                    for r in ok:
                        per_world[int(r["world_seed"])].append(float(r["discovered_pct"]))
                    means = [sum(v) / len(v) for v in per_world.values()]
                    n = len(means)
                    mean = sum(means) / n
                    sem = (
                        math.sqrt(sum((m - mean) ** 2 for m in means) / (n - 1) / n)
                        if n > 1
                        else float("nan")
                    )
                    trials = max(len(v) for v in per_world.values())
                    out.append(
                        {
                            "date": date,
                            "commit": commit[:7],
                            "folder": str(folder.relative_to(ROOT)),
                            "scenario": proto["scenario"],
                            "planner": name,
                            "options": ", ".join(f"{k}={v}" for k, v in opts.items()),
                            "worlds": n,
                            "trials": trials,
                            "missions": len(ok),
                            "discovered_pct": round(mean, 2),
                            "sem_over_worlds": round(sem, 2),
                        }
                    )
    # a folder committed again with other planners' rows changed keeps this planner's run
    seen: set[tuple[object, ...]] = set()
    unique = []
    for r in out:
        key = (r["folder"], r["planner"], r["options"], r["missions"], r["discovered_pct"])
        if key not in seen:
            seen.add(key)
            unique.append(r)
    unique.sort(key=lambda r: (str(r["date"]), str(r["folder"]), str(r["planner"])))
    return unique


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("roots", nargs="*", default=list(DEFAULT_ROOTS))
    ap.add_argument("--out", type=Path, default=Path("experiments/results/test-runs"))
    args = ap.parse_args()
    recs = records([ROOT / r for r in args.roots])
    out = ROOT / args.out
    out.mkdir(parents=True, exist_ok=True)
    with (out / "test-runs.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS)
        w.writeheader()
        w.writerows(recs)
    lines = [
        "| date | planner | options | scenario | worlds × trials "
        "| % discovered ± s.e. (worlds) | folder |",
        "|---|---|---|---|---:|---:|---|",
    ]
    for r in recs:
        lines.append(
            f"| {r['date']} | {r['planner']} | {r['options']} | {r['scenario']} | "
            f"{r['worlds']} × {r['trials']} | "
            f"{r['discovered_pct']:.2f} ± {r['sem_over_worlds']:.2f} | "
            f"`{r['folder']}` ({r['commit']}) |"
        )
    (out / "test-runs.md").write_text("\n".join(lines) + "\n")
    print(f"{len(recs)} test runs -> {out}/test-runs.md")


if __name__ == "__main__":
    main()
