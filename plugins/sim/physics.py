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
* Contacts (``track_contacts``, on by default): after every step the rover's contacts with the
  static world are read from DART's last collision result and kept as episodes per (link,
  obstacle) pair (:mod:`sojourn.plugins.sim.contacts`): ``contacts`` holds the ongoing ones,
  ``contact_episodes`` every one begun (the newest 10 000). Read-only: the physics is the same
  with it off. A step with only wheels on the ground costs a dictionary look-up per contact:
  about 6 % of the step on the default world (six contacts), 13 % on the flat box ground (twelve).

Poses are base_link's (the centre of the middle axle) in the world frame.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import dartpy as dart
import numpy as np

from sojourn.core.transforms import quat_from_matrix
from sojourn.plugins.sim.contacts import BODY, WHEEL, ContactEpisode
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
                 encoders: Encoders | None = None, encoder_period_s: float = 0.01,
                 track_contacts: bool = True, contact_gap_s: float = 0.1):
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
        self.track_contacts = bool(track_contacts)
        self.contact_gap_s = float(contact_gap_s)
        self.contacts: dict[tuple[str, str], ContactEpisode] = {}
        self.contact_episodes: deque[ContactEpisode] = deque(maxlen=10_000)
        self._forget_contact_objects()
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
        self._forget_contact_objects()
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
        if getattr(self, "contacts", None):
            self.contacts.clear()        # a jump, not a contact that goes on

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
            if self.track_contacts:
                self._read_contacts()
            if self.encoders is not None and self._steps % self._encoder_every == 0:
                self._update_encoders()

    # -- contacts ---------------------------------------------------------------------------
    def _forget_contact_objects(self) -> None:
        """Drop what is known of DART's collision objects: after the world changes, an address may
        be reused by a new object (see _pair)."""
        self._pairs: dict = {}
        self._shape_roles: dict | None = None

    def _roles_of_shapes(self) -> dict:
        """Every collidable shape in the world → (name, role): role 'wheel' or 'body' for the rover's
        links (named by link), 'ground' or 'obstacle' for the rest, named by their mesh file's stem
        (mars_world's exported terrain has one ``<mesh name>.obj`` per collision shape, in
        ``build_meshes`` order) or, for a primitive shape, by their link."""
        wheels = {j.getChildBodyNode().getName() for j in self.wheels}
        roles = {}
        for k in range(self.world.getNumSkeletons()):
            skel = self.world.getSkeleton(k)
            rover = skel.getName() == self.rover.getName()
            for b in range(skel.getNumBodyNodes()):
                body = skel.getBodyNode(b)
                for i in range(body.getNumShapeNodes()):
                    node = body.getShapeNode(i)
                    if node.getCollisionAspect() is None:
                        continue
                    shape = node.getShape()
                    if rover:
                        name = body.getName()
                        role = WHEEL if name in wheels else BODY
                    else:
                        name = Path(shape.getMeshPath()).stem if shape.getType() == "MeshShape" else body.getName()
                        role = "ground" if name == "ground" else "obstacle"
                    # The Shape objects are held here, so pybind11 hands back these very objects
                    # from a collision object's getShape(): the dictionary look-up is by identity.
                    roles[shape] = (name, role)
        return roles

    def obstacle_names(self) -> list[str]:
        """The names contacts give the static world's collision shapes, in the world's order: for a
        mars_world terrain, its meshes in ``build_meshes`` order (the ground first)."""
        return [name for name, role in self._roles_of_shapes().values() if role not in (WHEEL, BODY)]

    def _pair(self, o1, o2):
        """What a contact between two collision objects is: None (not the rover against the world,
        or a wheel on the ground: never reported) or ((link, obstacle), kind, sign of the normal).
        Cached by the collision objects' Python wrappers, as the cheapest key there is (a Python
        attribute per object; asking for the shape as well would double the cost of a step's
        look-ups): DART keeps one collision object per shape for the world's life, and pybind11
        returns the same wrapper while one is held, which the cache does. Not by the objects'
        ShapeFrame: with dartpy 6.20, holding a ShapeFrame got from a collision object until the
        interpreter exits crashes it."""
        if self._shape_roles is None:
            self._shape_roles = self._roles_of_shapes()
        a = self._shape_roles.get(o1.getShape())
        b = self._shape_roles.get(o2.getShape())
        if a is None or b is None:   # a skeleton added to the world directly: look again, once
            self._shape_roles = self._roles_of_shapes()
            a, b = self._shape_roles.get(o1.getShape()), self._shape_roles.get(o2.getShape())
        result = None
        if a is not None and b is not None:
            sign = 1.0
            if b[1] in (WHEEL, BODY):
                a, b, sign = b, a, -1.0
            if a[1] in (WHEEL, BODY) and b[1] not in (WHEEL, BODY) and not (a[1] == WHEEL and b[1] == "ground"):
                result = ((a[0], b[0]), a[1], sign)
        self._pairs[(o1, o2)] = result
        return result

    def _read_contacts(self) -> None:
        touching = None
        pairs = self._pairs
        for c in self.world.getLastCollisionResult().getContacts():
            o1, o2 = c.collisionObject1, c.collisionObject2
            try:
                pair = pairs[(o1, o2)]
            except KeyError:
                pair = self._pair(o1, o2)
            if pair is None:
                continue
            # DART's normal points from the second object into the first: turn it to point into the
            # rover's link.
            key, kind, sign = pair
            if touching is None:
                touching = {}
            acc = touching.get(key)
            if acc is None:
                touching[key] = acc = [kind, np.zeros(3), np.zeros(3), np.zeros(3), 0]
            acc[1] += c.force
            acc[2] += c.point
            acc[3] += sign * c.normal
            acc[4] += 1
        if touching is None and not self.contacts:
            return
        t = self.world.getTime()
        for key, (kind, force, point, normal, n) in (touching or {}).items():
            episode = self.contacts.get(key)
            if episode is None:
                episode = self.contacts[key] = ContactEpisode(key[0], key[1], kind, start_s=t)
                self.contact_episodes.append(episode)
            f = float(np.linalg.norm(force))
            episode.last_s = t
            episode.steps += 1
            episode.impulse += f * self.step_s
            episode.peak_force = max(episode.peak_force, f)
            episode.position = point / n
            norm = float(np.linalg.norm(normal))
            if norm > 0:
                episode.normal = normal / norm
        for key in [k for k, e in self.contacts.items() if t - e.last_s > self.contact_gap_s]:
            del self.contacts[key]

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
