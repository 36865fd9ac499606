"""Dataset kind ``motion-lrf``: camera images, LRF scans, odometry and ego-motions on disk.

``dataset.yaml`` fields (all optional except that something must be present)::

    camera: {model, width, height, K, dist, frame}     # camlidar.geometry.camera dict
    camera_frame: cam0
    lrf_frame: lrf
    images: [{file: images/000000.png, stamp: 0.0}, ...]
    scans: scans.npz              # angles, ranges, offsets (K+1,), stamps (K,)
    motions: motions.npz          # camera (M,4,4) and/or laser (M,4,4): T_k_k'
    odometry: {file: odometry.npz, world: odom, body: lrf}   # stamps (N,), T_world_body
    camera_poses: cam_poses.txt   # user pose files, TUM format: t x y z qx qy qz qw
    laser_poses: lrf_poses.txt    # (poses of the camera / LRF in any fixed frame)

With ``camera_poses`` and ``laser_poses`` the motions are the relative motions between
consecutive camera poses, the laser pose being interpolated at each camera stamp.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from camlidar.data.motion_lrf import MotionLrfObservations
from camlidar.data.sensors import Image, LaserScan
from camlidar.data.trajectory import Trajectory
from camlidar.errors import InputFormatError
from camlidar.geometry import se3
from camlidar.io.dataset import DatasetFormat, register_format
from camlidar.io.image_file import read_image, write_png
from camlidar.io.npz import load_npz, save_npz
from camlidar.io.pose_file import read_tum

__all__ = ["read_motion_lrf", "read_tum_poses", "write_motion_lrf"]

KIND = "motion-lrf"


def write_motion_lrf(obs: MotionLrfObservations, folder: Path) -> dict[str, Any]:
    """Write the data files of ``obs`` into ``folder``; return the ``dataset.yaml`` fields."""
    from camlidar.geometry.camera import camera_to_dict

    fields: dict[str, Any] = {"camera_frame": obs.camera_frame, "lrf_frame": obs.lrf_frame}
    if obs.camera is not None:
        fields["camera"] = camera_to_dict(obs.camera)
    if obs.images:
        (folder / "images").mkdir()
        entries = []
        for k, img in enumerate(obs.images):
            name = f"images/{k:06d}.png"
            write_png(folder / name, img.pixels)
            entries.append({"file": name, "stamp": float(img.stamp)})
        fields["images"] = entries
    if obs.scans:
        sizes = [s.angles.shape[0] for s in obs.scans]
        offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        arrays: dict[str, NDArray[Any]] = {
            "angles": np.concatenate([s.angles for s in obs.scans]),
            "ranges": np.concatenate([s.ranges for s in obs.scans]),
            "offsets": offsets,
            "stamps": np.array([s.stamp for s in obs.scans]),
        }
        if all(s.intensities is not None for s in obs.scans):
            arrays["intensities"] = np.concatenate(
                [np.asarray(s.intensities) for s in obs.scans]
            )
        save_npz(folder / "scans.npz", **arrays)
        fields["scans"] = "scans.npz"
    motions: dict[str, NDArray[Any]] = {}
    if obs.camera_motions is not None:
        motions["camera"] = np.asarray(obs.camera_motions)
    if obs.laser_motions is not None:
        motions["laser"] = np.asarray(obs.laser_motions)
    if motions:
        save_npz(folder / "motions.npz", **motions)
        fields["motions"] = "motions.npz"
    if obs.odometry is not None:
        save_npz(folder / "odometry.npz", stamps=obs.odometry.stamps,
                  T_world_body=obs.odometry.T_world_body)
        fields["odometry"] = {"file": "odometry.npz", "world": obs.odometry.world,
                              "body": obs.odometry.body}
    return fields


def read_tum_poses(path: Path) -> Trajectory:
    """A TUM-format pose file (``t x y z qx qy qz qw`` per line, ``#`` comments), named after
    its file: :func:`camlidar.io.pose_file.read_tum` (unit quaternions, increasing stamps)."""
    if not path.is_file():
        raise InputFormatError(f"{path}: no such pose file")
    return read_tum(path, world="world", body=path.stem)


def _relative(P: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.array([se3.inverse(P[k]) @ P[k + 1] for k in range(P.shape[0] - 1)])


def read_motion_lrf(
    fields: Mapping[str, Any], folder: Path, options: Mapping[str, Any]
) -> MotionLrfObservations:
    """Inverse of :func:`write_motion_lrf` (plus user pose files); no options are used."""
    from camlidar.geometry.camera import camera_from_dict

    cam_frame = str(fields.get("camera_frame", "cam0"))
    lrf_frame = str(fields.get("lrf_frame", "lrf"))
    camera = camera_from_dict(fields["camera"]) if fields.get("camera") else None
    images = []
    for k, e in enumerate(fields.get("images") or []):
        if not isinstance(e, Mapping) or "file" not in e:
            raise InputFormatError(f"dataset.yaml images[{k}]: needs 'file' and 'stamp'")
        images.append(Image(read_image(folder / str(e["file"])), float(e.get("stamp", k)),
                            cam_frame))
    scans = []
    if fields.get("scans"):
        z = load_npz(folder / str(fields["scans"]), ("angles", "ranges", "offsets", "stamps"))
        off = z["offsets"].astype(np.int64)
        if off.shape[0] != z["stamps"].shape[0] + 1 or off[-1] != z["angles"].shape[0]:
            raise InputFormatError(f"{folder / str(fields['scans'])}: offsets do not match")
        inten = z.get("intensities")
        for k in range(off.shape[0] - 1):
            sl = slice(int(off[k]), int(off[k + 1]))
            scans.append(LaserScan(z["angles"][sl], z["ranges"][sl],
                                   None if inten is None else inten[sl],
                                   float(z["stamps"][k]), lrf_frame))
    cm = lm = None
    if fields.get("motions"):
        z = load_npz(folder / str(fields["motions"]), ())
        cm, lm = z.get("camera"), z.get("laser")
    if fields.get("camera_poses") or fields.get("laser_poses"):
        if not (fields.get("camera_poses") and fields.get("laser_poses")):
            raise InputFormatError("dataset.yaml: camera_poses and laser_poses go together")
        cam_traj = read_tum_poses(folder / str(fields["camera_poses"]))
        lrf_traj = read_tum_poses(folder / str(fields["laser_poses"]))
        cm = _relative(cam_traj.T_world_body)
        lm = _relative(lrf_traj.interpolate(cam_traj.stamps))
    odometry = None
    if fields.get("odometry"):
        od = fields["odometry"]
        if not isinstance(od, Mapping) or "file" not in od:
            raise InputFormatError("dataset.yaml odometry: needs 'file'")
        z = load_npz(folder / str(od["file"]), ("stamps", "T_world_body"))
        odometry = Trajectory(z["stamps"], z["T_world_body"], str(od.get("world", "odom")),
                              str(od.get("body", lrf_frame)))
    return MotionLrfObservations(
        camera=camera, images=tuple(images), scans=tuple(scans), camera_motions=cm,
        laser_motions=lm, odometry=odometry, camera_frame=cam_frame, lrf_frame=lrf_frame,
    )


register_format(DatasetFormat(KIND, write_motion_lrf, read_motion_lrf))
