"""Scenario motion-lrf, its dataset kind on disk, and the registered ``handeye`` method."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from camlidar.cli.main import main
from camlidar.data.motion_lrf import MotionLrfObservations
from camlidar.data.sensors import Image
from camlidar.errors import InputFormatError, InsufficientDataError
from camlidar.eval.errors import compare_results
from camlidar.geometry import se3
from camlidar.io.calibration_file import load_result
from camlidar.io.dataset import load_dataset, write_dataset
from camlidar.methods.registry import get_method, resolve_config
from camlidar.sim.registry import get_scenario


@pytest.fixture(scope="module")
def general():
    return get_scenario("motion-lrf").simulate(seed=1, motion="general", steps=16, images=True)


@pytest.fixture(scope="module")
def planar():
    return get_scenario("motion-lrf").simulate(seed=2, motion="planar", steps=30, images=False)


def _calibrate(ds, **cfg):
    m = get_method("handeye")
    r = m.calibrate(ds.observations, resolve_config(m, cfg), None)
    return r, compare_results(r, ds.truth)[0]


def test_registered():
    m = get_method("handeye")
    assert m.scenario == "motion-lrf" and "motion-lrf" in m.observation_kinds


def test_given_motions_general(general):
    r, e = _calibrate(general, compare_opencv=True)
    # 15 motions with 0.05 deg / 2 mm noise each: a few cm, consistent with the covariance.
    assert e.rotation_deg < 0.5 and e.translation_m < 0.04
    d = r.diagnostics
    assert d["camera_motion_source"] == "given" and d["laser_motion_source"] == "given"
    assert not d["unobservable"]
    assert set(d["opencv_xyz_rpy"]) == {"tsai", "park", "horaud", "andreff", "daniilidis"}
    assert r.primary.parent == "cam0" and r.primary.child == "lrf"
    assert e.nees is not None and e.nees < 22.5  # chi-square(6) 99.9 %


def test_planar_reports_height_and_prior_fixes_it(planar):
    r, e = _calibrate(planar)
    names = [u["name"] for u in r.diagnostics["unobservable"]]
    assert len(names) == 1 and "camera height" in names[0]
    assert "camera_height" in r.diagnostics["note"]
    sig = r.primary.sigma()
    assert sig is not None and np.max(sig[:3]) > 100.0  # inflated, not a fake number
    assert e.rotation_deg < 0.5
    h = planar.meta["camera_height_above_lrf_m"]
    r2, e2 = _calibrate(planar, camera_height=h)
    assert not r2.diagnostics["unobservable"]
    assert e2.rotation_deg < 0.5 and e2.translation_m < 0.02
    sig2 = r2.primary.sigma()
    assert sig2 is not None and np.max(sig2[:3]) < 0.05


def test_planar_prior_extrinsic_from_config(planar):
    xyz_rpy = [float(v) for v in planar.truth.primary.xyz_rpy()]
    r, e = _calibrate(planar, prior_xyz_rpy=xyz_rpy, prior_sigma=[0.01] * 3 + [0.01] * 3)
    assert not r.diagnostics["unobservable"]
    assert e.rotation_deg < 0.5 and e.translation_m < 0.02


@pytest.mark.parametrize("matcher", ["hausdorff", "icp"])
def test_planar_scan_matching_laser_motions(planar, matcher):
    h = planar.meta["camera_height_above_lrf_m"]
    r, e = _calibrate(planar, laser_motion_source=matcher, camera_height=h)
    assert r.diagnostics["laser_motion_source"].startswith(f"scan matching ({matcher})")
    assert e.rotation_deg < 1.5 and e.translation_m < 0.05


def test_camera_motions_from_images(general):
    r, e = _calibrate(general, camera_motion_source="images")
    assert "images" in r.diagnostics["camera_motion_source"]
    # 15 monocular motions of 320x240 images: coarse, but the covariance must say so.
    assert e.rotation_deg < 2.0 and e.translation_m < 0.4
    assert e.nees is not None and e.nees < 22.5


def test_textureless_images_raise_naming_the_pair(general):
    obs = general.observations
    flat = tuple(Image(np.full((240, 320), 128, np.uint8), im.stamp, im.frame)
                 for im in obs.images)
    bad = MotionLrfObservations(camera=obs.camera, images=flat, scans=obs.scans,
                                laser_motions=obs.laser_motions)
    m = get_method("handeye")
    with pytest.raises(InsufficientDataError, match=r"first: images 0 and 1.*texture"):
        m.calibrate(bad, resolve_config(m, {}), None)


def test_bad_inputs():
    with pytest.raises(InputFormatError, match="no images, scans or motions"):
        MotionLrfObservations()
    m = get_method("handeye")
    obs = MotionLrfObservations(camera_motions=np.eye(4)[None], laser_motions=np.eye(4)[None])
    with pytest.raises(InsufficientDataError, match="at least 2 motions"):
        m.calibrate(obs, resolve_config(m, {}), None)
    with pytest.raises(InputFormatError, match="laser_motion_source"):
        m.calibrate(obs, resolve_config(m, {"laser_motion_source": "magic"}), None)
    with pytest.raises(InputFormatError, match="camera_height"):
        m.calibrate(obs, resolve_config(m, {"camera_height": "tall"}), None)
    with pytest.raises(InputFormatError, match="prior_sigma"):
        m.calibrate(obs, resolve_config(m, {"prior_sigma": [0.1] * 6}), None)


def test_dataset_roundtrip(tmp_path: Path):
    ds = get_scenario("motion-lrf").simulate(seed=3, steps=5)
    out = write_dataset(ds.kind, ds.observations, tmp_path / "d", truth=ds.truth)
    back = load_dataset(out)
    assert back.kind == "motion-lrf" and back.truth is not None
    a, b = ds.observations, back.observations
    assert len(b.images) == len(a.images) == 5 and len(b.scans) == 5
    assert np.array_equal(b.images[2].pixels, a.images[2].pixels)
    assert np.array_equal(b.scans[3].ranges, a.scans[3].ranges, equal_nan=True)
    assert np.array_equal(b.camera_motions, a.camera_motions)
    assert np.array_equal(b.laser_motions, a.laser_motions)
    assert np.array_equal(b.odometry.T_world_body, a.odometry.T_world_body)
    assert np.array_equal(b.camera.K, a.camera.K)
    assert len(b.laser_views()) == 5


def test_user_pose_files(tmp_path: Path):
    """Two TUM pose files (camera and LRF in any fixed frames) are enough."""
    rng = np.random.default_rng(4)
    X = se3.transform_from_xyz_rpy([0.1, 0.2, -0.3, -1.6, 0.05, -1.5])  # T_cam0_lrf
    lines_c, lines_l = [], []
    T_w = np.eye(4)
    for k in range(12):
        T_w = T_w @ se3.se3_exp(np.r_[rng.uniform(-0.3, 0.3, 3), rng.uniform(-0.3, 0.3, 3)])
        T_cam = T_w @ se3.inverse(X)  # camera pose in the LRF's fixed frame...
        T_cam = se3.transform_from_xyz_rpy([5, 1, 0, 0, 0, 1]) @ T_cam  # ...re-anchored
        for T, lines in ((T_cam, lines_c), (T_w, lines_l)):
            q = se3.quat_xyzw_from_matrix(T[:3, :3])
            lines.append(" ".join(f"{v:.17g}" for v in (k * 0.1, *T[:3, 3], *q)))
    (tmp_path / "cam.txt").write_text("# t x y z qx qy qz qw\n" + "\n".join(lines_c) + "\n")
    (tmp_path / "lrf.txt").write_text("\n".join(lines_l) + "\n")
    (tmp_path / "dataset.yaml").write_text(
        "camlidar_dataset: 1\nkind: motion-lrf\ncamera_poses: cam.txt\nlaser_poses: lrf.txt\n")
    obs = load_dataset(tmp_path).observations
    m = get_method("handeye")
    r = m.calibrate(obs, resolve_config(m, {}), None)
    assert np.max(np.abs(se3.se3_log(r.primary.T @ se3.inverse(X)))) < 1e-7


@pytest.mark.parametrize("bad, match", [
    ("0.2 1 0 0 0 0 0 2", "not a unit quaternion"),  # norm 2: not a rotation
    ("0.0 1 0 0 0 0 0 1", "strictly increasing"),  # the stamp of line 1 again
    ("0.2 1 0 0 0 0 1", "7 columns, expected 8"),
])
def test_user_pose_files_with_a_bad_line_are_refused(tmp_path: Path, bad: str,
                                                     match: str) -> None:
    good = ["0.0 0 0 0 0 0 0 1", "0.1 0.5 0 0 0 0 0.1 0.99498743710662"]
    (tmp_path / "cam.txt").write_text("\n".join([*good, bad]) + "\n")
    (tmp_path / "lrf.txt").write_text("\n".join(good) + "\n")
    (tmp_path / "dataset.yaml").write_text(
        "camlidar_dataset: 1\nkind: motion-lrf\ncamera_poses: cam.txt\nlaser_poses: lrf.txt\n")
    with pytest.raises(InputFormatError, match=match) as info:
        load_dataset(tmp_path)
    assert "cam.txt line 3" in str(info.value)


def test_cli_simulate_and_calibrate(tmp_path: Path):
    data = tmp_path / "data"
    assert main(["simulate", "motion-lrf", "--seed", "5", "--steps", "20", "--no-images",
                 "--out", str(data)]) == 0
    res = tmp_path / "r.yaml"
    assert main(["calibrate", "handeye", str(data), "sigma_rotation_deg=0.05",
                 "-o", str(res)]) == 0
    r = load_result(res)
    truth = load_result(data / "truth.yaml")
    e = compare_results(r, truth)[0]
    assert e.rotation_deg < 1.0 and e.translation_m < 0.05
