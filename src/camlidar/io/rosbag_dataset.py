"""A ROS bag as a dataset: ``camlidar calibrate METHOD run.bag --camera-topic T --lidar-topic T``.

A bag can hold the data of several observation kinds, so the bag alone does not say which
one to build; the reader takes it from ``options["kind"]`` (``camlidar calibrate`` passes the
method's kind). Options (all strings unless noted):

``kind``
    ``scan-image`` (PointCloud2 sweeps + images), ``motion-lrf`` (LaserScan + images and/or
    a trajectory), ``lrf-target`` (LaserScan + images of a target; needs ``target``) or
    ``pushbroom-rig`` (push-broom LaserScan + a camera rig's images + vehicle poses) or
    ``board-scan`` (PointCloud2 + images of a checkerboard; needs ``target``).
``camera_topic``
    ``sensor_msgs/Image`` or ``CompressedImage`` topic (required). scan-image and
    pushbroom-rig take a rig: several topics separated by commas, camera 0 first; the
    cameras' mounting comes from ``/tf_static`` (or, when it links camera 0 but not the
    others, from the rectification and projection of one stereo calibration, ``R`` and
    ``P`` in the cameras' CameraInfo, which the read notes then say).
``lidar_topic``
    ``PointCloud2`` (scan-image) or ``LaserScan`` (the others) topic; required except for
    motion-lrf with a trajectory.
``camera_info_topic``
    ``sensor_msgs/CameraInfo`` topic(s), one per camera topic; default: ``camera_info`` next
    to each image topic (``/cam/image_raw`` -> ``/cam/camera_info``). Required: the
    intrinsics come from it.
``odometry_topic``
    ``nav_msgs/Odometry``: poses of the LRF, or of a frame tied to it on ``/tf_static``
    (motion-lrf); poses of the vehicle base (pushbroom-rig); scan-image: poses of the lidar
    or of a frame tied to it, with which every sweep is deskewed to its image's time
    (camera 0's) from its points' own times
    (:func:`~camlidar.data.sweep_motion.deskew_with_trajectory`) — a turn during the sweep
    otherwise moves the calibration along the optical axis (docs/targetless.md, "Which frames"); a
    rig's further cameras get the lidar's motion from camera 0's image time to theirs
    (``ScanImageFrame.T_lidar_at_image``), and every camera the lidar's velocity at its
    image time (``ScanImageFrame.lidar_twist_at_image``, from the same poses:
    :func:`~camlidar.data.sweep_motion.lidar_twist`).
``world_frame``
    instead of an odometry topic, take the trajectory from ``/tf``: poses in this frame of
    the LRF (motion-lrf, scan-image: the lidar) or of ``base_frame`` (pushbroom-rig), chains
    of moving and fixed transforms composed
    (:func:`~camlidar.io.rosbag.read_transform_trajectory`).
``base_frame``
    the vehicle frame of a pushbroom-rig trajectory read from ``/tf`` (default ``base_link``).
``trajectory``
    pushbroom-rig: a TUM or KITTI pose file of the base frame instead (visual odometry, INS);
    ``trajectory_times`` gives a KITTI file's stamps.
``sync_tolerance``
    seconds (float) within which an image and a sweep/scan pair up; default per kind
    (:data:`DEFAULT_TOLERANCE`).
``time_range``
    ``"a:b"`` seconds from the bag's first message (either end may be left out): only the
    images, sweeps and scans recorded then are read (poses are read whole). For every kind;
    a long recording's part, e.g. for the motion methods, which use consecutive frames
    (motion-lrf and pushbroom-rig decode every image read, and refuse a read that would take
    more than :data:`MAX_DECODED_IMAGE_BYTES`).
``clock_offset``
    scan-image: seconds (float, default 0, at most 1 s either way) that the camera stamps
    are behind the lidar's clock: an image stamped ``s`` was taken at lidar time ``s +
    clock_offset``. The images pair with the sweeps stamped nearest ``s + clock_offset``
    and, with ``odometry_topic`` / ``world_frame``, the sweeps are deskewed to that time
    (the lidar's motion to a further camera's image and the velocities too). A rig's
    further cameras pair with camera 0's images by their stamps as they are (one clock).
``frames``, ``max_frames``
    scan-image: which of the paired sweeps to use (:mod:`camlidar.io.frame_selection`, as
    for KITTI: ``frames=0:200:10``, ``max_frames=10`` spread over them); without either, at
    most :data:`DEFAULT_MAX_FRAMES` spread over the recording. Only the sweeps and images
    used are decoded.
``intensity_field``, ``ring_field``
    scan-image: the PointCloud2 field read as each point's reflectivity and laser ring
    (default: the first of ``intensity``, ``intensities``, ``reflectivity``, ``i``, and of
    ``ring``, ``channel``, ``laser_id``, ``line``; ``''``: none). An Ouster cloud carries
    both ``intensity`` (the signal) and ``reflectivity`` (calibrated): ``intensity_field=
    reflectivity`` takes the latter.
``target``
    target YAML file (lrf-target; a checkerboard target for board-scan).
``stamp``
    ``header`` (default) or ``bag`` (recording time, for drivers that leave stamps at zero).

Frames come from the message headers (CameraInfo for the camera, the sweeps/scans for the
lidar). For scan-image and pushbroom-rig, the camera 0 -> lidar transform on ``/tf_static``
(if the bag has one, directly or through the base) becomes the nominal starting point. The
pairing reports (:class:`~camlidar.data.time_sync.SyncReport`) are kept on the observations so
callers can print them: ``sync_report`` (the camera-lidar pairing) and ``sync_reports`` (that
one first, then one per further camera of a rig, paired with camera 0); a scan-image set
also carries ``frames_report`` (which sweeps were used, when not all) and ``deskew_report``
(what deskewing did), one line each or None.
"""

