"""The camera's motion since the keyframe from 3-D–2-D correspondences: PnP inside RANSAC, then a
Levenberg–Marquardt refinement on the inliers, with the refined pose's covariance.

Poses are 4×4 matrices; ``T_a_b`` maps points in frame b into frame a. PnP gives ``T_cur_kf``:
the keyframe's points in the current camera's frame."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from sojourn.plugins.visual_odometry.config import MotionConfig
from sojourn.plugins.visual_odometry.rig import StereoRig


def to_matrix(rvec: np.ndarray, tvec: np.ndarray) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = cv2.Rodrigues(np.asarray(rvec, np.float64).reshape(3))[0]
    t[:3, 3] = np.asarray(tvec, np.float64).reshape(3)
    return t


def to_vectors(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return cv2.Rodrigues(np.ascontiguousarray(t[:3, :3]))[0].reshape(3), t[:3, 3].copy()


@dataclass
class Motion:
    t_cur_kf: np.ndarray     # 4×4
    inliers: np.ndarray      # bool mask over the correspondences
    covariance: np.ndarray   # 6×6 over (rotation vector, translation) of t_cur_kf
    rms_px: float            # RMS reprojection error of the inliers

    @property
    def count(self) -> int:
        return int(self.inliers.sum())


def estimate_motion(points: np.ndarray, pixels: np.ndarray, rig: StereoRig, guess: np.ndarray,
                    cfg: MotionConfig, min_pixel_sigma: float) -> Motion | None:
    """``points`` (N×3, keyframe camera frame) seen at ``pixels`` (N×2) in the current image;
    ``guess`` is the predicted ``T_cur_kf``. None when PnP finds no solution."""
    if len(points) < max(6, cfg.min_inliers):
        return None
    obj, img = np.ascontiguousarray(points, np.float64), np.ascontiguousarray(pixels, np.float64)
    rvec, tvec = to_vectors(guess)
    # OpenCV's RANSAC draws from its own fixed-seed generator: a frame's result depends on its input alone.
    ok, rvec, tvec, idx = cv2.solvePnPRansac(
        obj, img, rig.k, None, rvec.reshape(3, 1), tvec.reshape(3, 1), useExtrinsicGuess=True,
        iterationsCount=cfg.ransac_iterations, reprojectionError=cfg.ransac_threshold_px,
        confidence=cfg.ransac_confidence, flags=cv2.SOLVEPNP_ITERATIVE)
    if not ok or idx is None or len(idx) < 6:
        return None
    inliers = np.zeros(len(obj), bool)
    inliers[idx.ravel()] = True
    rvec, tvec = cv2.solvePnPRefineLM(obj[inliers], img[inliers], rig.k, None, rvec, tvec)
    # The refined pose may take in or let go of a few borderline points: classify once more.
    projected, _ = cv2.projectPoints(obj, rvec, tvec, rig.k, None)
    error = np.linalg.norm(projected.reshape(-1, 2) - img, axis=1)
    inliers = error < cfg.ransac_threshold_px
    if inliers.sum() < 6:
        return None
    rms = float(np.sqrt(np.mean(error[inliers] ** 2)))
    return Motion(to_matrix(rvec, tvec), inliers, pnp_covariance(obj[inliers], rvec, tvec, rig,
                                                                 max(rms, min_pixel_sigma)), rms)


def pnp_covariance(points: np.ndarray, rvec: np.ndarray, tvec: np.ndarray, rig: StereoRig,
                   sigma_px: float) -> np.ndarray:
    """σ² (JᵀJ)⁻¹, J the Jacobian of the reprojections with respect to (rvec, tvec): the
    first-order covariance of a least-squares pose under isotropic pixel noise σ."""
    _, jac = cv2.projectPoints(points, rvec, tvec, rig.k, None)
    j = jac[:, :6]
    return sigma_px**2 * np.linalg.pinv(j.T @ j)
