"""ROS 1 and ROS 2 bags read without a ROS installation, through the ``rosbags`` library.

One function per kind of data: :func:`read_scans` (``sensor_msgs/LaserScan``),
:func:`read_clouds` (``PointCloud2``), :func:`read_images` (``Image`` and ``CompressedImage``),
:func:`read_camera_info` (``CameraInfo`` -> camera model) and
:func:`read_camera_rectification` (its ``R`` and ``P``, which place a stereo pair),
:func:`read_static_transforms` and :func:`lookup_static_transform` (``tf2_msgs/TFMessage``
on ``/tf_static``, chains composed),
:func:`read_transform_trajectory` (``/tf`` chains of moving and fixed transforms,
interpolated like a tf lookup) and :func:`read_odometry`
(``nav_msgs/Odometry``), plus :func:`list_topics` and :func:`read_stamps` (every message's
stamp and frame from its header alone, to pair a long recording before decoding the few
messages used: the readers' ``keep``).

``path`` is a ROS 1 ``.bag`` file, a ROS 2 bag folder (``metadata.yaml`` + ``.db3`` or
``.mcap``), or a single ``.db3`` / ``.mcap`` file. Anything wrong with the input (missing
topic, wrong message type, truncated or corrupt file, an uncalibrated CameraInfo) raises
:class:`~camlidar.errors.InputFormatError` naming the bag, the topic and the field.

Stamps are ``header.stamp`` in seconds (``sec + 1e-9 * nanosec`` as a float64, so about
0.2 us resolution at today's epoch); ``stamp="bag"`` takes the time the message was recorded
instead, for drivers that leave the header stamp at zero. Frames are ``header.frame_id``
without a leading ``/``; pass ``frame=`` to use camlidar's short names (``cam0``, ``lidar``).
``time_range=(start, stop)`` (seconds of recording time) reads only part of a long bag.
"""

from __future__ import annotations

import sqlite3
import struct
from collections.abc import Callable, Container, Iterator, Mapping, Sequence
from contextlib import contextmanager, suppress
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import cv2
import numpy as np
from numpy.typing import NDArray

from camlidar.data.extrinsic import Extrinsic
from camlidar.data.frame_graph import chain_extrinsic
from camlidar.data.sensors import Image, LaserScan, PointCloud
from camlidar.data.trajectory import Trajectory
from camlidar.errors import InputFormatError, InsufficientDataError
from camlidar.geometry import se3
from camlidar.geometry.camera import FisheyeCamera, PinholeCamera
from camlidar.io.camera_file import camera_from_ros
from camlidar.io.point_fields import PointTime, absolute_point_times, pick_field

__all__ = [
    "BagTopic",
    "MessageStamp",
    "bag_start_time",
    "list_topics",
    "lookup_static_transform",
    "read_camera_info",
    "read_camera_rectification",
    "read_clouds",
    "read_images",
    "read_odometry",
    "read_scans",
    "read_stamps",
    "read_static_transforms",
    "read_transform_trajectory",
]

StampSource = Literal["header", "bag"]

LASER_SCAN = "sensor_msgs/msg/LaserScan"
POINT_CLOUD2 = "sensor_msgs/msg/PointCloud2"
IMAGE = "sensor_msgs/msg/Image"
COMPRESSED_IMAGE = "sensor_msgs/msg/CompressedImage"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
ODOMETRY = "nav_msgs/msg/Odometry"
# ROS 1 bags recorded before tf2 carry the old tf message, with the same layout.
TF_MESSAGES = ("tf2_msgs/msg/TFMessage", "tf/msg/tfMessage")

# PointField.datatype -> numpy scalar type (sensor_msgs/PointField constants).
_POINT_FIELD_TYPES = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}
# Per-point attribute names used by common drivers, most specific first.
INTENSITY_FIELDS = ("intensity", "intensities", "reflectivity", "i")
RING_FIELDS = ("ring", "channel", "laser_id", "line")
TIME_FIELDS = ("time", "t", "timestamp", "time_offset", "offset_time")

# sensor_msgs/Image encodings: name -> (numpy scalar type, channels).
_ENCODINGS = {
    "mono8": ("u1", 1), "8uc1": ("u1", 1), "mono16": ("u2", 1), "16uc1": ("u2", 1),
    "rgb8": ("u1", 3), "bgr8": ("u1", 3), "rgba8": ("u1", 4), "bgra8": ("u1", 4),
    "rgb16": ("u2", 3), "bgr16": ("u2", 3), "rgba16": ("u2", 4), "bgra16": ("u2", 4),
    "bayer_rggb8": ("u1", 1), "bayer_bggr8": ("u1", 1), "bayer_gbrg8": ("u1", 1),
    "bayer_grbg8": ("u1", 1),
}
# OpenCV names a Bayer pattern by the second row's first two pixels, hence the swap.
_BAYER = {
    "bayer_rggb8": cv2.COLOR_BayerBG2RGB, "bayer_bggr8": cv2.COLOR_BayerRG2RGB,
    "bayer_gbrg8": cv2.COLOR_BayerGR2RGB, "bayer_grbg8": cv2.COLOR_BayerGB2RGB,
}