from __future__ import annotations

from collections.abc import Callable, Container, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import numpy as np

from camlidar.data.board_scan import BoardScanObservations, BoardScanView, CheckerboardSpec
from camlidar.data.lrf_target import LrfTargetObservations, LrfTargetSnapshot
from camlidar.data.motion_lrf import MotionLrfObservations
from camlidar.data.pushbroom import PushbroomDrive, PushbroomObservations
from camlidar.data.rig import CameraRig
from camlidar.data.scan_image import ScanImageFrame, ScanImageObservations
from camlidar.data.sensors import Image
from camlidar.data.sweep_motion import deskew_sweeps_to_images
from camlidar.data.time_sync import SyncReport, clock_offset_option, pair_messages
from camlidar.data.trajectory import Trajectory
from camlidar.errors import CalibrationError, InputFormatError, InsufficientDataError
from camlidar.io import rosbag
from camlidar.io.camera_file import rig_from_rectification
from camlidar.io.dataset import ANY_KIND, ForeignFormat, register_foreign_format
from camlidar.io.frame_selection import DEFAULT_MAX_FRAMES, frames_note, select_frames
from camlidar.io.point_fields import field_name_option

__all__ = ["BAG_KINDS", "DEFAULT_MAX_FRAMES", "DEFAULT_TOLERANCE", "is_bag",
           "read_bag_observations"]

# Seconds between an image and its sweep/scan: a spinning lidar sweeps in 0.1 s, so half a
# sweep for scan-image; a moving LRF rig needs tighter pairs; target snapshots are static.
# A rig's further cameras pair with camera 0 within the same tolerance. Push-broom data
# pairs nothing: every image gets the scans swept after it (data/swathe.py).
DEFAULT_TOLERANCE = {"scan-image": 0.05, "motion-lrf": 0.02, "lrf-target": 0.1,
                     "board-scan": 0.1}
BAG_KINDS = ("scan-image", "motion-lrf", "lrf-target", "board-scan", "pushbroom-rig")
_OPTIONS = {"kind", "camera_topic", "lidar_topic", "camera_info_topic", "odometry_topic",
            "sync_tolerance", "target", "stamp", "world_frame", "base_frame", "trajectory",
            "trajectory_times", "frames", "max_frames", "time_range", "clock_offset",
            "intensity_field", "ring_field"}
# Decoded images a motion-lrf or pushbroom-rig read may hold (those methods use every
# consecutive frame): a 10-minute 30 Hz 720p recording is 50 GB.
MAX_DECODED_IMAGE_BYTES = 8 * 2**30


def is_bag(path: str | Path) -> bool:
    """Whether ``path`` is a ROS 1 ``.bag``, a ROS 2 bag folder, or a ``.db3`` / ``.mcap``."""
    p = Path(path)
    if p.is_file():
        return p.suffix.lower() in (".bag", ".db3", ".mcap")
    return p.is_dir() and (p / "metadata.yaml").is_file()


def _text(options: Mapping[str, Any], key: str, required: bool, kind: str) -> str | None:
    v = options.get(key)
    if v is None or str(v) == "":
        if required:
            flag = "--" + key.replace("_", "-")
            raise InputFormatError(f"ROS bag ({kind}): give {flag} TOPIC")
        return None
    return str(v)


