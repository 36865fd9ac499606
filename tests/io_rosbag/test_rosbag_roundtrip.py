"""Bags written with rosbags (ROS 1, ROS 2 sqlite3, ROS 2 mcap) read back exactly."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
from rosbag_test_writers import STORAGES, Msgs, write_bag

from camlidar.errors import InputFormatError
from camlidar.geometry import se3
from camlidar.geometry.camera import FisheyeCamera, PinholeCamera
from camlidar.io import rosbag

F4, F8, U2, U4 = 7, 8, 4, 6
T0 = 1_700_000_000
DT_NS = 100_000_000  # bag record times: T0 s + k * 0.1 s


def _stamp(k: int) -> tuple[int, int]:
    return T0 + k, 123_456_789 + 1000 * k


def _sec(k: int) -> float:
    s, n = _stamp(k)
    return s + n * 1e-9


@dataclass
class Truth:
    """What was written, for comparison."""

    scans: list[dict[str, Any]] = field(default_factory=list)
    clouds_a: list[dict[str, np.ndarray]] = field(default_factory=list)
    clouds_b: list[dict[str, np.ndarray]] = field(default_factory=list)
    images: dict[str, np.ndarray] = field(default_factory=dict)
    tf: dict[tuple[str, str], np.ndarray] = field(default_factory=dict)
    odom: list[np.ndarray] = field(default_factory=list)


def _cloud_a(m: Msgs, k: int, rng: np.random.Generator, truth: Truth) -> Any:
    """Velodyne-like: little endian x y z f4, pad, intensity f4, ring u2, time f4 (rel s)."""
    n = 7
    dt = np.dtype({"names": ["x", "y", "z", "intensity", "ring", "time"],
                   "formats": ["<f4", "<f4", "<f4", "<f4", "<u2", "<f4"],
                   "offsets": [0, 4, 8, 16, 20, 24], "itemsize": 32})
    a = np.zeros(n, dtype=dt)
    for c in "xyz":
        a[c] = rng.uniform(-5, 5, n)
    a["intensity"] = rng.uniform(0, 255, n)
    a["ring"] = rng.integers(0, 16, n)
    a["time"] = np.linspace(0, 0.09, n)
    a["x"][2] = np.nan  # no return
    a["x"][4] = a["y"][4] = a["z"][4] = 0.0  # origin = no return
    keep = np.ones(n, bool)
    keep[[2, 4]] = False
    truth.clouds_a.append({
        "xyz": np.stack([a[c].astype(np.float64) for c in "xyz"], 1)[keep],
        "intensity": a["intensity"].astype(np.float64)[keep],
        "ring": a["ring"].astype(np.int64)[keep],
        "time": _sec(k) + a["time"].astype(np.float64)[keep],
    })
    fields = [m.point_field("x", 0, F4), m.point_field("y", 4, F4), m.point_field("z", 8, F4),
              m.point_field("intensity", 16, F4), m.point_field("ring", 20, U2),
              m.point_field("time", 24, F4)]
    return m.cloud(m.header(*_stamp(k), "velodyne"), fields, a.tobytes(), 1, n, 32, 32 * n,
                   False)


def _cloud_b(m: Msgs, k: int, rng: np.random.Generator, truth: Truth) -> Any:
    """Ouster-like: big endian, organised 2x3 with row padding, shuffled f8 offsets, t u4 ns."""
    h, w, step, pad = 2, 3, 40, 5
    dt = np.dtype({"names": ["y", "x", "z", "t", "reflectivity"],
                   "formats": [">f8", ">f8", ">f8", ">u4", ">u2"],
                   "offsets": [0, 8, 16, 24, 28], "itemsize": step})
    a = np.zeros(h * w, dtype=dt)
    for c in "xyz":
        a[c] = rng.uniform(-50, 50, h * w)
    a["t"] = rng.integers(0, 100_000_000, h * w)
    a["reflectivity"] = rng.integers(0, 60000, h * w)
    rows = a.tobytes()
    data = b"".join(rows[r * w * step:(r + 1) * w * step] + b"\xab" * pad for r in range(h))
    truth.clouds_b.append({
        "xyz": np.stack([a[c].astype(np.float64) for c in "xyz"], 1),
        "intensity": a["reflectivity"].astype(np.float64),
        "time": _sec(k) + a["t"].astype(np.float64) * 1e-9,
    })
    fields = [m.point_field("y", 0, F8), m.point_field("x", 8, F8), m.point_field("z", 16, F8),
              m.point_field("t", 24, U4), m.point_field("reflectivity", 28, U2)]
    return m.cloud(m.header(*_stamp(k), "os_sensor"), fields, data, h, w, step, w * step + pad,
                   True)


def _images(m: Msgs, rng: np.random.Generator, truth: Truth) -> list[tuple[str, str, Any]]:
    h, w = 5, 7
    rgb = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
    mono = rng.integers(0, 256, (h, w), dtype=np.uint8)
    mono16 = rng.integers(0, 65536, (h, w), dtype=np.uint16)
    hdr = m.header(*_stamp(0), "camera_optical")
    pad = 3
    out = [
        ("/img/rgb8", "sensor_msgs/msg/Image",
         m.image(hdr, "rgb8", h, w, 3 * w + pad,
                 b"".join(r.tobytes() + b"\0" * pad for r in rgb))),
        ("/img/bgr8", "sensor_msgs/msg/Image",
         m.image(hdr, "bgr8", h, w, 3 * w, np.ascontiguousarray(rgb[:, :, ::-1]).tobytes())),
        ("/img/mono8", "sensor_msgs/msg/Image", m.image(hdr, "mono8", h, w, w, mono.tobytes())),
        ("/img/mono16", "sensor_msgs/msg/Image",
         m.image(hdr, "mono16", h, w, 2 * w, mono16.astype(">u2").tobytes(), big=True)),
        ("/img/png", "sensor_msgs/msg/CompressedImage",
         m.compressed(hdr, "png", cv2.imencode(".png", rgb[:, :, ::-1])[1].tobytes())),
    ]
    truth.images = {"/img/rgb8": rgb, "/img/bgr8": rgb, "/img/mono8": mono,
                    "/img/mono16": mono16, "/img/png": rgb}
    # Bayer RGGB mosaic of one colour: the demosaiced interior is that colour.
    mosaic = np.zeros((8, 8), np.uint8)
    mosaic[0::2, 0::2] = 200
    mosaic[0::2, 1::2] = 100
    mosaic[1::2, 0::2] = 100
    mosaic[1::2, 1::2] = 50
    out.append(("/img/bayer", "sensor_msgs/msg/Image",
                m.image(hdr, "bayer_rggb8", 8, 8, 8, mosaic.tobytes())))
    return out


K = np.array([[500.0, 0.0, 320.5], [0.0, 510.0, 240.25], [0.0, 0.0, 1.0]])


def _build(tmp: Path, storage: str) -> tuple[Path, Truth]:
    rng = np.random.default_rng(7)
    m = Msgs(storage)
    truth = Truth()
    rec: list[tuple[str, str, int, Any]] = []
    t_ns = T0 * 10**9
    for k in range(3):
        n = 11
        ranges = rng.uniform(0.5, 10.0, n).astype(np.float32)
        ranges[3], ranges[5] = 25.0, 0.01  # beyond range_max, below range_min
        inten = rng.uniform(0, 1000, n).astype(np.float32)
        scan = m.laser_scan(m.header(*_stamp(k), "/laser"), -0.5, 0.1, ranges, inten, 0.05,
                            20.0, 1e-4)
        exp_r = ranges.astype(np.float64)
        exp_r[[3, 5]] = np.nan
        a0, inc = float(np.float32(-0.5)), float(np.float32(0.1))
        truth.scans.append({"ranges": exp_r, "intensities": inten.astype(np.float64),
                            "angles": a0 + inc * np.arange(n),
                            "times": _sec(k) + float(np.float32(1e-4)) * np.arange(n)})
        rec.append(("/scan", "sensor_msgs/msg/LaserScan", t_ns + k * DT_NS, scan))
        rec.append(("/points", "sensor_msgs/msg/PointCloud2", t_ns + k * DT_NS,
                    _cloud_a(m, k, rng, truth)))
        rec.append(("/ouster", "sensor_msgs/msg/PointCloud2", t_ns + k * DT_NS,
                    _cloud_b(m, k, rng, truth)))
    for topic, typ, msg in _images(m, rng, truth):
        rec.append((topic, typ, t_ns, msg))
    hdr = m.header(*_stamp(0), "camera_optical")
    rec.append(("/cam/info", "sensor_msgs/msg/CameraInfo",
                t_ns, m.camera_info(hdr, 640, 480, "plumb_bob", K,
                                    np.array([-0.2, 0.05, 1e-3, -2e-3, 0.01]))))
    rec.append(("/fish/info", "sensor_msgs/msg/CameraInfo",
                t_ns, m.camera_info(hdr, 640, 480, "equidistant", K,
                                    np.array([0.1, -0.02, 0.003, -0.0004]))))
    rec.append(("/rat/info", "sensor_msgs/msg/CameraInfo",
                t_ns, m.camera_info(hdr, 640, 480, "rational_polynomial", K,
                                    np.array([0.1, 0.01, 1e-3, 1e-3, 0.0, 0.05, 0.0, 0.0]))))
    rec.append(("/bad/info", "sensor_msgs/msg/CameraInfo",
                t_ns, m.camera_info(hdr, 640, 480, "plumb_bob", np.zeros((3, 3)),
                                    np.zeros(5))))
    tf_edges = {
        ("base_link", "velodyne"): se3.transform_from_xyz_rpy([0.5, 0.0, 1.2, 0.01, -0.02,
                                                               0.03]),
        ("base_link", "camera_link"): se3.transform_from_xyz_rpy([0.7, 0.1, 1.0, 0.0, 0.1,
                                                                  -0.05]),
        ("camera_link", "camera_optical"): se3.transform_from_xyz_rpy(
            [0.0, 0.0, 0.0, -np.pi / 2, 0.0, -np.pi / 2]),
    }
    tfs = [m.transform_stamped(m.header(*_stamp(0), p), c, T) for (p, c), T in tf_edges.items()]
    rec.append(("/tf_static", "tf2_msgs/msg/TFMessage", t_ns, m.tf_message(tfs)))
    for k in range(5):
        T = se3.transform_from_xyz_rpy([0.3 * k, 0.1 * k * k, 0.0, 0.0, 0.0, 0.2 * k])
        truth.odom.append(T)
        hdr_k = m.header(*_stamp(k), "odom")
        rec.append(("/odom", "nav_msgs/msg/Odometry", t_ns + k * DT_NS,
                    m.odometry(hdr_k, "base_link", T)))
        rec.append(("/tf", "tf2_msgs/msg/TFMessage", t_ns + k * DT_NS,
                    m.tf_message([m.transform_stamped(hdr_k, "base_link", T)])))
    # rosbags returns each written T exactly after the quaternion round trip; compare to that.
    truth.tf = {e: se3.make_transform(se3.matrix_from_quat_xyzw(se3.quat_xyzw_from_matrix(
        T[:3, :3])), T[:3, 3]) for e, T in tf_edges.items()}
    rec.sort(key=lambda r: r[2])
    return write_bag(tmp / f"bag_{storage}", m, rec), truth


@pytest.fixture(scope="module", params=STORAGES)
def bag(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
        ) -> tuple[Path, Truth, str]:
    path, truth = _build(tmp_path_factory.mktemp(request.param), request.param)
    return path, truth, request.param


def test_list_topics(bag: tuple[Path, Truth, str]) -> None:
    path, _, _ = bag
    topics = {t.name: t for t in rosbag.list_topics(path)}
    assert topics["/scan"].msgtype == "sensor_msgs/msg/LaserScan"
    assert topics["/scan"].count == 3
    assert topics["/tf_static"].msgtype == "tf2_msgs/msg/TFMessage"


def test_laser_scans(bag: tuple[Path, Truth, str]) -> None:
    path, truth, _ = bag
    scans = rosbag.read_scans(path, "/scan")
    assert len(scans) == 3
    for s, t in zip(scans, truth.scans, strict=True):
        np.testing.assert_array_equal(s.ranges, t["ranges"])
        np.testing.assert_array_equal(s.angles, t["angles"])
        np.testing.assert_array_equal(s.intensities, t["intensities"])
        np.testing.assert_array_equal(s.point_times, t["times"])
        assert s.frame == "laser"
    assert scans[1].stamp == _sec(1)
    assert rosbag.read_scans(path, "scan", frame="lrf")[0].frame == "lrf"


def test_point_clouds_any_layout(bag: tuple[Path, Truth, str]) -> None:
    path, truth, _ = bag
    clouds = rosbag.read_clouds(path, "/points", frame="lidar")
    for c, t in zip(clouds, truth.clouds_a, strict=True):
        np.testing.assert_array_equal(c.xyz, t["xyz"])
        np.testing.assert_array_equal(c.intensity, t["intensity"])
        np.testing.assert_array_equal(c.ring, t["ring"])
        np.testing.assert_array_equal(c.time, t["time"])
        assert c.frame == "lidar" and len(c) == 5
    clouds = rosbag.read_clouds(path, "/ouster")
    for c, t in zip(clouds, truth.clouds_b, strict=True):
        np.testing.assert_array_equal(c.xyz, t["xyz"])
        np.testing.assert_array_equal(c.intensity, t["intensity"])
        np.testing.assert_array_equal(c.time, t["time"])
        assert c.ring is None and c.frame == "os_sensor"
    bare = rosbag.read_clouds(path, "/ouster", intensity_field="", time_field="")
    assert bare[0].intensity is None and bare[0].time is None


def test_images(bag: tuple[Path, Truth, str]) -> None:
    path, truth, _ = bag
    for topic, want in truth.images.items():
        (img,) = rosbag.read_images(path, topic, frame="cam0")
        assert img.pixels.dtype == want.dtype, topic
        np.testing.assert_array_equal(img.pixels, want, err_msg=topic)
        assert img.frame == "cam0" and img.stamp == _sec(0)
    (bayer,) = rosbag.read_images(path, "/img/bayer")
    np.testing.assert_array_equal(bayer.pixels[2:-2, 2:-2], np.broadcast_to([200, 100, 50],
                                                                           (4, 4, 3)))


def test_camera_info(bag: tuple[Path, Truth, str]) -> None:
    path, _, _ = bag
    cam = rosbag.read_camera_info(path, "/cam/info", frame="cam0")
    assert isinstance(cam, PinholeCamera)
    np.testing.assert_array_equal(cam.K, K)
    np.testing.assert_array_equal(cam.dist, [-0.2, 0.05, 1e-3, -2e-3, 0.01])
    assert (cam.width, cam.height, cam.frame) == (640, 480, "cam0")
    fish = rosbag.read_camera_info(path, "/fish/info")
    assert isinstance(fish, FisheyeCamera) and fish.frame == "camera_optical"
    np.testing.assert_array_equal(fish.dist, [0.1, -0.02, 0.003, -0.0004])
    rat = rosbag.read_camera_info(path, "/rat/info")
    assert isinstance(rat, PinholeCamera) and rat.dist.size == 8
    np.testing.assert_array_equal(rat.dist, [0.1, 0.01, 1e-3, 1e-3, 0.0, 0.05, 0.0, 0.0])


def test_camera_info_zero_focal_length(bag: tuple[Path, Truth, str]) -> None:
    path, _, storage = bag
    field_name = "'K'" if storage == "ros1" else "'k'"
    with pytest.raises(InputFormatError, match=f"/bad/info.*{field_name}.*focal"):
        rosbag.read_camera_info(path, "/bad/info")


def test_static_transforms_and_chains(bag: tuple[Path, Truth, str]) -> None:
    path, truth, _ = bag
    edges = rosbag.read_static_transforms(path)
    assert {(e.parent, e.child) for e in edges} == set(truth.tf)
    for e in edges:
        np.testing.assert_array_equal(e.T, truth.tf[(e.parent, e.child)])
    # camera_optical <- velodyne goes up to base_link and down the other branch.
    e = rosbag.lookup_static_transform(path, "camera_optical", "velodyne")
    want = (se3.inverse(truth.tf[("camera_link", "camera_optical")])
            @ se3.inverse(truth.tf[("base_link", "camera_link")])
            @ truth.tf[("base_link", "velodyne")])
    np.testing.assert_allclose(e.T, want, atol=1e-14)
    assert (e.parent, e.child) == ("camera_optical", "velodyne")
    # Direction: the velodyne origin lands where the camera sees it.
    p = se3.transform_points(e.T, np.zeros((1, 3)))[0]
    np.testing.assert_allclose(p, want[:3, 3], atol=1e-14)
    with pytest.raises(InputFormatError, match="'nowhere' not in the transform tree"):
        rosbag.lookup_static_transform(path, "nowhere", "velodyne")


def test_odometry_and_tf_trajectory(bag: tuple[Path, Truth, str]) -> None:
    path, truth, _ = bag
    traj = rosbag.read_odometry(path, "/odom")
    assert (traj.world, traj.body) == ("odom", "base_link")
    np.testing.assert_array_equal(traj.stamps, [_sec(k) for k in range(5)])
    np.testing.assert_allclose(traj.T_world_body, np.array(truth.odom), atol=1e-14)
    tf_traj = rosbag.read_transform_trajectory(path, "odom", "base_link")
    np.testing.assert_array_equal(tf_traj.T_world_body, traj.T_world_body)
    inv = rosbag.read_transform_trajectory(path, "base_link", "odom")
    np.testing.assert_allclose(inv.T_world_body[3] @ traj.T_world_body[3], np.eye(4),
                               atol=1e-14)


def test_time_range(bag: tuple[Path, Truth, str]) -> None:
    path, _, _ = bag
    scans = rosbag.read_scans(path, "/scan", time_range=(T0 + 0.05, T0 + 1.0))
    assert [s.stamp for s in scans] == [_sec(1), _sec(2)]
    with pytest.raises(InputFormatError, match="time_range"):
        rosbag.read_scans(path, "/scan", time_range=(2.0, 1.0))


def test_stamps_from_the_header_bytes(bag: tuple[Path, Truth, str], monkeypatch: Any) -> None:
    """read_stamps parses each header from the serialised bytes (no message decoded) and
    agrees with the full deserialisation; read_* take its positions in ``keep``."""
    from rosbags.highlevel import AnyReader

    path = bag[0]
    want = {
        "/points": [(c.stamp, c.frame) for c in rosbag.read_clouds(path, "/points")],
        "/scan": [(s.stamp, s.frame) for s in rosbag.read_scans(path, "/scan")],
        "/img/bayer": [(i.stamp, i.frame) for i in rosbag.read_images(path, "/img/bayer")],
    }
    calls = []
    full = AnyReader.deserialize
    monkeypatch.setattr(AnyReader, "deserialize",
                        lambda self, raw, typ: calls.append(typ) or full(self, raw, typ))
    got = {
        "/points": rosbag.read_stamps(path, "/points", "cloud"),
        "/scan": rosbag.read_stamps(path, "/scan", "scan"),
        "/img/bayer": rosbag.read_stamps(path, "/img/bayer", "image"),
    }
    assert calls == []
    for topic, stamps in got.items():
        assert [(s.stamp, s.frame) for s in stamps] == want[topic], topic
    # by bag time instead: the recording clock
    bag_t = rosbag.read_stamps(path, "/points", "cloud", stamp="bag")
    assert [s.stamp for s in bag_t] == [c.stamp for c in rosbag.read_clouds(
        path, "/points", stamp="bag")]
    (second,) = rosbag.read_clouds(path, "/points", keep={1})
    assert second.stamp == want["/points"][1][0]
