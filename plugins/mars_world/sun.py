"""Where the sun is in a world's sky: its direction from the site's latitude, the sun's
declination and the local solar time, which runs on with the run's time.

The horizon coordinates are the textbook spherical-astronomy ones, with the hour angle
H = 15° × (local solar time − 12) in Mars hours (a sol of 88 775.244 s is 24 of them; Allison &
McEwen 2000 for Mars's clock):

    sin e = sin φ sin δ + cos φ cos δ cos H
    azimuth from north, towards east: atan2(−cos δ sin H, cos φ sin δ − sin φ cos δ cos H)

The world's frame is x east, y north, z up (REP-103), so the direction is
(cos e sin A, cos e cos A, sin e) for that azimuth A.
"""

from __future__ import annotations

import math

import numpy as np

from sojourn.plugins.mars_world.world import Light

SOL_S = 88775.244          # a mean solar day on Mars, s
HOUR_S = SOL_S / 24.0      # a Mars hour, s


def horizon(light: Light, seconds: float) -> tuple[float, float]:
    """(elevation, azimuth from north towards east) of the sun, degrees, ``seconds`` after the run's
    first frame."""
    t = light.local_time_h + (0.0 if light.fixed else seconds / HOUR_S)
    h = math.radians(15.0 * (t - 12.0))
    phi, dec = math.radians(light.latitude_deg), math.radians(light.declination_deg)
    sin_e = math.sin(phi) * math.sin(dec) + math.cos(phi) * math.cos(dec) * math.cos(h)
    azimuth = math.atan2(-math.cos(dec) * math.sin(h), math.cos(phi) * math.sin(dec) - math.sin(phi) * math.cos(dec) * math.cos(h))
    return math.degrees(math.asin(max(-1.0, min(1.0, sin_e)))), math.degrees(azimuth) % 360.0


def direction(elevation_deg: float, azimuth_deg: float) -> np.ndarray:
    """Unit vector towards the sun in the world (x east, y north, z up), azimuth from north towards east."""
    e, a = math.radians(elevation_deg), math.radians(azimuth_deg)
    return np.array([math.cos(e) * math.sin(a), math.cos(e) * math.cos(a), math.sin(e)])
