"""KITTI object and KITTI raw folders as scan–image observations.

Conventions (those of the KITTI devkit, written out):

* Velodyne ``.bin``: little-endian float32, N x 4 = (x, y, z, reflectance); lidar frame
  x forward, y left, z up, metres; reflectance in [0, 1].
* Images are rectified; camera i's frame is its *rectified* frame, in which
  ``pixel ~ K_i @ p_cami`` with ``K_i = P_rect_0i[:, :3]`` and no distortion.
* ``T_cami_velo = [I | K_i^-1 P_rect_0i[:, 3]] @ R_rect_00 @ Tr_velo_to_cam`` where
  ``Tr_velo_to_cam`` maps Velodyne points into the *unrectified* camera 0 and ``R_rect_00``
  rotates camera 0 into its rectified frame. So ``K_i @ T_cami_velo[:3] ==
  P_rect_0i @ R_rect_00 @ Tr_velo_to_cam``, exactly the devkit's projection.
* Object layout (``training/`` with ``calib/ velodyne/ image_2/``): calib per frame, keys
  ``P0..P3``, ``R0_rect``, ``Tr_velo_to_cam``; cameras named ``image_<i>``.
* Raw layout (a ``*_drive_XXXX_sync`` folder with ``velodyne_points/data`` and
  ``image_0<i>/data``): ``calib_cam_to_cam.txt`` (``R_rect_00``, ``P_rect_0i``, ``S_rect_0i``)
  and ``calib_velo_to_cam.txt`` (``R``, ``T``). KITTI ships them in the date folder, the
  drive's parent; copies found inside the drive folder or its ``calib/`` are used first.
  ``calib_imu_to_velo.txt`` (``R``, ``T``: ``X_velo = R X_imu + T``, the OXTS unit's frame
  into the Velodyne's), looked for in the same places, is optional: without it the lidar's
  velocity (option ``deskew``) takes the IMU's axes and origin as the Velodyne's (they are
  1.2 m and 0.9 degrees apart on 2011_09_26).
* OXTS records (``oxts/data/<frame>.txt``, 30 numbers; ``oxts/dataformat.txt``): ``roll
  pitch yaw`` (rad) at indices 3-5, ``vf vl vu`` (m/s, 8-10) the velocity along the heading,
  leftward and upward *parallel and perpendicular to the earth's surface* (a level frame:
  the IMU's turned back by roll and pitch), ``wx wy wz`` (rad/s, 17-19) the angular rates
  about the IMU's own x forward, y left, z up (``wf wl wu``, 20-22, are the level frame's;
  on drive 0005 ``wx wy wz`` equal them rotated by roll and pitch to 7e-4 rad/s).

Reader options: ``frames`` (``"0:5"``, ``"1,3,7"``, a list or an int: indices into the sorted
frame list), ``cameras`` (``2`` or ``"2,3"``: KITTI camera numbers; default 2),
``max_frames`` (at most this many of the selected frames, evenly spread over them, the first
and last included; without ``frames`` or ``max_frames`` at most
:data:`~camlidar.io.frame_selection.DEFAULT_MAX_FRAMES` of the folder's, and the
observations' ``frames_report`` says so, as for ROS bags), and for raw drives with OXTS
``deskew`` (true: move every point to where it was when the lidar faced forward, the
instant KITTI triggers the cameras, from the OXTS speed and yaw rate and the point's azimuth;
the scan's sides, 90 degrees off, are 25 ms from that instant, 8-14 cm of travel at drive
0005's 3.1-5.8 m/s); deskewed frames also carry the lidar's velocity then
(``ScanImageFrame.lidar_twist_at_image``, the same for every camera: KITTI triggers them
together), from the frame's OXTS record (:func:`oxts_lidar_twist`), and ``clock_offset``
(seconds, with ``deskew``) moves each deskewed scan on by that velocity to the instant that
far after the trigger (the images' exposure, e.g. an offset ``estimate_clock_offset``
found; first order, as the costs apply one). The calibration file's
extrinsic is returned as ``nominal`` (the search start when no initial guess is given, and
the reference for benchmarks).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from camlidar.data.scan_image import ScanImageFrame, ScanImageObservations
from camlidar.data.sensors import Image, PointCloud
from camlidar.data.sweep_motion import deskew_to_forward
from camlidar.data.time_sync import MAX_CLOCK_OFFSET_S, clock_offset_option
from camlidar.errors import InputFormatError
from camlidar.geometry import se3
from camlidar.geometry.camera import PinholeCamera
from camlidar.io.dataset import ForeignFormat, bool_option, register_foreign_format
from camlidar.io.frame_selection import (
    DEFAULT_MAX_FRAMES,
    frames_note,
    parse_index_list,
    select_frames,
)
from camlidar.io.image_file import read_image

__all__ = [
    "KittiCalibration",
    "T_cam_velo_from_projection",
    "find_raw_drive",
    "kitti_object_split",
    "oxts_lidar_twist",
    "parse_calib_text",
    "parse_index_list",
    "read_imu_to_velo",
    "read_kitti_object",
    "read_kitti_raw",
    "read_object_calibration",
    "read_raw_calibration",
    "read_velodyne_bin",
]

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class KittiCalibration:
    """What a KITTI calibration says about camera ``i``.

    Attributes:
        P_rect: {i: (3, 4) projection of rectified camera-0 points into rectified camera i}.
        R_rect_00: (3, 3) rectifying rotation of camera 0.
        T_cam0_velo: (4, 4) Velodyne -> unrectified camera 0 (``Tr_velo_to_cam``).
        sizes: {i: (width, height)} when the file states them.
    """

    P_rect: Mapping[int, F64]
    R_rect_00: F64
    T_cam0_velo: F64
    sizes: Mapping[int, tuple[int, int]]

    def K(self, i: int) -> F64:
        """(3, 3) intrinsic matrix of rectified camera ``i``."""
        return np.array(self._P(i)[:, :3], dtype=np.float64)

    def T_cam_velo(self, i: int) -> F64:
        """(4, 4) Velodyne -> rectified camera ``i``."""
        return T_cam_velo_from_projection(self._P(i), self.R_rect_00, self.T_cam0_velo)

    def _P(self, i: int) -> F64:
        if i not in self.P_rect:
            raise InputFormatError(
                f"KITTI calibration: no projection for camera {i} (has {sorted(self.P_rect)})"
            )
        return self.P_rect[i]

    def camera(self, i: int, width: int, height: int) -> PinholeCamera:
        """Distortion-free pinhole model of rectified camera ``i``, frame ``cam<i>``."""
        return PinholeCamera(self.K(i), np.zeros(5), width, height, f"cam{i}")


def T_cam_velo_from_projection(P_rect_0i: F64, R_rect_00: F64, T_cam0_velo: F64) -> F64:
    """``[I | K^-1 P[:, 3]] @ R_rect_00 @ T_cam0_velo`` as a (4, 4) rigid transform.

    ``P_rect_0i`` (3, 4), ``R_rect_00`` (3, 3), ``T_cam0_velo`` (4, 4) Velodyne -> unrectified
    camera 0. The result maps Velodyne points into rectified camera i.
    """
    P = np.asarray(P_rect_0i, dtype=np.float64)
    K = P[:, :3]
    T_shift = np.eye(4)
    T_shift[:3, 3] = np.linalg.solve(K, P[:, 3])
    R4 = np.eye(4)
    R4[:3, :3] = R_rect_00
    # Kept exactly as the product (not re-orthonormalised) so that K @ T[:3] reproduces the
    # devkit projection to round-off; the printed 7 digits make R rigid to ~1e-7 only.
    return T_shift @ R4 @ np.asarray(T_cam0_velo, dtype=np.float64)


def parse_calib_text(path: Path) -> dict[str, F64]:
    """``key: v v v`` lines of a KITTI calibration file -> {key: float64 vector}.

    Lines whose values are not numbers (``calib_time: 09-Jan-2012 ...``) are skipped.
    Non-finite numbers are kept (the field's reader refuses them by name).
    """
    try:
        text = path.read_text(encoding="utf-8", errors="strict")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputFormatError(f"{path}: cannot read KITTI calibration ({exc})") from None
    out: dict[str, F64] = {}
    for line in text.splitlines():
        key, sep, rest = line.partition(":")
        if not sep:
            continue
        try:
            vals = np.array([float(v) for v in rest.split()], dtype=np.float64)
        except ValueError:
            continue
        if vals.size:
            # non-finite values are kept: the field's reader names them (_matrix), instead
            # of calling the field missing
            out[key.strip()] = vals
    return out


def _matrix(d: Mapping[str, F64], key: str, shape: tuple[int, int], path: Path) -> F64:
    if key not in d:
        raise InputFormatError(f"{path}: missing field {key!r}")
    v = d[key]
    if v.size != shape[0] * shape[1]:
        raise InputFormatError(
            f"{path}: field {key!r} has {v.size} numbers, expected {shape[0] * shape[1]}"
        )
    if not np.all(np.isfinite(v)):
        raise InputFormatError(f"{path}: field {key!r} holds NaN or infinity")
    return v.reshape(shape)


def _rigid(R: F64, t: F64, what: str) -> F64:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t
    return se3.validate_transform(T, what, tol=1e-4)


def read_object_calibration(path: str | Path) -> KittiCalibration:
    """Calibration of one KITTI object frame (``calib/<id>.txt``)."""
    p = Path(path)
    d = parse_calib_text(p)
    P = {i: _matrix(d, f"P{i}", (3, 4), p) for i in range(4) if f"P{i}" in d}
    if not P:
        raise InputFormatError(f"{p}: no projection matrices P0..P3")
    R0 = _matrix(d, "R0_rect", (3, 3), p)
    Tr = _matrix(d, "Tr_velo_to_cam", (3, 4), p)
    return KittiCalibration(P, R0, _rigid(Tr[:, :3], Tr[:, 3], f"{p} Tr_velo_to_cam"), {})


def _raw_calib_dir(drive: Path) -> Path:
    for cand in (drive, drive / "calib", drive.parent):
        if (cand / "calib_cam_to_cam.txt").is_file() and (cand / "calib_velo_to_cam.txt").is_file():
            return cand
    raise InputFormatError(
        f"{drive}: calib_cam_to_cam.txt / calib_velo_to_cam.txt not found in the drive folder, "
        "its calib/ or its parent (the date folder)"
    )


def read_raw_calibration(drive: str | Path) -> KittiCalibration:
    """Calibration of a KITTI raw drive (files in the drive folder, its calib/ or its parent)."""
    folder = _raw_calib_dir(Path(drive))
    c2c = folder / "calib_cam_to_cam.txt"
    v2c = folder / "calib_velo_to_cam.txt"
    dc = parse_calib_text(c2c)
    dv = parse_calib_text(v2c)
    P = {i: _matrix(dc, f"P_rect_0{i}", (3, 4), c2c) for i in range(4) if f"P_rect_0{i}" in dc}
    if not P:
        raise InputFormatError(f"{c2c}: no rectified projections P_rect_0i")
    sizes = {}
    for i in P:
        s = dc.get(f"S_rect_0{i}")
        if s is not None and s.size == 2:
            if not (np.all(np.isfinite(s)) and np.all(s >= 1)):
                raise InputFormatError(f"{c2c}: field 'S_rect_0{i}' is no image size: {s}")
            sizes[i] = (round(float(s[0])), round(float(s[1])))
    R0 = _matrix(dc, "R_rect_00", (3, 3), c2c)
    R = _matrix(dv, "R", (3, 3), v2c)
    T = _matrix(dv, "T", (1, 3), v2c)[0]
    return KittiCalibration(P, R0, _rigid(R, T, f"{v2c} [R|T]"), sizes)


def read_imu_to_velo(drive: str | Path) -> F64 | None:
    """(4, 4) ``T_velo_imu`` (OXTS unit -> Velodyne) of a raw drive from
    ``calib_imu_to_velo.txt`` (drive folder, its calib/ or its parent), or None without one."""
    d = Path(drive)
    for cand in (d, d / "calib", d.parent):
        f = cand / "calib_imu_to_velo.txt"
        if f.is_file():
            dv = parse_calib_text(f)
            return _rigid(_matrix(dv, "R", (3, 3), f), _matrix(dv, "T", (1, 3), f)[0],
                          f"{f} [R|T]")
    return None


def read_velodyne_bin(path: str | Path, frame: str = "lidar", stamp: float = 0.0) -> PointCloud:
    """A Velodyne ``.bin`` (float32 N x 4: x, y, z, reflectance) as a :class:`PointCloud`."""
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise InputFormatError(f"{p}: cannot read ({exc})") from None
    if len(raw) == 0:
        raise InputFormatError(f"{p}: empty Velodyne file (no points)")
    if len(raw) % 16:
        raise InputFormatError(
            f"{p}: {len(raw)} bytes is not a whole number of 16-byte points "
            "(float32 x, y, z, reflectance): the file is truncated or not a KITTI scan"
        )
    a = np.frombuffer(raw, dtype="<f4").reshape(-1, 4)
    if not np.all(np.isfinite(a)):
        raise InputFormatError(f"{p}: contains NaN or infinite values: not a KITTI scan")
    if np.abs(a[:, :3]).max() > 1e4:
        raise InputFormatError(f"{p}: coordinates beyond 10 km: not a KITTI scan (wrong format?)")
    return PointCloud(
        xyz=a[:, :3].astype(np.float64),
        intensity=a[:, 3].astype(np.float64),
        stamp=stamp,
        frame=frame,
    )


# --- layout detection --------------------------------------------------------------------


def kitti_object_split(path: Path) -> Path | None:
    """The folder holding ``calib/ velodyne/ image_<i>/`` under ``path``, or ``None``."""
    for cand in (
        path,
        path / "training",
        path / "object" / "training",
        path / "data" / "object" / "training",
        path / "testing",
    ):
        if (
            (cand / "calib").is_dir()
            and (cand / "velodyne").is_dir()
            and any((cand / f"image_{i}").is_dir() for i in range(4))
        ):
            return cand
    return None


def _is_drive(p: Path) -> bool:
    return (p / "velodyne_points" / "data").is_dir() and any(
        (p / f"image_0{i}" / "data").is_dir() for i in range(4)
    )


def find_raw_drive(path: Path) -> Path | None:
    """The KITTI raw drive folder at or (up to 3 levels) below ``path`` when it is unique."""
    if _is_drive(path):
        return path
    if not path.is_dir():
        return None
    found: list[Path] = []
    level = [path]
    for _ in range(3):
        nxt: list[Path] = []
        for d in level:
            try:
                subs = sorted(x for x in d.iterdir() if x.is_dir() and not x.name.startswith("."))
            except OSError:
                continue
            for s in subs:
                if _is_drive(s):
                    found.append(s)
                else:
                    nxt.append(s)
        if found:
            break
        level = nxt
    return found[0] if len(found) == 1 else None


# --- options -----------------------------------------------------------------------------


def _check_options(options: Mapping[str, Any]) -> None:
    known = {"frames", "cameras", "camera", "max_frames", "deskew", "clock_offset"}
    unknown = set(options) - known
    if unknown:
        raise InputFormatError(
            f"KITTI reader: unknown option(s) {sorted(unknown)} "
            "(options: frames, cameras, max_frames, deskew, clock_offset)"
        )
    bool_option(options, "deskew")


def _clock_offset(options: Mapping[str, Any]) -> float:
    """Option ``clock_offset`` (seconds, raw drives with ``deskew``), 0 when not given."""
    raw = options.get("clock_offset")
    if raw is None:
        return 0.0
    if isinstance(raw, bool) or not isinstance(raw, (int, float)):  # numbers only here
        raise InputFormatError(f"option clock_offset: expected a finite number of seconds "
                               f"within +-{MAX_CLOCK_OFFSET_S:g}, got {raw!r}")
    offset = clock_offset_option(raw)
    if not options.get("deskew", False):
        raise InputFormatError(
            "option clock_offset: moves the deskewed scans on by the OXTS motion; give "
            "deskew=true too")
    return offset


def _select(
    names: list[str], options: Mapping[str, Any], where: Path
) -> tuple[list[int], list[int], str | None]:
    """Frame indices, KITTI camera numbers and the frames note (None when all are used)."""
    _check_options(options)
    n = len(names)
    if n == 0:
        raise InputFormatError(f"{where}: no Velodyne scans found")
    # A full raw drive has hundreds of frames (3 GB of float images for 1000 at two
    # cameras); 20 spread over it reach the accuracy targets (docs/targetless.md, "Which frames").
    frames = select_frames(options, n, DEFAULT_MAX_FRAMES)
    cam_opt = options.get("cameras", options.get("camera", 2))
    cams = parse_index_list(cam_opt, 4, "cameras")
    if not cams or any(not 0 <= c <= 3 for c in cams) or len(set(cams)) != len(cams):
        raise InputFormatError(
            f"option cameras: expected distinct KITTI cameras 0..3, got {cam_opt!r}"
        )
    return frames, cams, frames_note(options, len(frames), n, "frames")


def _with_frames_report(obs: ScanImageObservations, note: str | None) -> ScanImageObservations:
    # the same extra attribute the ROS bag reader sets, printed by every command reading DATA
    object.__setattr__(obs, "frames_report", note)
    return obs


def _rig(
    calib: KittiCalibration, cams: list[int], sizes: Mapping[int, tuple[int, int]]
) -> tuple[tuple[PinholeCamera, ...], tuple[F64, ...], F64]:
    cameras = tuple(calib.camera(i, *sizes[i]) for i in cams)
    T0 = _rigid_part(calib.T_cam_velo(cams[0]))
    T0_inv = se3.inverse(T0)
    T_cam_rig = tuple(
        np.eye(4) if k == 0 else _rigid_part(_rigid_part(calib.T_cam_velo(i)) @ T0_inv)
        for k, i in enumerate(cams)
    )
    return cameras, T_cam_rig, T0


def _rigid_part(T: F64) -> F64:
    """Nearest rigid transform (rotation block projected onto SO(3))."""
    U, _, Vt = np.linalg.svd(T[:3, :3])
    out = T.copy()
    out[:3, :3] = U @ Vt
    return out


def _image(path: Path, frame: str, size: tuple[int, int] | None) -> Image:
    px = read_image(path)
    if size is not None and (px.shape[1], px.shape[0]) != size:
        raise InputFormatError(
            f"{path}: image is {px.shape[1]}x{px.shape[0]} but the calibration says "
            f"{size[0]}x{size[1]}"
        )
    return Image(px, frame=frame)


# --- readers -----------------------------------------------------------------------------


def read_kitti_object(
    path: str | Path, options: Mapping[str, Any] | None = None
) -> ScanImageObservations:
    """Scan–image observations from a KITTI object split (``training/`` or a parent of it).

    All selected frames must share one calibration (the object split mixes recording days);
    select frames with ``frames=...`` otherwise.
    """
    options = dict(options or {})
    root = kitti_object_split(Path(path))
    if root is None:
        raise InputFormatError(f"{path}: not a KITTI object folder (calib/, velodyne/, image_<i>/)")
    for key in ("deskew", "clock_offset"):
        if options.get(key):  # the object split has no OXTS: nothing to move the scans by
            raise InputFormatError(f"option {key}: for KITTI raw drives (OXTS); the object "
                                   "split has no vehicle motion")
    bins = sorted((root / "velodyne").glob("*.bin"))
    frames, cams, note = _select([b.stem for b in bins], options, root)
    calibs: dict[str, KittiCalibration] = {}
    for k in frames:
        stem = bins[k].stem
        calibs[stem] = read_object_calibration(root / "calib" / f"{stem}.txt")
    first = calibs[bins[frames[0]].stem]
    for stem, c in calibs.items():
        same = np.allclose(c.T_cam0_velo, first.T_cam0_velo, atol=1e-9) and all(
            i in c.P_rect and np.allclose(c.P_rect[i], first.P_rect[i], atol=1e-9) for i in cams
        )
        if not same:
            raise InputFormatError(
                f"{root}: frame {stem} has a different calibration from frame "
                f"{bins[frames[0]].stem}; choose frames of one recording day "
                "(data option frames=...)"
            )
    sizes: dict[int, tuple[int, int]] = {}
    out_frames = []
    for k in frames:
        stem = bins[k].stem
        images = []
        for i in cams:
            img_path = root / f"image_{i}" / f"{stem}.png"
            img = _image(img_path, f"cam{i}", sizes.get(i))
            sizes.setdefault(i, (img.shape[1], img.shape[0]))
            images.append(img)
        out_frames.append(ScanImageFrame(read_velodyne_bin(bins[k]), tuple(images), stem))
    cameras, T_cam_rig, T0 = _rig(first, cams, sizes)
    return _with_frames_report(ScanImageObservations(
        cameras, T_cam_rig, tuple(out_frames), "lidar", T0, "KITTI calibration file"
    ), note)


def read_kitti_raw(
    path: str | Path, options: Mapping[str, Any] | None = None
) -> ScanImageObservations:
    """Scan–image observations from a KITTI raw drive folder (``*_drive_XXXX_sync``)."""
    options = dict(options or {})
    drive = find_raw_drive(Path(path))
    if drive is None:
        raise InputFormatError(
            f"{path}: not a KITTI raw drive (velodyne_points/data, image_0i/data)"
        )
    bins = sorted((drive / "velodyne_points" / "data").glob("*.bin"))
    frames, cams, note = _select([b.stem for b in bins], options, drive)
    calib = read_raw_calibration(drive)
    sizes = dict(calib.sizes)
    deskew = bool(options.get("deskew", False))
    offset = _clock_offset(options)
    T_velo_imu = read_imu_to_velo(drive) if deskew else None
    out_frames = []
    for k in frames:
        stem = bins[k].stem
        images = []
        for i in cams:
            img_path = drive / f"image_0{i}" / "data" / f"{stem}.png"
            if not img_path.is_file():
                raise InputFormatError(f"{img_path}: image missing for scan {stem}")
            img = _image(img_path, f"cam{i}", sizes.get(i))
            sizes.setdefault(i, (img.shape[1], img.shape[0]))
            images.append(img)
        cloud = read_velodyne_bin(bins[k])
        twists = None
        if deskew:
            # KITTI triggers the cameras when the lidar faces forward; the images' own stamps
            # come about 10 ms later and are not the exposure (deskewing to them moved the
            # fitted extrinsic 4-8 cm along the optical axis, docs/targetless.md). The HDL-64E
            # sweeps clockwise seen from above.
            # the frame's OXTS record, read once: forward speed vf and yaw rate wz for the
            # deskew, all of it for the lidar's velocity
            rec = _oxts_record(drive, int(stem), 20)
            cloud = deskew_to_forward(cloud, rec[8], rec[19], clockwise=True)
            # one trigger for every camera: the lidar's velocity at it, once per camera
            twist = _oxts_twist(rec, drive, int(stem), T_velo_imu)
            twists = tuple(twist.copy() for _ in cams)
            if offset:
                # the images exposed `offset` after the trigger: on by the velocity then
                # (first order, as the histogram costs apply an estimated offset)
                moved = se3.transform_points(se3.se3_exp(-offset * twist), cloud.xyz)
                cloud = dataclasses.replace(cloud, xyz=moved)
        out_frames.append(ScanImageFrame(cloud, tuple(images), stem, None, twists))
    cameras, T_cam_rig, T0 = _rig(calib, cams, sizes)
    return _with_frames_report(ScanImageObservations(
        cameras, T_cam_rig, tuple(out_frames), "lidar", T0, "KITTI calibration file"
    ), note)


def _oxts_record(drive: Path, index: int, fields: int) -> list[float]:
    """The numbers of OXTS record ``index``; at least ``fields`` of them."""
    p = drive / "oxts" / "data" / f"{index:010d}.txt"
    try:
        v = [float(x) for x in p.read_text(encoding="utf-8").split()]
    except (OSError, ValueError) as exc:
        raise InputFormatError(f"{p}: cannot read OXTS record ({exc})") from None
    if len(v) < fields:
        raise InputFormatError(f"{p}: OXTS record has {len(v)} fields, expected 30")
    return v


def _oxts_twist(v: list[float], drive: Path, index: int, T_velo_imu: F64 | None) -> F64:
    """:func:`oxts_lidar_twist` of ``v``, drive ``drive``'s OXTS record ``index`` (its
    numbers through ``wz``, index 19, must be finite)."""
    if not np.all(np.isfinite(v[:20])):
        raise InputFormatError(f"{drive / 'oxts' / 'data' / f'{index:010d}.txt'}: OXTS "
                               "record has NaN or infinite values")
    return oxts_lidar_twist(v, T_velo_imu)


def oxts_lidar_twist(record: list[float] | F64, T_velo_imu: F64 | None) -> F64:
    """(6,) the Velodyne's velocity ``(v, omega)`` in its own frame (x forward, y left, z up;
    m/s, rad/s) from one OXTS record (module docstring: its numbers in file order).

    The OXTS unit's own velocity in its axes is ``v_imu = (Ry(pitch) Rx(roll))^T (vf, vl,
    vu)`` (the level frame's velocity turned into the IMU's; the devkit's ``R = Rz(yaw)
    Ry(pitch) Rx(roll)`` maps IMU axes into the world), its angular velocity ``w_imu = (wx,
    wy, wz)``. The Velodyne, rigidly mounted at ``T_velo_imu = [R | T]``
    (``calib_imu_to_velo.txt``), moves with ``w_velo = R w_imu`` and, its origin sitting at
    ``r = -R^T T`` in IMU coordinates, ``v_velo = R (v_imu + w_imu x r) = R v_imu + T x (R
    w_imu)``: exactly ``Ad(T_velo_imu) (v_imu, w_imu)``, no first-order step (on drive 0005
    the 1.2 m lever arm adds up to 0.12 m/s forward and 0.22 m/s sideways in the turns). With
    ``T_velo_imu`` None (no calibration file) the IMU's axes and origin are taken as the
    Velodyne's: ``(v_imu, w_imu)`` as it is.
    """
    v = np.asarray(record, dtype=np.float64).reshape(-1)
    if v.size < 20:
        raise InputFormatError(f"OXTS record: {v.size} numbers, expected 30")
    roll, pitch = float(v[3]), float(v[4])
    R_level_imu = se3.so3_exp([0.0, pitch, 0.0]) @ se3.so3_exp([roll, 0.0, 0.0])
    xi_imu = np.concatenate([R_level_imu.T @ v[8:11], v[17:20]])
    if T_velo_imu is None:
        return xi_imu
    return np.asarray(se3.adjoint(T_velo_imu) @ xi_imu, dtype=np.float64)


def _detect_object(p: Path) -> bool:
    return p.is_dir() and kitti_object_split(p) is not None


def _detect_raw(p: Path) -> bool:
    return p.is_dir() and find_raw_drive(p) is not None


register_foreign_format(
    ForeignFormat("kitti-object", "scan-image", _detect_object, read_kitti_object)
)
register_foreign_format(ForeignFormat("kitti-raw", "scan-image", _detect_raw, read_kitti_raw))
