"""Small plugins the tests launch as real processes (`plugin: fixture_plugins:Name`)."""

from __future__ import annotations

import os
import sys
import time

import numpy as np
from pydantic import BaseModel, Field

from sojourn.core.plugin import Input, Output, Plugin
from sojourn.plugins.sojourner import DriveCommand
from sojourn.schemas import Header, LaserScan, PoseStamped


class Relay(Plugin):
    """Republishes each scan on `out` and counts them."""

    inputs = {"scan": Input(LaserScan, queue=100)}
    outputs = {"out": Output(LaserScan)}

    def on_scan(self, msg: LaserScan) -> None:
        self.publish("out", msg)


class SlowSink(Plugin):
    """Takes `delay_s` per message: its keep-last queue must drop the oldest."""

    class Params(BaseModel):
        delay_s: float = 0.05
        queue: int = 2

    inputs = {"scan": Input(LaserScan, queue=2)}

    def on_scan(self, msg: LaserScan) -> None:
        time.sleep(self.params.delay_s)


class SlowByteSink(SlowSink):
    """A SlowSink whose queue is deep in messages but holds only ~4 kB of payload."""

    inputs = {"scan": Input(LaserScan, queue=1000, queue_bytes=4000)}


class Crasher(Plugin):
    """Exits with `code` (or raises, with code -1) after `after_s` seconds; with `once_marker`,
    only when that file does not exist yet (it creates it), so a respawned one stays up."""

    class Params(BaseModel):
        after_s: float = 0.3
        code: int = 3
        once_marker: str = ""

    def on_start(self) -> None:
        self.t0 = time.monotonic()
        if self.params.once_marker:
            if os.path.exists(self.params.once_marker):
                return
            open(self.params.once_marker, "w").close()
        self.every(0.05, self.check)

    def check(self) -> None:
        if time.monotonic() - self.t0 >= self.params.after_s:
            if self.params.code < 0:
                raise RuntimeError("deliberate crash")
            sys.stdout.flush()
            os._exit(self.params.code)


class Ticker(Plugin):
    """Publishes a PoseStamped stamped with the run's clock every `period_s`."""

    class Params(BaseModel):
        period_s: float = Field(0.1, gt=0)

    outputs = {"tick": Output(PoseStamped)}

    def on_start(self) -> None:
        self.every(self.params.period_s, lambda: self.publish("tick", PoseStamped(header=Header(stamp=self.now()))))


class Stubborn(Plugin):
    """Ignores SIGINT and SIGTERM: the launcher has to escalate to SIGKILL."""

    def on_start(self) -> None:
        import signal
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)


class Logger(Plugin):
    """Logs one info line per period (its records also go to the `log` key)."""

    def on_start(self) -> None:
        self.n = 0
        self.every(0.1, self.tick)

    def tick(self) -> None:
        self.n += 1
        self.log.info("tick %d", self.n)


__all__ = ["Crasher", "Logger", "Relay", "SlowSink", "Stubborn", "Ticker"]


class SlowSampler(Plugin):
    """A lockstep member that takes `delay_s` of wall time per sample (every `period_s` of sim
    time) and publishes the sample's stamp on `sample`; with `die_at_s` > 0 the process ends
    (status 3) at its first sample at or after that sim time."""

    class Params(BaseModel):
        period_s: float = Field(0.25, gt=0)
        delay_s: float = Field(0.2, ge=0)
        die_at_s: float = 0.0

    outputs = {"sample": Output(PoseStamped)}

    def on_start(self) -> None:
        from sojourn.core.lockstep import SampleSchedule
        self.schedule = SampleSchedule(self, self.params.period_s, self.sample)

    def sample(self, stamp: int) -> None:
        if 0 < self.params.die_at_s <= stamp / 1e9:
            sys.stdout.flush()
            os._exit(3)
        time.sleep(self.params.delay_s)
        self.publish("sample", PoseStamped(header=Header(stamp=stamp)))


class LockstepDriver(Plugin):
    """A commanding lockstep member that drives every wheel at `wheel_velocity` (rad/s, no steering)
    from each of its times: an open-loop drive that is the same in every run, however loaded the
    machine (the simulator holds each time until the command stamped with it has come)."""

    class Params(BaseModel):
        period_s: float = Field(0.1, gt=0)
        wheel_velocity: float = 3.0

    outputs = {"drive": Output(DriveCommand)}

    def on_start(self) -> None:
        from sojourn.core.lockstep import SampleSchedule
        self.schedule = SampleSchedule(self, self.params.period_s, self.drive, commands=True, resend=self.drive)

    def drive(self, stamp: int) -> None:
        self.publish("drive", DriveCommand(header=Header(stamp=stamp), wheel_velocity=np.full(6, self.params.wheel_velocity),
                                           steering_angle=np.zeros(4)))
