"""Own files of a turning car: a ``dataset.yaml`` with the clouds' per-point times and a TUM
trajectory deskews every sweep to its image's time (README, "Your own files").

The simulated car turns left at 0.19 rad/s and 4 m/s through each sweep, which moves `mi`'s
optimum about 3 cm along the optical axis (tests/methods_targetless/
test_targetless_sweep_motion.py). Here the sweeps are written as a user's recorder would
write them: binary PCD with a Velodyne-style ``time`` field (float32 seconds since the
sweep's stamp), PNG images with their own stamps, and the vehicle base's poses at 100 Hz in
a TUM file, the lidar mounted on the base by ``T_body_lidar``.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from own_files_support import ros_camera_info

from camlidar.cli.main import main
from camlidar.data.sensors import PointCloud
from camlidar.data.trajectory import Trajectory
from camlidar.errors import InputFormatError
from camlidar.geometry import se3
from camlidar.geometry.camera import camera_to_dict
from camlidar.io.calibration_file import load_result
from camlidar.io.dataset import load_dataset
from camlidar.io.image_file import write_png
from camlidar.io.pose_file import write_tum
from camlidar.io.scan_image_dataset import write_pcd_binary
from camlidar.sim.registry import SimulatedDataset
from camlidar.sim.spinning_lidar import simulate_spinning_lidar

SPEED, YAW_RATE = 4.0, 0.19
GAP = 1.0  # seconds between the stops as written (the simulator's are 0.1 s apart)
T_BASE_LIDAR = se3.transform_from_xyz_rpy([0.8, 0.0, 1.7, 0.0, 0.0, 0.02])


def _drive(d: np.ndarray) -> np.ndarray:
    """(M, 4, 4) the lidar's pose ``d`` s after the forward instant in its pose then: the
    simulator's planar motion, ``SPEED * d`` along x, turned ``YAW_RATE * d``."""
    return np.array([se3.transform_from_xyz_rpy([SPEED * x, 0, 0, 0, 0, YAW_RATE * x])
                     for x in d])


@pytest.fixture(scope="module")
def turning() -> SimulatedDataset:
    return simulate_spinning_lidar(0, scene="street", n_scans=6, width=414, height=125,
                                   reflectivity_noise=0.0, image_noise=0.0,
                                   speed=SPEED, yaw_rate=YAW_RATE)


def _shift(k: int) -> float:
    """Seconds stop ``k`` moves on the written clock (stop k at k * GAP)."""
    return k * GAP - 0.1 * k


def _write_timed_pcd(path: Path, cloud: PointCloud) -> None:
    """x y z intensity (float64), ring (uint16), time (float32 s since ``stamp``)."""
    assert cloud.time is not None and cloud.intensity is not None and cloud.ring is not None
    arr = np.zeros(len(cloud), dtype=[("x", "<f8"), ("y", "<f8"), ("z", "<f8"),
                                      ("intensity", "<f8"), ("ring", "<u2"), ("time", "<f4")])
    for k, name in enumerate("xyz"):
        arr[name] = cloud.xyz[:, k]
    arr["intensity"], arr["ring"] = cloud.intensity, cloud.ring
    arr["time"] = cloud.time - cloud.stamp  # the simulator's sweep starts at its stamp
    head = (
        "VERSION 0.7\nFIELDS x y z intensity ring time\nSIZE 8 8 8 8 2 4\n"
        "TYPE F F F F U F\nCOUNT 1 1 1 1 1 1\n"
        f"WIDTH {len(arr)}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {len(arr)}\n"
        "DATA binary\n"
    )
    path.write_bytes(head.encode("ascii") + arr.tobytes())


def write_own_drive(folder: Path, ds: SimulatedDataset, span: float = 0.07,
                    times: bool = True, t0: float = 0.0) -> dict[str, Any]:
    """The turning drive as a user's folder; returns the ``dataset.yaml`` written. Poses at
    100 Hz ``span`` s either side of each image's time (a sweep spans 0.05 s either side);
    ``t0`` seconds added to every stamp (the clouds' time fields are offsets)."""
    obs = ds.observations
    (folder / "clouds").mkdir(parents=True)
    (folder / "images").mkdir()
    frames, stamps, poses = [], [], []
    for k, fr in enumerate(obs.frames):
        dt = _shift(k) + t0
        (img,) = fr.images
        if times:
            _write_timed_pcd(folder / f"clouds/{k:04d}.pcd", fr.cloud)
        else:
            write_pcd_binary(folder / f"clouds/{k:04d}.pcd",
                             dataclasses.replace(fr.cloud, time=None))
        write_png(folder / f"images/{k:04d}.png", img.pixels)
        frames.append({"label": fr.label, "stamp": fr.cloud.stamp + dt,
                       "image_stamps": [img.stamp + dt],
                       "cloud": f"clouds/{k:04d}.pcd", "images": [f"images/{k:04d}.png"]})
        # each stop somewhere else in the world; only the motion through a sweep matters
        T_world_fwd = se3.transform_from_xyz_rpy([50.0 * k, 3.0 * k, 0.0, 0, 0, 0.4 * k])
        d = np.arange(-span, span + 1e-9, 0.01)
        stamps.append(img.stamp + dt + d)
        poses.append(T_world_fwd @ _drive(d) @ se3.inverse(T_BASE_LIDAR))
    write_tum(folder / "base.tum", Trajectory(np.concatenate(stamps), np.concatenate(poses)))
    assert obs.nominal is not None
    doc: dict[str, Any] = {
        "camlidar_dataset": 1, "kind": "scan-image",
        "cameras": [camera_to_dict(c) for c in obs.cameras],
        "nominal": obs.nominal.tolist(),
        "trajectory": "base.tum", "T_body_lidar": T_BASE_LIDAR.tolist(),
        "frames": frames}
    (folder / "dataset.yaml").write_text(yaml.safe_dump(doc))
    return doc


