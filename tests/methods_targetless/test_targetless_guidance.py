"""The targetless result's advice lines (``diagnostics["guidance"]``, printed by calibrate):
too few frames, frames that disagree, a covariance of the model alone, clouds without laser
lines."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from camlidar.data.extrinsic import Extrinsic
from camlidar.data.result import CalibrationResult
from camlidar.geometry import se3
from camlidar.io.kitti import read_kitti_raw
from camlidar.methods.registry import get_method, resolve_config
from camlidar.methods.targetless_guidance import guidance_lines
from camlidar.sim.spinning_lidar import simulate_spinning_lidar


def _jk(offsets: list[list[float]]) -> dict[str, object]:
    """Jackknife diagnostics as ``jackknife_frames`` writes them, from (rho mm, phi deg)."""
    X = np.array(offsets, dtype=float)
    d = X - X.mean(axis=0)
    cov = (len(X) - 1) / len(X) * (d.T @ d)
    return {"offsets_mm_deg": offsets,
            "rotation_deg": float(np.sqrt(np.trace(cov[3:, 3:]))),
            "translation_mm": float(np.sqrt(np.trace(cov[:3, :3])))}


def test_guidance_lines() -> None:
    assert guidance_lines(None, 10, 0) == []
    few = guidance_lines(None, 3, 0)
    assert len(few) == 1 and few[0].startswith("only 3 frame(s)")
    assert "frame_jackknife=true (3 more runs)" in few[0]
    assert "frame_jackknife" not in guidance_lines(None, 1, 0)[0]  # nothing to leave out
    # 5-6 frames: the milder line, also naming the check; 7 and more: none
    for n in (5, 6):
        (line,) = guidance_lines(None, n, 0)
        assert line.startswith(f"{n} frames: with fewer than 7")
        assert f"frame_jackknife=true ({n} more runs)" in line
    assert guidance_lines(None, 7, 0) == []
    # frames that agree (10-frame KITTI-like spread): no line, also with few frames
    agree = _jk([[10, -20, 5, 0.1, -0.05, 0.02], [-15, 10, 0, -0.1, 0.05, 0.0],
                 [5, 10, -5, 0.0, 0.0, -0.02]])
    assert guidance_lines(agree, 3, 0) == []
    # frames that disagree: the largest leave-one-out offset is named (2.0 deg / 30 cm here)
    apart = _jk([[300, 0, 0, 2.0, 0, 0], [-100, 0, 0, -0.5, 0, 0], [-50, 0, 0, -0.5, 0, 0]])
    lines = guidance_lines(apart, 3, 0)
    assert len(lines) == 1 and lines[0].startswith("the frames disagree")
    assert "up to 2 deg / 30 cm" in lines[0]
    # translation alone is enough (rotation spread 0.03 deg, translation 16 cm)
    slid = _jk([[200, 0, 0, 0.02, 0, 0], [-100, 0, 0, -0.02, 0, 0], [-100, 0, 0, 0.0, 0, 0]])
    assert guidance_lines(slid, 3, 0)[0].startswith("the frames disagree")
    both = guidance_lines(None, 2, 2)
    assert len(both) == 2 and "ring indices" in both[1]
    # a covariance of the model alone, on enough frames: it says what it leaves out
    (model,) = guidance_lines(None, 10, 0, model_covariance=True)
    assert model.startswith("the reported sigma is the model's")
    assert "frame_jackknife=true (10 more runs)" in model
    assert guidance_lines(None, 7, 0, model_covariance=True) == [model.replace("10 more", "7 more")]
    # with a jackknife the covariance holds the frames' spread; with few frames the few-frame
    # line already says that the covariance cannot show it
    assert guidance_lines(agree, 10, 0, model_covariance=True) == []
    assert guidance_lines(None, 5, 0, model_covariance=True)[0].startswith("5 frames:")


def test_few_simulated_frames_get_the_advice_and_ten_do_not() -> None:
    m = get_method("mi")
    # no search: the advice does not depend on it
    cfg = resolve_config(m, {"global_search": False, "optimizer": "none", "final_step": 0.0,
                             "covariance": False})
    three = simulate_spinning_lidar(1, scene="garage", n_scans=3, width=414, height=125)
    res = m.calibrate(three.observations, cfg, None)
    assert res.diagnostics["guidance"][0].startswith("only 3 frame(s)")
    ten = simulate_spinning_lidar(1, scene="garage", n_scans=10, width=207, height=63)
    assert "guidance" not in m.calibrate(ten.observations, cfg, None).diagnostics
    # with the covariance (the default) ten frames get the line on what it leaves out
    with_cov = m.calibrate(ten.observations, {**cfg, "covariance": True}, None)
    assert with_cov.primary.covariance is not None
    (line,) = with_cov.diagnostics["guidance"]
    assert line.startswith("the reported sigma is the model's")


def test_three_kitti_frames_that_disagree_are_flagged(shared_data: Path) -> None:
    """Drive 0048 (3 frames, both cameras): the default mi from a start 6.8 deg / 7.7 cm off
    the reference ends 13 deg / 43 cm away with a CRLB of 0.013-0.015 deg per axis; the frame
    jackknife spreads 1.7 deg / 7 cm (measured) and says so."""
    folder = shared_data / "kitti_raw_2011_09_26_drive_0048_emmetz"
    if not folder.is_dir():
        pytest.skip(f"{folder} is missing")
    obs = read_kitti_raw(folder, {"cameras": "2,3"})
    rng = np.random.default_rng(2024)  # the targetless benchmark's first start
    xi = np.r_[rng.uniform(-0.1, 0.1, 3), np.radians(rng.uniform(-5, 5, 3))]
    start = CalibrationResult("start", (Extrinsic(se3.se3_exp(xi) @ obs.nominal, obs.rig_frame,
                                                  obs.lidar_frame),))
    m = get_method("mi")
    plain = m.calibrate(obs, resolve_config(m, {}), start)
    assert plain.diagnostics["guidance"][0].startswith("only 3 frame(s)")
    jack = m.calibrate(obs, resolve_config(m, {"frame_jackknife": True}), start)
    d = se3.se3_log(jack.primary.T @ se3.inverse(obs.nominal))
    rot_deg = float(np.degrees(np.linalg.norm(d[3:])))
    sig_deg = float(np.degrees(np.sqrt(np.trace(plain.primary.covariance[3:, 3:]))))
    assert rot_deg > 1.0 and sig_deg < 0.1, (rot_deg, sig_deg)  # wrong and confident
    assert jack.diagnostics["guidance"][0].startswith("the frames disagree")
    assert jack.diagnostics["frame_jackknife"]["rotation_deg"] > 1.0