def _tolerance(options: Mapping[str, Any], kind: str) -> float:
    raw = options.get("sync_tolerance", DEFAULT_TOLERANCE[kind])
    try:
        tol = float(raw)
    except (TypeError, ValueError):
        raise InputFormatError(f"sync_tolerance: expected seconds, got {raw!r}") from None
    if not (np.isfinite(tol) and tol > 0):
        raise InputFormatError(f"sync_tolerance: must be a positive number of seconds, got {tol}")
    return tol


def _topic_list(options: Mapping[str, Any], key: str) -> list[str]:
    raw = options.get(key)
    if raw is None:
        return []
    return [t.strip() for t in str(raw).split(",") if t.strip()]


def _cameras(path: Path, options: Mapping[str, Any], kind: str,
             rig: bool) -> list[tuple[str, Any]]:
    """``(image topic, camera model)`` per camera; the models come from CameraInfo."""
    topics = _topic_list(options, "camera_topic")
    if not topics:
        raise InputFormatError(f"ROS bag ({kind}): give --camera-topic TOPIC")
    if len(topics) > 1 and not rig:
        raise InputFormatError(
            f"ROS bag ({kind}): one camera topic is calibrated at a time, got {len(topics)}"
        )
    infos = _topic_list(options, "camera_info_topic")
    if infos and len(infos) != len(topics):
        raise InputFormatError(
            f"ROS bag: {len(topics)} camera topics but {len(infos)} camera info topics; give "
            "one per camera, in the same order"
        )
    out = [(topic, rosbag.read_camera_info(path, info))
           for topic, info in zip(topics, _camera_info_topics(options, topics), strict=True)]
    frames = [c.frame for _, c in out]
    if len(set(frames)) != len(frames):
        raise InputFormatError(f"ROS bag: the camera topics share a frame: {frames}")
    return out


def _camera_info_topics(options: Mapping[str, Any], topics: list[str]) -> list[str]:
    """The CameraInfo topic of each image topic: option ``camera_info_topic``, else the
    image topic's namespace + ``/camera_info`` (``/cam0/image_raw`` -> ``/cam0/camera_info``)."""
    return _topic_list(options, "camera_info_topic") or [
        topic.rsplit("/", 1)[0] + "/camera_info" if "/" in topic else "camera_info"
        for topic in topics]


def _all_images(path: Path, topics: list[tuple[str, Any]], rd: _Read) -> list[list[Image]]:
    """Every image of each camera topic (the motion and push-broom methods use consecutive
    frames), after checking that decoding them fits in :data:`MAX_DECODED_IMAGE_BYTES`:
    a long recording would otherwise exhaust the memory before any message says why."""
    total, counts, firsts = 0, [], []
    for topic, camera in topics:
        stamps = _image_stamps(path, topic, camera, rd)
        first = _images(path, topic, camera, rd, keep={0}) if stamps else []
        size = first[0].pixels.nbytes if first else 0
        counts.append(f"{len(stamps)} images of {camera.width}x{camera.height} on {topic!r}")
        total += len(stamps) * size
        firsts.append((first, len(stamps)))
    if total > MAX_DECODED_IMAGE_BYTES:
        raise InputFormatError(
            f"{path}: {', '.join(counts)} would take {_size(total)} decoded (more than "
            f"{_size(MAX_DECODED_IMAGE_BYTES)}); read a part of the recording with "
            "--data-option time_range=a:b (seconds from the bag's start)"
        )
    # the first image of each topic is already decoded: the rest follow it
    return [first + (_images(path, topic, camera, rd, keep=range(1, n)) if n > 1 else [])
            for (topic, camera), (first, n) in zip(topics, firsts, strict=True)]


def _size(n_bytes: int) -> str:
    return f"{n_bytes / 2**30:.1f} GiB" if n_bytes >= 2**30 else f"{n_bytes / 2**20:.1f} MiB"


def _images(path: Path, topic: str, camera: Any, rd: _Read,
            keep: Container[int] | None = None) -> list[Image]:
    """Images of ``topic`` (those at positions ``keep``), named after the camera
    (CameraInfo's frame); frames and sizes must match."""
    out = []
    for img in rosbag.read_images(path, topic, **rd.sensors, keep=keep):
        _check_image_frame(path, topic, img.frame, camera)
        if img.shape != (camera.height, camera.width):
            raise InputFormatError(
                f"{path}: topic {topic!r}: image is {img.shape[1]}x{img.shape[0]} but the "
                f"CameraInfo says {camera.width}x{camera.height}"
            )
        out.append(img)
    return out


def _check_image_frame(path: Path, topic: str, frame: str, camera: Any) -> None:
    if frame != camera.frame:
        raise InputFormatError(
            f"{path}: topic {topic!r}: header.frame_id {frame!r} differs from the "
            f"CameraInfo frame {camera.frame!r}; images and CameraInfo must be of one camera"
        )