@dataclass(frozen=True)
class BagTopic:
    """One topic of a bag: name, message type (``pkg/msg/Type``) and message count."""

    name: str
    msgtype: str
    count: int


# --- opening and iterating -------------------------------------------------------------


def _reader_errors() -> tuple[type[BaseException], ...]:
    """Everything rosbags or its storage back ends raise on a bad file.

    A parser of untrusted bytes fails in many ways (rosbags' own errors, sqlite, struct,
    asserts on record layout, short reads); all of them mean "this bag cannot be read".
    """
    from rosbags.highlevel import AnyReaderError
    from rosbags.rosbag1 import ReaderError as Reader1Error
    from rosbags.rosbag2 import ReaderError as Reader2Error
    from rosbags.serde import SerdeError
    from rosbags.typesys import TypesysError

    errors: tuple[type[BaseException], ...] = (
        AnyReaderError, Reader1Error, Reader2Error, SerdeError, TypesysError, sqlite3.Error,
        struct.error, OSError, EOFError, ValueError, KeyError, IndexError, TypeError,
        AssertionError, AttributeError, UnicodeDecodeError, MemoryError, OverflowError,
    )
    # Recent rosbags read .db3 files through apsw, whose errors are not sqlite3's.
    with suppress(ImportError):
        import apsw

        errors += (apsw.Error,)
    return errors


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__


@contextmanager
def _open(path: str | Path) -> Iterator[Any]:
    """An open ``rosbags`` AnyReader on ``path``; bad files raise InputFormatError."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    p = Path(path)
    if not p.exists():
        raise InputFormatError(f"{p}: no such bag file or folder")
    errors = _reader_errors()
    try:
        # Only used when a ROS 2 bag carries no message definitions (recorded before Iron).
        reader = AnyReader([p], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
        reader.open()
    except errors as exc:
        raise InputFormatError(
            f"{p}: not a readable ROS bag ({_first_line(exc)}); the file may be truncated "
            "or corrupt"
        ) from None
    try:
        yield reader
    finally:
        with suppress(*errors):
            reader.close()


def bag_start_time(path: str | Path) -> float:
    """Recording time of the bag's first message, seconds (the clock ``time_range`` uses)."""
    with _open(path) as reader:
        return int(reader.start_time) * 1e-9


def _describe_topics(reader: Any) -> str:
    items = sorted(reader.topics.items())
    if not items:
        return "the bag has no topics"
    return "available: " + ", ".join(
        f"{name} ({info.msgtype}, {info.msgcount} msgs)" for name, info in items
    )


def _connections(reader: Any, path: Path, topic: str, msgtypes: Sequence[str]) -> list[Any]:
    """Connections of ``topic``; missing topic or wrong type raise naming the alternatives."""
    names = {c.topic for c in reader.connections}
    if topic not in names and "/" + topic.lstrip("/") in names:
        topic = "/" + topic.lstrip("/")
    conns = [c for c in reader.connections if c.topic == topic]
    if not conns:
        raise InputFormatError(f"{path}: no topic {topic!r}; {_describe_topics(reader)}")
    wrong = sorted({c.msgtype for c in conns} - set(msgtypes))
    if wrong:
        raise InputFormatError(
            f"{path}: topic {topic!r} holds {', '.join(wrong)}, expected "
            f"{' or '.join(msgtypes)}"
        )
    return conns


def _window(time_range: tuple[float, float] | None) -> tuple[int | None, int | None]:
    """Bag-time window in seconds -> ``[start, stop)`` in nanoseconds."""
    if time_range is None:
        return None, None
    try:
        lo, hi = (float(v) for v in time_range)
    except (TypeError, ValueError):
        raise InputFormatError(
            f"time_range: expected (start, stop) in seconds, got {time_range!r}"
        ) from None
    if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
        raise InputFormatError(f"time_range: need finite start < stop, got ({lo}, {hi})")
    return round(lo * 1e9), round(hi * 1e9)


def _messages(
    path: str | Path, topic: str, msgtypes: Sequence[str],
    time_range: tuple[float, float] | None = None,
    keep: Container[int] | None = None,
    decode: Callable[[Any, bytes, str], Any] | None = None,
) -> Iterator[tuple[str, Any, int]]:
    """``(msgtype, message, bag_time_ns)`` of every message on ``topic``, in bag order.

    ``time_range = (start, stop)`` keeps messages recorded in ``[start, stop)`` seconds of
    bag time (the recording clock, not the header stamps). ``keep``: only the messages at
    these positions (0 = the topic's first message in the window) are deserialised and
    yielded — a long recording's other sweeps and images are never decoded. ``decode``
    ``(reader, raw bytes, msgtype)`` replaces the full deserialisation (:func:`_header`).
    """
    p = Path(path)
    errors = _reader_errors()
    start, stop = _window(time_range)
    with _open(p) as reader:
        conns = _connections(reader, p, topic, msgtypes)
        it = reader.messages(connections=conns, start=start, stop=stop)
        k = -1
        while True:
            try:
                con, t_ns, raw = next(it)
                k += 1
                if keep is not None and k not in keep:
                    continue
                msg = (reader.deserialize(raw, con.msgtype) if decode is None
                       else decode(reader, raw, con.msgtype))
            except StopIteration:
                return
            except errors as exc:
                raise InputFormatError(
                    f"{p}: topic {topic!r}: could not read a message ({_first_line(exc)}); "
                    "the bag may be truncated or corrupt"
                ) from None
            yield con.msgtype, msg, int(t_ns)


