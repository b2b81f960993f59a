#!/usr/bin/env bash
# Set up, lint, type-check, then run the test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
.venv/bin/ruff check src tests benchmarks examples
.venv/bin/ruff format --check src tests benchmarks examples
.venv/bin/mypy src/ipp3d
# small matrices: multi-threaded BLAS only adds latency (see src/ipp3d/cli/main.py)
export OPENBLAS_NUM_THREADS=1
# the tests run in TEST_WORKERS processes (pytest-xdist; default 2, one per core of the
# reference machine; 0 runs them in this process); the Ray tests share one of them
# (tests/conftest.py), so no worker's local Ray instance meets another worker's test
exec .venv/bin/python -m pytest -q -n "${TEST_WORKERS:-2}" --dist loadgroup "$@"