def _image_stamps(path: Path, topic: str, camera: Any, rd: _Read) -> list[Any]:
    """Stamps (:class:`~camlidar.io.rosbag.MessageStamp`) of every image on ``topic``."""
    out = rosbag.read_stamps(path, topic, "image", **rd.sensors)
    for st in out:
        _check_image_frame(path, topic, st.frame, camera)
    return out


def _decode(path: Path, topic: str, positions: list[int],
            read: Callable[[set[int]], list[Any]]) -> dict[int, Any]:
    """The messages of ``topic`` at ``positions``, decoded by ``read(keep)``, by position."""
    wanted = sorted(set(positions))
    got = read(set(wanted))
    if len(got) != len(wanted):  # the bag's index and its messages disagree
        raise InputFormatError(
            f"{path}: topic {topic!r}: {len(got)} messages read back of {len(wanted)} paired; "
            "the bag may be truncated or corrupt"
        )
    return dict(zip(wanted, got, strict=True))


def _decoded_images(path: Path, topic: str, camera: Any, rd: _Read,
                    positions: list[int]) -> list[Image]:
    """Camera ``topic``'s images at ``positions`` (one per kept frame), decoded."""
    by_pos = _decode(path, topic, positions,
                     lambda idx: _images(path, topic, camera, rd, keep=idx))
    return [by_pos[p] for p in positions]


def _one_frame(items: list[Any], path: Path, topic: str) -> str:
    names = sorted({str(x.frame) for x in items})
    if len(names) != 1:
        raise InputFormatError(f"{path}: topic {topic!r}: header.frame_id changes: {names}")
    return names[0]


def _pairs(images: list[Any], others: list[Any], tol: float, names: tuple[str, str],
           path: Path, clock_offset: float = 0.0) -> tuple[list[tuple[Any, Any]], SyncReport]:
    """Images paired with ``others``, image stamp + ``clock_offset`` against their stamps
    (the report's ``dt``: other's stamp - image's - clock_offset)."""
    # pair_messages adds its offset to the b stamps (the others): -clock_offset there is
    # +clock_offset on the images.
    pairs, report = pair_messages(images, others, tol, offset=-clock_offset, names=names)
    if not pairs:
        shifted = f" of its stamp {1000 * clock_offset:+.1f} ms" if clock_offset else ""
        raise InsufficientDataError(
            f"{path}: no {names[0]} message has a {names[1]} message within {tol} s"
            f"{shifted} ({len(images)} {names[0]}, {len(others)} {names[1]} messages); check "
            "the topics, or raise --sync-tolerance"
        )
    return pairs, report


def _static(path: Path, parent: str, child: str) -> Any:
    """``T_parent_child`` from ``/tf_static``, or None when the bag does not have it."""
    try:
        return rosbag.lookup_static_transform(path, parent, child).T
    except CalibrationError:
        return None


def _rig_mounting(path: Path, options: Mapping[str, Any], cams: list[tuple[str, Any]],
                  body: str) -> tuple[list[Any], str | None]:
    """``T_cam_body`` (4, 4) of every camera, and a note when they come from the CameraInfo
    messages. From ``/tf_static``; or, when it links camera 0 to ``body`` but not every
    further camera, from the rectification and projection of one stereo calibration in
    the cameras' CameraInfo (a stereo driver publishes them, and a bag often has no
    transform between the two optical frames): ``T_cami_body = T_cami_cam0 T_cam0_body``.
    Raises InputFormatError when neither places every camera."""
    linked = [np.eye(4) if cam.frame == body else _static(path, cam.frame, body)
              for _, cam in cams]
    missing = [cam.frame for (_, cam), T in zip(cams, linked, strict=True) if T is None]
    if not missing:
        return linked, None
    unlinked = f"/tf_static does not link camera {missing[0]!r} to {body!r}"
    T_cam0_body, cam0 = linked[0], cams[0][1].frame
    if T_cam0_body is None:
        raise InputFormatError(f"{path}: {unlinked}; a rig needs the mounting of each camera")
    topics = _camera_info_topics(options, [topic for topic, _ in cams])
    rig = rig_from_rectification(
        [rosbag.read_camera_rectification(path, topic) for topic in topics], ("R", "P"))
    if rig is None:
        raise InputFormatError(
            f"{path}: {unlinked}, and the CameraInfo messages carry no stereo rectification "
            "(R, P with a baseline); a rig needs the mounting of each camera")
    baselines = ", ".join(f"{cam.frame} {100 * np.linalg.norm(T[:3, 3]):.1f} cm"
                          for (_, cam), T in zip(cams[1:], rig[1:], strict=True))
    return [T @ T_cam0_body for T in rig], (
        f"cameras placed by their CameraInfo's stereo rectification (R, P): {baselines} "
        f"from {cam0} ({unlinked})")