def _collect(items: list[Any], path: str | Path, topic: str) -> list[Any]:
    if not items:
        raise InsufficientDataError(f"{path}: topic {topic!r} has no messages")
    return items


def list_topics(path: str | Path) -> list[BagTopic]:
    """Every topic of the bag, sorted by name."""
    with _open(path) as reader:
        return [
            BagTopic(name, str(info.msgtype), int(info.msgcount))
            for name, info in sorted(reader.topics.items())
        ]


# --- shared field readers --------------------------------------------------------------


def _stamp(msg: Any, t_ns: int, source: StampSource, topic: str) -> float:
    """Message time in seconds from ``header.stamp`` or the bag's record time."""
    if source == "bag":
        return t_ns * 1e-9
    if source != "header":
        raise InputFormatError(f"stamp: expected 'header' or 'bag', got {source!r}")
    st = msg.header.stamp
    return _header_seconds(int(st.sec), int(st.nanosec), topic)


def _header_seconds(sec: int, nsec: int, topic: str) -> float:
    if sec == 0 and nsec == 0:
        raise InputFormatError(
            f"topic {topic!r}: header.stamp is zero; the driver did not stamp its messages "
            "(read with stamp='bag' to use the recording time)"
        )
    return sec + nsec * 1e-9


def _frame(frame_id: str, override: str | None, topic: str, field: str) -> str:
    if override is not None:
        if not override:
            raise InputFormatError("frame: must be a non-empty name")
        return override
    name = str(frame_id).lstrip("/")
    if not name:
        raise InputFormatError(
            f"topic {topic!r}: {field} is empty; pass frame=NAME to name the sensor frame"
        )
    return name


# --- laser scans ------------------------------------------------------------------------


def _laser_scan(msg: Any, topic: str, stamp: float, frame: str) -> LaserScan:
    ranges = np.asarray(msg.ranges, dtype=np.float64)
    n = ranges.size
    if n == 0:
        raise InputFormatError(f"topic {topic!r}: LaserScan field 'ranges' is empty")
    inc = float(msg.angle_increment)
    if not np.isfinite(inc) or (inc == 0.0 and n > 1):
        raise InputFormatError(f"topic {topic!r}: LaserScan field 'angle_increment' is {inc}")
    angles = float(msg.angle_min) + inc * np.arange(n, dtype=np.float64)
    lo, hi = float(msg.range_min), float(msg.range_max)
    if hi > lo:
        # REP 117: readings outside [range_min, range_max] are not measurements.
        with np.errstate(invalid="ignore"):
            ranges = np.where((ranges < lo) | (ranges > hi), np.nan, ranges)
    inten = np.asarray(msg.intensities, dtype=np.float64)
    if inten.size not in (0, n):
        raise InputFormatError(
            f"topic {topic!r}: LaserScan field 'intensities' has {inten.size} values for "
            f"{n} ranges"
        )
    dt = float(msg.time_increment)
    times = stamp + dt * np.arange(n, dtype=np.float64) if dt != 0.0 else None
    return LaserScan(angles, ranges, inten if inten.size else None, stamp, frame, times)


def read_scans(
    path: str | Path, topic: str, *, frame: str | None = None, stamp: StampSource = "header",
    time_range: tuple[float, float] | None = None, keep: Container[int] | None = None,
) -> list[LaserScan]:
    """``sensor_msgs/LaserScan`` messages as :class:`LaserScan`, in bag order.

    Beam ``i`` has bearing ``angle_min + i * angle_increment``; readings outside
    ``[range_min, range_max]`` become NaN (no return); ``point_times`` is
    ``stamp + i * time_increment`` when the driver fills ``time_increment``. ``keep``: only
    the messages at these positions on the topic (see :func:`read_stamps`).
    """
    out = []
    for _, msg, t_ns in _messages(path, topic, (LASER_SCAN,), time_range, keep):
        s = _stamp(msg, t_ns, stamp, topic)
        out.append(_laser_scan(msg, topic, s, _frame(msg.header.frame_id, frame, topic,
                                                     "header.frame_id")))
    return _collect(out, path, topic)


# --- point clouds -----------------------------------------------------------------------


