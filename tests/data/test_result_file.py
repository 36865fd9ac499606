"""Result YAML: round trip, validation naming the bad field, atomic writes."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from camlidar.data import CalibrationResult, Extrinsic
from camlidar.errors import InputFormatError
from camlidar.geometry import se3
from camlidar.io.calibration_file import dump_result, load_result, save_result


def _result() -> CalibrationResult:
    rng = np.random.default_rng(5)
    T = se3.se3_exp(rng.normal(size=6) * [0.5, 0.5, 0.5, 1, 1, 1])
    A = rng.normal(size=(6, 6)) * 1e-3
    cov = A @ A.T
    return CalibrationResult(
        "vtarget",
        (Extrinsic(T, "cam0", "lrf", cov), Extrinsic(se3.inverse(T), "cam1", "lidar")),
        {"cost": 0.125, "iterations": 7, "converged": True, "weak": ["z"]},
        {"max_iterations": 50},
    )


def test_round_trip_is_bit_exact(tmp_path: Path) -> None:
    r = _result()
    path = save_result(r, tmp_path / "result.yaml")
    back = load_result(path)
    assert back.method == r.method
    assert back.extrinsics == r.extrinsics  # exact: T and covariance bit for bit
    assert dict(back.diagnostics) == dict(r.diagnostics)
    assert dict(back.config) == dict(r.config)
    text = path.read_text()
    assert text.startswith("# camlidar calibration result")
    doc = yaml.safe_load(text)
    assert doc["camlidar_calibration"] == 1
    e = doc["extrinsics"][0]
    np.testing.assert_allclose(se3.transform_from_xyz_rpy(e["xyz_rpy"]), r.primary.T, atol=1e-12)
    np.testing.assert_allclose(se3.matrix_from_quat_xyzw(e["quaternion_xyzw"]), r.primary.R,
                               atol=1e-12)


def test_get_inverts_when_needed() -> None:
    r = _result()
    inv = r.get("lrf", "cam0")
    np.testing.assert_allclose(inv.T @ r.primary.T, np.eye(4), atol=1e-12)
    assert inv.covariance is not None
    with pytest.raises(InputFormatError, match="no extrinsic T_cam3_lrf"):
        r.get("cam3", "lrf")


@pytest.mark.parametrize(
    "edit, field",
    [
        (lambda d: d.pop("camlidar_calibration"), "camlidar_calibration"),
        (lambda d: d.update(camlidar_calibration=9), "camlidar_calibration"),
        (lambda d: d["extrinsics"][0].pop("parent"), "parent"),
        (lambda d: d["extrinsics"][0].update(T=[[1, 0], [0, 1]]), r"extrinsics\[0\]\.T"),
        (lambda d: d["extrinsics"][0]["T"][0].__setitem__(3, float("nan")), "NaN"),
        (lambda d: d["extrinsics"][0]["T"][0].__setitem__(0, 2.0), "orthonormal"),
        (lambda d: d["extrinsics"][0].update(covariance=[[1.0] * 6] * 5), "covariance"),
        (lambda d: d["extrinsics"][0].update(covariance=(-np.eye(6)).tolist()), "semi-definite"),
        (lambda d: d.update(extrinsics=[]), "extrinsics"),
    ],
)
def test_bad_fields_are_named(tmp_path: Path, edit, field: str) -> None:  # type: ignore[no-untyped-def]
    doc = yaml.safe_load(dump_result(_result()))
    edit(doc)
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(InputFormatError, match=field):
        load_result(path)


def test_not_yaml_and_missing(tmp_path: Path) -> None:
    p = tmp_path / "x.yaml"
    p.write_text("extrinsics: [unclosed")
    with pytest.raises(InputFormatError, match="not valid YAML"):
        load_result(p)
    with pytest.raises(InputFormatError, match="no such file"):
        load_result(tmp_path / "missing.yaml")


def test_failed_write_leaves_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    target = tmp_path / "result.yaml"
    target.write_text("old contents")

    def boom(result: CalibrationResult) -> str:
        raise RuntimeError("disk full")

    import camlidar.io.calibration_file as cf

    monkeypatch.setattr(cf, "dump_result", boom)
    with pytest.raises(RuntimeError):
        cf.save_result(_result(), target)
    assert target.read_text() == "old contents"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["result.yaml"]


def test_a_guess_written_by_hand_may_give_xyz_rpy(tmp_path: Path) -> None:
    """An initial guess needs no 4x4 matrix: six numbers, as the result file prints them;
    the README's example is the camera of its own-files ``nominal``."""
    readme = Path(__file__).resolve().parents[2] / "README.md"
    if not readme.is_file():
        pytest.skip("README.md is not beside the tests")
    (block,) = [b.split("```", 1)[0] for b in readme.read_text(encoding="utf-8").split(
        "```yaml\n")[1:] if "\nmethod: guess\n" in b]
    p = tmp_path / "guess.yaml"
    p.write_text(block)
    nominal = np.array([[0, -1, 0, 0.0], [0, 0, -1, -0.08], [1, 0, 0, -0.27], [0, 0, 0, 1]])
    np.testing.assert_allclose(load_result(p).primary.T, nominal, rtol=0, atol=1e-4)
    T = se3.transform_from_xyz_rpy([0.05, -0.08, -0.27, -1.5708, 0.0, -1.5708])
    # a written result's xyz_rpy gives back its T (to the angles' rounding) when T is cut
    save_result(CalibrationResult("r", (Extrinsic(T, "cam0", "lidar"),)), tmp_path / "r.yaml")
    doc = yaml.safe_load((tmp_path / "r.yaml").read_text())
    del doc["extrinsics"][0]["T"]
    (tmp_path / "cut.yaml").write_text(yaml.safe_dump(doc))
    np.testing.assert_allclose(load_result(tmp_path / "cut.yaml").primary.T, T, rtol=0,
                               atol=1e-14)
    for value, msg in (("[0.1, 0.2]", r"xyz_rpy: expected 6 numbers"),
                       ("[0, 0, 0, .nan, 0, 0]", "xyz_rpy: contains NaN"),
                       ("[a, b, c, d, e, f]", "xyz_rpy: not a numeric")):
        p.write_text("camlidar_calibration: 1\nmethod: guess\nextrinsics:\n"
                     f"- {{parent: cam0, child: lidar, xyz_rpy: {value}}}\n")
        with pytest.raises(InputFormatError, match=msg):
            load_result(p)
    p.write_text("camlidar_calibration: 1\nmethod: guess\nextrinsics:\n"
                 "- {parent: cam0, child: lidar}\n")
    with pytest.raises(InputFormatError, match=r"missing field 'T' .*xyz_rpy instead"):
        load_result(p)