def _scan_image(path: Path, options: Mapping[str, Any], rd: _Read) -> ScanImageObservations:
    kind = "scan-image"
    clock_offset = clock_offset_option(options.get("clock_offset"))
    cams = _cameras(path, options, kind, rig=True)
    lidar_topic = _text(options, "lidar_topic", True, kind)
    assert lidar_topic is not None
    tol = _tolerance(options, kind)
    (cam_topic, camera), others = cams[0], cams[1:]
    T_cam_rig, rig_note = _rig_mounting(path, options, cams, camera.frame)
    # Pair by the stamps first and decode only the sweeps and images used: a long recording
    # has thousands of sweeps, of which 10-20 spread over it are what the methods need.
    image_stamps = _image_stamps(path, cam_topic, camera, rd)
    cloud_stamps = rosbag.read_stamps(path, lidar_topic, "cloud", **rd.sensors)
    lidar_frame = _one_frame(cloud_stamps, path, lidar_topic)
    names = ("camera", "lidar") if not others else (camera.frame, "lidar")
    pairs, report = _pairs(image_stamps, cloud_stamps, tol, names, path, clock_offset)
    reports = [report]
    # Every further camera pairs with camera 0's paired images (camera stamps both: no
    # clock_offset between them); a sweep is used when every camera of the rig has an image
    # of it. per_camera: pair -> that camera's image index.
    per_camera: list[dict[int, int]] = []
    for topic, cam in others:
        _, rep = pair_messages([img for img, _ in pairs], _image_stamps(path, topic, cam, rd),
                               tol, names=(camera.frame, cam.frame))
        reports.append(rep)
        per_camera.append({int(i): int(j) for i, j in rep.pairs})
    usable = [k for k in range(len(pairs)) if all(k in m for m in per_camera)]
    if not usable:
        raise InsufficientDataError(
            f"{path}: no sweep has an image from every camera of the rig within {tol} s; "
            "check the camera topics, or raise --sync-tolerance"
        )
    keep = [usable[i] for i in select_frames(options, len(usable), DEFAULT_MAX_FRAMES)]
    frames_report = frames_note(options, len(keep), len(usable), "sweeps")
    intensity_field = field_name_option(options, "intensity_field", "PointCloud2")
    ring_field = field_name_option(options, "ring_field", "PointCloud2")
    clouds = _decode(path, lidar_topic, [int(report.pairs[k][1]) for k in keep],
                     lambda idx: rosbag.read_clouds(path, lidar_topic, **rd.sensors,
                                                    intensity_field=intensity_field,
                                                    ring_field=ring_field, keep=idx))
    clouds_kept = [clouds[int(report.pairs[k][1])] for k in keep]
    shots = [_decoded_images(path, cam_topic, camera, rd,
                             [int(report.pairs[k][0]) for k in keep])]
    shots += [_decoded_images(path, topic, cam, rd, [m[k] for k in keep])
              for (topic, cam), m in zip(others, per_camera, strict=True)]
    images_kept = [tuple(shot[n] for shot in shots) for n in range(len(keep))]
    motions: list[tuple[np.ndarray, ...] | None] = [None] * len(keep)
    twists: list[tuple[np.ndarray, ...] | None] = [None] * len(keep)
    deskew = _lidar_trajectory(path, options, lidar_frame, rd)
    deskew_note = None
    if deskew is not None:
        traj, source = deskew
        clouds_kept, motions, twists, deskew_note = deskew_sweeps_to_images(
            traj, source, clouds_kept, images_kept, f"{path}: topic {lidar_topic!r}",
            clock_offset)
    # labelled by the sweep's position on the lidar topic, so a frame can be found again
    frames = tuple(
        ScanImageFrame(clouds_kept[n], images_kept[n], f"{int(report.pairs[k][1]):04d}",
                       motions[n], twists[n])
        for n, k in enumerate(keep)
    )
    nominal = _static(path, camera.frame, lidar_frame)
    obs = ScanImageObservations(
        tuple(c for _, c in cams), tuple(T_cam_rig), frames, lidar_frame, nominal,
        f"{path.name} /tf_static" if nominal is not None else "",
    )
    object.__setattr__(obs, "deskew_report", deskew_note)
    object.__setattr__(obs, "frames_report", frames_report)
    object.__setattr__(obs, "rig_report", rig_note)
    return _with_report(obs, report, reports)


