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
