"""CLI contract: exit codes, one-line errors, evaluate output."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from camlidar.cli.main import main
from camlidar.data import CalibrationResult, Extrinsic
from camlidar.geometry import se3
from camlidar.io.calibration_file import save_result


def _save(path: Path, T: np.ndarray, cov: np.ndarray | None = None) -> Path:
    return save_result(CalibrationResult("test", (Extrinsic(T, "cam0", "lidar", cov),)), path)


def test_evaluate_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    T_true = se3.transform_from_xyz_rpy([0.1, -0.2, 0.3, 0.01, 0.02, -0.03])
    delta = se3.transform_from_xyz_rpy([0.003, 0.0, -0.004, 0.0, np.radians(0.5), 0.0])
    _save(tmp_path / "truth.yaml", T_true)
    # the estimate is stored the other way round: evaluate must invert it
    est = save_result(CalibrationResult("test", (Extrinsic(se3.inverse(delta @ T_true), "lidar",
                                                           "cam0"),)), tmp_path / "est.yaml")
    assert main(["evaluate", str(est), "--truth", str(tmp_path / "truth.yaml"), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    e = out["extrinsics"][0]
    assert e["rotation_error_deg"] == pytest.approx(0.5, abs=1e-9)
    assert e["translation_error_m"] == pytest.approx(
        np.linalg.norm((delta @ T_true)[:3, 3] - T_true[:3, 3]), abs=1e-12)


def test_evaluate_nees(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    T_true = np.eye(4)
    xi = np.array([0.01, 0, 0, 0, 0, 0])
    _save(tmp_path / "truth.yaml", T_true)
    _save(tmp_path / "est.yaml", se3.se3_exp(xi), np.eye(6) * 1e-4)
    main(["evaluate", str(tmp_path / "est.yaml"), "--truth", str(tmp_path / "truth.yaml"),
          "--json"])
    e = json.loads(capsys.readouterr().out)["extrinsics"][0]
    assert e["nees"] == pytest.approx(1.0, rel=1e-9)


@pytest.mark.parametrize(
    "argv, words",
    [
        (["evaluate", "missing.yaml", "--truth", "missing.yaml"], "no such file"),
        (["calibrate", "no-such-method", ".", "-o", "r.yaml"], "unknown method"),
    ],
)
def test_user_errors_are_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                  argv: list[str], words: str,
                                  monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 1
    err = capsys.readouterr().err.strip()
    assert words in err
    assert len(err.splitlines()) == 1
    assert not (tmp_path / "r.yaml").exists()


def test_bad_truth_file_names_field(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _save(tmp_path / "est.yaml", np.eye(4))
    (tmp_path / "truth.yaml").write_text("camlidar_calibration: 1\nmethod: x\nextrinsics: 3\n")
    assert main(["evaluate", str(tmp_path / "est.yaml"), "--truth",
                 str(tmp_path / "truth.yaml")]) == 1
    assert "'extrinsics'" in capsys.readouterr().err


def test_console_script_and_module_entry(tmp_path: Path) -> None:
    out = subprocess.run([sys.executable, "-m", "camlidar", "methods"], capture_output=True,
                         text=True, check=False, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    bad = subprocess.run([sys.executable, "-m", "camlidar", "evaluate", "x.yaml", "--truth",
                          "y.yaml"], capture_output=True, text=True, check=False, cwd=tmp_path)
    assert bad.returncode == 1
    assert "Traceback" not in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1


def test_help_does_not_import_heavy_modules(tmp_path: Path) -> None:
    code = ("import sys; from camlidar.cli.main import build_parser; build_parser(['--help']); "
            "print(','.join(m for m in ('cv2', 'scipy', 'numba', 'matplotlib') "
            "if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=tmp_path)
    assert out.stdout.strip() == ""


@pytest.mark.parametrize(
    "argv, words",
    [
        (["export", "r.yaml", "--format", "urdf2"], "invalid choice: 'urdf2'"),
        (["calibrate", "mi"], "required"),
        (["frobnicate"], "invalid choice: 'frobnicate'"),
        (["simulate", "motion-lrf", "--seed", "-1", "--out", "x"], "expected an integer >= 0"),
        (["demo", "--seed", "-2"], "expected an integer >= 0"),
    ],
)
def test_usage_mistakes_are_one_line_and_exit_1(argv: list[str], words: str,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    # argparse's own exit is 2 with the usage block; the CLI's contract is one line and 1.
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 1
    err = capsys.readouterr().err.strip()
    assert words in err and "--help" in err
    assert len(err.splitlines()) == 1


def test_method_options_after_the_flags(tmp_path: Path,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    # The usage line puts key=value after -o: those reach the method's options (here an
    # unknown one, refused by name), while a stray word is still a usage mistake.
    data = tmp_path / "data"
    assert main(["simulate", "motion-lrf", "--out", str(data), "--steps", "4"]) == 0
    capsys.readouterr()
    out = tmp_path / "r.yaml"
    assert main(["calibrate", "handeye", str(data), "-o", str(out), "bogus_option=1"]) == 1
    assert "no option 'bogus_option'" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        main(["calibrate", "handeye", str(data), "-o", str(out), "stray"])
    assert exc.value.code == 1
    err = capsys.readouterr().err.strip()
    assert "unrecognized arguments: stray" in err and len(err.splitlines()) == 1
    assert not out.exists()


@pytest.mark.parametrize("command", ["calibrate", "overlay", "report", "export"])
def test_output_path_is_checked_before_the_work(tmp_path: Path, command: str,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    # The data does not exist: the error about -o shows that it is checked first, before
    # a calibration could run for minutes and then fail to write.
    (tmp_path / "out").mkdir()
    missing = str(tmp_path / "missing")
    argv = {
        "calibrate": ["calibrate", "mi", missing, "-o", str(tmp_path / "out")],
        "overlay": ["overlay", missing, missing, "-o", str(tmp_path / "out")],
        "report": ["report", missing, missing, "-o", str(tmp_path / "out")],
        "export": ["export", missing, "--format", "json", "-o", str(tmp_path / "out")],
    }[command]
    assert main(argv) == 1
    err = capsys.readouterr().err.strip()
    assert "is a folder; give a file name" in err and len(err.splitlines()) == 1
    assert main([*argv[:-1], str(tmp_path / "no-such-folder" / "r.yaml")]) == 1
    assert "output folder" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]
    assert not any((tmp_path / "out").iterdir())
