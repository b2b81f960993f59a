"""Shared fixtures: small worlds that build in milliseconds."""

from __future__ import annotations

import pytest

from ipp3d.world import World, random_orchard


@pytest.fixture(scope="session")
def test_world() -> World:
    """A random test-layout orchard (seed 1000, the first benchmark world)."""
    return World(random_orchard(1000))
