"""Two runs of the same missions (two code versions, two settings), paired mission by mission.

Reads two ``missions.csv`` files with the same rows (as ``benchmarks/noise_levels.py``
writes them), pairs the rows on ``--keys`` and reports, per ``--group`` and over all
rows, the mean of ``B - A`` for each of ``--fields`` with its standard error over the
pairs, a bootstrap 95 % interval of that mean (pairs resampled, ``--bootstrap`` times,
seed 0) and how many pairs differ at all.

    .venv/bin/python experiments/scripts/paired_csv.py A/missions.csv B/missions.csv \\
        --out experiments/results/some-check [--keys planner,level,world,trial]
        [--group planner,level] [--fields discovered_pct,map_occupied_iou,collisions]
        [--exclude level=voxel] [--bootstrap 10000]

Writes ``paired.md`` and ``paired.json`` to ``--out``.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
from collections import defaultdict
from pathlib import Path

import numpy as np

from ipp3d.io import atomic_write_text


def load(path: Path, keys: list[str]) -> dict[tuple[str, ...], dict[str, str]]:
    """The rows of a missions.csv by their key (SystemExit on a repeated key)."""
    rows: dict[tuple[str, ...], dict[str, str]] = {}
    with path.open(newline="") as f:
        for row in csv.DictReader(f):
            key = tuple(row[k] for k in keys)
            if key in rows:
                raise SystemExit(f"{path}: key {key} appears twice; add a --keys column")
            rows[key] = row
    return rows


def summary(diffs: list[float], resamples: int) -> dict[str, float]:
    """Mean, standard error over pairs, bootstrap 95 % interval of the mean, pairs and
    pairs that differ."""
    d = np.asarray(diffs, dtype=np.float64)
    n = d.size
    se = float(d.std(ddof=1) / math.sqrt(n)) if n > 1 else 0.0
    rng = np.random.default_rng(0)
    means = d[rng.integers(0, n, size=(resamples, n))].mean(axis=1)
    low, high = np.quantile(means, [0.025, 0.975])
    return {
        "mean": float(d.mean()),
        "se": se,
        "ci_low": float(low),
        "ci_high": float(high),
        "pairs": n,
        "differ": int((d != 0).sum()),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("a", type=Path, help="missions.csv of run A (the reference)")
    ap.add_argument("b", type=Path, help="missions.csv of run B")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--keys", default="planner,level,world,trial")
    ap.add_argument("--group", default="planner,level")
    ap.add_argument("--fields", default="discovered_pct,map_occupied_iou,collisions")
    ap.add_argument("--exclude", default="", help="COLUMN=VALUE rows to leave out")
    ap.add_argument("--bootstrap", type=int, default=10000, help="resamples of the interval")
    args = ap.parse_args()
    exclude = tuple(args.exclude.split("=", 1)) if args.exclude else None
    keys, group, fields = (v.split(",") for v in (args.keys, args.group, args.fields))
    a, b = load(args.a, keys), load(args.b, keys)
    if set(a) != set(b):
        raise SystemExit(f"the runs hold different missions ({len(set(a) ^ set(b))} unpaired)")
    result: dict[str, dict[str, dict[str, float]]] = {}
    for field in fields:
        groups: dict[str, list[float]] = defaultdict(list)
        for key, row in a.items():
            if exclude and row[exclude[0]] == exclude[1]:
                continue
            if row[field] == "" or b[key][field] == "":
                continue  # a figure this row does not have (the voxel camera's map IoU)
            diff = float(b[key][field]) - float(row[field])
            groups[" / ".join(row[g] for g in group)].append(diff)
        groups["all"] = [d for diffs in list(groups.values()) for d in diffs]
        result[field] = {name: summary(d, args.bootstrap) for name, d in groups.items()}
    lines = [f"# {args.b.parent.name} against {args.a.parent.name}, paired per mission", ""]
    for field, table in result.items():
        lines += [f"## {field} (B - A)", ""]
        lines += ["| rows | mean | SE | 95 % interval | pairs | differ |"]
        lines.append("|---|---:|---:|---|---:|---:|")
        for name, s in table.items():
            lines.append(
                f"| {name} | {s['mean']:+.3f} | {s['se']:.3f} "
                f"| [{s['ci_low']:+.3f}, {s['ci_high']:+.3f}] | {s['pairs']} | {s['differ']} |"
            )
        lines.append("")
    text = "\n".join(lines)
    print(text)
    atomic_write_text(args.out / "paired.md", text)
    atomic_write_text(args.out / "paired.json", json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
