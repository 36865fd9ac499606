"""Build ROS messages and write them to ROS 1 / ROS 2 (sqlite3, mcap) bags with rosbags."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

STORAGES = ("ros1", "sqlite3", "mcap")

_TF_MSG = "geometry_msgs/TransformStamped[] transforms\n"


class Msgs:
    """Message builders for one ROS version's typestore (ROS 1 has Header.seq, upper-case K)."""

    def __init__(self, storage: str) -> None:
        self.ros1 = storage == "ros1"
        self.storage = storage
        self.ts = get_typestore(Stores.ROS1_NOETIC if self.ros1 else Stores.ROS2_HUMBLE)
        if "tf2_msgs/msg/TFMessage" not in self.ts.types:
            self.ts.register(get_types_from_msg(_TF_MSG, "tf2_msgs/msg/TFMessage"))
        self.t = self.ts.types

    def header(self, sec: int, nsec: int, frame: str) -> Any:
        kw: dict[str, Any] = {"stamp": self.t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec),
                              "frame_id": frame}
        if self.ros1:
            kw["seq"] = 0
        return self.t["std_msgs/msg/Header"](**kw)

    def laser_scan(self, hdr: Any, angle_min: float, inc: float, ranges: np.ndarray,
                   intensities: np.ndarray, range_min: float, range_max: float,
                   time_inc: float) -> Any:
        n = ranges.size
        return self.t["sensor_msgs/msg/LaserScan"](
            header=hdr, angle_min=angle_min, angle_max=angle_min + inc * (n - 1),
            angle_increment=inc, time_increment=time_inc, scan_time=0.1, range_min=range_min,
            range_max=range_max, ranges=ranges.astype(np.float32),
            intensities=intensities.astype(np.float32))

    def point_field(self, name: str, offset: int, datatype: int, count: int = 1) -> Any:
        return self.t["sensor_msgs/msg/PointField"](name=name, offset=offset, datatype=datatype,
                                                    count=count)

    def cloud(self, hdr: Any, fields: list[Any], data: bytes, height: int, width: int,
              point_step: int, row_step: int, big: bool) -> Any:
        return self.t["sensor_msgs/msg/PointCloud2"](
            header=hdr, height=height, width=width, fields=fields, is_bigendian=big,
            point_step=point_step, row_step=row_step,
            data=np.frombuffer(data, dtype=np.uint8).copy(), is_dense=False)

    def image(self, hdr: Any, enc: str, h: int, w: int, step: int, data: bytes,
              big: bool = False) -> Any:
        return self.t["sensor_msgs/msg/Image"](
            header=hdr, height=h, width=w, encoding=enc, is_bigendian=int(big), step=step,
            data=np.frombuffer(data, dtype=np.uint8).copy())

    def compressed(self, hdr: Any, fmt: str, data: bytes) -> Any:
        return self.t["sensor_msgs/msg/CompressedImage"](
            header=hdr, format=fmt, data=np.frombuffer(data, dtype=np.uint8).copy())

    def camera_info(self, hdr: Any, w: int, h: int, model: str, K: np.ndarray,
                    D: np.ndarray, R: Any = None, P: Any = None) -> Any:
        """A CameraInfo; without ``R`` and ``P`` a single camera's (R = I, P = [K | 0])."""
        roi = self.t["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0,
                                                         width=0, do_rectify=False)
        R = np.eye(3) if R is None else np.asarray(R, dtype=np.float64)
        P = np.c_[K, np.zeros(3)] if P is None else np.asarray(P, dtype=np.float64)
        mats = {"d": np.asarray(D, dtype=np.float64), "k": np.asarray(K, np.float64).ravel(),
                "r": R.ravel(), "p": P.ravel()}
        if self.ros1:
            mats = {k.upper(): v for k, v in mats.items()}
        return self.t["sensor_msgs/msg/CameraInfo"](
            header=hdr, height=h, width=w, distortion_model=model, binning_x=0, binning_y=0,
            roi=roi, **mats)

    def transform_stamped(self, hdr: Any, child: str, T: np.ndarray) -> Any:
        from camlidar.geometry import se3

        q = se3.quat_xyzw_from_matrix(T[:3, :3])
        V = self.t["geometry_msgs/msg/Vector3"]
        Q = self.t["geometry_msgs/msg/Quaternion"]
        tr = self.t["geometry_msgs/msg/Transform"](
            translation=V(x=T[0, 3], y=T[1, 3], z=T[2, 3]),
            rotation=Q(x=q[0], y=q[1], z=q[2], w=q[3]))
        return self.t["geometry_msgs/msg/TransformStamped"](header=hdr, child_frame_id=child,
                                                            transform=tr)

    def tf_message(self, transforms: list[Any]) -> Any:
        return self.t["tf2_msgs/msg/TFMessage"](transforms=transforms)

    def odometry(self, hdr: Any, child: str, T: np.ndarray) -> Any:
        from camlidar.geometry import se3

        q = se3.quat_xyzw_from_matrix(T[:3, :3])
        P = self.t["geometry_msgs/msg/Point"](x=T[0, 3], y=T[1, 3], z=T[2, 3])
        Q = self.t["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3])
        pose = self.t["geometry_msgs/msg/PoseWithCovariance"](
            pose=self.t["geometry_msgs/msg/Pose"](position=P, orientation=Q),
            covariance=np.zeros(36))
        V = self.t["geometry_msgs/msg/Vector3"]
        twist = self.t["geometry_msgs/msg/TwistWithCovariance"](
            twist=self.t["geometry_msgs/msg/Twist"](linear=V(x=0.0, y=0.0, z=0.0),
                                                    angular=V(x=0.0, y=0.0, z=0.0)),
            covariance=np.zeros(36))
        return self.t["nav_msgs/msg/Odometry"](header=hdr, child_frame_id=child, pose=pose,
                                               twist=twist)


def write_bag(base: Path, msgs: Msgs, records: list[tuple[str, str, int, Any]]) -> Path:
    """Write ``(topic, msgtype, bag_time_ns, message)`` records; returns the bag path."""
    ts = msgs.ts
    if msgs.ros1:
        path = base.with_suffix(".bag")
        writer: Any = Writer1(path)
    else:
        plugin = StoragePlugin.MCAP if msgs.storage == "mcap" else StoragePlugin.SQLITE3
        path = base
        writer = Writer2(path, version=9, storage_plugin=plugin)
    conns: dict[str, Any] = {}
    with writer:
        for topic, msgtype, t_ns, msg in records:
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=ts)
            raw = ts.serialize_ros1(msg, msgtype) if msgs.ros1 else ts.serialize_cdr(msg, msgtype)
            writer.write(conns[topic], t_ns, raw)
    return path