def _point_rows(msg: Any, topic: str) -> NDArray[np.uint8]:
    """(N, point_step) bytes of the cloud's points, row padding removed."""
    h, w = int(msg.height), int(msg.width)
    step, row_step = int(msg.point_step), int(msg.row_step)
    data = np.frombuffer(memoryview(msg.data), dtype=np.uint8)
    if h * w == 0:
        return np.zeros((0, max(step, 1)), dtype=np.uint8)
    if step <= 0 or row_step < w * step:
        raise InputFormatError(
            f"topic {topic!r}: PointCloud2 fields 'point_step' ({step}) / 'row_step' "
            f"({row_step}) do not fit width {w}"
        )
    need = (h - 1) * row_step + w * step
    if data.size < need:
        raise InputFormatError(
            f"topic {topic!r}: PointCloud2 field 'data' has {data.size} bytes, "
            f"{h}x{w} points need {need}"
        )
    if row_step == w * step:
        return data[: h * w * step].reshape(h * w, step)
    padded = np.zeros(h * row_step, dtype=np.uint8)
    padded[: min(data.size, h * row_step)] = data[: h * row_step]
    return padded.reshape(h, row_step)[:, : w * step].reshape(h * w, step)


def _field_values(msg: Any, rows: NDArray[np.uint8], name: str, topic: str) -> NDArray[Any]:
    """(N,) values of the named PointField (first element when ``count > 1``)."""
    field = next(f for f in msg.fields if f.name == name)
    code = int(field.datatype)
    if code not in _POINT_FIELD_TYPES:
        raise InputFormatError(
            f"topic {topic!r}: PointCloud2 field {name!r} has unknown datatype {code}"
        )
    dt = np.dtype(_POINT_FIELD_TYPES[code]).newbyteorder(">" if msg.is_bigendian else "<")
    off = int(field.offset)
    if off < 0 or off + dt.itemsize > rows.shape[1]:
        raise InputFormatError(
            f"topic {topic!r}: PointCloud2 field {name!r} (offset {off}, {dt.itemsize} bytes) "
            f"lies outside point_step {rows.shape[1]}"
        )
    col = np.ascontiguousarray(rows[:, off : off + dt.itemsize])
    return col.view(dt).reshape(-1).astype(dt.newbyteorder("="))


def _point_cloud(
    msg: Any, topic: str, stamp: float, frame: str, point_time: PointTime,
    fields: Mapping[str, str | None],
) -> PointCloud:
    names = {f.name for f in msg.fields}
    for axis in ("x", "y", "z"):
        if axis not in names:
            have = ", ".join(sorted(names)) or "none"
            raise InputFormatError(
                f"topic {topic!r}: PointCloud2 has no field {axis!r} (fields: {have})"
            )
    chosen = {
        "intensity": pick_field(names, INTENSITY_FIELDS, fields.get("intensity")),
        "ring": pick_field(names, RING_FIELDS, fields.get("ring")),
        "time": pick_field(names, TIME_FIELDS, fields.get("time")),
    }
    for role, name in chosen.items():
        if name is not None and name not in names:
            raise InputFormatError(
                f"topic {topic!r}: PointCloud2 has no field {name!r} for {role} "
                f"(fields: {', '.join(sorted(names))})"
            )
    rows = _point_rows(msg, topic)
    xyz = np.stack(
        [_field_values(msg, rows, a, topic).astype(np.float64) for a in ("x", "y", "z")], axis=1
    )
    # NaN marks "no return" in organised clouds; some drivers (Ouster) write the origin instead.
    keep = np.all(np.isfinite(xyz), axis=1) & np.any(xyz != 0.0, axis=1)
    intensity = ring = times = None
    if chosen["intensity"] is not None:
        intensity = _field_values(msg, rows, chosen["intensity"], topic).astype(np.float64)
        keep &= np.isfinite(intensity)
        intensity = intensity[keep]
    if chosen["ring"] is not None:
        ring = _field_values(msg, rows, chosen["ring"], topic).astype(np.int64)[keep]
    if chosen["time"] is not None:
        raw = _field_values(msg, rows, chosen["time"], topic)[keep]
        times = absolute_point_times(raw, stamp, point_time,
                                     f"topic {topic!r}: PointCloud2 field {chosen['time']!r}")
    return PointCloud(xyz[keep], intensity, ring, times, stamp, frame)


def read_clouds(
    path: str | Path,
    topic: str,
    *,
    frame: str | None = None,
    stamp: StampSource = "header",
    point_time: PointTime = "auto",
    intensity_field: str | None = None,
    ring_field: str | None = None,
    time_field: str | None = None,
    time_range: tuple[float, float] | None = None,
    keep: Container[int] | None = None,
) -> list[PointCloud]:
    """``sensor_msgs/PointCloud2`` messages as :class:`PointCloud` (``xyz`` (N, 3) metres).

    Any field layout and either byte order is decoded from the message's own ``fields``
    (offset, datatype). ``x``, ``y``, ``z`` are required; intensity, ring and per-point time
    are optional and found under their usual names (:data:`INTENSITY_FIELDS`,
    :data:`RING_FIELDS`, :data:`TIME_FIELDS`), or under the names given (``""`` = ignore).
    Points with a NaN coordinate or at the exact origin (no return) are skipped. ``keep``:
    only the messages at these positions on the topic (see :func:`read_stamps`).
    """
    names = {"intensity": intensity_field, "ring": ring_field, "time": time_field}
    out = []
    for _, msg, t_ns in _messages(path, topic, (POINT_CLOUD2,), time_range, keep):
        s = _stamp(msg, t_ns, stamp, topic)
        fr = _frame(msg.header.frame_id, frame, topic, "header.frame_id")
        out.append(_point_cloud(msg, topic, s, fr, point_time, names))
    return _collect(out, path, topic)


