"""The camera's sensor: from the light each pixel receives to the mono8 grey level.

Grey = 255 × radiance × gain, where the gain stands for exposure time × analogue gain. With
``auto`` the gain is steered towards the one that puts the metered mean at ``target_grey``, by
``rate`` of the way (in log) each frame, as a camera's auto-exposure loop converges over a few
frames; the first frame starts at the right gain. Then the noise of a real sensor: shot noise
(the electrons' Poisson count, a full well of ``full_well_e`` electrons at 255 before gain, so
its variance in grey levels is grey × gain × 255 / full_well_e), read noise, clipping and
rounding. A bright sky or a dark shadow in view changes the gain, and with it every grey level
the visual odometry tracks.
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import BaseModel, ConfigDict, Field


class Exposure(BaseModel):
    model_config = ConfigDict(extra="forbid")

    auto: bool = Field(True, description="auto-exposure; off: the fixed ``gain``")
    gain: float = Field(1.0, gt=0, description="the fixed gain (grey = 255 × radiance × gain) without auto")
    target_grey: float = Field(110.0, gt=0, lt=255, description="the metered mean grey auto-exposure aims at")
    rate: float = Field(0.5, gt=0, le=1, description="share of the way (in log gain) to the target's gain each frame")
    min_gain: float = Field(0.1, gt=0, description="auto-exposure's least gain")
    max_gain: float = Field(30.0, gt=0, description="… and largest (the shortest and longest exposure × gain)")
    full_well_e: float | None = Field(8000.0, gt=0, description="electrons at grey 255 before gain (the "
                                      "shot noise); None: no shot noise")
    read_noise_dn: float = Field(1.0, ge=0, description="read noise, grey levels (Gaussian)")


class AutoExposure:
    """The gain over frames (one per camera pair) and the sensor's noise."""

    def __init__(self, config: Exposure):
        self.config = config
        self.gain: float | None = None

    def meter(self, radiance: np.ndarray) -> float:
        """The gain for the frame whose light is ``radiance``; steps the auto-exposure loop."""
        c = self.config
        if not c.auto:
            return c.gain
        mean = float(np.mean(radiance))
        wanted = c.target_grey / (255.0 * mean) if mean > 0 else c.max_gain
        wanted = min(max(wanted, c.min_gain), c.max_gain)
        self.gain = wanted if self.gain is None else math.exp(
            math.log(self.gain) + c.rate * (math.log(wanted) - math.log(self.gain)))
        return self.gain

    def image(self, radiance: np.ndarray, gain: float, rng: np.random.Generator) -> np.ndarray:
        """The mono8 image of ``radiance`` at ``gain``, with the sensor's noise drawn from ``rng``."""
        c = self.config
        grey = radiance.astype(np.float64) * (255.0 * gain)
        sigma2 = np.zeros_like(grey) if c.full_well_e is None else np.clip(grey, 0.0, None) * (gain * 255.0 / c.full_well_e)
        sigma2 += c.read_noise_dn ** 2
        if c.full_well_e is not None or c.read_noise_dn:
            grey += rng.standard_normal(grey.shape) * np.sqrt(sigma2)
        return np.clip(np.rint(grey), 0, 255).astype(np.uint8)
