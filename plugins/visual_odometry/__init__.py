"""Stereo visual odometry (thesis §3.2; its /stereo/odom of §6.6): the rover's motion from the
rectified grey pair of the stereo camera, with OpenCV, in the five parts the thesis lists after
RTAB-Map: feature detection, optical flow, motion estimation, pose update, keyframe update.

Per pair (``StereoOdometry.process_frame`` in odometry.py): Shi–Tomasi corners bucketed into a grid
(features.py) get depths from their left→right match on the same row (stereo.py) when a keyframe
is taken; each new left image tracks them by pyramidal Lucas–Kanade with a forward–backward check
(tracking.py); PnP in RANSAC and a Levenberg–Marquardt refinement give the motion since the
keyframe (motion.py). A frame with too few inliers, a blank image (sky, lens cap) or an impossible
jump is rejected: the pose coasts on the last good velocity and its covariance grows. All of it
is set by one ``VoConfig`` (config.py), the ``vo`` param.

The plugin pairs the left and right images by stamp, reads the rig from the two CameraInfo
(rectified, undistorted; right P[0, 3] = −fx · baseline), looks up the static
``base_link`` → left optical frame on TF once, and publishes the base's pose as ``Odometry`` on
``stereo/odom``: ``header.frame_id`` = ``odom_frame`` (``visual_odom``: base_link where the first
pair was taken), ``child_frame_id`` = ``base_frame``, the 6×6 covariance over (x, y, z, roll,
pitch, yaw), the twist in base_link from the last two poses. With ``publish_tf`` it also
broadcasts ``odom_frame`` → ``base_frame``, in place of the wheel odometer (then give both the
same ``odom_frame`` and turn the wheel odometer's TF off).
"""

from __future__ import annotations

import time

import cv2
import numpy as np
from pydantic import BaseModel, Field

from sojourn.core.plugin import Input, Output, Plugin
from sojourn.core.tf import to_msg
from sojourn.core.tf_buffer import TransformError
from sojourn.core.transforms import RigidTransform
from sojourn.plugins.visual_odometry.config import VoConfig
from sojourn.plugins.visual_odometry.odometry import FrameResult, StereoOdometry, block_rotate
from sojourn.plugins.visual_odometry.rig import RigError, StereoRig, base_pose
from sojourn.schemas import CameraInfo, Header, Image, Odometry, Pose, Quaternion, Twist, Vector3
from sojourn.schemas.nav import PoseWithCovariance, TwistWithCovariance

__all__ = ["FrameResult", "RigError", "StereoOdometry", "StereoRig", "VisualOdometry", "VoConfig"]

_TO_GREY = {"rgb8": cv2.COLOR_RGB2GRAY, "bgr8": cv2.COLOR_BGR2GRAY, "rgba8": cv2.COLOR_RGBA2GRAY,
            "bgra8": cv2.COLOR_BGRA2GRAY}


