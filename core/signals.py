"""Stopping on SIGINT / SIGTERM without taking a lock in the signal handler.

Python runs a signal handler on the main thread between any two bytecodes, including inside code
that holds a lock, and inside an earlier handler. A handler that waits for such a lock never
returns: ``threading.Event.set()`` takes the event's lock, so a second signal arriving while the
first handler is inside ``set()`` (or a signal arriving while the main thread is entering
``Event.wait()``) deadlocks the process for good. :class:`Flag` is an Event whose ``set`` takes no
lock (``queue.SimpleQueue.put`` is documented reentrant), so handlers may call it.
"""

from __future__ import annotations

import queue
import signal
import threading
from typing import Callable


class Flag:
    """``set`` / ``is_set`` / ``wait`` as ``threading.Event``; ``set`` is safe in a signal handler."""

    def __init__(self) -> None:
        self._set = False
        self._wake: queue.SimpleQueue = queue.SimpleQueue()

    def set(self) -> None:
        self._set = True
        self._wake.put(None)

    def is_set(self) -> bool:
        return self._set

    def wait(self, timeout: float | None = None) -> bool:
        if not self._set:
            try:
                self._wake.get(timeout=timeout)
            except queue.Empty:
                return self._set
            self._wake.put(None)  # and the next waiter
        return True


def stop_on_signals(flag: Flag, signums=(signal.SIGINT, signal.SIGTERM)) -> Callable[[], None]:
    """Set ``flag`` on these signals (main thread only: elsewhere nothing is installed); returns
    the function that puts the previous handlers back."""
    if threading.current_thread() is not threading.main_thread():
        return lambda: None
    old = {s: signal.signal(s, lambda *_: flag.set()) for s in signums}

    def restore() -> None:
        for s, handler in old.items():
            signal.signal(s, handler)
    return restore