def _lidar_trajectory(path: Path, options: Mapping[str, Any], lidar_frame: str,
                      rd: _Read) -> tuple[Trajectory, str] | None:
    """scan-image: the lidar's poses for deskewing and where they came from, or ``None``
    (no ``odometry_topic`` or ``world_frame``: the sweeps are used as recorded)."""
    kind = "scan-image"
    odo = _text(options, "odometry_topic", False, kind)
    if odo is not None:
        return _odometry(path, odo, lidar_frame, rd), f"odometry {odo!r}"
    world = _text(options, "world_frame", False, kind)
    if world is not None:
        return (rosbag.read_transform_trajectory(path, world, lidar_frame, stamp=rd.stamp),
                f"/tf poses in {world!r}")
    return None


def _odometry(path: Path, topic: str, lrf_frame: str | None, rd: _Read) -> Trajectory:
    """Odometry re-expressed as poses of the LRF's (or lidar's) frame (via ``/tf_static``
    when needed)."""
    traj = rosbag.read_odometry(path, topic, stamp=rd.stamp)
    if lrf_frame is None or traj.body == lrf_frame:
        return traj
    T_body_lrf = _static(path, traj.body, lrf_frame)
    if T_body_lrf is None:
        raise InputFormatError(
            f"{path}: topic {topic!r}: odometry is of frame {traj.body!r}, the scans of "
            f"{lrf_frame!r}, and /tf_static does not link them"
        )
    return traj.attached(T_body_lrf, lrf_frame)


def _motion_lrf(path: Path, options: Mapping[str, Any], rd: _Read) -> MotionLrfObservations:
    kind = "motion-lrf"
    ((cam_topic, camera),) = _cameras(path, options, kind, rig=False)
    odo_topic = _text(options, "odometry_topic", False, kind)
    world = _text(options, "world_frame", False, kind)
    lidar_topic = _text(options, "lidar_topic", odo_topic is None and world is None, kind)
    (images,) = _all_images(path, [(cam_topic, camera)], rd)
    scans: list[Any] = []
    report = None
    lrf_frame = None
    if lidar_topic is not None:
        all_scans = rosbag.read_scans(path, lidar_topic, **rd.sensors)
        lrf_frame = _one_frame(all_scans, path, lidar_topic)
        pairs, report = _pairs(images, all_scans, _tolerance(options, kind),
                               ("camera", "LRF"), path)
        images = [img for img, _ in pairs]
        scans = [scan for _, scan in pairs]
    odometry = _odometry(path, odo_topic, lrf_frame, rd) if odo_topic else None
    if odometry is None and world is not None:
        if lrf_frame is None:
            raise InputFormatError("ROS bag (motion-lrf): --world-frame needs --lidar-topic "
                                   "(the trajectory is of the LRF's frame)")
        odometry = rosbag.read_transform_trajectory(path, world, lrf_frame, stamp=rd.stamp)
    if lrf_frame is None:
        lrf_frame = odometry.body if odometry is not None else "lrf"
    obs = MotionLrfObservations(camera=camera, images=tuple(images), scans=tuple(scans),
                                odometry=odometry, camera_frame=camera.frame,
                                lrf_frame=lrf_frame)
    return _with_report(obs, report)


def _target(options: Mapping[str, Any], kind: str, what: str) -> Any:
    from camlidar.io.lrf_target_dataset import read_target_file

    target_file = options.get("target")
    if not target_file:
        raise InputFormatError(f"ROS bag ({kind}): give --target FILE ({what})")
    return read_target_file(str(target_file))


def _camera_and_sensor(
    path: Path, options: Mapping[str, Any], kind: str, rd: _Read, read: Any, sensor: str,
    sensor_kind: str,
) -> tuple[Any, str, list[tuple[Any, Any]], SyncReport]:
    """One camera's images paired with one sensor topic (``sensor_kind`` messages, read by
    ``read``): ``(camera, sensor frame, [(image, message)], report)``. Paired by the stamps
    first; only the paired images and messages are decoded."""
    ((cam_topic, camera),) = _cameras(path, options, kind, rig=False)
    lidar_topic = _text(options, "lidar_topic", True, kind)
    assert lidar_topic is not None
    msg_stamps = rosbag.read_stamps(path, lidar_topic, sensor_kind, **rd.sensors)
    frame = _one_frame(msg_stamps, path, lidar_topic)
    _, report = _pairs(_image_stamps(path, cam_topic, camera, rd), msg_stamps,
                       _tolerance(options, kind), ("camera", sensor), path)
    images = _decoded_images(path, cam_topic, camera, rd, [int(i) for i, _ in report.pairs])
    msgs = _decode(path, lidar_topic, [int(j) for _, j in report.pairs],
                   lambda idx: read(path, lidar_topic, **rd.sensors, keep=idx))
    pairs = [(img, msgs[int(j)]) for img, (_, j) in zip(images, report.pairs, strict=True)]
    return camera, frame, pairs, report


