"""Paired comparisons of planners measured on the same worlds.

Two planners benchmarked on the same test worlds differ far less from world to world than
their spreads suggest: a hard world is hard for both. Comparing the per-world means
removes that shared part. For every world both planners ran (a world's mean over its
trials, missions with an error left out), the difference ``planner - baseline`` in %
discovered is taken; the result is the mean of those differences, its standard error
(sample standard deviation over ``sqrt(worlds)``) and on how many worlds the planner
was better, equal or worse. The trials of one world need not match: a search planner run
with 2 trials per world is compared with a 20-trial run on the same worlds.
"""

from __future__ import annotations

import dataclasses
import math
from collections import defaultdict
from typing import Any

import numpy as np

from ipp3d.errors import ConfigError

TIE_PCT = 1e-9
"""Per-world differences within this many points count as ties."""


@dataclasses.dataclass(frozen=True)
class PairedDifference:
    """``planner - baseline`` in % discovered over the worlds both ran."""

    planner: str
    baseline: str
    worlds: int
    """Worlds both planners have at least one successful mission on."""
    mean: float
    """Mean of the per-world differences (points of % discovered)."""
    sem: float
    """Standard error of that mean (NaN with a single world)."""
    better: int
    equal: int
    worse: int

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready fields (NaN as None)."""
        out = dataclasses.asdict(self)
        out["sem"] = None if math.isnan(self.sem) else round(self.sem, 4)
        out["mean"] = round(self.mean, 4)
        return out


def world_means(rows: list[dict[str, str]], planner: str) -> dict[int, float]:
    """Mean % discovered per world seed of ``planner`` (missions with an error left out)."""
    per_world: dict[int, list[float]] = defaultdict(list)
    for r in rows:
        if r["planner"] == planner and not r["error"]:
            per_world[int(r["world_seed"])].append(float(r["discovered_pct"]))
    return {w: float(np.mean(v)) for w, v in per_world.items()}


def paired_difference(rows: list[dict[str, str]], planner: str, baseline: str) -> PairedDifference:
    """Paired ``planner - baseline`` over their common worlds (see the module doc)."""
    a, b = world_means(rows, planner), world_means(rows, baseline)
    common = sorted(a.keys() & b.keys())
    if not common:
        raise ConfigError(
            f"{planner!r} and {baseline!r} share no world with a successful mission; a "
            "paired comparison needs the same world seeds"
        )
    diff = np.array([a[w] - b[w] for w in common])
    sem = float(diff.std(ddof=1) / math.sqrt(diff.shape[0])) if diff.shape[0] > 1 else math.nan
    return PairedDifference(
        planner=planner,
        baseline=baseline,
        worlds=len(common),
        mean=float(diff.mean()),
        sem=sem,
        better=int((diff > TIE_PCT).sum()),
        equal=int((np.abs(diff) <= TIE_PCT).sum()),
        worse=int((diff < -TIE_PCT).sum()),
    )


def paired_table(differences: list[PairedDifference]) -> str:
    """Markdown table of paired differences against one baseline."""
    if not differences:
        return ""
    lines = [
        f"Paired against `{differences[0].baseline}` (per-world means; mean of the "
        "differences ± its standard error):",
        "",
        "| planner | worlds | difference (points) | better / equal / worse |",
        "|---|---:|---:|---:|",
    ]
    for d in differences:
        sem = "n/a" if math.isnan(d.sem) else f"{d.sem:.2f}"
        lines.append(
            f"| {d.planner} | {d.worlds} | {d.mean:+.2f} ± {sem} | "
            f"{d.better} / {d.equal} / {d.worse} |"
        )
    return "\n".join(lines) + "\n"
