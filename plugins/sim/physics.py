"""The simulator's physics core, without the bus: the rover (``rover.urdf``) on static ground in a
DART world, stepped at a fixed time step, with its wheels and steering driven like motors.

* Wheels: DART ``SERVO`` actuators, commanded in rad/s. The constraint solver finds the torque that
  reaches the commanded velocity, within the URDF's ``effort`` limit (10 N·m), so a wheel can stall
  or slip like a motor instead of being an ideal velocity source.
* Steering: ``SERVO`` actuators too, commanded by a proportional position loop run every step
  (velocity = gain · angle error, limited to the URDF's velocity), with the ±60° joint limits.
* Static world: a large ground box (top face at z = 0), or a terrain URDF (``terrain_urdf``: the
  mars_world meshes, see :mod:`sojourn.plugins.sim.terrain`), and any number of extra static bodies,
  each a URDF (:meth:`RoverPhysics.add_static_urdf`) or a single mesh file such as an OBJ
  (:meth:`RoverPhysics.add_static_mesh`): dartpy cannot build a mesh shape from arrays, but it
  loads mesh files through its URDF loader.

* Encoders (optional, :mod:`sojourn.plugins.sim.encoders`): slip and resolution applied to the
  wheel angles every ``encoder_period_s``; ``joint_states(measured=True)`` reads them.

Poses are base_link's (the centre of the middle axle) in the world frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import dartpy as dart
import numpy as np

from sojourn.core.transforms import quat_from_matrix
from sojourn.plugins.sim.encoders import Encoders
from sojourn.plugins.sojourner import STEER_JOINTS, WHEEL_JOINTS

URDF = Path(__file__).with_name("rover.urdf")
MARS_GRAVITY = (0.0, 0.0, -3.71)
DETECTORS = {
    "bullet": lambda: dart.collision.BulletCollisionDetector(),
    "ode": lambda: dart.collision.OdeCollisionDetector(),
    "fcl": lambda: dart.collision.FCLCollisionDetector(),
}


@dataclass
class GroundTruth:
    """base_link in the world: position (3,), quaternion (x, y, z, w), and its velocity expressed in
    base_link (linear (3,), angular (3,)), at ``time_s`` of simulated time."""

    time_s: float
    position: np.ndarray
    quaternion: np.ndarray
    linear: np.ndarray
    angular: np.ndarray

    @property
    def yaw(self) -> float:
        x, y, z, w = self.quaternion
        return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


class RoverPhysics:
    """One rover on flat ground in a DART world. ``command(...)`` then ``step(n)``."""

    def __init__(self, *, step_s: float = 0.001, gravity: Sequence[float] = MARS_GRAVITY,
                 friction: float = 1.0, start: tuple[float, float, float] = (0.0, 0.0, 0.0),
                 urdf: str | Path = URDF, ground_size_m: float = 200.0, detector: str = "ode",
                 steer_gain: float = 20.0, terrain_urdf: str | Path | None = None,
                 encoders: Encoders | None = None, encoder_period_s: float = 0.01):
        self.step_s = float(step_s)
        self.friction = float(friction)
        self.steer_gain = float(steer_gain)
        self.world = dart.simulation.World()
        self.world.setTimeStep(self.step_s)
        self.world.setGravity(np.asarray(gravity, dtype=float))
        self.world.setCollisionDetector(DETECTORS[detector]())

        self.rover = dart.utils.DartLoader().parseSkeleton(str(Path(urdf).resolve()))
        if self.rover is None:
            raise RuntimeError(f"DART could not load {urdf}")
        self._set_friction(self.rover)
        self.world.addSkeleton(self.rover)
        self.base = self.rover.getBodyNode("base_link")
        self.wheels = [self.rover.getJoint(n) for n in WHEEL_JOINTS]
        self.steering = [self.rover.getJoint(n) for n in STEER_JOINTS]
        if None in self.wheels or None in self.steering:
            raise RuntimeError(f"{urdf} lacks a joint of {WHEEL_JOINTS + STEER_JOINTS}")
        for j in self.wheels + self.steering:
            j.setActuatorType(dart.dynamics.ActuatorType.SERVO)
        for j in self.wheels:   # continuous: no position limit
            j.setPositionLowerLimit(0, -math.inf)
            j.setPositionUpperLimit(0, math.inf)
        for j in self.steering:
            j.setLimitEnforcement(True)
        self._steer_vmax = [j.getVelocityUpperLimit(0) for j in self.steering]

        if terrain_urdf is None:
            self.add_static_urdf_string(_box_urdf("ground", (ground_size_m, ground_size_m, 1.0), (0, 0, -0.5)))
        else:
            self.add_static_urdf(terrain_urdf)
        self.encoders = encoders
        self._encoder_every = max(1, round(encoder_period_s / self.step_s))
        self._steps = 0
        self.wheel_velocity = np.zeros(6)
        self.steering_angle = np.zeros(4)
        self.reset_pose(*start)

    # -- the static world -------------------------------------------------------------------
    def add_static_urdf_string(self, text: str) -> dart.dynamics.Skeleton:
        """A URDF whose root is welded to the world, with the world's friction: ground, rocks."""
        loader = dart.utils.DartLoader()
        options = dart.utils.DartLoaderOptions()
        options.mDefaultRootJointType = dart.utils.DartLoaderRootJointType.FIXED
        loader.setOptions(options)
        skel = loader.parseSkeletonString(text, "")
        if skel is None:
            raise RuntimeError("DART could not parse a static URDF")
        self._set_friction(skel)
        self.world.addSkeleton(skel)
        return skel

    def add_static_urdf(self, path: str | Path) -> dart.dynamics.Skeleton:
        return self.add_static_urdf_string(Path(path).read_text().replace(
            'filename="./', f'filename="{Path(path).resolve().parent}/'))

    def add_static_mesh(self, mesh: str | Path, name: str = "mesh",
                        xyz: Sequence[float] = (0, 0, 0), rpy: Sequence[float] = (0, 0, 0)) -> dart.dynamics.Skeleton:
        """A static triangle mesh (OBJ, STL, … anything DART's mesh loader reads), in world coordinates
        once placed at ``xyz``/``rpy``: the hook for the world generator's rocks."""
        path = Path(mesh).resolve()
        if not path.exists():
            raise FileNotFoundError(path)
        o = f'<origin xyz="{" ".join(map(str, xyz))}" rpy="{" ".join(map(str, rpy))}"/>'
        g = f'<geometry><mesh filename="{path}"/></geometry>'
        return self.add_static_urdf_string(
            f'<robot name="{name}"><link name="{name}"><visual>{o}{g}</visual>'
            f'<collision>{o}{g}</collision></link></robot>')

    def _set_friction(self, skel: dart.dynamics.Skeleton) -> None:
        for b in range(skel.getNumBodyNodes()):
            body = skel.getBodyNode(b)
            for s in range(body.getNumShapeNodes()):
                dyn = body.getShapeNode(s).getDynamicsAspect()
                if dyn is not None:
                    dyn.setFrictionCoeff(self.friction)

    # -- state ------------------------------------------------------------------------------
    def reset_pose(self, x: float, y: float, yaw: float, z: float | None = None) -> None:
        """Put base_link at (x, y) heading ``yaw``, its wheels just touching flat ground at z = 0."""
        self.rover.resetPositions()
        self.rover.resetVelocities()
        z = 0.065 + 0.002 if z is None else z
        self.rover.getRootJoint().setPositions(np.array([0.0, 0.0, yaw, x, y, z]))
        if getattr(self, "encoders", None) is not None:
            self.encoders._true = None   # the wheels' angles restart: re-reference, keep the count

    @property
    def time_s(self) -> float:
        return self.world.getTime()

    def command(self, wheel_velocity: Sequence[float], steering_angle: Sequence[float]) -> None:
        """Wheel angular velocities (rad/s, WHEELS order) and steering angles (rad, STEERED order)."""
        self.wheel_velocity = np.asarray(wheel_velocity, dtype=float).reshape(6)
        self.steering_angle = np.asarray(steering_angle, dtype=float).reshape(4)

    def step(self, n: int = 1) -> None:
        for _ in range(n):
            for j, w in zip(self.wheels, self.wheel_velocity):
                j.setCommand(0, w)
            for j, target, vmax in zip(self.steering, self.steering_angle, self._steer_vmax):
                v = self.steer_gain * (target - j.getPosition(0))
                j.setCommand(0, max(-vmax, min(vmax, v)))
            self.world.step()
            self._steps += 1
            if self.encoders is not None and self._steps % self._encoder_every == 0:
                self._update_encoders()

    def _update_encoders(self) -> None:
        R = np.asarray(self.base.getWorldTransform().rotation())
        v = R.T @ np.asarray(self.base.getLinearVelocity())
        w = R.T @ np.asarray(self.base.getAngularVelocity())
        forward = 1.0 if float(np.mean(self.wheel_velocity)) >= 0 else -1.0
        pitch = forward * float(R[2, 0])                         # sin of the nose-up angle, signed by direction
        curvature = min(abs(w[2]) / abs(v[0]), 10.0) if abs(v[0]) > 1e-3 else 0.0
        self.encoders.update(np.array([j.getPosition(0) for j in self.wheels]), pitch, curvature)

    def run(self, seconds: float) -> None:
        self.step(max(0, round(seconds / self.step_s)))

    def ground_truth(self) -> GroundTruth:
        T = self.base.getWorldTransform()
        R = np.asarray(T.rotation())
        v_world = np.asarray(self.base.getLinearVelocity())
        w_world = np.asarray(self.base.getAngularVelocity())
        return GroundTruth(self.time_s, np.asarray(T.translation(), dtype=float).copy(), np.asarray(quat_from_matrix(R), dtype=float),
                           R.T @ v_world, R.T @ w_world)

    def link_transforms(self, welded: bool) -> list[tuple[str, str, np.ndarray, np.ndarray]]:
        """(parent, child, translation, quaternion (x, y, z, w)) of every link below base_link:
        those welded to their parent (``welded=True``: static) or those on a joint. A revolute
        link's transform is its joint's fixed offset then a turn of the joint angle about its
        axis, computed directly: far cheaper than converting DART's matrices at every publish."""
        if not hasattr(self, "_links"):
            self._links = []
            for i in range(self.rover.getNumBodyNodes()):
                body = self.rover.getBodyNode(i)
                parent = body.getParentBodyNode()
                if parent is None:
                    continue
                joint = body.getParentJoint()
                offset = np.asarray(joint.getTransformFromParentBodyNode().matrix())
                simple = (joint.getType() == "RevoluteJoint"
                          and np.allclose(np.asarray(joint.getTransformFromChildBodyNode().matrix()), np.eye(4))
                          and np.allclose(offset[:3, :3], np.eye(3)))
                axis = np.asarray(joint.getAxis(), dtype=float) if simple else None
                self._links.append((body, parent.getName(), joint.getNumDofs() == 0, joint, offset[:3, 3].copy(), axis))
        out = []
        for body, parent, is_welded, joint, offset, axis in self._links:
            if is_welded != welded:
                continue
            if axis is not None:
                half = joint.getPosition(0) / 2
                out.append((parent, body.getName(), offset, np.array([*(axis * math.sin(half)), math.cos(half)])))
            else:
                M = np.asarray(body.getRelativeTransform().matrix())
                out.append((parent, body.getName(), M[:3, 3].copy(), np.asarray(quat_from_matrix(M[:3, :3]), dtype=float)))
        return out

    def joint_states(self, measured: bool = False) -> tuple[list[str], np.ndarray, np.ndarray]:
        """Names (wheels, then steering), positions (rad) and velocities (rad/s): the true ones,
        or with ``measured`` (and encoders set) the wheels' as their encoders read them."""
        joints = self.wheels + self.steering
        position = np.array([j.getPosition(0) for j in joints])
        velocity = np.array([j.getVelocity(0) for j in joints])
        if measured and self.encoders is not None:
            if self.encoders._true is None:
                self._update_encoders()
            position[:6] = self.encoders.angles()
            velocity[:6] *= self.encoders.velocity_factor()
        return list(WHEEL_JOINTS + STEER_JOINTS), position, velocity


def _box_urdf(name: str, size: Sequence[float], xyz: Sequence[float]) -> str:
    g = f'<geometry><box size="{" ".join(map(str, size))}"/></geometry>'
    o = f'<origin xyz="{" ".join(map(str, xyz))}" rpy="0 0 0"/>'
    return (f'<robot name="{name}"><link name="{name}"><visual>{o}{g}</visual>'
            f'<collision>{o}{g}</collision></link></robot>')
