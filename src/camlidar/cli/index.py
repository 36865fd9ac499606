"""``camlidar index FOLDER --clouds GLOB --images GLOB [GLOB ...] --camera FILE [FILE ...]``:
write ``FOLDER/dataset.yaml`` over a user's own clouds and images, paired by the stamps in
their file names (:mod:`camlidar.io.file_index`)."""

from __future__ import annotations

import argparse
import math
from pathlib import Path


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("folder", metavar="FOLDER",
                   help="the recording's folder; dataset.yaml is written there")
    p.add_argument("--clouds", required=True, metavar="GLOB",
                   help="glob of the cloud files inside FOLDER, e.g. 'lidar/*.pcd' (.pcd, .ply, "
                        "KITTI .bin), named by time (1700000000.123456.pcd, ...ns.pcd, "
                        "1700000000_123456789.pcd) or frame number (000123.pcd)")
    p.add_argument("--images", required=True, nargs="+", metavar="GLOB",
                   help="glob of each camera's images inside FOLDER, camera 0 first")
    p.add_argument("--camera", required=True, nargs="+", metavar="FILE",
                   help="the camera file, relative to FOLDER or absolute: a ROS camera_info "
                        "YAML for one camera, a Kalibr camchain for one or several, or the "
                        "ROS camera_info files of a stereo calibration, camera 0 first")
    p.add_argument("--tolerance", type=float, default=0.05, metavar="S",
                   help="seconds within which an image and a cloud pair up (default 0.05, "
                        "half a 10 Hz sweep)")
    p.add_argument("--init", metavar="FILE",
                   help="a result file whose first extrinsic (T_cam0_lidar) is the starting "
                        "guess (else give --init to calibrate)")
    p.add_argument("--trajectory", metavar="FILE",
                   help="poses of the lidar, or of a body it is mounted on (--body-lidar), as a "
                        "TUM file inside FOLDER: every sweep is then deskewed to its image's "
                        "time from its points' time field")
    p.add_argument("--body-lidar", metavar="X,Y,Z,ROLL,PITCH,YAW",
                   help="with --trajectory: the lidar in the body's frame (T_body_lidar), "
                        "metres and radians as xyz_rpy (default: the poses are the lidar's)")
    p.add_argument("--board", metavar="COLS,ROWS,SQUARE",
                   help="checkerboard views for checkerboard-3d instead (kind board-scan): "
                        "the board's inner corners (OpenCV's pattern size) and square, "
                        "metres, e.g. 7,5,0.1; one camera")
    p.add_argument("--force", action="store_true", help="replace an existing dataset.yaml")


