"""Time, headers, the clock and log records."""

from __future__ import annotations

from typing import ClassVar

from pydantic import Field

from sojourn.core.message import Message

NS_PER_S = 1_000_000_000


class Time(Message):
    """A point in time split like ROS's builtin_interfaces/Time."""

    __type_name__ = "sojourn/Time"
    sec: int = 0
    nanosec: int = Field(0, ge=0, lt=NS_PER_S)

    @classmethod
    def from_ns(cls, ns: int) -> "Time":
        sec, nanosec = divmod(int(ns), NS_PER_S)
        return cls(sec=sec, nanosec=nanosec)

    def to_ns(self) -> int:
        return self.sec * NS_PER_S + self.nanosec


class Header(Message):
    """Stamp and frame of a message. ``stamp`` is in nanoseconds of the run's clock (wall time
    since the Unix epoch, or simulated time when the run uses a sim clock)."""

    __type_name__ = "sojourn/Header"
    stamp: int = Field(0, ge=0)
    frame_id: str = ""


class Clock(Message):
    """The current time of a simulated or replayed run, published on the ``clock`` key."""

    __type_name__ = "sojourn/Clock"
    clock: int = Field(ge=0, description="nanoseconds")


class Log(Message):
    """A log record; levels follow Python logging (and ROS 2): 10 debug … 50 fatal."""

    __type_name__ = "sojourn/Log"
    DEBUG: ClassVar[int] = 10
    INFO: ClassVar[int] = 20
    WARN: ClassVar[int] = 30
    ERROR: ClassVar[int] = 40
    FATAL: ClassVar[int] = 50

    stamp: int = 0
    level: int = 20
    name: str = Field("", description="the node that logged it")
    msg: str = ""
    file: str = ""
    function: str = ""
    line: int = 0
