"""The thesis's error statistics kept up to date sample by sample, for a live run.

The same definitions as :func:`sojourn.plugins.evaluator.metrics.evaluate`: the ground truth is
expressed in the frame of its first pose (planar part), each estimate sample is paired with the
truth interpolated linearly at its stamp (never extrapolated: a sample waits until the truth has
passed it), and mean and σ with 1/n are accumulated by Welford's update (Knuth, TAOCP vol. 2,
§4.2.2), which gives eqs. 7.1 and 7.2 without keeping the samples.
"""

from __future__ import annotations

import bisect
import math
from collections import deque
from dataclasses import dataclass, field


@dataclass
class Welford:
    n: int = 0
    mean: float = 0.0
    m2: float = 0.0

    def add(self, x: float) -> None:
        self.n += 1
        d = x - self.mean
        self.mean += d / self.n
        self.m2 += d * (x - self.mean)

    @property
    def std(self) -> float:
        """σ with 1/n (eq. 7.2)."""
        return math.sqrt(self.m2 / self.n) if self.n else math.nan


@dataclass
class RunningError:
    """Feed it truth and estimate samples in any interleaving; read ``x``, ``y``, ``norm``."""

    window_s: float = 30.0          # truth kept for late estimates, s
    max_pending: int = 2000         # estimates waiting for the truth to pass them
    x: Welford = field(default_factory=Welford)
    y: Welford = field(default_factory=Welford)
    norm: Welford = field(default_factory=Welford)
    max_norm: float = 0.0
    last: tuple[float, float] = (math.nan, math.nan)
    last_stamp: int = 0
    skipped: int = 0                # estimates before the truth began or older than its window

    def __post_init__(self) -> None:
        self._start: tuple[float, float, float] | None = None   # x, y, yaw of the truth's first pose
        self._stamps: deque[int] = deque()
        self._xy: deque[tuple[float, float]] = deque()
        self._pending: deque[tuple[int, float, float]] = deque(maxlen=self.max_pending)

    def add_truth(self, stamp: int, x: float, y: float, yaw: float) -> bool:
        """False (ignored) for a stamp not after the previous truth sample."""
        if self._stamps and stamp <= self._stamps[-1]:
            return False
        if self._start is None:
            self._start = (x, y, yaw)
        x0, y0, yaw0 = self._start
        c, s = math.cos(yaw0), math.sin(yaw0)
        dx, dy = x - x0, y - y0
        self._stamps.append(stamp)
        self._xy.append((c * dx + s * dy, -s * dx + c * dy))   # in the start frame
        oldest = stamp - int(self.window_s * 1e9)
        while len(self._stamps) > 2 and self._stamps[1] < oldest:
            self._stamps.popleft()
            self._xy.popleft()
        self._drain()
        return True

    def add_estimate(self, stamp: int, x: float, y: float) -> None:
        if len(self._pending) == self._pending.maxlen:
            self.skipped += 1                  # the oldest waiting one falls out
        self._pending.append((stamp, x, y))
        self._drain()

    def _drain(self) -> None:
        if not self._stamps:
            return
        newest, waiting = self._stamps[-1], []
        while self._pending:
            item = self._pending.popleft()
            if item[0] > newest:
                waiting.append(item)
            elif item[0] < self._stamps[0]:
                self.skipped += 1
            else:
                self._add(*item)
        self._pending.extend(waiting)

    def _add(self, stamp: int, x: float, y: float) -> None:
        i = bisect.bisect_left(self._stamps, stamp)
        if self._stamps[i] == stamp:
            gx, gy = self._xy[i]
        else:
            t0, t1 = self._stamps[i - 1], self._stamps[i]
            f = (stamp - t0) / (t1 - t0)
            (ax, ay), (bx, by) = self._xy[i - 1], self._xy[i]
            gx, gy = ax + f * (bx - ax), ay + f * (by - ay)
        ex, ey = gx - x, gy - y
        n = math.hypot(ex, ey)
        self.x.add(ex)
        self.y.add(ey)
        self.norm.add(n)
        self.max_norm = max(self.max_norm, n)
        self.last, self.last_stamp = (ex, ey), max(self.last_stamp, stamp)

    @property
    def count(self) -> int:
        return self.norm.n

    @property
    def pending(self) -> int:
        """Estimates newer than the newest truth, waiting for it."""
        return len(self._pending)
