"""Shared fixtures: small worlds that build in milliseconds."""

from __future__ import annotations

import os

# small matrices: multi-threaded BLAS only adds latency (set before numpy loads)
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import pytest

from ipp3d.world import World, random_orchard


@pytest.fixture(scope="session")
def test_world() -> World:
    """A random test-layout orchard (seed 1000, the first benchmark world)."""
    return World(random_orchard(1000))


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Run every Ray test in one xdist worker (``--dist loadgroup``, scripts/test.sh): a
    local Ray instance of one worker would otherwise be found by another worker's test of
    ``--ray-address auto``, which must find none."""
    for item in items:
        if item.get_closest_marker("ray") is not None:
            item.add_marker(pytest.mark.xdist_group("ray"))
