"""Push-broom rig calibration (seed 001): recovery, ALT vs once-off, schedule, executors."""

from __future__ import annotations

import multiprocessing as mp
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace

import numpy as np
import pytest

from camlidar.data.pushbroom import PushbroomDrive, PushbroomObservations
from camlidar.data.rig import CameraRig
from camlidar.data.trajectory import Trajectory
from camlidar.errors import InputFormatError, InsufficientDataError
from camlidar.eval.errors import compare_results
from camlidar.geometry import se3
from camlidar.methods.pushbroom import calibrate_pushbroom
from camlidar.methods.registry import get_method, resolve_config
from camlidar.optim.pushbroom_alt import penalty_covariance, upper_level
from camlidar.sim.pushbroom_rig import simulate


@pytest.fixture(scope="module")
def sim():
    return simulate(0, length=10.0, image_rate=5.0, scan_rate=25.0, width=320, height=240)


def _config(**kw):
    m = get_method("pushbroom")
    return resolve_config(m, {**m.demo_config, "covariance": False, **kw})


def _errors(result, truth):
    errs = compare_results(result, truth)
    return max(e.translation_m for e in errs), max(e.rotation_deg for e in errs)


def test_alt_recovers_from_3cm_1deg(sim):
    r = calibrate_pushbroom(sim.observations, _config(covariance=True))
    t, d = _errors(r, sim.truth)
    # Measured 8.3 mm / 0.50 deg (once-off NID 17.2 mm / 0.82 deg) from a 30 mm / 0.93 deg
    # start: 4 images per camera of a 10 m drive with no scans beyond it, so the LRF pitch /
    # along-track valley is barely pinned.
    assert t < 0.02 and d < 0.6
    assert all(e.covariance is not None for e in r.extrinsics)
    # The covariance owns up to that error (measured NEES 2.8; 99.9 % of chi2(6) is 22.5),
    # where the old vote-count information gave hundreds.
    for e in r.extrinsics:
        xi = se3.se3_log(e.T @ se3.inverse(sim.truth.get(e.parent, "lrf").T))
        assert float(xi @ np.linalg.solve(e.covariance, xi)) < 22.5
    # One extrinsic per camera, consistent with the rig's transform.
    T01 = r.get("cam0", "lrf").T @ se3.inverse(r.get("cam1", "lrf").T)
    rig01 = sim.observations.rig.T_cami_camj("cam0", "cam1").T
    dev = se3.se3_log(T01 @ se3.inverse(rig01))
    assert np.linalg.norm(dev[:3]) < 1e-3 and np.linalg.norm(dev[3:]) < 1e-4


def test_alt_keeps_the_rig_once_off_does_not(sim):
    once = calibrate_pushbroom(sim.observations, _config(mode="nid"))
    T01 = once.get("cam0", "lrf").T @ se3.inverse(once.get("cam1", "lrf").T)
    rig01 = sim.observations.rig.T_cami_camj("cam0", "cam1").T
    # Independent per-camera registrations disagree with the rig by millimetres.
    assert np.linalg.norm(se3.se3_log(T01 @ se3.inverse(rig01))[:3]) > 1e-3
    t_once, _ = _errors(once, sim.truth)
    alt = calibrate_pushbroom(sim.observations, _config())
    t_alt, _ = _errors(alt, sim.truth)
    assert t_alt <= t_once + 0.005


def test_penalty_schedule_and_upper_level():
    P = penalty_covariance(5.0, 5.0)
    assert np.allclose(np.diag(P), 25.0)
    rng = np.random.default_rng(0)
    T0 = se3.se3_exp(rng.normal(size=6))
    T01 = se3.se3_exp(rng.normal(size=6) * 0.1)
    hats = [T0, se3.inverse(T01) @ T0]  # already consistent with the rig
    P_rig = [np.eye(6), np.eye(6) * 1e-8]
    out = upper_level(hats, P, [np.eye(4), T01], P_rig)
    for a, b in zip(out, hats, strict=True):
        assert np.allclose(a, b, atol=1e-9)
    # Inconsistent lower-level solutions: the rig constraint wins, the mean sits between.
    bumped = [se3.se3_exp([0.01, 0, 0, 0, 0, 0]) @ hats[0], hats[1]]
    out = upper_level(bumped, P, [np.eye(4), T01], P_rig)
    dev = se3.se3_log(out[0] @ se3.inverse(out[1]) @ se3.inverse(T01))
    assert np.linalg.norm(dev) < 1e-6
    shift = se3.se3_log(out[0] @ se3.inverse(hats[0]))[:3]
    assert 0.003 < shift[0] < 0.007


def test_schedule_shrinks_by_omega(sim):
    r = calibrate_pushbroom(sim.observations, _config(iterations=3, nm_evals=40, omega=0.25))
    sig = [h["sigma_t_m"] for h in r.diagnostics["history"]]
    assert np.allclose(sig, [5.0, 2.5, 1.25][: len(sig)])