@dataclass(frozen=True)
class MessageStamp:
    """Time and frame of one message, without its data (for pairing before decoding)."""

    stamp: float
    frame: str


_STAMPED = {"cloud": (POINT_CLOUD2,), "image": (IMAGE, COMPRESSED_IMAGE), "scan": (LASER_SCAN,)}


def read_stamps(
    path: str | Path, topic: str, kind: str, *, stamp: StampSource = "header",
    time_range: tuple[float, float] | None = None,
) -> list[MessageStamp]:
    """Stamp and ``header.frame_id`` of every ``kind`` (``"cloud"``, ``"image"`` or
    ``"scan"``) message on ``topic``, in bag order: position ``k`` of this list is position
    ``k`` that ``read_clouds`` / ``read_images`` / ``read_scans`` take in ``keep``. Only each
    message's header is read (:func:`_header`), so a long recording costs neither decoding
    nor memory here."""
    if stamp not in ("header", "bag"):
        raise InputFormatError(f"stamp: expected 'header' or 'bag', got {stamp!r}")
    out = []
    for _, (sec, nsec, frame_id), t_ns in _messages(path, topic, _STAMPED[kind], time_range,
                                                    decode=_header):
        s = t_ns * 1e-9 if stamp == "bag" else _header_seconds(sec, nsec, topic)
        out.append(MessageStamp(s, _frame(frame_id, None, topic, "header.frame_id")))
    return _collect(out, path, topic)


def _header(reader: Any, raw: bytes, msgtype: str) -> tuple[int, int, str]:
    """``(sec, nanosec, frame_id)`` of a message whose first field is its ``std_msgs/Header``,
    read from the serialised bytes: the stamps pass then costs no decoding of the clouds
    and images (ROS 1: seq, sec, nsec, length-prefixed frame; ROS 2 CDR: 4-byte
    encapsulation, sec, nanosec, length-prefixed NUL-terminated frame). Anything unexpected
    falls back to the full deserialisation."""
    try:
        if reader.is2:
            order = "<" if raw[1] == 1 else ">"  # CDR_LE / CDR_BE
            sec, nsec, n = struct.unpack_from(order + "iII", raw, 4)
            if n == 0 or 16 + n > len(raw) or raw[16 + n - 1] != 0:
                raise ValueError
            frame = raw[16:16 + n - 1]
        else:
            sec, nsec, n = struct.unpack_from("<III", raw, 4)
            if 16 + n > len(raw):
                raise ValueError
            frame = raw[16:16 + n]
        return int(sec), int(nsec), bytes(frame).decode("utf-8")
    except (ValueError, IndexError, struct.error, UnicodeDecodeError):
        msg = reader.deserialize(raw, msgtype)
        st = msg.header.stamp
        return int(st.sec), int(st.nanosec), str(msg.header.frame_id)


# --- images -----------------------------------------------------------------------------


def _raw_image(msg: Any, topic: str) -> NDArray[Any]:
    enc = str(msg.encoding).lower()
    if enc not in _ENCODINGS:
        raise InputFormatError(
            f"topic {topic!r}: Image field 'encoding' is {msg.encoding!r}; supported: "
            f"{', '.join(sorted(_ENCODINGS))}"
        )
    kind, ch = _ENCODINGS[enc]
    dt = np.dtype(kind).newbyteorder(">" if msg.is_bigendian else "<")
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    row = w * ch * dt.itemsize
    data = np.frombuffer(memoryview(msg.data), dtype=np.uint8)
    if h <= 0 or w <= 0:
        raise InputFormatError(f"topic {topic!r}: Image is {w}x{h} pixels")
    if step < row or data.size < (h - 1) * step + row:
        raise InputFormatError(
            f"topic {topic!r}: Image field 'data' ({data.size} bytes, step {step}) is too "
            f"short for {w}x{h} {enc}"
        )
    if data.size < h * step:
        data = np.concatenate([data, np.zeros(h * step - data.size, dtype=np.uint8)])
    px = np.ascontiguousarray(data[: h * step].reshape(h, step)[:, :row])
    px = px.view(dt).astype(dt.newbyteorder("=")).reshape(h, w, ch)
    if enc in _BAYER:
        return np.asarray(cv2.cvtColor(px[:, :, 0], _BAYER[enc]))
    if ch == 1:
        return px[:, :, 0]
    if enc.startswith("bgr"):
        return px[:, :, 2::-1]
    return px[:, :, :3]


