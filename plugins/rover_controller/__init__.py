"""The rover's base controller: velocity commands (Twist) in, wheel velocities and steering angles
out, by the kinematics of the thesis, §6.2 (see ``kinematics``)."""

from __future__ import annotations

import math

import numpy as np
from pydantic import BaseModel, Field

from sojourn.core.plugin import Input, Output, Plugin
from sojourn.plugins.rover_controller.kinematics import wheel_commands
from sojourn.plugins.sojourner import DriveCommand, RoverGeometry
from sojourn.schemas import Header, TwistStamped


class RoverController(Plugin):
    """Turns cmd_vel (v, ω) into six-wheel drive commands; stops the wheels when cmd_vel goes quiet."""

    class Params(BaseModel):
        geometry: RoverGeometry = Field(default_factory=RoverGeometry, description="drive-train dimensions")
        max_speed: float = Field(0.5, gt=0, description="fastest wheel's ground speed, m/s; a faster command "
                                                        "is scaled down whole, keeping its turn centre")
        cmd_timeout_s: float = Field(0.5, gt=0, description="without cmd_vel this long, command the wheels to stop")
        rate_hz: float = Field(20.0, gt=0, description="how often the current command is republished")

    inputs = {"cmd_vel": Input(TwistStamped, queue=1)}  # only the newest command matters
    outputs = {"drive": Output(DriveCommand)}

    def on_start(self) -> None:
        self.wheels: np.ndarray | None = None   # nothing is published before the first cmd_vel
        self.steering = np.zeros(4)
        self.last_cmd_ns = 0
        self.stamp = 0        # of the command being carried out: a simulator in lockstep waits for it
        self.stopped = False
        self.every(1.0 / self.params.rate_hz, self.tick)

    def on_cmd_vel(self, msg: TwistStamped) -> None:
        v, w = msg.twist.linear.x, msg.twist.angular.z
        if not (math.isfinite(v) and math.isfinite(w)):
            self.log.warning("ignored non-finite cmd_vel v=%s ω=%s", v, w)
            return
        g = self.params.geometry
        wheels, self.steering, _ = wheel_commands(v, w, g)
        # Scaling every wheel velocity alike is scaling (v, ω) alike: same arc, same steering, slower.
        peak = float(np.max(np.abs(wheels))) * g.wheel_radius
        if peak > self.params.max_speed:
            wheels = wheels * (self.params.max_speed / peak)
        self.wheels = wheels
        self.last_cmd_ns = self.now()
        self.stamp = msg.header.stamp or self.last_cmd_ns
        self.stopped = False
        self.send()

    def tick(self) -> None:
        if self.wheels is None:
            return
        if not self.stopped and self.now() - self.last_cmd_ns >= self.params.cmd_timeout_s * 1e9:
            # Watchdog: a silent or dead commander must not leave the rover driving. The steering
            # stays where it is: there is no reason to move it while stopped.
            self.wheels = np.zeros(6)
            self.stamp = self.now()
            self.stopped = True
            self.log.info("no cmd_vel for %.2f s: wheels stopped", self.params.cmd_timeout_s)
        self.send()  # the stop too is repeated: one lost message must not leave the wheels turning

    def send(self) -> None:
        # A repeat keeps its command's stamp: it says the same, and must not pass for a newer one.
        self.publish("drive", DriveCommand(header=Header(stamp=self.stamp), wheel_velocity=self.wheels,
                                           steering_angle=self.steering))