def test_executors_give_identical_bits(sim):
    dask_distributed = pytest.importorskip("dask.distributed")
    cfg = _config(mode="alt", iterations=2, nm_evals=40)
    serial = calibrate_pushbroom(sim.observations, cfg)
    with ProcessPoolExecutor(2, mp_context=mp.get_context("spawn")) as ex:
        pooled = calibrate_pushbroom(sim.observations, cfg, executor=ex)
    with dask_distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster, dask_distributed.Client(cluster) as client:
        dasked = calibrate_pushbroom(sim.observations, cfg, executor=client.get_executor())
        address = cluster.scheduler_address
        by_spec = calibrate_pushbroom(
            sim.observations, {**cfg, "executor": "dask://" + address.split("://")[1]}
        )
    for other in (pooled, dasked, by_spec):
        for a, b in zip(serial.extrinsics, other.extrinsics, strict=True):
            assert np.array_equal(a.T, b.T)


def test_bad_input_raises_typed_errors(sim, tmp_path):
    obs = sim.observations
    d = obs.drives[0]
    late = Trajectory(d.trajectory.stamps + 1000.0, d.trajectory.T_world_body,
                      d.trajectory.world, d.trajectory.body)
    shifted = replace(obs, drives=(PushbroomDrive(late, d.images, d.scans),))
    with pytest.raises(InputFormatError, match="no overlap"):
        calibrate_pushbroom(shifted, _config())
    one_cam = CameraRig({"cam0": obs.rig.cameras["cam0"]}, {"cam0": obs.rig.T_cam_rig["cam0"]},
                        rig_frame="base")
    with pytest.raises(InputFormatError, match="image streams"):
        PushbroomObservations(one_cam, obs.drives, obs.lrf_frame)
    with pytest.raises(InsufficientDataError, match="initial guess"):
        calibrate_pushbroom(obs, {**_config(), "init_xyz_rpy": []})
    with pytest.raises(InputFormatError, match="executor"):
        calibrate_pushbroom(obs, _config(executor="cluster-please"))
    from camlidar.io.dataset import load_dataset, write_dataset

    folder = write_dataset("pushbroom-rig", obs, tmp_path / "ds")
    poses = tmp_path / "poses.txt"
    poses.write_text("0.0 0 0 0 0 0 0 1\n0.1 nan 0 0 0 0 0 1\n")
    with pytest.raises(InputFormatError):
        load_dataset(folder, {"trajectory": str(poses)})
    with pytest.raises(InputFormatError, match="trajectory_body"):
        poses.write_text("0.0 0 0 0 0 0 0 1\n0.1 1 0 0 0 0 0 1\n")
        load_dataset(folder, {"trajectory": str(poses), "trajectory_body": "cam7"})


def test_initial_guess_of_any_camera_is_used_through_the_rig(sim):
    from camlidar.data.extrinsic import Extrinsic
    from camlidar.data.result import CalibrationResult

    T1 = sim.truth.get("cam1", "lrf").T
    init = CalibrationResult("guess", (Extrinsic(T1, "cam1", "lrf"),))
    r = calibrate_pushbroom(sim.observations, _config(mode="nid", nm_evals=10, nm_restarts=0),
                            init)
    assert r.diagnostics["start"].startswith("initial guess (T_cam1_lrf)")
    t, d = _errors(r, sim.truth)
    assert t < 0.01 and d < 0.3  # ten evaluations from the truth stay near it
    with pytest.raises(InputFormatError, match="no T_<camera>_lrf"):
        bad = CalibrationResult("guess", (Extrinsic(T1, "cam9", "lrf"),))
        calibrate_pushbroom(sim.observations, _config(), bad)


def test_stops_on_time_limit(sim):
    r = calibrate_pushbroom(sim.observations,
                            _config(iterations=5, nm_evals=10, time_limit_s=0.0))
    assert r.diagnostics["iterations"] == 1
    assert r.diagnostics["stop_reason"] == "time_limit"
    assert r.diagnostics["converged"] is False


def test_config_made_in_code_gets_the_declared_ranges(sim):
    # resolve_config refuses these from the CLI; a config built in code went past it, and
    # bins=300 wrapped the brightest beams round to bin 0
    cfg = _config()
    with pytest.raises(InputFormatError, match=r"option bins: expected a value in \[2, 256\]"):
        calibrate_pushbroom(sim.observations, {**cfg, "bins": 300})
    with pytest.raises(InputFormatError, match=r"option omega: expected a value in \(0, 1\]"):
        calibrate_pushbroom(sim.observations, {**cfg, "omega": 0.0})
    # in the range but not a whole number
    with pytest.raises(InputFormatError, match=r"option bins: expected an integer in \[2, 256\]"):
        calibrate_pushbroom(sim.observations, {**cfg, "bins": 64.5})