def _lrf_target(path: Path, options: Mapping[str, Any], rd: _Read) -> LrfTargetObservations:
    kind = "lrf-target"
    target = _target(options, kind, "the target YAML")
    camera, lrf_frame, pairs, report = _camera_and_sensor(
        path, options, kind, rd, rosbag.read_scans, "LRF", "scan")
    snaps = tuple(LrfTargetSnapshot(scan, img, label=f"{k:04d}")
                  for k, (img, scan) in enumerate(pairs))
    obs = LrfTargetObservations(camera, target, snaps, lrf_frame=lrf_frame)
    return _with_report(obs, report)


def _pushbroom(path: Path, options: Mapping[str, Any], rd: _Read) -> PushbroomObservations:
    kind = "pushbroom-rig"
    cams = _cameras(path, options, kind, rig=True)
    lidar_topic = _text(options, "lidar_topic", True, kind)
    assert lidar_topic is not None
    scans = rosbag.read_scans(path, lidar_topic, **rd.sensors)
    lrf_frame = _one_frame(scans, path, lidar_topic)
    traj = _vehicle_trajectory(path, options, rd)
    T_cam_base, rig_note = _rig_mounting(path, options, cams, traj.body)
    rig = CameraRig(
        cameras={c.frame: c for _, c in cams},
        T_cam_rig={c.frame: T for (_, c), T in zip(cams, T_cam_base, strict=True)},
        rig_frame=traj.body,
    )
    images = tuple(tuple(shot) for shot in _all_images(path, cams, rd))
    drive = PushbroomDrive(traj, images, tuple(scans))
    # A mounting of the LRF on /tf_static (via the base or directly) is the starting guess.
    nominal = _static(path, cams[0][1].frame, lrf_frame)
    obs = PushbroomObservations(rig, (drive,), lrf_frame, nominal,
                                f"{path.name} /tf_static" if nominal is not None else "")
    object.__setattr__(obs, "rig_report", rig_note)
    return _with_report(obs, None)


def _vehicle_trajectory(path: Path, options: Mapping[str, Any], rd: _Read) -> Trajectory:
    """Poses ``T_world_base`` of a push-broom drive: pose file, odometry or ``/tf``."""
    kind = "pushbroom-rig"
    base = _text(options, "base_frame", False, kind)
    if options.get("trajectory"):
        from camlidar.io.pose_file import read_pose_file

        return read_pose_file(str(options["trajectory"]),
                              times=options.get("trajectory_times") or None,
                              body=base or "base_link")
    odo = _text(options, "odometry_topic", False, kind)
    if odo is not None:
        traj = rosbag.read_odometry(path, odo, stamp=rd.stamp)
        if base is not None and traj.body != base:
            raise InputFormatError(
                f"{path}: topic {odo!r}: odometry is of {traj.body!r}, not base_frame {base!r}"
            )
        return traj
    world = _text(options, "world_frame", False, kind)
    if world is not None:
        return rosbag.read_transform_trajectory(path, world, base or "base_link", stamp=rd.stamp)
    raise InputFormatError(
        "ROS bag (pushbroom-rig): the vehicle poses are needed: give --odometry-topic, "
        "--world-frame (poses from /tf) or --trajectory FILE"
    )


def _board_scan(path: Path, options: Mapping[str, Any], rd: _Read) -> BoardScanObservations:
    kind = "board-scan"
    target = _target(options, kind, "a checkerboard target YAML")
    if target.kind != "checkerboard":
        raise InputFormatError(
            f"{options['target']}: board-scan needs a checkerboard target, this one is "
            f"{target.kind!r}"
        )
    b = target.boards[0]
    board = CheckerboardSpec(b.cols, b.rows, b.square)
    camera, lidar_frame, pairs, report = _camera_and_sensor(
        path, options, kind, rd, rosbag.read_clouds, "lidar", "cloud")
    views = tuple(BoardScanView(img, cloud, f"{k:04d}") for k, (img, cloud) in enumerate(pairs))
    return _with_report(BoardScanObservations(camera, board, views, lidar_frame), report)


