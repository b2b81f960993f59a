#!/usr/bin/env bash
# Main job: set up, then fly one mission on a random test world and write out/.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
exec .venv/bin/ipp3d mission --planner rl --scenario random --seed 0 --budget 10 --out out/ "$@"
