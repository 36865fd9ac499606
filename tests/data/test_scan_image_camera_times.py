"""``ScanImageFrame.T_lidar_at_image``: rig cameras whose images come from other instants than
the sweep's — validated, kept by subsets and datasets, used for each camera's points; and
``lidar_twist_at_image``, the lidar's velocity at each image, with the simulator's camera
clock (``image_delay``) and snapshot sweeps of a moving car (``deskewed``)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from camlidar.costs.scan_image_cost import prepare_pairs
from camlidar.data.scan_image import ScanImageFrame
from camlidar.errors import InputFormatError
from camlidar.geometry import se3
from camlidar.io.dataset import load_dataset, write_dataset
from camlidar.sim.spinning_lidar import simulate_spinning_lidar


@pytest.fixture(scope="module")
def rig():  # type: ignore[no-untyped-def]
    return simulate_spinning_lidar(2, scene="garage", n_scans=2, cameras=2, width=160,
                                   height=60)


def _with_motion(obs, T1):  # type: ignore[no-untyped-def]
    return dataclasses.replace(obs, frames=tuple(
        dataclasses.replace(f, T_lidar_at_image=(np.eye(4), T1)) for f in obs.frames))


def test_each_camera_sees_the_points_at_its_own_image_time(rig, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    T1 = se3.transform_from_xyz_rpy([0.12, 0.004, 0.0, 0.0, 0.0, 0.0057])
    obs = _with_motion(rig.observations, T1)
    f = obs.frames[0]
    assert np.array_equal(f.points_for_camera(0), f.cloud.xyz)
    np.testing.assert_allclose(f.points_for_camera(1), f.cloud.xyz @ T1[:3, :3].T + T1[:3, 3])
    # The prepared pairs of camera 1 hold those points; camera 0's are the cloud's.
    T_ref = rig.truth.primary.T
    plain, moved = prepare_pairs(rig.observations, T_ref), prepare_pairs(obs, T_ref)
    assert np.array_equal(plain.P[:plain.starts[1]], moved.P[:moved.starts[1]])
    a, b = moved.starts[1], moved.starts[2]
    src = moved.source[a:b]
    np.testing.assert_allclose(moved.P[a:b], se3.transform_points(T1, f.cloud.xyz[src]),
                               rtol=0, atol=1e-5)  # float32 points
    # Subsets keep each camera's motion; camera 1 alone becomes the rig.
    sub = obs.subset(frames=[1], cameras=[1])
    assert sub.frames[0].T_lidar_at_image is not None
    assert np.array_equal(sub.frames[0].T_lidar_at_image[0], T1)
    # A written dataset reads back with them.
    back = load_dataset(write_dataset("scan-image", obs, tmp_path / "ds")).observations
    for g, h in zip(obs.frames, back.frames, strict=True):
        assert h.T_lidar_at_image is not None and g.T_lidar_at_image is not None
        np.testing.assert_array_equal(np.array(h.T_lidar_at_image), np.array(g.T_lidar_at_image))
    plain_back = load_dataset(write_dataset("scan-image", rig.observations, tmp_path / "p"))
    assert all(h.T_lidar_at_image is None for h in plain_back.observations.frames)


def test_one_motion_per_image_and_rigid(rig) -> None:  # type: ignore[no-untyped-def]
    f = rig.observations.frames[0]
    with pytest.raises(InputFormatError, match="1 T_lidar_at_image for 2 images"):
        ScanImageFrame(f.cloud, f.images, "x", (np.eye(4),))
    bad = np.eye(4)
    bad[0, 0] = 2.0
    with pytest.raises(InputFormatError, match=r"T_lidar_at_image\[1\]"):
        ScanImageFrame(f.cloud, f.images, "x", (np.eye(4), bad))
    with pytest.raises(InputFormatError, match="camera_delay"):
        simulate_spinning_lidar(0, n_scans=1, camera_delay=0.03)


def test_the_lidar_s_twist_per_camera_is_validated_and_kept(tmp_path: Path) -> None:
    # ``lidar_twist_at_image``: the lidar's velocity at each camera's image time (what a
    # clock offset moves the points along); the simulator fills it for a moving car.
    ds = simulate_spinning_lidar(3, scene="garage", n_scans=2, cameras=2, width=160, height=60,
                                 speed=3.0, speed_spread=1.0, yaw_rate=0.1, deskewed=True)
    obs = ds.observations
    for f in obs.frames:
        assert f.lidar_twist_at_image is not None and len(f.lidar_twist_at_image) == 2
        v = f.lidar_twist_at_image[1]
        assert 2.0 <= v[0] <= 4.0 and v[5] == 0.1 and not np.any(v[1:5])
    assert obs.frames[0].lidar_twist_at_image[0][0] != obs.frames[1].lidar_twist_at_image[0][0]
    sub = obs.subset(frames=[1], cameras=[1])
    assert np.array_equal(sub.frames[0].lidar_twist_at_image[0],
                          obs.frames[1].lidar_twist_at_image[1])
    back = load_dataset(write_dataset("scan-image", obs, tmp_path / "ds")).observations
    for g, h in zip(obs.frames, back.frames, strict=True):
        np.testing.assert_array_equal(np.array(h.lidar_twist_at_image),
                                      np.array(g.lidar_twist_at_image))
    f = obs.frames[0]
    with pytest.raises(InputFormatError, match="1 twists for 2 images"):
        ScanImageFrame(f.cloud, f.images, "x", lidar_twist_at_image=(np.zeros(6),))
    with pytest.raises(InputFormatError, match=r"lidar_twist_at_image\[1\]: expected 6 finite"):
        ScanImageFrame(f.cloud, f.images, "x",
                       lidar_twist_at_image=(np.zeros(6), np.r_[np.zeros(5), np.nan]))
    with pytest.raises(InputFormatError, match=r"lidar_twist_at_image\[0\]: expected 6 finite"):
        ScanImageFrame(f.cloud, f.images, "x", lidar_twist_at_image=(np.zeros(3), np.zeros(6)))


def test_the_simulated_camera_clock_and_snapshot_sweeps() -> None:
    # deskewed: a moving car's sweep is the snapshot of the stop's pose (no point times
    # spread over a revolution, the same cloud as the car standing there); image_delay moves
    # only the images, which keep their stamps
    kw = dict(scene="garage", n_scans=1, width=160, height=60)
    still = simulate_spinning_lidar(4, **kw)
    snap = simulate_spinning_lidar(4, speed=5.0, deskewed=True, **kw)
    late = simulate_spinning_lidar(4, speed=5.0, deskewed=True, image_delay=0.05, **kw)
    a, b, c = (d.observations.frames[0] for d in (still, snap, late))
    assert np.array_equal(a.cloud.xyz, b.cloud.xyz) and np.array_equal(b.cloud.xyz, c.cloud.xyz)
    assert np.array_equal(a.images[0].pixels, b.images[0].pixels)
    assert not np.array_equal(b.images[0].pixels, c.images[0].pixels)
    assert c.images[0].stamp == b.images[0].stamp
    assert late.meta["image_delay"] == 0.05 and late.meta["deskewed"] is True
    with pytest.raises(InputFormatError, match="need a moving car"):
        simulate_spinning_lidar(0, n_scans=1, image_delay=0.03)
    with pytest.raises(InputFormatError, match="speed_spread, yaw_rate_spread: expected >= 0"):
        simulate_spinning_lidar(0, n_scans=1, speed=1.0, speed_spread=-1.0)
    # each stop's own turn rate, in the twist
    turning = simulate_spinning_lidar(4, scene="garage", n_scans=3, width=160, height=60,
                                      speed=5.0, yaw_rate_spread=0.2, deskewed=True)
    rates = [f.lidar_twist_at_image[0][5] for f in turning.observations.frames]
    assert all(abs(w) <= 0.2 for w in rates) and len(set(rates)) == 3
    assert turning.meta["yaw_rate_spread"] == 0.2
