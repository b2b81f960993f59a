#!/usr/bin/env bash
# The measurements of the beyond-the-paper directions (docs/rl.md, docs/results.md).
#
#   bash scripts/beyond_evidence.sh [--workers N] STEP [STEP ...]
#
# Steps:
#   select:NAME   pick runs/NAME's best snapshot on the validation worlds (ipp3d validate,
#                 random layout, 2000-2029) and ship it as src/ipp3d/models/NAME
#   val:NAME      rl with model NAME on validation worlds 2000-2009 (1 trial, budget 10)
#                 of every layout family: random and the unseen clustered, rows, uneven;
#                 folders docs/results/beyond/val/NAME/FAMILY (val:dynamic-k20 is the
#                 shipped policy's reference; val:oracle and val:greedy run those planners)
#   compare:NAME  paired per-world comparison of val:NAME against val:dynamic-k20, per
#                 family (docs/results/beyond/val/NAME/FAMILY/vs-dynamic-k20)
#   test:NAME     the main protocol (25 test worlds x 20 trials) and the three unseen
#                 families (10 test worlds x 2 trials), as in docs/results.md
# Test worlds are used only by test:, for a model already chosen on the validation worlds.
set -euo pipefail
cd "$(dirname "$0")/.."
export OPENBLAS_NUM_THREADS=1
ipp3d=${IPP3D:-.venv/bin/ipp3d}
workers=1
if [ "${1:-}" = "--workers" ]; then
  workers=$2
  shift 2
fi
[ $# -ge 1 ] || { sed -n 2,18p "$0" >&2; exit 2; }
FAMILIES=(random clustered rows uneven)
VAL=(--seed0 2000 --worlds 10 --trials 1 --budget 10)

for step in "$@"; do
  echo "== $step"
  name=${step#*:}
  case "$step" in
    select:*)
      if [ -f "src/ipp3d/models/$name/policy.safetensors" ]; then
        echo "already shipped: src/ipp3d/models/$name"
        continue
      fi
      $ipp3d validate "runs/$name" --workers "$workers" --select-to "src/ipp3d/models/$name"
      ;;
    val:*)
      case "$name" in
        oracle | greedy) who=(--planners "$name") ;;
        *) who=(--planners rl --planner-option "rl.model=$name") ;;
      esac
      for f in "${FAMILIES[@]}"; do
        $ipp3d benchmark "${who[@]}" --scenario "$f" "${VAL[@]}" --workers "$workers" \
          --out "docs/results/beyond/val/$name/$f"
      done
      ;;
    compare:*)
      for f in "${FAMILIES[@]}"; do
        $ipp3d report "docs/results/beyond/val/dynamic-k20/$f" "docs/results/beyond/val/$name/$f" \
          --baseline "docs/results/beyond/val/dynamic-k20/$f" \
          --out "docs/results/beyond/val/$name/$f/vs-dynamic-k20"
      done
      ;;
    test:*)
      $ipp3d benchmark --planners rl --planner-option "rl.model=$name" --worlds 25 --trials 20 \
        --budget 10 --workers "$workers" --out "docs/results/beyond/test/$name/random"
      for f in clustered rows uneven; do
        $ipp3d benchmark --planners rl --planner-option "rl.model=$name" --scenario "$f" \
          --worlds 10 --trials 2 --budget 10 --workers "$workers" \
          --out "docs/results/beyond/test/$name/$f"
      done
      ;;
    *)
      echo "unknown step $step" >&2
      exit 2
      ;;
  esac
done