@pytest.fixture(scope="module")
def drive(tmp_path_factory: Any, turning: SimulatedDataset) -> Path:
    folder = tmp_path_factory.mktemp("own_deskew") / "drive"
    write_own_drive(folder, turning)
    return folder


def test_sweeps_become_snapshots_at_their_images_time(
        drive: Path, turning: SimulatedDataset) -> None:
    obs = load_dataset(drive).observations
    raw = load_dataset(drive, {"deskew": False}).observations
    assert raw.deskew_report is None  # type: ignore[attr-defined]
    assert obs.deskew_report.startswith(  # type: ignore[attr-defined]
        "6 sweeps deskewed to their images' times with trajectory 'base.tum'")
    worst = worst_time = worst_twist = 0.0
    for k, (f, f_raw, f_sim) in enumerate(zip(obs.frames, raw.frames,
                                              turning.observations.frames, strict=True)):
        assert f_sim.cloud.time is not None and f_raw.cloud.time is not None
        assert f.cloud.time is None and f.cloud.stamp == f.images[0].stamp
        # the relative float32 times came back absolute, on the written clock
        dt = _shift(k)
        worst_time = max(worst_time, float(np.max(np.abs(
            f_raw.cloud.time - (f_sim.cloud.time + dt)))))
        np.testing.assert_array_equal(f_raw.cloud.xyz, f_sim.cloud.xyz)
        assert f_raw.lidar_twist_at_image is None
        # Exact: each point from its firing pose into the pose at the forward instant, where
        # the simulator renders the image.
        T = _drive(f_sim.cloud.time - f_sim.images[0].stamp)
        want = np.einsum("nij,nj->ni", T[:, :3, :3], f_sim.cloud.xyz) + T[:, :3, 3]
        worst = max(worst, float(np.max(np.linalg.norm(f.cloud.xyz - want, axis=1))))
        assert f.lidar_twist_at_image is not None
        worst_twist = max(worst_twist, float(np.max(np.abs(
            f.lidar_twist_at_image[0] - [SPEED, 0, 0, 0, 0, YAW_RATE]))))
    # measured: 3.7e-9 s (float32 offsets of at most 0.1 s), 3.3e-8 m, 3.0e-7 m/s or rad/s
    # (the poses' stamps are k * GAP - 0.1 k + arange steps, not exact decimals)
    assert worst_time < 1e-8 and worst < 1e-6 and worst_twist < 1e-5, (
        worst_time, worst, worst_twist)


def test_calibration_of_the_turning_drive_is_back_at_the_truth(
        tmp_path: Path, drive: Path, turning: SimulatedDataset,
        capsys: pytest.CaptureFixture[str]) -> None:
    errs = {}
    for label, extra in (("deskewed", []), ("raw", ["--data-option", "deskew=false"])):
        out = tmp_path / f"{label}.yaml"
        assert main(["calibrate", "mi", str(drive), *extra, "-o", str(out)]) == 0
        printed = capsys.readouterr().out
        assert ("deskew: 6 sweeps deskewed" in printed) == (label == "deskewed")
        errs[label] = se3.se3_log(load_result(out).primary.T
                                  @ se3.inverse(turning.truth.primary.T))
    xi = errs["deskewed"]
    # measured: rho (+0.05, -0.10, +0.09) cm, phi (-0.006, -0.001, -0.000) deg; as recorded
    # (deskew=false) rho (+1.38, -1.18, -3.12) cm, phi (-0.040, +0.002, +0.062) deg, the
    # turn's shift along the optical axis
    assert np.all(np.abs(xi[:3]) < 5e-3) and np.all(np.abs(np.degrees(xi[3:])) < 0.02), xi
    assert errs["raw"][2] < -0.02, errs["raw"]


def _edit(folder: Path, change: Any) -> None:
    doc = yaml.safe_load((folder / "dataset.yaml").read_text())
    change(doc)
    (folder / "dataset.yaml").write_text(yaml.safe_dump(doc))


