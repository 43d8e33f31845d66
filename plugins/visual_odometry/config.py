"""The one configuration of the stereo visual odometry: a section per stage of the frame pipeline,
each field with its default and why. ``VoConfig()`` is tuned for the simulated T265-like pair
(424×400, 100° field of view, 64 mm baseline) at 2 Hz and the rover's 0.05–0.2 m/s."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid")


class FeatureConfig(_Section):
    """Corners of the left image of a keyframe (Shi–Tomasi), spread over a grid."""

    grid_cols: int = Field(8, ge=1, le=64, description="columns of the bucketing grid")
    grid_rows: int = Field(6, ge=1, le=64, description="rows of the bucketing grid")
    per_cell: int = Field(12, ge=1, description="strongest corners kept per grid cell: spreads the "
                          "features, so that no single rock holds all of them and the pose stays observable")
    quality: float = Field(0.005, gt=0, lt=1, description="Shi–Tomasi quality level, relative to the best corner")
    min_distance_px: float = Field(7.0, ge=1, description="minimum distance between two corners")
    border_px: int = Field(10, ge=0, description="no corner this close to the image edge (KLT needs a window)")


class StereoConfig(_Section):
    """Depth of each corner from its match in the right image of the rectified pair."""

    min_disparity_px: float = Field(1.5, gt=0, description="nearest accepted disparity: beyond fx·b/this "
                                    "(7.6 m by default) depth is too uncertain to help the motion")
    max_disparity_px: float = Field(25.0, gt=0, description="largest accepted disparity (nearest depth fx·b/this, "
                                    "0.46 m by default): nearer ground leaves the view or changes scale too much "
                                    "to be tracked beyond a frame or two, and would only force keyframes")
    max_row_error_px: float = Field(1.0, gt=0, description="epipolar constraint: a rectified match lies on the same row")
    max_check_error_px: float = Field(0.5, gt=0, description="left→right→left round trip must come back this close")
    window_px: int | None = Field(None, ge=5, description="side of the left→right KLT window (None: the tracking's). "
                                  "Both windows bias the distance, oppositely (bench/vo_scale.py: a larger stereo "
                                  "window lengthens it, a larger tracking window shortens it; 21/21 px: 1.2–1.8 % "
                                  "short, 11/11: within 0.5 %)")


class TrackingConfig(_Section):
    """Pyramidal Lucas–Kanade tracking of the keyframe's corners into each new left image."""

    window_px: int = Field(11, ge=5, description="side of the KLT window. 11, not OpenCV's usual 21: on the "
                           "ground a window's texture stretches between frames and its disparity changes across "
                           "it, and a 21-px window measured the distance 1.5 % short (0.9848 over 5 figure-eight "
                           "seeds, bench/vo_scale.py), 11 px 0.2 % (0.9977)")
    levels: int = Field(3, ge=0, le=6, description="pyramid levels above the image (covers shifts of ~2^levels·window/2)")
    max_check_error_px: float = Field(1.0, gt=0, description="forward–backward consistency: a track whose "
                                      "backward tracking misses its start by more is dropped")
    min_eigen: float = Field(1e-3, gt=0, description="KLT's minimum eigenvalue: flat (texture-free) windows fail")


class MotionConfig(_Section):
    """Camera motion from the keyframe's 3-D points and their tracked pixels: PnP + RANSAC + LM."""

    ransac_threshold_px: float = Field(1.5, gt=0, description="reprojection error of a RANSAC inlier")
    ransac_iterations: int = Field(100, ge=10, description="RANSAC iterations")
    ransac_confidence: float = Field(0.999, gt=0, lt=1, description="RANSAC stops once this sure of its best set")
    min_inliers: int = Field(25, ge=6, description="fewer inliers: the frame is rejected and the pose carried "
                             "on by the last good motion")
    min_texture_std: float = Field(4.0, ge=0, description="grey-level standard deviation below which a frame is "
                                   "blank (sky, lens cap, dark) and rejected before tracking")
    max_speed_mps: float = Field(2.0, gt=0, description="a motion faster than this between frames is an outlier solution")
    coast_frames: int = Field(10, ge=0, description="rejected frames in a row after which the pose stops "
                              "coasting on the last good velocity (and only its covariance grows)")


class KeyframeConfig(_Section):
    """When to take a new keyframe (re-detect and re-triangulate): tracking against a keyframe
    for as long as it holds keeps the drift from growing frame by frame."""

    min_tracked: int = Field(50, ge=6, description="new keyframe when fewer inliers than this remain (of the "
                             "~200 a keyframe starts with); fewer keyframes, less drift, but PnP needs enough points")
    max_translation_m: float = Field(0.6, gt=0, description="new keyframe after moving this far from the last")
    max_rotation_deg: float = Field(20.0, gt=0, description="new keyframe after turning this much")


class CovarianceConfig(_Section):
    """How the reported uncertainty grows."""

    min_pixel_sigma: float = Field(0.3, gt=0, description="floor of the pixel noise used for the PnP covariance "
                                   "(the inliers' RMS reprojection error is used when larger)")
    per_metre_sigma: float = Field(0.02, ge=0, description="σ of position added per metre moved (depth errors "
                                   "the reprojection covariance does not see), m/√m")
    rejected_sigma_m: float = Field(0.05, ge=0, description="σ of position added per rejected frame, m")
    rejected_sigma_rad: float = Field(0.02, ge=0, description="σ of attitude added per rejected frame, rad")


class VoConfig(_Section):
    """Everything the pipeline needs; each module takes its own section."""

    features: FeatureConfig = Field(default_factory=FeatureConfig, description="corner detection")
    stereo: StereoConfig = Field(default_factory=StereoConfig, description="left–right matching")
    tracking: TrackingConfig = Field(default_factory=TrackingConfig, description="temporal tracking")
    motion: MotionConfig = Field(default_factory=MotionConfig, description="PnP and frame rejection")
    keyframes: KeyframeConfig = Field(default_factory=KeyframeConfig, description="keyframe policy")
    covariance: CovarianceConfig = Field(default_factory=CovarianceConfig, description="uncertainty model")
