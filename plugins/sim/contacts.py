"""The simulator's contact reports: the ``sojourn/Collision`` message and the contact episodes the
physics tracks (:class:`ContactEpisode`).

A contact *episode* is one (rover link, obstacle) pair touching: it begins on the first physics
step that has a contact between them and ends once they have had none for ``gap_s`` (0.1 s by
default): DART's contacts flicker for a step or two as a wheel rolls or a body grinds, and one
touch must not read as many.

Two kinds, so that a scorer can tell a collision from driving:

* ``body``: a link other than a wheel (``base_link``, ``solar_panel``, ``sensor_mount``) touches
  anything, the ground included (high-centred on a rock or a ridge, the belly on the terrain).
  A real collision: the rover was driven into something it should have avoided.
* ``wheel``: a wheel touches a rock (any obstacle but the ground). Normal climbing for a rocker-
  bogie rover; reported so that a scorer can count it or ignore it (``kind != "body"``).

A wheel on the ground is never an episode. The obstacle is the mesh's name in mars_world's
``build_meshes`` (``ground``, ``medium_12``, ``ring_3``, ``overhang_0_slab``), a static mesh's
file name without its extension, or the link's name for a primitive shape (the flat world's
``ground`` box).

This module is imported by every process that meets the message type (the ``sojourn.messages``
entry point), so it imports nothing heavy: no DART.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar, Literal

import numpy as np
from pydantic import Field

from sojourn.core.message import Message
from sojourn.schemas import Header, Vector3

__all__ = ["BODY", "Collision", "ContactEpisode", "WHEEL"]

BODY = "body"
WHEEL = "wheel"


class Collision(Message):
    """A contact between the rover and the world, from the simulator: one on the step the (link,
    obstacle) contact begins, then at most one per ``collision_period_s`` of sim time while it lasts
    (the Sim plugin's param, 0.5 s by default). See :mod:`sojourn.plugins.sim.contacts` for the
    kinds and the episodes."""

    __type_name__ = "sojourn/Collision"
    BODY: ClassVar[str] = BODY
    WHEEL: ClassVar[str] = WHEEL

    header: Header = Field(default_factory=Header, description="stamp: sim time of this report; frame_id: the world")
    link: str = Field(description="the rover's link in contact: base_link, solar_panel, sensor_mount, bogie_left, "
                                  "wheel_link_front_left, ...")
    obstacle: str = Field(description="what it touches: a mars_world mesh name (ground, medium_12, ...)")
    kind: Literal["body", "wheel"] = Field(description="'body': a link other than a wheel touches anything, "
                                                       "the ground included (a collision); 'wheel': a wheel "
                                                       "touches a rock (climbing; a scorer may ignore it). "
                                                       "Wheels on the ground are never reported")
    first: bool = Field(description="the episode's first report: the contact began on this step")
    position: Vector3 = Field(default_factory=Vector3, description="world frame, m: the mean of the pair's "
                                                                   "contact points on the newest step")
    normal: Vector3 = Field(default_factory=Vector3, description="unit vector, world frame: from the obstacle "
                                                                 "into the link (the way the obstacle pushes)")
    impulse: float = Field(ge=0, description="N·s over the episode so far, not per step: Σ |F|·Δt over its "
                                             "steps, F the pair's total contact force (normal and friction) on "
                                             "a step. On the first report, the first step's")
    peak_force: float = Field(ge=0, description="N: the largest per-step contact force of the episode so far")
    duration: float = Field(ge=0, description="s of sim time since the episode began (0 on the first report)")


@dataclass(eq=False)
class ContactEpisode:
    """One (link, obstacle) pair's contact, updated by the physics on every step it touches.

    ``position`` and ``normal`` are the newest step's (world frame; the normal from the obstacle
    into the link); ``impulse`` is Σ |F|·Δt over the episode's steps, ``peak_force`` the largest |F|.
    ``reported_s`` is for a consumer that rate-limits its reports (the Sim plugin)."""

    link: str
    obstacle: str
    kind: str
    start_s: float
    last_s: float = 0.0
    steps: int = 0
    impulse: float = 0.0
    peak_force: float = 0.0
    position: np.ndarray = field(default_factory=lambda: np.zeros(3))
    normal: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    reported_s: float | None = None

    @property
    def duration_s(self) -> float:
        return self.last_s - self.start_s

    def message(self, stamp: int, frame_id: str) -> Collision:
        p, n = self.position, self.normal
        return Collision(header=Header(stamp=stamp, frame_id=frame_id), link=self.link, obstacle=self.obstacle,
                         kind=self.kind, first=self.reported_s is None,
                         position=Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2])),
                         normal=Vector3(x=float(n[0]), y=float(n[1]), z=float(n[2])),
                         impulse=float(self.impulse), peak_force=float(self.peak_force),
                         duration=max(0.0, float(self.duration_s)))
