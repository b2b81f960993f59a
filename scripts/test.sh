#!/usr/bin/env bash
# Set up, lint, then run the test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
.venv/bin/ruff check src tests benchmarks examples
.venv/bin/ruff format --check src tests benchmarks examples
# small matrices: multi-threaded BLAS only adds latency (see src/ipp3d/cli/main.py)
export OPENBLAS_NUM_THREADS=1
exec .venv/bin/python -m pytest -q "$@"