def _compressed_image(msg: Any, topic: str) -> NDArray[Any]:
    buf = np.frombuffer(memoryview(msg.data), dtype=np.uint8)
    img = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED) if buf.size else None
    if img is None:
        raise InputFormatError(
            f"topic {topic!r}: CompressedImage field 'data' ({buf.size} bytes, format "
            f"{msg.format!r}) could not be decoded"
        )
    if img.ndim == 3:
        img = cv2.cvtColor(img, cv2.COLOR_BGRA2RGB if img.shape[2] == 4 else cv2.COLOR_BGR2RGB)
    return np.asarray(img)


def read_images(
    path: str | Path, topic: str, *, frame: str | None = None, stamp: StampSource = "header",
    time_range: tuple[float, float] | None = None, keep: Container[int] | None = None,
) -> list[Image]:
    """``sensor_msgs/Image`` or ``CompressedImage`` messages as :class:`Image`.

    Pixels are (H, W) grey or (H, W, 3) RGB, uint8 or uint16 as recorded (``bgr*`` encodings
    are reordered to RGB, alpha is dropped, Bayer patterns are demosaiced). ``keep``: only
    the messages at these positions on the topic (see :func:`read_stamps`).
    """
    out = []
    for msgtype, msg, t_ns in _messages(path, topic, (IMAGE, COMPRESSED_IMAGE), time_range,
                                        keep):
        s = _stamp(msg, t_ns, stamp, topic)
        fr = _frame(msg.header.frame_id, frame, topic, "header.frame_id")
        px = _raw_image(msg, topic) if msgtype == IMAGE else _compressed_image(msg, topic)
        out.append(Image(px, s, fr))
    return _collect(out, path, topic)


# --- camera info ------------------------------------------------------------------------


def _msg_field(msg: Any, name: str) -> tuple[str, Any]:
    """ROS 2 spells CameraInfo's matrices in lower case (``k``), ROS 1 in upper case (``K``)."""
    for n in (name.lower(), name.upper()):
        if hasattr(msg, n):
            return n, getattr(msg, n)
    raise InputFormatError(f"CameraInfo has no field {name!r}")


def _camera(msg: Any, topic: str, frame: str) -> PinholeCamera | FisheyeCamera:
    kname, k = _msg_field(msg, "k")
    dname, d = _msg_field(msg, "d")
    return camera_from_ros(k, d, str(msg.distortion_model), int(msg.width), int(msg.height),
                           frame, f"topic {topic!r}: CameraInfo", kname, dname)


def read_camera_info(
    path: str | Path, topic: str, *, frame: str | None = None
) -> PinholeCamera | FisheyeCamera:
    """The camera model of the first ``sensor_msgs/CameraInfo`` message on ``topic``.

    ``plumb_bob`` and ``rational_polynomial`` give a :class:`PinholeCamera` (OpenCV's
    coefficient order, the same as ROS's), ``equidistant`` a :class:`FisheyeCamera`. The
    model is the one of the raw (distorted) image, i.e. ``K`` and ``D``, not ``P``.
    """
    for _, msg, _t in _messages(path, topic, (CAMERA_INFO,)):
        fr = _frame(msg.header.frame_id, frame, topic, "header.frame_id")
        return _camera(msg, topic, fr)
    raise InsufficientDataError(f"{path}: topic {topic!r} has no messages")


def read_camera_rectification(
    path: str | Path, topic: str
) -> tuple[NDArray[np.float64], NDArray[np.float64], str]:
    """``(R (3, 3), P (3, 4), where)`` of the first ``CameraInfo`` message on ``topic``: the
    rectification and projection of a stereo calibration, which place the cameras of one
    rectified pair (:func:`~camlidar.io.camera_file.rig_from_rectification`); ``where``
    names the topic for messages. Raises InputFormatError when they are not finite numbers.
    """
    where = f"topic {topic!r}: CameraInfo"
    for _, msg, _t in _messages(path, topic, (CAMERA_INFO,)):
        out = []
        for name, shape in (("r", (3, 3)), ("p", (3, 4))):
            field, values = _msg_field(msg, name)
            a = np.asarray(values, dtype=np.float64)
            if a.size != shape[0] * shape[1] or not np.all(np.isfinite(a)):
                raise InputFormatError(
                    f"{where}: field {field!r} is not {shape[0]}x{shape[1]} finite numbers")
            out.append(a.reshape(shape))
        return out[0], out[1], where
    raise InsufficientDataError(f"{path}: topic {topic!r} has no messages")


# --- transforms -------------------------------------------------------------------------


def _transform(tr: Any, topic: str, where: str) -> NDArray[np.float64]:
    q = tr.rotation
    quat = np.array([q.x, q.y, q.z, q.w], dtype=np.float64)
    t = np.array([tr.translation.x, tr.translation.y, tr.translation.z], dtype=np.float64)
    n = float(np.linalg.norm(quat))
    if not (np.all(np.isfinite(quat)) and np.all(np.isfinite(t))) or abs(n - 1.0) > 1e-3:
        raise InputFormatError(
            f"topic {topic!r}: {where}: transform.rotation is not a unit quaternion "
            f"(norm {n:.6g}) or values are not finite"
        )
    return se3.make_transform(se3.matrix_from_quat_xyzw(quat), t)


