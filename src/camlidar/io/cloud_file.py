"""One point-cloud file by its suffix: ``.pcd``, ``.ply`` or a KITTI Velodyne ``.bin``.

The dataset folders a user assembles from their own recordings (kinds ``scan-image`` and
``board-scan``) name each frame's cloud by path; this is the one place that turns such a
path into a :class:`PointCloud` (xyz (N, 3) metres in the lidar frame, the reflectivity,
ring and per-point time where the file has them).
"""

from __future__ import annotations

from pathlib import Path

from camlidar.data.sensors import PointCloud
from camlidar.errors import InputFormatError
from camlidar.io.pcd import read_pcd
from camlidar.io.ply import read_ply
from camlidar.io.point_fields import PointTime

__all__ = ["CLOUD_SUFFIXES", "read_cloud"]

CLOUD_SUFFIXES = (".pcd", ".ply", ".bin")


def read_cloud(path: str | Path, frame: str = "lidar", stamp: float = 0.0,
               intensity_field: str | None = None, point_time: PointTime = "auto"
               ) -> PointCloud:
    """The cloud in ``path`` by its suffix (case-insensitive): PCD (ascii, binary,
    binary_compressed), PLY (ascii or binary) or KITTI's float32 x, y, z, reflectance
    ``.bin``. ``intensity_field`` names the reflectivity's field (``""``: none; None: the
    first usual one); a ``.bin`` has only its reflectance. A PCD's or PLY's time field
    becomes absolute seconds (``point_time``: whether it counts from ``stamp``,
    :func:`~camlidar.io.point_fields.absolute_point_times`). Raises InputFormatError."""
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix == ".pcd":
        return read_pcd(p, frame=frame, stamp=stamp, intensity_field=intensity_field,
                        point_time=point_time)
    if suffix == ".ply":
        return read_ply(p, frame=frame, stamp=stamp, intensity_field=intensity_field,
                        point_time=point_time)
    if suffix == ".bin":
        if intensity_field not in (None, "", "reflectance"):
            raise InputFormatError(
                f"{p}: a KITTI .bin holds x, y, z and reflectance only, no field "
                f"{intensity_field!r} for the reflectivity")
        # kitti registers its folder layouts on import; imported here, as the dataset
        # registry imports its reader modules, only when a .bin is read
        from camlidar.io.kitti import read_velodyne_bin

        cloud = read_velodyne_bin(p, frame=frame, stamp=stamp)
        return cloud if intensity_field != "" else PointCloud(cloud.xyz, stamp=stamp,
                                                              frame=frame)
    raise InputFormatError(
        f"{p}: not a point-cloud file camlidar reads (expected {', '.join(CLOUD_SUFFIXES)})")