class VisualOdometry(Plugin):
    """Stereo visual odometry (OpenCV: corners, KLT, PnP-RANSAC, keyframes): Odometry of base_link
    in its own odom frame on stereo/odom, optionally odom → base_link on TF."""

    class Params(BaseModel):
        vo: VoConfig = Field(default_factory=VoConfig, description="the pipeline's settings (config.py)")
        odom_frame: str = Field("visual_odom", description="frame of the estimate: base_link at the first pair")
        base_frame: str = Field("base_link", description="the rover frame whose pose is published")
        publish_tf: bool = Field(False, description="broadcast odom_frame → base_frame (in place of the wheel odometer)")
        pair_tolerance_s: float = Field(0.002, ge=0, description="a left and a right image closer in stamp than "
                                        "this are one pair")
        tf_timeout_s: float = Field(0.2, ge=0, description="wall time to wait for base_frame → camera on TF per pair")

    # A pair needs both images: hold a few of each while its other half is on the way.
    inputs = {"left_image": Input(Image, key="left/image_raw", queue=4),
              "right_image": Input(Image, key="right/image_raw", queue=4),
              "left_info": Input(CameraInfo, key="left/camera_info", queue=1),
              "right_info": Input(CameraInfo, key="right/camera_info", queue=1)}
    outputs = {"odom": Output(Odometry, key="stereo/odom")}

    def on_start(self) -> None:
        self.pending: dict[str, dict[int, Image]] = {"left": {}, "right": {}}
        self.infos: dict[str, CameraInfo] = {}
        self.deferred: tuple[Image, Image] | None = None   # the pair that came before its camera_info
        self.odometry: StereoOdometry | None = None
        self.base_from_cam: RigidTransform | None = None
        self.last: tuple[int, RigidTransform, np.ndarray] | None = None   # stamp, base pose, covariance
        self.last_stamp = -1
        self.frames = self.rejected = 0
        self.busy_s = 0.0
        self.tf  # listen from the start: a replay sends the static transforms once, before the first pair

    def on_stop(self) -> None:
        if self.frames:
            self.log.info("%d pairs, %d rejected, %.1f ms per pair", self.frames, self.rejected,
                          1000 * self.busy_s / self.frames)

    # -- inputs ---------------------------------------------------------------------------------
    def on_left_info(self, msg: CameraInfo) -> None:
        self.info_arrived("left", msg)

    def on_right_info(self, msg: CameraInfo) -> None:
        self.info_arrived("right", msg)

    def info_arrived(self, side: str, msg: CameraInfo) -> None:
        self.infos[side] = msg
        # The camera publishes each image before its camera_info: the very first pair is complete
        # before the rig is known, and would be lost (and with it where the odometry starts).
        if self.deferred is not None and len(self.infos) == 2:
            left, right = self.deferred
            self.deferred = None
            self.pair(left, right)

    def on_left_image(self, msg: Image) -> None:
        self.arrived("left", msg)

    def on_right_image(self, msg: Image) -> None:
        self.arrived("right", msg)

    def arrived(self, side: str, msg: Image) -> None:
        other = "right" if side == "left" else "left"
        tolerance = int(self.params.pair_tolerance_s * 1e9)
        match = next((s for s in self.pending[other] if abs(s - msg.header.stamp) <= tolerance), None)
        if match is None:
            waiting = self.pending[side]
            waiting[msg.header.stamp] = msg
            while len(waiting) > 8:                 # the other half never came
                del waiting[min(waiting)]
            return
        partner = self.pending[other].pop(match)
        for waiting in self.pending.values():       # older halves cannot pair any more
            for s in [s for s in waiting if s < match]:
                del waiting[s]
        left, right = (msg, partner) if side == "left" else (partner, msg)
        self.pair(left, right)

    # -- a pair ---------------------------------------------------------------------------------
    def pair(self, left: Image, right: Image) -> None:
        stamp = left.header.stamp or self.now()
        if stamp <= self.last_stamp:
            self.say("stale", "dropping a stereo pair stamped %d, not after the last one (%d)", stamp, self.last_stamp)
            return
        if not self.ready(left, right):
            return
        images = self.grey(left), self.grey(right)
        if images[0] is None or images[1] is None:
            return
        rig = self.odometry.rig
        if any(im.shape != (rig.height, rig.width) for im in images):
            self.say("size", "dropping a pair of %s and %s images: the camera_info says %d×%d",
                     images[0].shape[::-1], images[1].shape[::-1], rig.width, rig.height)
            return
        t = time.perf_counter()
        try:
            result = self.odometry.process_frame(images[0], images[1], stamp * 1e-9)
        except (cv2.error, np.linalg.LinAlgError, ValueError) as e:  # a pathological image: skip it, keep going
            self.say("failed", "a stereo pair failed (%s); skipping it", e)
            return
        self.busy_s += time.perf_counter() - t
        self.frames += 1
        self.last_stamp = stamp
        if not result.accepted:
            self.rejected += 1
            self.say("rejected", "pair rejected (%s): pose carried on by the last good motion (%d of %d so far)",
                     result.reason, self.rejected, self.frames)
        self.send(stamp, result)

    def ready(self, left: Image, right: Image) -> bool:
        """Whether the rig and the camera's mount are known (learnt on the first pair that has them)."""
        p = self.params
        if self.odometry is None:
            if len(self.infos) < 2:
                self.say("infos", "waiting for left and right camera_info before the first pair", level="info")
                self.deferred = (left, right)
                return False
            try:
                self.odometry = StereoOdometry(StereoRig.from_infos(self.infos["left"], self.infos["right"]), p.vo)
            except RigError as e:
                self.say("rig", "cannot use the camera_info: %s", e, level="error")
                return False
            self.log.info("stereo rig %d×%d, fx %.1f px, baseline %.1f mm", self.odometry.rig.width,
                          self.odometry.rig.height, self.odometry.rig.fx, 1000 * self.odometry.rig.baseline_m)
        if self.base_from_cam is None:
            if not left.header.frame_id:
                self.say("frame", "dropping pairs whose left image has no header.frame_id: the camera's "
                         "mount on TF cannot be looked up")
                return False
            try:
                self.base_from_cam = self.tf.lookup(p.base_frame, left.header.frame_id, timeout_s=p.tf_timeout_s)
            except TransformError as e:
                self.say("tf", "no %s → %s on TF yet, skipping pairs: %s", p.base_frame, left.header.frame_id, e)
                return False
        return True

    def grey(self, msg: Image) -> np.ndarray | None:
        if msg.encoding in ("mono8", "8UC1"):
            return np.ascontiguousarray(msg.data)
        if msg.encoding in _TO_GREY:
            return cv2.cvtColor(np.ascontiguousarray(msg.data), _TO_GREY[msg.encoding])
        self.say("encoding", "dropping %s images: visual odometry takes mono8 (or rgb8/bgr8/rgba8/bgra8)", msg.encoding)
        return None

    def send(self, stamp: int, result: FrameResult) -> None:
        p, b = self.params, self.base_from_cam
        base = base_pose(b, result.pose)
        # The camera's (position, rotation) covariance in the first camera frame, turned into the
        # odom frame (base_link at the first pair); the lever arm's share is left out (first order).
        r = b.as_matrix()[:3, :3]
        covariance = block_rotate(result.covariance, r)
        twist, twist_cov = Twist(), np.zeros((6, 6))
        if self.last is not None:
            dt = (stamp - self.last[0]) * 1e-9
            step = self.last[1].inverse() @ base
            rotvec = cv2.Rodrigues(step.as_matrix()[:3, :3])[0].ravel()
            twist = Twist(linear=Vector3(x=step.translation[0] / dt, y=step.translation[1] / dt,
                                         z=step.translation[2] / dt),
                          angular=Vector3(x=rotvec[0] / dt, y=rotvec[1] / dt, z=rotvec[2] / dt))
            twist_cov = np.diag(np.clip(np.diag(covariance - self.last[2]), 1e-9, None)) / dt**2
        self.last = (stamp, base, covariance)
        if p.publish_tf:
            self.send_transforms([to_msg(p.odom_frame, p.base_frame, stamp, base)])
        (x, y, z), (qx, qy, qz, qw) = base.translation, base.rotation
        self.publish("odom", Odometry(
            header=Header(stamp=stamp, frame_id=p.odom_frame), child_frame_id=p.base_frame,
            pose=PoseWithCovariance(pose=Pose(position=Vector3(x=x, y=y, z=z),
                                              orientation=Quaternion(x=qx, y=qy, z=qz, w=qw)),
                                    covariance=covariance),
            twist=TwistWithCovariance(twist=twist, covariance=twist_cov)))
