"""The rectified stereo rig the odometry needs: one pinhole K shared by both eyes and the baseline,
read from the pair's CameraInfo (ROS convention: the right P[0, 3] = −fx · baseline)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from sojourn.schemas import CameraInfo

if TYPE_CHECKING:
    from sojourn.core.transforms import RigidTransform


class RigError(ValueError):
    """The CameraInfo pair does not describe a rectified, undistorted stereo rig."""


@dataclass(frozen=True)
class StereoRig:
    k: np.ndarray          # 3×3 intrinsics of the rectified images (both eyes)
    baseline_m: float      # distance between the optical centres, right eye on the left's +x
    width: int
    height: int

    @property
    def fx(self) -> float:
        return float(self.k[0, 0])

    @property
    def fx_b(self) -> float:
        """Disparity (px) × depth (m): depth = fx_b / disparity."""
        return self.fx * self.baseline_m

    @classmethod
    def from_infos(cls, left: CameraInfo, right: CameraInfo) -> "StereoRig":
        """Checks what the pipeline relies on and says which field is wrong when it does not hold."""
        if (left.width, left.height) != (right.width, right.height) or left.width < 16 or left.height < 16:
            raise RigError(f"left and right images must have one size of at least 16×16, got "
                           f"{left.width}×{left.height} and {right.width}×{right.height}")
        for side, info in (("left", left), ("right", right)):
            if np.any(info.d != 0):
                raise RigError(f"{side} camera_info has distortion d={info.d.tolist()}: rectify the images first")
            if not np.all(np.isfinite(info.p)) or info.p[0, 0] <= 0 or info.p[1, 1] <= 0:
                raise RigError(f"{side} camera_info p has no positive focal length: {info.p.tolist()}")
        k = left.p[:, :3]
        if not np.allclose(k, right.p[:, :3], rtol=1e-6, atol=1e-6):
            raise RigError("left and right camera_info p[:, :3] differ: the pair is not rectified to one K")
        if left.p[0, 3] != 0:
            raise RigError(f"left camera_info p[0, 3] is {left.p[0, 3]}, a rectified left eye has 0")
        baseline = -right.p[0, 3] / k[0, 0]
        if not baseline > 0:
            raise RigError(f"right camera_info p[0, 3] = {right.p[0, 3]}: must be −fx·baseline < 0")
        return cls(k=np.array(k, dtype=np.float64), baseline_m=float(baseline), width=left.width, height=left.height)

    def project(self, points: np.ndarray) -> np.ndarray:
        """Pixels (N×2) of camera-frame points (N×3, z > 0)."""
        uvw = points @ self.k.T
        return uvw[:, :2] / uvw[:, 2:3]

    def back_project(self, pixels: np.ndarray, depth: np.ndarray) -> np.ndarray:
        """Camera-frame points (N×3) of pixels (N×2) at depths (N,)."""
        k = self.k
        x = (pixels[:, 0] - k[0, 2]) / k[0, 0]
        y = (pixels[:, 1] - k[1, 2]) / k[1, 1]
        return np.column_stack([x * depth, y * depth, depth])


def base_pose(base_from_cam: "RigidTransform", camera_pose: np.ndarray) -> "RigidTransform":
    """The odometry's camera pose (4×4, in the first camera frame) as the rover's: base_link's pose
    in the frame base_link had at the first pair."""
    from sojourn.core.transforms import RigidTransform

    return base_from_cam @ RigidTransform.from_matrix(camera_pose) @ base_from_cam.inverse()