def _stamped_transforms(
    path: str | Path, topic: str
) -> Iterator[tuple[str, str, float, int, NDArray[np.float64]]]:
    """``(parent, child, header stamp s, bag time ns, T_parent_child)`` of every transform."""
    for _, msg, t_ns in _messages(path, topic, TF_MESSAGES):
        for tf in msg.transforms:
            parent = str(tf.header.frame_id).lstrip("/")
            child = str(tf.child_frame_id).lstrip("/")
            if not parent or not child:
                raise InputFormatError(
                    f"topic {topic!r}: a transform has an empty header.frame_id or "
                    "child_frame_id"
                )
            st = tf.header.stamp
            stamp = int(st.sec) + int(st.nanosec) * 1e-9
            yield parent, child, stamp, t_ns, _transform(tf.transform, topic,
                                                         f"{parent} -> {child}")


def read_static_transforms(
    path: str | Path, topics: Sequence[str] = ("/tf_static",)
) -> list[Extrinsic]:
    """Fixed transforms ``T_parent_child`` (``header.frame_id`` -> ``child_frame_id``).

    One extrinsic per child frame, sorted by (parent, child). A frame that appears twice with
    a different parent or a different transform (beyond 1e-9) is not static and raises.
    Pass ``topics=("/tf_static", "/tf")`` for bags that publish fixed joints on ``/tf``.
    """
    by_child: dict[str, tuple[str, NDArray[np.float64], str]] = {}
    for topic in topics:
        for parent, child, _s, _t, T in _stamped_transforms(path, topic):
            old = by_child.get(child)
            if old is not None and (old[0] != parent or np.max(np.abs(old[1] - T)) > 1e-9):
                raise InputFormatError(
                    f"{path}: frame {child!r} has changing transforms (parent {old[0]!r} on "
                    f"{old[2]}, parent {parent!r} on {topic}); it is not static - read it "
                    "with read_transform_trajectory"
                )
            by_child[child] = (parent, T, topic)
    if not by_child:
        raise InsufficientDataError(f"{path}: no transforms on {', '.join(topics)}")
    return sorted(
        (Extrinsic(T, parent, child) for child, (parent, T, _) in by_child.items()),
        key=lambda e: (e.parent, e.child),
    )


def lookup_static_transform(
    path: str | Path, parent: str, child: str, topics: Sequence[str] = ("/tf_static",)
) -> Extrinsic:
    """``T_parent_child`` between any two frames of the static tf tree, chains composed."""
    return chain_extrinsic(read_static_transforms(path, topics), parent, child)


def _trajectory(
    stamps: list[float], poses: list[NDArray[np.float64]], world: str, body: str, what: str
) -> Trajectory:
    """Sorted trajectory; repeated stamps with the same pose are merged, different ones raise."""
    order = np.argsort(np.asarray(stamps), kind="stable")
    ts: list[float] = []
    Ts: list[NDArray[np.float64]] = []
    for i in order:
        if ts and stamps[i] == ts[-1]:
            if np.max(np.abs(poses[i] - Ts[-1])) > 1e-9:
                raise InputFormatError(
                    f"{what}: two different poses at the same stamp {stamps[i]:.9f} s"
                )
            continue
        ts.append(stamps[i])
        Ts.append(poses[i])
    return Trajectory(np.array(ts), np.array(Ts), world, body)


