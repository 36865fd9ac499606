"""The documented workflow end to end: simulate, calibrate, evaluate, overlay, export, demo."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from camlidar.cli.main import main
from camlidar.io.calibration_file import load_result


def test_simulate_calibrate_evaluate_overlay(tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    data = tmp_path / "data"
    assert main(["simulate", "motion-lrf", "--seed", "3", "--out", str(data), "--steps", "12",
                 "--given-motions"]) == 0
    assert (data / "dataset.yaml").is_file() and (data / "truth.yaml").is_file()
    result = tmp_path / "result.yaml"
    assert main(["calibrate", "handeye", str(data), "-o", str(result)]) == 0
    capsys.readouterr()
    assert main(["evaluate", str(result), "--truth", str(data / "truth.yaml"), "--json"]) == 0
    err = json.loads(capsys.readouterr().out)["extrinsics"][0]
    # 12 general motions with the scenario's default motion noise
    assert err["rotation_error_deg"] < 1.0
    assert err["translation_error_m"] < 0.1
    png = tmp_path / "overlay.png"
    assert main(["overlay", str(result), str(data), "-o", str(png)]) == 0
    img = cv2.imread(str(png))
    assert img is not None and img.ndim == 3
    # coloured laser dots: some pixels are far from grey
    spread = img.max(axis=2).astype(int) - img.min(axis=2).astype(int)
    assert int((spread > 60).sum()) > 20
    out = tmp_path / "tf.txt"
    assert main(["export", str(result), "--format", "json", "-o", str(out)]) == 0
    doc = json.loads(out.read_text())
    T = np.array(doc["T_parent_child"])
    np.testing.assert_allclose(T, load_result(result).primary.T, atol=1e-12)


def test_calibrate_refuses_wrong_data_kind(tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    data = tmp_path / "data"
    assert main(["simulate", "motion-lrf", "--out", str(data), "--steps", "4"]) == 0
    capsys.readouterr()
    assert main(["calibrate", "handeye", str(data), "bogus_option=1", "-o",
                 str(tmp_path / "r.yaml")]) == 1
    assert "no option 'bogus_option'" in capsys.readouterr().err
    assert not (tmp_path / "r.yaml").exists()


def test_simulate_refuses_non_empty_folder(tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "keep.txt").write_text("x")
    assert main(["simulate", "motion-lrf", "--out", str(tmp_path / "busy")]) == 1
    assert "already exists" in capsys.readouterr().err
    assert sorted(p.name for p in (tmp_path / "busy").iterdir()) == ["keep.txt"]


def test_demo_quick_one_method(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "demo"
    assert main(["demo", "--quick", "--method", "handeye", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "handeye" in text
    result = load_result(out / "motion-lrf-handeye.yaml")
    assert result.method == "handeye"
    assert (out / "motion-lrf-handeye.png").is_file()
    assert "noise textures" not in text  # no note for a method the scenario does not mislead


def test_demo_says_where_the_scenario_misleads_a_method(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "demo"
    assert main(["demo", "--quick", "--method", "edge", "--out", str(out)]) == 0
    text = " ".join(capsys.readouterr().out.split())  # the console wraps long lines
    # the simulated garage's textures: the edge row ends degrees off (3.7 deg measured)
    assert load_result(out / "spinning-lidar-edge.yaml").method == "edge"
    assert "edge: the simulator's noise textures put strong image gradients everywhere" in text
    assert "KITTI drive 0005" in text


def test_overlay_of_a_swathe_uses_the_drawn_extrinsic(tmp_path: Path) -> None:
    """A rear push-broom LRF is seen by a forward camera only through its swathe."""
    data = tmp_path / "pb"
    assert main(["simulate", "pushbroom-rig", "--out", str(data), "--length", "4",
                 "--image-rate", "5", "--scan-rate", "25", "--width", "320",
                 "--height", "240"]) == 0
    png = tmp_path / "pb.png"
    assert main(["overlay", str(data / "truth.yaml"), str(data), "-o", str(png)]) == 0
    img = cv2.imread(str(png))
    spread = img.max(axis=2).astype(int) - img.min(axis=2).astype(int)
    assert int((spread > 60).sum()) > 50


def test_overlay_writes_the_format_its_file_name_names(tmp_path: Path,
                                                       capsys: pytest.CaptureFixture[str]) -> None:
    data = tmp_path / "data"
    assert main(["simulate", "motion-lrf", "--seed", "3", "--out", str(data), "--steps",
                 "4"]) == 0
    truth = str(data / "truth.yaml")
    # each file starts with its format's signature (it was PNG whatever the name said)
    for name, magic in (("o.png", b"\x89PNG"), ("o.JPG", b"\xff\xd8\xff"), ("o.bmp", b"BM"),
                        ("o.tiff", b"II*\x00")):
        assert main(["overlay", truth, str(data), "-o", str(tmp_path / name)]) == 0
        assert (tmp_path / name).read_bytes()[:len(magic)] == magic, name
        assert cv2.imread(str(tmp_path / name)) is not None
    capsys.readouterr()
    # a name whose format is not written is refused before the work, nothing is written
    for name in ("o.gif", "overlay"):
        assert main(["overlay", truth, str(data), "-o", str(tmp_path / name)]) == 1
        err = capsys.readouterr().err.strip()
        assert "expected an image file name ending in .png" in err, err
        assert len(err.splitlines()) == 1
        assert not (tmp_path / name).exists()
