"""The odometry's distance scale, learnt from the scan matches as the rover drives.

Wheels on loose ground report more distance than the rover made (slip, a tyre radius off by a
percent or two): a steady few percent that the scan matcher corrects where the scan pins the
motion, and that comes back in full where it does not (a rock field seen by a 2D LiDAR at a few
rocks, a corridor). Local SLAM's prior is the odometry's step, so a biased step keeps pulling the
matches, and unmatched scans carry the bias straight into the map. Like the odometry calibration
in Kümmerle et al., "Simultaneous Calibration, Localization, and Mapping" (IROS 2011), one scale
per odometry is estimated from the scan evidence, here online and recursively: each matched
step's length along the odometry's direction, weighted by the match's variance in that direction,
against the odometry's length; old evidence fades over ``memory`` metres (slip changes with the
ground); a prior at 1 keeps a start with no evidence where the odometry says.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import Field

from sojourn.core.params import Settings


class OdometryScaleConfig(Settings):
    estimate: bool = Field(True, description="learn the odometry's distance scale from the matches and scale "
                           "its steps by it (the prior of local SLAM, the factor of an unmatched scan, the live "
                           "pose between scans)")
    evidence: Literal["line_matches", "all_matches"] = Field(
        "line_matches", description="which matches teach the scale: only those the lines refined (lines.py: free "
        "of the grid's lean, which comes short along the travel and would teach a scale too small; a rock field "
        "seen by a 2D LiDAR gives none, and the scale stays 1), or every match (a rock field, with an "
        "odometry whose heading is better than the matches: launch/navigate_lidar.yaml)")
    memory: float = Field(30.0, gt=0, description="m driven over which a match's evidence fades to 1/e: slip "
                          "changes with the ground, a calibration error does not")
    prior_sigma: float = Field(0.03, gt=0, description="σ of the scale before any evidence (1 ± this)")
    min_step: float = Field(0.05, ge=0, description="m: steps shorter than this (turns on the spot) say nothing "
                            "about the distance")
    bounds: tuple[float, float] = Field((0.8, 1.25), description="the scale is kept within these")


class OdometryScale:
    """Recursive weighted least squares of matched length = scale × odometry length."""

    def __init__(self, config: OdometryScaleConfig):
        self.config = config
        self._info = 0.0            # Σ d²/σ² of the evidence kept
        self._moment = 0.0          # Σ d·z/σ²
        self.observations = 0

    @property
    def value(self) -> float:
        c = self.config
        if not c.estimate:
            return 1.0
        prior = 1.0 / c.prior_sigma ** 2
        lo, hi = c.bounds
        return min(max((prior + self._moment) / (prior + self._info), lo), hi)

    def scaled(self, delta: np.ndarray) -> np.ndarray:
        """An odometry step (x, y, θ in the previous pose's frame) with its translation scaled."""
        s = self.value
        return delta if s == 1.0 else np.array([delta[0] * s, delta[1] * s, delta[2]])

    def observe(self, odometry_step: np.ndarray, matched_step: np.ndarray, covariance_xy: np.ndarray) -> None:
        """One matched scan: the raw odometry's step and the matched step (both in the previous
        node's frame) and the covariance of the match's translation in that frame."""
        c = self.config
        d = math.hypot(odometry_step[0], odometry_step[1])
        if not c.estimate or d < c.min_step:
            return
        u = np.asarray(odometry_step[:2]) / d
        z = float(u @ np.asarray(matched_step[:2]))          # how far the scans say it went that way
        var = float(u @ covariance_xy @ u)
        fade = math.exp(-d / c.memory)
        self._info = fade * self._info + d * d / var
        self._moment = fade * self._moment + d * z / var
        self.observations += 1