def read_transform_trajectory(
    path: str | Path, parent: str, child: str, topic: str = "/tf",
    *, stamp: StampSource = "header", static_topics: Sequence[str] = ("/tf_static",),
) -> Trajectory:
    """Poses ``T_parent_child`` over time from the bag's tf tree (e.g. ``map`` -> ``laser``).

    The chain joining the two frames may mix moving edges (on ``topic``, e.g. ``map`` ->
    ``odom`` and ``odom`` -> ``base_link``) and fixed joints (on ``static_topics``, e.g.
    ``base_link`` -> ``laser``); each edge may be stored either way round. Like a tf lookup,
    every moving edge is interpolated (slerp + linear) at the output stamps, which are those
    of the moving edge with the most samples, kept where every moving edge of the chain is
    defined - nothing is extrapolated.

    Raises:
        InsufficientDataError: no transform joins the frames, or the moving edges of the
            chain do not overlap in time.
        InputFormatError: the chain has no moving edge (read it with
            :func:`lookup_static_transform`).
    """
    where = f"{path}: topic {topic!r}"
    series: dict[tuple[str, str], tuple[list[float], list[NDArray[np.float64]]]] = {}
    for p, c, s_hdr, t_ns, T in _stamped_transforms(path, topic):
        ts, Ts = series.setdefault((p, c), ([], []))
        ts.append(s_hdr if stamp == "header" else t_ns * 1e-9)
        Ts.append(T)
    moving = {key: _trajectory(ts, Ts, key[0], key[1], where) for key, (ts, Ts) in series.items()}
    names = {t.name for t in list_topics(path)}
    fixed: dict[tuple[str, str], NDArray[np.float64]] = {}
    present = [t for t in static_topics if t in names]
    if present:
        with suppress(InsufficientDataError):
            for e in read_static_transforms(path, present):
                if (e.parent, e.child) not in moving:
                    fixed[(e.parent, e.child)] = e.T
    steps = _frame_path(parent, child, set(moving) | set(fixed))
    if steps is None:
        known = sorted({f for key in (*moving, *fixed) for f in key})
        raise InsufficientDataError(
            f"{where}: no chain of transforms joins {parent!r} to {child!r} "
            f"(frames: {', '.join(known) or 'none'})"
        )
    chain = [(key, forward) for key, forward in steps]
    trajs = [moving[key] for key, _ in chain if key in moving]
    if not trajs:
        raise InputFormatError(
            f"{path}: {parent!r} -> {child!r} is fixed (only static transforms join them); "
            "read it with lookup_static_transform"
        )
    lo = max(t.stamps[0] for t in trajs)
    hi = min(t.stamps[-1] for t in trajs)
    densest = max(trajs, key=len)
    keep = (densest.stamps >= lo) & (densest.stamps <= hi)
    stamps = densest.stamps[keep]
    if stamps.size == 0:
        raise InsufficientDataError(
            f"{where}: the moving transforms between {parent!r} and {child!r} do not overlap "
            "in time"
        )
    out = np.broadcast_to(np.eye(4), (stamps.size, 4, 4)).copy()
    for key, forward in chain:
        if key in moving:
            # The densest edge is used at its own samples, bit for bit.
            traj = moving[key]
            T = traj.T_world_body[keep] if traj is densest else traj.interpolate(stamps)
            step = T if forward else np.linalg.inv(T)
        else:
            step = np.broadcast_to(fixed[key] if forward else se3.inverse(fixed[key]),
                                   (stamps.size, 4, 4))
        out = np.einsum("nij,njk->nik", out, step)
    return Trajectory(stamps, out, parent, child)


def _frame_path(
    parent: str, child: str, edges: set[tuple[str, str]]
) -> list[tuple[tuple[str, str], bool]] | None:
    """Edges from ``parent`` to ``child`` as ``((a, b), walked a -> b)``, fewest first."""
    adjacency: dict[str, list[tuple[str, tuple[str, str], bool]]] = {}
    for a, b in sorted(edges):
        adjacency.setdefault(a, []).append((b, (a, b), True))
        adjacency.setdefault(b, []).append((a, (a, b), False))
    came: dict[str, tuple[str, tuple[str, str], bool] | None] = {parent: None}
    queue = [parent]
    while queue:
        frame = queue.pop(0)
        if frame == child:
            break
        for nxt, key, forward in adjacency.get(frame, []):
            if nxt not in came:
                came[nxt] = (frame, key, forward)
                queue.append(nxt)
    if child not in came or parent == child:
        return None
    steps: list[tuple[tuple[str, str], bool]] = []
    frame = child
    while (back := came[frame]) is not None:
        steps.append((back[1], back[2]))
        frame = back[0]
    return steps[::-1]


# --- odometry ---------------------------------------------------------------------------


def read_odometry(
    path: str | Path,
    topic: str,
    *,
    world: str | None = None,
    body: str | None = None,
    stamp: StampSource = "header",
    time_range: tuple[float, float] | None = None,
) -> Trajectory:
    """``nav_msgs/Odometry`` poses as a :class:`Trajectory` ``T_world_body``.

    ``world`` defaults to ``header.frame_id`` and ``body`` to ``child_frame_id``; messages are
    sorted by stamp. The pose covariance and the twist are not read.
    """
    stamps: list[float] = []
    poses: list[NDArray[np.float64]] = []
    names: set[tuple[str, str]] = set()
    for _, msg, t_ns in _messages(path, topic, (ODOMETRY,), time_range):
        stamps.append(_stamp(msg, t_ns, stamp, topic))
        w = _frame(msg.header.frame_id, world, topic, "header.frame_id")
        b = _frame(msg.child_frame_id, body, topic, "child_frame_id")
        names.add((w, b))
        pose = msg.pose.pose
        q = pose.orientation
        quat = np.array([q.x, q.y, q.z, q.w], dtype=np.float64)
        n = float(np.linalg.norm(quat))
        if not np.all(np.isfinite(quat)) or abs(n - 1.0) > 1e-3:
            raise InputFormatError(
                f"topic {topic!r}: pose.pose.orientation is not a unit quaternion (norm {n:.6g})"
            )
        p = pose.position
        poses.append(se3.make_transform(se3.matrix_from_quat_xyzw(quat), [p.x, p.y, p.z]))
    if not stamps:
        raise InsufficientDataError(f"{path}: topic {topic!r} has no messages")
    if len(names) > 1:
        raise InputFormatError(
            f"topic {topic!r}: odometry frames change over the bag: {sorted(names)}"
        )
    w, b = names.pop()
    return _trajectory(stamps, poses, w, b, f"{path}: topic {topic!r}")
