"""Dataset kind ``board-scan``: checkerboard views by a camera and a 3D laser.

``dataset.yaml`` fields::

    camera: camera dict of camlidar.geometry.camera.camera_to_dict
    board: {cols, rows, square}   # inner corners (OpenCV patternSize order) and metres
    lidar_frame: lidar
    views: [{label, stamp, cloud: clouds/<k>.pcd, image: images/<k>.png}]

The writer's clouds are binary PCD (float64 ``x y z`` in the laser frame, metres, plus the
optional fields of :func:`camlidar.io.scan_image_dataset.write_pcd_binary`), its images grey
or RGB PNG; both round-trip exactly. The reader takes any cloud ``io.cloud_file.read_cloud``
reads and any image OpenCV reads (README, "Your own files").
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from camlidar.data.board_scan import BoardScanObservations, BoardScanView, CheckerboardSpec
from camlidar.data.sensors import Image
from camlidar.errors import InputFormatError
from camlidar.geometry.camera import camera_from_dict, camera_to_dict
from camlidar.io.camera_file import read_one_camera
from camlidar.io.cloud_file import read_cloud
from camlidar.io.dataset import DatasetFormat, register_format
from camlidar.io.image_file import read_image, write_png
from camlidar.io.scan_image_dataset import entry_stamp, write_pcd_binary

__all__: list[str] = []


def _write(obs: BoardScanObservations, folder: Path) -> dict[str, Any]:
    if not isinstance(obs, BoardScanObservations):
        raise InputFormatError(f"board-scan writer: got {type(obs).__name__}")
    (folder / "clouds").mkdir()
    (folder / "images").mkdir()
    views = []
    for k, v in enumerate(obs.views):
        cloud_rel, image_rel = f"clouds/{k:04d}.pcd", f"images/{k:04d}.png"
        write_pcd_binary(folder / cloud_rel, v.cloud)
        write_png(folder / image_rel, v.image.pixels)
        views.append({"label": v.label or f"{k:04d}", "stamp": float(v.cloud.stamp),
                      "cloud": cloud_rel, "image": image_rel})
    b = obs.board
    return {
        "camera": camera_to_dict(obs.camera),
        "board": {"cols": int(b.cols), "rows": int(b.rows), "square": float(b.square)},
        "lidar_frame": obs.lidar_frame,
        "views": views,
    }


def _board(v: Any, where: str) -> CheckerboardSpec:
    if not isinstance(v, Mapping) or not {"cols", "rows", "square"} <= set(v):
        raise InputFormatError(f"{where}: field 'board' needs cols, rows and square")
    try:
        return CheckerboardSpec(int(v["cols"]), int(v["rows"]), float(v["square"]))
    except (TypeError, ValueError):
        raise InputFormatError(f"{where}: board cols/rows/square are not numbers") from None


def _read(
    fields: Mapping[str, Any], folder: Path, options: Mapping[str, Any]
) -> BoardScanObservations:
    where = f"{folder}/dataset.yaml"
    if options:
        raise InputFormatError(f"board-scan reader: unknown option(s) {sorted(options)}")
    for key in ("camera", "board", "views"):
        if key not in fields:
            raise InputFormatError(f"{where}: missing field {key!r}")
    cam = (read_one_camera(folder / fields["camera"], "cam0", f"{where}: camera",
                           "a board view needs one")
           if isinstance(fields["camera"], str) else camera_from_dict(fields["camera"]))
    board = _board(fields["board"], where)
    lidar_frame = str(fields.get("lidar_frame", "lidar"))
    if not isinstance(fields["views"], list):
        raise InputFormatError(f"{where}: field 'views' must be a list")
    views = []
    for i, v in enumerate(fields["views"]):
        if not isinstance(v, Mapping) or "cloud" not in v or "image" not in v:
            raise InputFormatError(f"{where}: each view needs cloud and image")
        stamp = entry_stamp(v, f"{where}: view {v.get('label', i)!r}")
        cloud = read_cloud(folder / str(v["cloud"]), frame=lidar_frame, stamp=stamp)
        img = Image(read_image(folder / str(v["image"])), stamp=stamp, frame=cam.frame)
        views.append(BoardScanView(img, cloud, str(v.get("label", ""))))
    return BoardScanObservations(cam, board, tuple(views), lidar_frame)


register_format(DatasetFormat("board-scan", _write, _read))
