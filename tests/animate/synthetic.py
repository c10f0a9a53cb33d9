"""A synthetic run: known angles and tensions, so the drawing can be checked against them."""

from __future__ import annotations

import numpy as np


def write_trajectory(folder, duration_s=4.0, step_s=0.01):
    t = np.round(np.arange(0.0, duration_s + step_s / 2, step_s), 10)
    platform = 1.0 * np.sin(t)
    body = 3.0 * np.sin(1.7 * t + 0.3) - 0.5  # reaches -3.5 .. +2.5 deg: both lean directions
    ankle = body - platform
    cw = 700.0 + 600.0 * np.sin(2.0 * t)
    ccw = 1500.0 * (1 + np.cos(3.0 * t)) / 2
    folder.mkdir(parents=True, exist_ok=True)
    header = "time_s,platform_angle_deg,body_angle_deg,ankle_angle_deg,tension_cw_N,tension_ccw_N"
    rows = np.column_stack([t, platform, body, ankle, cw, ccw])
    np.savetxt(folder / "trajectory.csv", rows, delimiter=",", header=header, comments="", fmt="%.10g")
    return folder
