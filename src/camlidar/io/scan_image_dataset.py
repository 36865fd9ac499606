"""Dataset kind ``scan-image``: lidar clouds (PCD) + camera images (PNG) + camera models.

``dataset.yaml`` fields::

    cameras: [camera dicts of camlidar.geometry.camera.camera_to_dict]
    T_cam_rig: [4x4 per camera; the first is the identity]
    lidar_frame: lidar
    nominal: 4x4 T_rig_lidar or null
    nominal_source: text
    point_time: auto | relative | absolute (optional; how the clouds' time fields count)
    trajectory: poses file (optional; TUM, or KITTI poses with trajectory_times)
    trajectory_times: the KITTI poses' times file (optional)
    T_body_lidar: 4x4, the lidar in the trajectory's body frame (optional; default identity)
    frames: [{label, stamp, cloud: clouds/<label>.pcd, images: [images/<label>_<cam>.png, ...],
              image_stamps: [seconds per camera] (optional; default the frame's stamp),
              T_lidar_at_image: [4x4 per camera] (optional),
              lidar_twist_at_image: [6 numbers per camera, v m/s and omega rad/s] (optional)}]

A frame's ``stamp`` is its cloud's (the sweep's; a cloud's time field counts from it unless
``point_time`` says the times are absolute, :func:`~camlidar.io.point_fields.
absolute_point_times`), ``image_stamps`` its images'. With a ``trajectory`` (the poses
``T_world_body`` of the lidar, or of a body it is mounted on by ``T_body_lidar``, on the
lidar's clock) every sweep is deskewed to its camera-0 image's time from its points' own
times, and each camera gets the lidar's motion to its image and its velocity there
(:func:`~camlidar.data.sweep_motion.deskew_sweeps_to_images`, as from a ROS bag with
odometry); reader option ``deskew=false`` reads the sweeps as recorded, ``clock_offset``
(seconds) says how far the camera stamps run behind the lidar's clock.

The writer's clouds are binary PCD with float64 ``x y z`` (metres, lidar frame) and
optional ``intensity``, ``time`` (float64, absolute) and ``ring`` (int32), so they
round-trip exactly and open in any PCD viewer. The reader takes any cloud file
``io.cloud_file.read_cloud`` reads (``.pcd``, ``.ply``, KITTI ``.bin``) and any image OpenCV
reads, so a folder of a user's own files needs only a ``dataset.yaml`` beside them (README,
"Your own files").
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from pathlib import Path
from typing import IO, Any

import numpy as np

from camlidar.data.scan_image import ScanImageFrame, ScanImageObservations
from camlidar.data.sensors import Image, PointCloud
from camlidar.data.sweep_motion import deskew_sweeps_to_images
from camlidar.data.time_sync import clock_offset_option
from camlidar.data.trajectory import Trajectory
from camlidar.errors import InputFormatError
from camlidar.geometry.camera import (
    FisheyeCamera,
    PinholeCamera,
    camera_from_dict,
    camera_to_dict,
)
from camlidar.io.atomic import write_atomic
from camlidar.io.camera_file import read_camera_file, read_one_camera, stereo_rig_from_ros
from camlidar.io.cloud_file import read_cloud
from camlidar.io.dataset import DatasetFormat, bool_option, register_format
from camlidar.io.frame_selection import frames_note, parse_index_list, select_frames
from camlidar.io.image_file import read_image, write_png
from camlidar.io.point_fields import field_name_option, point_time_option
from camlidar.io.pose_file import read_pose_file

__all__ = ["entry_stamp", "write_pcd_binary"]


def write_pcd_binary(path: str | Path, cloud: PointCloud) -> Path:
    """Write a cloud as binary PCD (float64 x y z [intensity] [time], int32 [ring])."""
    cols: list[tuple[str, np.ndarray, str]] = [
        ("x", cloud.xyz[:, 0], "<f8"),
        ("y", cloud.xyz[:, 1], "<f8"),
        ("z", cloud.xyz[:, 2], "<f8"),
    ]
    if cloud.intensity is not None:
        cols.append(("intensity", cloud.intensity, "<f8"))
    if cloud.time is not None:
        cols.append(("time", cloud.time, "<f8"))
    if cloud.ring is not None:
        cols.append(("ring", cloud.ring, "<i4"))
    dt = np.dtype([(n, t) for n, _, t in cols])
    arr = np.zeros(len(cloud), dtype=dt)
    for n, v, _ in cols:
        arr[n] = v
    types = " ".join("I" if t == "<i4" else "F" for _, _, t in cols)
    sizes = " ".join("4" if t == "<i4" else "8" for _, _, t in cols)
    header = (
        "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\n"
        f"FIELDS {' '.join(n for n, _, _ in cols)}\nSIZE {sizes}\nTYPE {types}\n"
        f"COUNT {' '.join('1' for _ in cols)}\nWIDTH {len(cloud)}\nHEIGHT 1\n"
        f"VIEWPOINT 0 0 0 1 0 0 0\nPOINTS {len(cloud)}\nDATA binary\n"
    )

    def write(fh: IO[bytes]) -> None:
        fh.write(header.encode("ascii"))
        fh.write(arr.tobytes())

    return write_atomic(path, write)


def _matrix(v: Any, what: str) -> np.ndarray:
    try:
        a = np.array(v, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputFormatError(f"dataset field {what}: not a 4x4 matrix") from None
    if a.shape != (4, 4):
        raise InputFormatError(f"dataset field {what}: expected 4x4, got shape {a.shape}")
    return a


def _twist(v: Any) -> np.ndarray:
    try:
        a = np.array(v, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputFormatError("dataset field lidar_twist_at_image: not 6 numbers") from None
    if a.shape != (6,):
        raise InputFormatError(
            f"dataset field lidar_twist_at_image: expected 6 numbers, got shape {a.shape}")
    return a


def _cameras(fields: Mapping[str, Any], folder: Path
             ) -> tuple[tuple[PinholeCamera | FisheyeCamera, ...], tuple[np.ndarray, ...]]:
    """The cameras and their ``T_cam_rig``: ``cameras`` is a list of camera dicts or camera
    files (one camera each, ``cam{i}`` by position), or one camera file (a Kalibr camchain
    names its cameras and gives their transforms); ``T_cam_rig`` is needed for several
    cameras unless a camchain gave it or their files are ROS camera_info files of one stereo
    calibration (:func:`~camlidar.io.camera_file.stereo_rig_from_ros`)."""
    where = f"{folder}/dataset.yaml"
    spec = fields["cameras"]
    from_file: tuple[np.ndarray, ...] | None = None
    if isinstance(spec, str):
        cams, from_file = read_camera_file(folder / spec)
    elif isinstance(spec, list) and spec:
        out: list[PinholeCamera | FisheyeCamera] = []
        for i, c in enumerate(spec):
            out.append(
                read_one_camera(folder / c, f"cam{i}", f"{where}: cameras[{i}]",
                                "name the camchain itself as cameras, or one camera's file "
                                "per entry")
                if isinstance(c, str) else camera_from_dict(c))
        cams = tuple(out)
    else:
        raise InputFormatError(
            f"{where}: cameras: expected a list of cameras (dicts or camera files) or one "
            "camera file")
    if "T_cam_rig" in fields:
        if not isinstance(fields["T_cam_rig"], list):
            raise InputFormatError(f"{where}: T_cam_rig: expected a list of 4x4 matrices")
        return cams, tuple(_matrix(T, "T_cam_rig") for T in fields["T_cam_rig"])
    if from_file is not None:
        return cams, from_file
    if len(cams) == 1:
        return cams, (np.eye(4),)
    if isinstance(spec, list) and all(isinstance(c, str) for c in spec):
        stereo = stereo_rig_from_ros([folder / c for c in spec])
        if stereo is not None:
            return cams, stereo
    raise InputFormatError(
        f"{where}: missing field 'T_cam_rig' (needed for {len(cams)} cameras; a Kalibr "
        "camchain or the ROS camera_info files of one stereo calibration give it)")


def _write(obs: ScanImageObservations, folder: Path) -> dict[str, Any]:
    if not isinstance(obs, ScanImageObservations):
        raise InputFormatError(f"scan-image writer: got {type(obs).__name__}")
    (folder / "clouds").mkdir()
    (folder / "images").mkdir()
    frames = []
    for k, fr in enumerate(obs.frames):
        label = fr.label or f"{k:04d}"
        stem = f"{k:04d}"
        cloud_rel = f"clouds/{stem}.pcd"
        write_pcd_binary(folder / cloud_rel, fr.cloud)
        imgs = []
        for img in fr.images:
            rel = f"images/{stem}_{img.frame}.png"
            write_png(folder / rel, img.pixels)
            imgs.append(rel)
        entry: dict[str, Any] = {"label": label, "stamp": float(fr.cloud.stamp),
                                 "cloud": cloud_rel, "images": imgs}
        if any(img.stamp != fr.cloud.stamp for img in fr.images):
            entry["image_stamps"] = [float(img.stamp) for img in fr.images]
        if fr.T_lidar_at_image is not None:
            entry["T_lidar_at_image"] = [np.asarray(T).tolist() for T in fr.T_lidar_at_image]
        if fr.lidar_twist_at_image is not None:
            entry["lidar_twist_at_image"] = [np.asarray(v).tolist()
                                             for v in fr.lidar_twist_at_image]
        frames.append(entry)
    out: dict[str, Any] = {
        "cameras": [camera_to_dict(c) for c in obs.cameras],
        "T_cam_rig": [np.asarray(T).tolist() for T in obs.T_cam_rig],
        "lidar_frame": obs.lidar_frame,
        "nominal": None if obs.nominal is None else np.asarray(obs.nominal).tolist(),
        "nominal_source": obs.nominal_source,
        "frames": frames,
    }
    if any(fr.cloud.time is not None for fr in obs.frames):
        # the PCD time fields hold absolute seconds, which "auto" would take as offsets
        # from the stamp when the clock starts near 0 (as the simulator's does)
        out["point_time"] = "absolute"
    return out


def entry_stamp(f: Mapping[str, Any], where: str) -> float:
    """A dataset entry's ``stamp`` in seconds (0 when left out); ``where`` names the entry
    in the InputFormatError a non-number raises (scan-image frames, board-scan views)."""
    try:
        return float(f.get("stamp", 0.0))
    except (TypeError, ValueError):
        raise InputFormatError(f"{where}: stamp {f['stamp']!r} is not a number") from None


def _stamps(f: Mapping[str, Any], n_cams: int, where: str) -> tuple[float, list[float]]:
    """A frame's cloud stamp and its images' (one per camera; default the cloud's)."""
    stamp = entry_stamp(f, where)
    raw = f.get("image_stamps")
    if raw is None:
        return stamp, [stamp] * n_cams
    if not isinstance(raw, list) or len(raw) != n_cams:
        raise InputFormatError(f"{where}: image_stamps must list one time per camera "
                               f"({n_cams}), in the cameras' order")
    try:
        out = [float(t) for t in raw]
    except (TypeError, ValueError):
        raise InputFormatError(f"{where}: image_stamps {raw!r}: not numbers") from None
    if not all(np.isfinite(out)):
        raise InputFormatError(f"{where}: image_stamps {raw!r}: not finite")
    return stamp, out


def _trajectory(fields: Mapping[str, Any], folder: Path, options: Mapping[str, Any]
                ) -> tuple[Trajectory, str] | None:
    """The lidar's poses to deskew with and their report name, or None (no ``trajectory``
    field, or option ``deskew=false``)."""
    where = f"{folder}/dataset.yaml"
    deskew = bool_option(options, "deskew")
    name = fields.get("trajectory")
    if name is None:
        if deskew:
            raise InputFormatError(f"option deskew: {where} names no trajectory (the "
                                   "lidar's poses) to deskew the sweeps with")
        if "clock_offset" in options:
            raise InputFormatError("option clock_offset: needs a dataset trajectory to "
                                   "deskew the sweeps to the images' times with")
        return None
    if deskew is False:
        if "clock_offset" in options:
            raise InputFormatError("option clock_offset: needs the sweeps deskewed "
                                   "(drop deskew=false)")
        return None
    if not isinstance(name, str):
        raise InputFormatError(f"{where}: trajectory: expected a poses file name")
    times = fields.get("trajectory_times")
    traj = read_pose_file(folder / name, None if times is None else folder / str(times),
                          world="world", body="body")
    lidar = str(fields.get("lidar_frame", "lidar"))
    return (traj.attached(fields.get("T_body_lidar", np.eye(4)), lidar, f"{where}: T_body_lidar"),
            f"trajectory {name!r}")


def _read(
    fields: Mapping[str, Any], folder: Path, options: Mapping[str, Any]
) -> ScanImageObservations:
    where_file = f"{folder}/dataset.yaml"
    for key in ("cameras", "frames"):
        if key not in fields:
            raise InputFormatError(f"{where_file}: missing field {key!r}")
    unknown = set(options) - {"frames", "max_frames", "cameras", "intensity_field", "deskew",
                              "clock_offset"}
    if unknown:
        raise InputFormatError(f"scan-image reader: unknown option(s) {sorted(unknown)}")
    cams, Ts = _cameras(fields, folder)
    lidar_frame = str(fields.get("lidar_frame", "lidar"))
    intensity_field = field_name_option(options, "intensity_field", "point-cloud")
    point_time = point_time_option(fields.get("point_time"), where_file)
    deskew = _trajectory(fields, folder, options)
    clock_offset = clock_offset_option(options.get("clock_offset"))
    entries = fields["frames"]
    if not isinstance(entries, list) or not entries:
        raise InputFormatError(f"{where_file}: frames: expected a list of frames")
    # the frames chosen first (all by default), so that a long recording's other files are
    # never read
    chosen = select_frames(options, len(entries))
    frames: list[ScanImageFrame] = []
    for i in chosen:
        f = entries[i]
        if not isinstance(f, Mapping) or "cloud" not in f or "images" not in f:
            raise InputFormatError(f"{where_file}: each frame needs cloud and images")
        where = f"{where_file}: frame {f.get('label', i)!r}"
        if not isinstance(f["images"], list) or len(f["images"]) != len(cams):
            raise InputFormatError(f"{where}: images must list one file per camera "
                                   f"({len(cams)}), in the cameras' order")
        stamp, image_stamps = _stamps(f, len(cams), where)
        cloud = read_cloud(folder / str(f["cloud"]), frame=lidar_frame, stamp=stamp,
                           intensity_field=intensity_field, point_time=point_time)
        imgs = tuple(
            Image(read_image(folder / str(p)), stamp=t, frame=c.frame)
            for p, c, t in zip(f["images"], cams, image_stamps, strict=True)
        )
        motions = f.get("T_lidar_at_image")
        if motions is not None and not isinstance(motions, list):
            raise InputFormatError(f"{where_file}: T_lidar_at_image: expected a list "
                                   "of 4x4 matrices, one per camera")
        twists = f.get("lidar_twist_at_image")
        if twists is not None and not isinstance(twists, list):
            raise InputFormatError(f"{where_file}: lidar_twist_at_image: expected a "
                                   "list of 6 numbers per camera")
        if deskew is not None and (motions is not None or twists is not None):
            raise InputFormatError(
                f"{where}: T_lidar_at_image / lidar_twist_at_image and a trajectory both "
                "give the lidar's motion; keep one (or read with deskew=false)")
        frames.append(ScanImageFrame(
            cloud, imgs, str(f.get("label", "")),
            None if motions is None else tuple(_matrix(T, "T_lidar_at_image") for T in motions),
            None if twists is None else tuple(_twist(v) for v in twists)))
    deskew_note = None
    if deskew is not None:
        clouds, motions_all, twists_all, deskew_note = deskew_sweeps_to_images(
            deskew[0], deskew[1], [f.cloud for f in frames], [f.images for f in frames],
            where_file, clock_offset)
        frames = [dataclasses.replace(f, cloud=c, T_lidar_at_image=m, lidar_twist_at_image=w)
                  for f, c, m, w in zip(frames, clouds, motions_all, twists_all, strict=True)]
    nominal = fields.get("nominal")
    obs = ScanImageObservations(
        cams,
        Ts,
        tuple(frames),
        lidar_frame,
        None if nominal is None else _matrix(nominal, "nominal"),
        str(fields.get("nominal_source", "")),
    )
    if "cameras" in options:
        obs = obs.subset(None, parse_index_list(options["cameras"], len(cams), "cameras"))
    # the same extra attributes the KITTI and bag readers set, printed by every command
    object.__setattr__(obs, "frames_report", frames_note(options, len(chosen), len(entries),
                                                         "frames"))
    object.__setattr__(obs, "deskew_report", deskew_note)
    return obs


register_format(DatasetFormat("scan-image", _write, _read))
