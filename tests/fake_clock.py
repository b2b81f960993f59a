"""A clock for tests of compute budgets: time moves only when told to."""

from __future__ import annotations


class FakeClock:
    """A clock that only moves when told to, or by ``tick`` seconds per read."""

    def __init__(self, tick: float = 0.0) -> None:
        self.now = 0.0
        self.tick = tick

    def __call__(self) -> float:
        t = self.now
        self.now += self.tick
        return t

    def advance(self, seconds: float) -> None:
        self.now += seconds
