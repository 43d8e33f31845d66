"""What every simulated sensor of the mars_world does the same way: load the world's meshes into a
ray-casting scene, broadcast its mount on ``tf_static``, and at each sample time look up the rover's
ground-truth pose at that stamp and render from it — on a :class:`~sojourn.core.lockstep.SampleSchedule`,
so a simulator in lockstep waits for each sample.

A sensor subclasses :class:`RayCastSensor`; its ``Params`` derive from :class:`SensorFrames` and
add ``world`` and ``rate_hz``, and it implements ``setup`` and ``sample_at``.

The ground truth it renders from is ``world_frame`` → ``truth_frame`` on TF (the simulator's
``base_link_truth``), not base_link: base_link's parent is the odometry's ``odom`` (REP-105), and a
frame has one parent. The sensor's mount hangs below ``base_frame``, as a real sensor's would.
Its outputs should be ``Output(..., block=True)``: Zenoh drops a message on a congested link by
default, which lost about one camera frame in 600 from a lockstep recording of the figure-eight.
"""

from __future__ import annotations

from typing import ClassVar

from pydantic import BaseModel, Field

from sojourn.core.lockstep import SampleSchedule
from sojourn.core.plugin import Plugin
from sojourn.core.tf import PoseAtStamp, to_msg
from sojourn.core.transforms import RigidTransform
from sojourn.plugins.mars_world.world import build_meshes, load_world, raycasting_scene


class SensorFrames(BaseModel):
    """The frames every ray-cast sensor works in (the base of their ``Params``)."""

    world_frame: str = Field("world", description="frame of the meshes and of the ground truth")
    base_frame: str = Field("base_link", description="the rover frame the sensor is mounted on (tf_static)")
    truth_frame: str = Field("base_link_truth", description="base_link where it truly is: world → truth_frame "
                             "is the simulator's ground truth on TF, rendered from")
    tf_timeout_s: float = Field(1.0, ge=0, description="wall time to wait for the pose at a sample's stamp; on "
                                "sim time it is on its way (the simulator sends it before the clock), but a "
                                "loaded machine can deliver it late")


class RayCastSensor(Plugin):
    """Base of the ray-cast sensors (not a plugin itself)."""

    #: What a sample is called in the log ("scans", "frames", ...).
    samples_are: ClassVar[str] = "samples"

    def setup(self, scene) -> list[tuple[str, str, RigidTransform]]:
        """Prepare rendering into ``scene`` (an open3d RaycastingScene); return the sensor's static
        transforms as (parent, child, transform)."""
        raise NotImplementedError

    def sample_at(self, stamp: int, world_from_base: RigidTransform) -> None:
        """Render and publish the sample stamped ``stamp``, taken from base_link at ``world_from_base``."""
        raise NotImplementedError

    def on_start(self) -> None:
        p = self.params
        mounts = self.setup(raycasting_scene(build_meshes(load_world(p.world))))
        stamp = self.now()
        self.send_transforms([to_msg(parent, child, stamp, tf) for parent, child, tf in mounts], static=True)
        # Listen from now on: a listener's first catch-up with the tree takes a moment.
        self.pose = PoseAtStamp(self.tf, self.log, p.world_frame, p.truth_frame, p.tf_timeout_s, self.samples_are)
        self.schedule = SampleSchedule(self, 1.0 / p.rate_hz, self._sample)

    def _sample(self, stamp: int) -> None:
        base = self.pose(stamp)  # the ground truth at the sample's stamp, if it has arrived
        if base is not None:
            self.sample_at(stamp, base)
