"""The pose error the timing benchmarks report (clock_offset.py, rolling_shutter.py)."""

from __future__ import annotations

from typing import Any

import numpy as np

from camlidar.geometry import se3


def pose_error(T: Any, T_ref: Any) -> tuple[float, float, list[float]]:
    """(rotation deg, translation cm, [rho cm x3, phi deg x3]) of ``T`` against ``T_ref``:
    the tangent vector of ``T @ T_ref^-1``."""
    xi = se3.se3_log(T @ se3.inverse(T_ref))
    per_axis = [float(v) for v in np.r_[xi[:3] * 100, np.degrees(xi[3:])]]
    return (float(np.degrees(np.linalg.norm(xi[3:]))), float(np.linalg.norm(xi[:3]) * 100),
            per_axis)