def test_bad_motion_input_is_refused_by_name(
        tmp_path: Path, turning: SimulatedDataset, capsys: pytest.CaptureFixture[str]) -> None:
    short = tmp_path / "short"
    write_own_drive(short, turning, span=0.03)  # the sweep's ends are not covered
    out = tmp_path / "r.yaml"
    assert main(["calibrate", "mi", str(short), "-o", str(out)]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and not out.exists()
    assert "sweep 0" in err and "outside the trajectory" in err, err

    untimed = tmp_path / "untimed"
    write_own_drive(untimed, turning, times=False)
    with pytest.raises(InputFormatError, match=r"sweep 0.*no time field"):
        load_dataset(untimed)
    assert len(load_dataset(untimed, {"deskew": False}).observations.frames) == 6
    with pytest.raises(InputFormatError, match="clock_offset: needs the sweeps deskewed"):
        load_dataset(untimed, {"deskew": False, "clock_offset": 0.01})

    ds = tmp_path / "drive"
    write_own_drive(ds, turning)
    with pytest.raises(InputFormatError, match="option deskew: expected true or false"):
        load_dataset(ds, {"deskew": "yes"})
    _edit(ds, lambda d: d["frames"][1].update(image_stamps=[0.1, 0.2]))
    with pytest.raises(InputFormatError, match=r"frame '.*': image_stamps must list one time "
                                               r"per camera \(1\)"):
        load_dataset(ds)
    _edit(ds, lambda d: d["frames"][1].update(image_stamps=["soon"]))
    with pytest.raises(InputFormatError, match=r"image_stamps .*not numbers"):
        load_dataset(ds)
    _edit(ds, lambda d: d["frames"][1].update(image_stamps=[d["frames"][1]["stamp"]],
                                              lidar_twist_at_image=[[4, 0, 0, 0, 0, 0]]))
    with pytest.raises(InputFormatError, match="lidar_twist_at_image and a trajectory both"):
        load_dataset(ds)
    _edit(ds, lambda d: (d["frames"][1].pop("lidar_twist_at_image"),
                         d.update(point_time="sometimes")))
    with pytest.raises(InputFormatError, match="point_time: expected 'auto', 'relative' or "
                                               "'absolute', got 'sometimes'"):
        load_dataset(ds)
    _edit(ds, lambda d: (d.pop("point_time"),
                         d.update(T_body_lidar=(2 * np.eye(4)).tolist())))
    with pytest.raises(InputFormatError, match="T_body_lidar"):
        load_dataset(ds)
    _edit(ds, lambda d: (d.pop("T_body_lidar"), d.pop("trajectory")))
    with pytest.raises(InputFormatError, match=r"option deskew: .* names no trajectory"):
        load_dataset(ds, {"deskew": True})
    with pytest.raises(InputFormatError, match="clock_offset: needs a dataset trajectory"):
        load_dataset(ds, {"clock_offset": 0.01})


def test_camlidar_index_writes_the_trajectory_fields(
        tmp_path: Path, turning: SimulatedDataset,
        capsys: pytest.CaptureFixture[str]) -> None:
    """The same drive with its files named by their stamps, indexed with ``--trajectory``
    and ``--body-lidar``: the same deskewed sweeps as the hand-written dataset.yaml."""
    # on a clock since 1970, as recorders name their files (stamps near 0 read as numbers)
    drive = tmp_path / "hand"
    hand = write_own_drive(drive, turning, t0=1_700_000_000.0)
    named = tmp_path / "named"
    (named / "lidar").mkdir(parents=True)
    (named / "cam0").mkdir()
    (named / "base.tum").write_bytes((drive / "base.tum").read_bytes())
    (named / "ost.yaml").write_text(ros_camera_info(turning.observations.cameras[0]))
    for f in hand["frames"]:
        (named / "lidar" / f"{round(f['stamp'] * 1e9)}.pcd").write_bytes(
            (drive / f["cloud"]).read_bytes())
        (named / "cam0" / f"{f['image_stamps'][0]:.6f}.png").write_bytes(
            (drive / f["images"][0]).read_bytes())
    args = ["index", str(named), "--clouds", "lidar/*.pcd", "--images", "cam0/*.png",
            "--camera", "ost.yaml"]
    assert main([*args, "--trajectory", "base.tum", "--body-lidar", "0.8,0,1.7,0,0,0.02"]) == 0
    capsys.readouterr()
    doc = yaml.safe_load((named / "dataset.yaml").read_text())
    assert doc["trajectory"] == "base.tum"
    assert np.array_equal(np.array(doc["T_body_lidar"]), T_BASE_LIDAR)
    obs, want = load_dataset(named).observations, load_dataset(drive).observations
    assert obs.deskew_report.startswith(  # type: ignore[attr-defined]
        "6 sweeps deskewed to their images' times with trajectory 'base.tum'")
    for a, b in zip(obs.frames, want.frames, strict=True):
        # the names hold the stamps to 1 ns (clouds) and 1 us (images)
        assert np.max(np.abs(a.cloud.xyz - b.cloud.xyz)) < 1e-5
    for extra, msg in ((["--body-lidar", "0.8,0,1.7"], "--body-lidar: needs --trajectory"),
                       (["--trajectory", "base.tum", "--body-lidar", "0.8,0,1.7"],
                        "--body-lidar: expected X,Y,Z,ROLL,PITCH,YAW"),
                       (["--trajectory", "none.tum"], "none.tum")):
        assert main([*args, "--force", *extra]) == 1
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and msg in err, err
