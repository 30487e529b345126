"""Clocks. Only sources, the robot port and the runtime loop read one; algorithms receive `t_ns`."""
from __future__ import annotations

import time
from typing import Protocol


class Clock(Protocol):
    def now_ns(self) -> int:
        """Current time in integer nanoseconds."""
        ...


class MonotonicClock:
    """The live clock: `time.monotonic_ns()`."""

    def now_ns(self) -> int:
        return time.monotonic_ns()


class ManualClock:
    """A clock for replay and tests: time moves only when told to."""

    def __init__(self, t_ns: int = 0) -> None:
        self._t_ns = int(t_ns)

    def now_ns(self) -> int:
        return self._t_ns

    def set_ns(self, t_ns: int) -> None:
        if t_ns < self._t_ns:
            raise ValueError(f"ManualClock cannot go backwards ({t_ns} < {self._t_ns})")
        self._t_ns = int(t_ns)

    def advance_ns(self, dt_ns: int) -> None:
        self.set_ns(self._t_ns + int(dt_ns))
