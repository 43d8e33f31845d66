"""The run's clock: wall time, or simulated time driven by Clock messages on the ``clock`` key.

Every stamp and timer in a node follows its clock, so a replayed recording or a simulator
running faster or slower than real time drives the whole graph consistently, as ROS's
``use_sim_time`` does.
"""

from __future__ import annotations

import threading
import time
from typing import Callable, Literal

ClockSource = Literal["wall", "sim"]
CLOCK_KEY = "clock"


class Clock:
    """Nanoseconds of the run's clock. ``sim`` clocks read 0 until the first Clock message."""

    def __init__(self, source: ClockSource = "wall"):
        self.source = source
        self._sim_ns = 0
        self._lock = threading.Lock()
        self._listeners: list[Callable[[], None]] = []

    @property
    def is_sim(self) -> bool:
        return self.source == "sim"

    def now(self) -> int:
        if self.source == "wall":
            return time.time_ns()
        with self._lock:
            return self._sim_ns

    def set_sim_time(self, ns: int) -> None:
        """Advance simulated time (called for each Clock message). A jump backwards, as when a
        replay restarts, is accepted: the newest message is the truth."""
        with self._lock:
            self._sim_ns = int(ns)
        for wake in self._listeners:
            wake()

    def on_change(self, wake: Callable[[], None]) -> None:
        self._listeners.append(wake)

    def seconds_until(self, deadline_ns: int) -> float | None:
        """Wall seconds to wait for ``deadline_ns``; None when only a Clock message can tell."""
        if self.source == "sim":
            return None
        return max(0.0, (deadline_ns - time.time_ns()) / 1e9)