def _with_report(obs: Any, report: SyncReport | None,
                 reports: list[SyncReport] | None = None) -> Any:
    # The observation types are frozen dataclasses shared by every reader; the reports are
    # extra information about how this one was built, so they ride along as attributes.
    object.__setattr__(obs, "sync_report", report)
    object.__setattr__(obs, "sync_reports",
                       tuple(reports) if reports is not None else
                       (() if report is None else (report,)))
    return obs


@dataclass(frozen=True)
class _Read:
    """How a builder reads its topics: the stamp source and, with option ``time_range``,
    the window of recording time its sensor messages (images, sweeps, scans) come from.
    Poses (odometry, ``/tf``) are read whole: interpolating near the window's ends needs
    the poses beyond them."""

    stamp: rosbag.StampSource
    window: tuple[float, float] | None = None

    @property
    def sensors(self) -> dict[str, Any]:
        """Keyword arguments of the rosbag readers of sensor messages."""
        return {"stamp": self.stamp, "time_range": self.window}


# Options only some kinds read.
_KIND_ONLY = {
    "odometry_topic": ("motion-lrf", "pushbroom-rig", "scan-image"),
    "world_frame": ("motion-lrf", "pushbroom-rig", "scan-image"),
    "base_frame": ("pushbroom-rig",),
    "trajectory": ("pushbroom-rig",),
    "trajectory_times": ("pushbroom-rig",),
    "frames": ("scan-image",),
    "max_frames": ("scan-image",),
    "clock_offset": ("scan-image",),
    "intensity_field": ("scan-image",),
    "ring_field": ("scan-image",),
    "target": ("lrf-target", "board-scan"),
    "sync_tolerance": tuple(DEFAULT_TOLERANCE),
}

_BUILDERS = {"scan-image": _scan_image, "motion-lrf": _motion_lrf, "lrf-target": _lrf_target,
             "pushbroom-rig": _pushbroom, "board-scan": _board_scan}


def read_bag_observations(path: str | Path, options: Mapping[str, Any]) -> Any:
    """Observations of kind ``options["kind"]`` from the bag at ``path`` (see module doc).

    Returns the kind's observation object with a ``sync_report`` attribute (the
    :class:`SyncReport` of the image pairing, or None when nothing was paired).
    """
    p = Path(path)
    unknown = sorted(set(options) - _OPTIONS)
    if unknown:
        raise InputFormatError(
            f"ROS bag reader: unknown option(s) {unknown}; known: {sorted(_OPTIONS)}"
        )
    kind = options.get("kind")
    if kind not in _BUILDERS:
        raise InputFormatError(
            f"{p}: a ROS bag can hold {', '.join(BAG_KINDS)} data; pass kind=KIND "
            f"(got {kind!r})"
        )
    # Options another kind reads would be silently ignored here: refuse them instead.
    ignored = sorted(k for k, kinds in _KIND_ONLY.items()
                     if k in options and options[k] not in (None, "") and kind not in kinds)
    if ignored:
        raise InputFormatError(
            f"ROS bag ({kind}): option(s) {', '.join(ignored)} do not apply to {kind} data "
            f"(they are for {', '.join(sorted({x for k in ignored for x in _KIND_ONLY[k]}))})"
        )
    stamp = str(options.get("stamp", "header"))
    if stamp not in ("header", "bag"):
        raise InputFormatError(f"stamp: expected 'header' or 'bag', got {stamp!r}")
    window = _time_window(p, options.get("time_range"))
    return _BUILDERS[str(kind)](p, options, _Read(cast(rosbag.StampSource, stamp), window))


def _time_window(path: Path, value: Any) -> tuple[float, float] | None:
    """Option ``time_range`` (``"a:b"`` or ``[a, b]``, seconds from the bag's first message,
    either end may be left out) as a window of recording time, or None."""
    if value is None or value == "":
        return None
    try:
        if isinstance(value, (list, tuple)) and len(value) == 2:
            lo_s, hi_s = value
        else:
            lo_s, hi_s = str(value).split(":")
        lo = 0.0 if lo_s is None or not str(lo_s).strip() else float(lo_s)
        hi = float("inf") if hi_s is None or not str(hi_s).strip() else float(hi_s)
    except (TypeError, ValueError):
        raise InputFormatError(
            f"option time_range: expected 'a:b' seconds from the bag's start, got {value!r}"
        ) from None
    if not (lo >= 0.0 and hi > lo):  # NaN fails too
        raise InputFormatError(f"option time_range: need 0 <= a < b, got {value!r}")
    start = rosbag.bag_start_time(path)
    return start + lo, start + min(hi, 1e9)  # an open end: any recording's length


# One format for every kind a bag can hold: the caller names the kind in options["kind"].
register_foreign_format(ForeignFormat("rosbag", ANY_KIND, is_bag, read_bag_observations))
