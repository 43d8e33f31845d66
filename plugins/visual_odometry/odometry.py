"""Stereo visual odometry, frame by frame: ``StereoOdometry.process_frame`` is the algorithm.

The estimate is the left camera's pose in the frame of the left camera at the first keyframe
(``T_c0_cur``, 4×4), with a 6×6 covariance over (position, rotation vector) in that frame. Each
frame's left image is tracked against the current keyframe, whose corners have depths from its
own stereo pair, and PnP gives the motion since the keyframe: between keyframes the error does
not add up frame by frame. A frame that cannot be trusted (blank, too few inliers, an impossible
jump) is rejected: the pose coasts on the last good velocity and the covariance grows."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sojourn.plugins.visual_odometry.config import VoConfig
from sojourn.plugins.visual_odometry.features import detect_corners
from sojourn.plugins.visual_odometry.motion import Motion, estimate_motion, to_matrix, to_vectors
from sojourn.plugins.visual_odometry.rig import StereoRig
from sojourn.plugins.visual_odometry.stereo import triangulate
from sojourn.plugins.visual_odometry.tracking import klt


@dataclass
class Keyframe:
    pose: np.ndarray            # T_c0_kf
    covariance: np.ndarray      # of pose, 6×6 over (position, rotation vector) in c0
    points: np.ndarray          # N×3 in the keyframe's camera frame
    pixels: np.ndarray          # N×2 where they were in the last accepted image
    alive: np.ndarray           # N bools: still tracked
    image: np.ndarray           # the last accepted left image (where ``pixels`` are)


@dataclass
class FrameResult:
    pose: np.ndarray            # T_c0_cur
    covariance: np.ndarray      # 6×6 over (position, rotation vector) in c0
    accepted: bool
    keyframe: bool = False      # a new keyframe was taken at this frame
    inliers: int = 0
    reason: str = ""            # why a frame was rejected


def rotation_angle(t: np.ndarray) -> float:
    return float(np.arccos(np.clip((np.trace(t[:3, :3]) - 1.0) / 2.0, -1.0, 1.0)))


def block_rotate(cov: np.ndarray, r: np.ndarray) -> np.ndarray:
    """A (position, rotation) covariance with both 3×3 blocks expressed in a frame rotated by r."""
    big = np.zeros((6, 6))
    big[:3, :3] = big[3:, 3:] = r
    return big @ cov @ big.T


class StereoOdometry:
    def __init__(self, rig: StereoRig, config: VoConfig | None = None):
        self.rig, self.cfg = rig, config or VoConfig()
        self.pose, self.covariance = np.eye(4), np.zeros((6, 6))
        self.velocity = (np.zeros(3), np.zeros(3))   # T_prev_cur per second: (rotation vector, translation)
        self.keyframe: Keyframe | None = None
        self.stamp: float | None = None
        self.rejected_in_a_row = 0

    def process_frame(self, left: np.ndarray, right: np.ndarray, stamp_s: float) -> FrameResult:
        """One rectified grey pair (H×W uint8) taken at ``stamp_s`` seconds (increasing)."""
        cfg = self.cfg
        dt = stamp_s - self.stamp if self.stamp is not None else 0.0
        self.stamp = stamp_s
        if self.keyframe is None:                        # the first textured pair starts the odometry
            took = self.new_keyframe(left, right)
            return FrameResult(self.pose.copy(), self.covariance.copy(), took, took,
                               reason="" if took else "too few stereo points to start")
        predicted = self.pose @ self.coasting(dt)        # constant velocity
        if left.std() < cfg.motion.min_texture_std:
            return self.reject(predicted, "blank image")

        kf = self.keyframe
        guess = np.linalg.inv(predicted) @ kf.pose       # T_cur_kf, to start the tracking and the PnP from
        tracked, pixels = self.track(left, guess)
        motion = estimate_motion(kf.points[tracked], pixels[tracked], self.rig, guess, cfg.motion,
                                 cfg.covariance.min_pixel_sigma)
        problem = self.implausible(motion, dt)
        if problem:
            result = self.reject(predicted, problem)
            # The keyframe is lost on a textured image: start afresh from it, at the coasted pose.
            result.keyframe = self.new_keyframe(left, right)
            return result

        self.accept(motion, tracked, pixels, left, dt)
        result = FrameResult(self.pose.copy(), self.covariance.copy(), True, inliers=motion.count)
        if self.needs_keyframe(motion):
            result.keyframe = self.new_keyframe(left, right)
        return result

    # -- the steps --------------------------------------------------------------------------------
    def coasting(self, dt: float) -> np.ndarray:
        """The motion over ``dt`` at the last good velocity (none after too many rejected frames:
        a rover that has stopped seeing is more likely stopped than still driving)."""
        if self.rejected_in_a_row >= self.cfg.motion.coast_frames or dt <= 0:
            return np.eye(4)
        rot, trans = self.velocity
        return to_matrix(rot * dt, trans * dt)

    def track(self, left: np.ndarray, guess: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The keyframe's live points tracked into ``left`` from the last accepted image, each
        search starting where the predicted pose projects the point: (mask, N×2 pixels)."""
        kf = self.keyframe
        live = np.flatnonzero(kf.alive)
        ahead = kf.points[live] @ guess[:3, :3].T + guess[:3, 3]
        start = kf.pixels[live].copy()
        front = ahead[:, 2] > 0.05
        start[front] = self.rig.project(ahead[front]).astype(np.float32)
        found, good = klt(kf.image, left, kf.pixels[live], start, self.cfg.tracking,
                          self.cfg.tracking.max_check_error_px)
        mask = np.zeros(len(kf.points), bool)
        mask[live[good]] = True
        pixels = kf.pixels.copy()
        pixels[live] = found
        return mask, pixels

    def implausible(self, motion: Motion | None, dt: float) -> str:
        """Why a motion is not to be trusted, or "" when it is."""
        if motion is None or motion.count < self.cfg.motion.min_inliers:
            return f"{0 if motion is None else motion.count} inliers < {self.cfg.motion.min_inliers}"
        step = np.linalg.inv(self.pose) @ self.keyframe.pose @ np.linalg.inv(motion.t_cur_kf)
        if dt > 0 and np.linalg.norm(step[:3, 3]) > self.cfg.motion.max_speed_mps * dt:
            return f"a jump of {np.linalg.norm(step[:3, 3]):.2f} m in {dt:.2f} s"
        return ""

    def accept(self, motion: Motion, tracked: np.ndarray, pixels: np.ndarray, left: np.ndarray,
               dt: float) -> None:
        kf, cov = self.keyframe, self.cfg.covariance
        new_pose = kf.pose @ np.linalg.inv(motion.t_cur_kf)
        if dt > 0:
            rot, trans = to_vectors(np.linalg.inv(self.pose) @ new_pose)
            self.velocity = (rot / dt, trans / dt)
        self.pose = new_pose
        # The relative pose's covariance, taken to the keyframe (first order: position −Rᵀ δt,
        # rotation −Rᵀ δr, cross terms left out) and to c0, on top of the keyframe's own.
        r_cur_kf = motion.t_cur_kf[:3, :3]
        swap = np.block([[motion.covariance[3:, 3:], motion.covariance[3:, :3]],
                         [motion.covariance[:3, 3:], motion.covariance[:3, :3]]])  # (t, r) order
        relative = block_rotate(block_rotate(swap, r_cur_kf.T), kf.pose[:3, :3])
        moved = float(np.linalg.norm(motion.t_cur_kf[:3, 3]))
        relative[:3, :3] += np.eye(3) * cov.per_metre_sigma**2 * moved
        self.covariance = kf.covariance + relative
        kf.alive = tracked & self.inlier_mask(tracked, motion)
        kf.pixels, kf.image = pixels, left
        self.rejected_in_a_row = 0

    @staticmethod
    def inlier_mask(tracked: np.ndarray, motion: Motion) -> np.ndarray:
        mask = np.zeros(len(tracked), bool)
        mask[np.flatnonzero(tracked)[motion.inliers]] = True
        return mask

    def reject(self, predicted: np.ndarray, reason: str) -> FrameResult:
        cov = self.cfg.covariance
        self.pose = predicted
        self.covariance = self.covariance + np.diag([cov.rejected_sigma_m**2] * 3 + [cov.rejected_sigma_rad**2] * 3)
        self.rejected_in_a_row += 1
        return FrameResult(self.pose.copy(), self.covariance.copy(), False, reason=reason)

    def needs_keyframe(self, motion: Motion) -> bool:
        k = self.cfg.keyframes
        t_kf_cur = np.linalg.inv(motion.t_cur_kf)
        return (motion.count < k.min_tracked or np.linalg.norm(t_kf_cur[:3, 3]) > k.max_translation_m
                or np.degrees(rotation_angle(t_kf_cur)) > k.max_rotation_deg)

    def new_keyframe(self, left: np.ndarray, right: np.ndarray) -> bool:
        """Corners of ``left`` with stereo depth become the keyframe at the current pose; False
        (and the old keyframe kept) when the pair has too few of them."""
        cfg = self.cfg
        if left.std() < cfg.motion.min_texture_std:
            return False
        pixels, points = triangulate(left, right, detect_corners(left, cfg.features), self.rig,
                                     cfg.stereo, cfg.tracking)
        if len(points) < max(cfg.motion.min_inliers, 6):
            return False
        self.keyframe = Keyframe(self.pose.copy(), self.covariance.copy(), points, pixels.copy(),
                                 np.ones(len(points), bool), left)
        return True