def run(args: argparse.Namespace) -> int:
    import numpy as np
    import yaml

    from camlidar.errors import InputFormatError
    from camlidar.io.atomic import write_text_atomic
    from camlidar.io.calibration_file import load_result
    from camlidar.io.camera_file import read_camera_file, stereo_rig_from_ros
    from camlidar.io.file_index import index_files

    folder = Path(args.folder)
    if not folder.is_dir():
        raise InputFormatError(f"{folder}: not a folder")
    out = folder / "dataset.yaml"
    if out.exists() and not args.force:
        raise InputFormatError(f"{out} exists (--force replaces it)")
    n_cams = len(args.images)
    # the camera files read now, so that a wrong one fails before anything is written
    counts = [len(read_camera_file(folder / f)[0]) for f in args.camera]
    if len(args.camera) > 1:
        if len(args.camera) != n_cams or any(c != 1 for c in counts):
            raise InputFormatError(
                f"--camera: {len(args.camera)} files for {n_cams} image pattern(s): give one "
                "camera file per pattern (ROS camera_info files of a stereo calibration) or "
                "one Kalibr camchain")
        if stereo_rig_from_ros([folder / f for f in args.camera]) is None:
            raise InputFormatError(
                "--camera: these camera_info files do not say how the cameras sit (no "
                "rectification_matrix and projection_matrix of one stereo calibration); "
                "give a Kalibr camchain of the rig")
    elif counts[0] != n_cams:
        raise InputFormatError(
            f"--camera: {n_cams} image pattern(s) need "
            + ("one camera file" if n_cams == 1 else
               f"one Kalibr camchain of {n_cams} cameras, or the ROS camera_info files of "
               "one stereo calibration, one per camera")
            + f"; {args.camera[0]} holds {counts[0]}")
    cameras: str | list[str] = args.camera[0] if len(args.camera) == 1 else list(args.camera)
    board = None if args.board is None else _board(args.board, n_cams, args.init)
    motion = _motion(folder, args.trajectory, args.body_lidar, board is not None)
    nominal = None
    if args.init:
        nominal = np.asarray(load_result(args.init).primary.T).tolist()
    index = index_files(folder, args.clouds, args.images, args.tolerance)
    doc: dict[str, object] = {"camlidar_dataset": 1}
    if board is None:
        doc.update(kind="scan-image", cameras=cameras, nominal=nominal,
                   nominal_source=f"--init {args.init}" if args.init else "", **motion,
                   frames=index.frames)
        hint = ("mi", "" if nominal is not None else " --init GUESS.yaml")
    else:
        # one view per frame: the board stands still, so the image's own stamp is not kept
        views = [{k: f[k] for k in ("label", "stamp", "cloud") if k in f}
                 | {"image": f["images"][0]} for f in index.frames]
        doc.update(kind="board-scan", camera=args.camera[0], board=board, views=views)
        hint = ("checkerboard-3d", "")
    write_text_atomic(out, yaml.safe_dump(doc, sort_keys=False, default_flow_style=None))
    print(index.summary())
    print(f"wrote {out}")
    print(f"next: camlidar calibrate {hint[0]} {folder}{hint[1]} -o result.yaml")
    return 0


def _board(text: str, n_cams: int, init: str | None) -> dict[str, float | int]:
    """``--board COLS,ROWS,SQUARE`` as the board-scan reader's ``board`` field."""
    from camlidar.errors import InputFormatError

    parts = text.split(",")
    try:
        cols, rows, square = int(parts[0]), int(parts[1]), float(parts[2])
    except (ValueError, IndexError):
        raise InputFormatError(f"--board: expected COLS,ROWS,SQUARE (e.g. 7,5,0.1), got "
                               f"{text!r}") from None
    if len(parts) != 3 or cols < 2 or rows < 2 or not square > 0:
        raise InputFormatError(f"--board: expected at least 2 x 2 inner corners and a "
                               f"positive square in metres, got {text!r}")
    if n_cams != 1:
        raise InputFormatError("--board: board views are seen by one camera (one --images)")
    if init is not None:
        raise InputFormatError("--init: checkerboard-3d needs no starting guess")
    return {"cols": cols, "rows": rows, "square": square}


def _motion(folder: Path, trajectory: str | None, body_lidar: str | None, board: bool
            ) -> dict[str, object]:
    """``--trajectory`` / ``--body-lidar`` as the scan-image reader's fields (the poses read
    now, so that a wrong file fails before anything is written)."""
    from camlidar.errors import InputFormatError
    from camlidar.geometry import se3
    from camlidar.io.pose_file import read_pose_file

    if trajectory is None:
        if body_lidar is not None:
            raise InputFormatError("--body-lidar: needs --trajectory (the body's poses)")
        return {}
    if board:
        raise InputFormatError("--trajectory: board views stand still; drop it with --board")
    read_pose_file(folder / trajectory)
    out: dict[str, object] = {"trajectory": trajectory}
    if body_lidar is not None:
        try:
            v = [float(x) for x in body_lidar.split(",")]
        except ValueError:
            v = []
        if len(v) != 6 or not all(map(math.isfinite, v)):
            raise InputFormatError(f"--body-lidar: expected X,Y,Z,ROLL,PITCH,YAW (metres, "
                                   f"radians), got {body_lidar!r}")
        out["T_body_lidar"] = se3.transform_from_xyz_rpy(v).tolist()
    return out
