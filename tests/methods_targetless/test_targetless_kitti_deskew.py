"""KITTI drive 0005 turns left in its first half and right in its second. Unless the scans
are deskewed to the cameras' trigger, each half's `mi` optimum sits several centimetres
along the optical axis from the other's, with opposite signs: a turn during the sweep
scales the scan's azimuths, and the extrinsic mimics the scale with that shift."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from camlidar.geometry import se3
from camlidar.io.kitti import read_kitti_raw
from camlidar.methods.registry import get_method, resolve_config

DRIVE = "kitti_raw_2011_09_26_drive_0005_deepak3994"


def _optical_axis_offset_cm(drive: Path, frames: str, deskew: bool) -> float:
    """`mi`'s local optimum from the KITTI reference (no global stage): its translation along
    camera 2's optical axis from the reference, in cm."""
    obs = read_kitti_raw(drive, {"frames": frames, "deskew": deskew})
    m = get_method("mi")
    res = m.calibrate(obs, resolve_config(m, {"global_search": False, "covariance": False}),
                      None)
    return float(se3.se3_log(res.primary.T @ se3.inverse(obs.nominal))[2] * 100)


def test_deskewed_halves_of_a_turning_drive_agree_along_the_optical_axis(
    shared_data: Path,
) -> None:
    drive = shared_data / DRIVE
    raw = [_optical_axis_offset_cm(drive, f, False) for f in ("0:10", "10:20")]
    fixed = [_optical_axis_offset_cm(drive, f, True) for f in ("0:10", "10:20")]
    # measured: raw +4.8 and -1.8 cm, deskewed +0.1 and -2.0 cm
    assert raw[0] - raw[1] > 5.0
    assert abs(fixed[0] - fixed[1]) < 3.0
    assert np.all(np.abs(fixed) < 3.0)
