"""An unobservable direction (planar motion: the camera height) in the printout and report:
the one-sigma of the determined part, the direction held, the note saying which."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from camlidar.cli.main import main
from camlidar.data.extrinsic import UNOBSERVED_VARIANCE, Extrinsic
from camlidar.io.calibration_file import load_result


def test_held_covariance_removes_only_the_inflated_direction() -> None:
    rng = np.random.default_rng(0)
    A = rng.normal(size=(6, 6))
    C_obs = 1e-6 * (A @ A.T + 6.0 * np.eye(6))
    # a null direction tilted a little off the z translation, with the motion methods' 1e6
    u = np.array([2e-3, 0.0, 1.0, 0.0, 0.0, 0.0])
    u /= np.linalg.norm(u)
    P = np.eye(6) - np.outer(u, u)
    held_truth = P @ C_obs @ P
    full = held_truth + 1e6 * np.outer(u, u)
    e = Extrinsic(np.eye(4), "cam0", "lrf", full)
    assert float(np.sqrt(full[0, 0])) > 1.0  # per axis the inflation reaches x: 2 m
    held, n = e.held_covariance()  # type: ignore[misc]
    assert n == 1
    # eigh of a matrix spanning 1e6 .. 1e-6 leaves ~1e-10 (measured 1.3e-10, entries 1e-5)
    np.testing.assert_allclose(held, held_truth, atol=1e-9)
    # a covariance without such a direction comes back as it is
    same, n0 = Extrinsic(np.eye(4), "cam0", "lrf", C_obs).held_covariance()  # type: ignore[misc]
    assert n0 == 0
    np.testing.assert_allclose(same, C_obs, rtol=1e-9, atol=1e-15)
    assert Extrinsic(np.eye(4), "cam0", "lrf").held_covariance() is None
    assert UNOBSERVED_VARIANCE < 1e6


def test_planar_motion_prints_the_held_sigma_and_the_note(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    data = tmp_path / "data"
    assert main(["simulate", "motion-lrf", "--seed", "0", "--out", str(data), "--motion",
                 "planar", "--no-images"]) == 0
    capsys.readouterr()
    result = tmp_path / "r.yaml"
    assert main(["calibrate", "handeye", str(data), "-o", str(result)]) == 0
    out = capsys.readouterr().out
    line = next(v for v in out.splitlines() if "1-sigma" in v)
    assert "1 unobservable direction(s) held" in line
    rho = [float(v) for v in re.findall(r"[\d.]+", line.split(":", 1)[1].split("|")[0])]
    # measured: 7.62 0.73 5.20 mm (the full covariance per axis: 1780 mm and more)
    assert len(rho) == 3 and max(rho) < 50.0, line
    assert "note: the motions do not determine: translation along lrf z" in out
    full = load_result(result).primary.sigma()
    assert full is not None and full[1] > 100.0  # the file keeps the inflated variance
    report = tmp_path / "r.html"
    assert main(["report", str(result), str(data), "-o", str(report), "--views", "0"]) == 0
    text = report.read_text()
    assert "1 unobservable direction(s) held" in text
    table = text[:text.index("roll, pitch, yaw")]  # the extrinsic's table
    mm = [float(v) for v in re.findall(r"<td>([\d.]+) mm</td>", table)]
    assert len(mm) == 3 and max(mm) < 50.0, mm
