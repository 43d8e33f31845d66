"""A recording replayed from inside a launch file, so that one ``sojourn launch`` runs a recorded
drive through a plugin and records what it makes (``launch/replay_rgbd_scan.yaml``).

It is ``sojourn replay`` as a node (``sojourn.core.recording.replay``, which also drives the
``clock`` key): it waits until the nodes named in ``wait_for`` are up, so they hear the
recording's first messages (the static transforms), replays, waits ``linger_s`` for the last
results to be recorded, and exits, which ends a run where it is ``required``. Run it on the wall
clock: it is what drives the run's sim clock.
"""

from __future__ import annotations

import threading
from pathlib import Path

from pydantic import BaseModel, Field

from sojourn.core import recording
from sojourn.core.plugin import Plugin


class Replay(Plugin):
    """Replays an MCAP recording onto the bus once the listed nodes are up, then exits."""

    class Params(BaseModel):
        file: str = Field(description="the MCAP recording to replay")
        topics: list[str] | None = Field(None, description="key expressions of the keys to replay "
                                         "(as recorded, e.g. rover/points); none: every key")
        rate: float = Field(1.0, gt=0, description="replay speed, × the recorded pace")
        fast: bool = Field(False, description="as fast as the bus takes it (ignores rate)")
        namespace_remap: str | None = Field(None, description="OLD=NEW: replay the recording's namespace "
                                            "OLD into NEW")
        wait_for: list[str] = Field(default_factory=list, description="node names (in this run's namespace) "
                                    "that must be up before the first message")
        wait_timeout_s: float = Field(30.0, gt=0, description="how long to wait for them")
        linger_s: float = Field(2.0, ge=0, description="wall time to stay up after the last message")
        exit_at_end: bool = Field(True, description="exit once done (ends a run where this node is required)")

    def on_start(self) -> None:
        if not Path(self.params.file).is_file():
            raise FileNotFoundError(f"no recording {self.params.file!r} to replay")
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self.run, name="replay", daemon=True)
        self.thread.start()

    def run(self) -> None:
        p = self.params
        try:
            if not self.wait_for_nodes():
                return
            self.log.info("replaying %s", p.file)
            counts = recording.replay(p.file, self.session, namespace_remap=p.namespace_remap, rate=p.rate,
                                      fast=p.fast, topics=p.topics, stop_event=self.stop)
            self.log.info("replayed %s: %s", p.file, counts)
            self.stop.wait(p.linger_s)
        except (recording.RecordingError, ValueError, OSError) as e:
            self.log.error("cannot replay %s: %s", p.file, e)
        finally:
            if p.exit_at_end:
                self._rt.request_stop()

    def wait_for_nodes(self) -> bool:
        p = self.params
        missing = self.missing_nodes(p.wait_for, p.wait_timeout_s, self.stop)
        if missing and not self.stop.is_set():
            self.log.error("%s not up after %.0f s: not replaying", ", ".join(sorted(missing)), p.wait_timeout_s)
            return False
        return not self.stop.is_set()

    def on_stop(self) -> None:
        self.stop.set()
        self.thread.join(timeout=5)
