"""The rover description: Table 6.2's wheel positions and the drive command's shape."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from sojourn.core import codec
from sojourn.plugins.sojourner import STEERED, WHEELS, DriveCommand, RoverGeometry


def test_wheel_positions_are_table_6_2():
    p = RoverGeometry().wheel_positions()
    assert np.allclose(p["front_right"], [0.22, -0.18]) and np.allclose(p["middle_right"], [0.0, -0.18])
    assert np.allclose(p["rear_right"], [-0.20, -0.18]) and np.allclose(p["front_left"], [0.22, 0.18])
    assert np.allclose(p["middle_left"], [0.0, 0.18]) and np.allclose(p["rear_left"], [-0.20, 0.18])
    assert set(STEERED) <= set(WHEELS) and not any(w.startswith("middle") for w in STEERED)


def test_drive_command_checks_its_arrays_and_travels():
    cmd = DriveCommand(wheel_velocity=np.arange(6.0), steering_angle=[0.1, -0.1, 0.2, -0.2])
    assert codec.decode(codec.encode(cmd), DriveCommand) == cmd
    with pytest.raises(ValidationError, match="shape"):
        DriveCommand(wheel_velocity=np.zeros(4), steering_angle=np.zeros(4))
    with pytest.raises(ValidationError):
        RoverGeometry(l3=-1)
