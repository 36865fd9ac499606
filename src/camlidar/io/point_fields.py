"""A point cloud from a structured array of named fields (the vertex table of PCD and PLY)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from camlidar.data.sensors import PointCloud
from camlidar.errors import InputFormatError

__all__ = ["cloud_from_fields"]


def cloud_from_fields(
    arr: Any,
    what: str,
    intensity_names: Sequence[str],
    time_names: Sequence[str],
    frame: str,
    stamp: float,
    intensity_field: str | None = None,
) -> PointCloud:
    """``x, y, z`` (required), the first present of ``intensity_names`` / ``time_names`` and
    ``ring`` of the structured array ``arr`` (N,); points with a non-finite coordinate are
    dropped. ``what`` names the source in errors (``"file.pcd: PCD"``). ``intensity_field``
    names the reflectivity's field instead (``""``: none)."""
    names = set(arr.dtype.names or ())
    if not {"x", "y", "z"} <= names:
        raise InputFormatError(f"{what} has no x, y, z fields (fields: {sorted(names)})")
    xyz = np.stack([arr["x"], arr["y"], arr["z"]], axis=1).astype(np.float64)
    keep = np.all(np.isfinite(xyz), axis=1)
    if not np.any(keep):
        raise InputFormatError(f"{what} holds no finite point")
    if intensity_field is not None and intensity_field not in ("", *names):
        raise InputFormatError(f"{what} has no field {intensity_field!r} for the reflectivity "
                               f"(fields: {', '.join(sorted(names))})")
    if intensity_field is not None:
        inten = arr[intensity_field] if intensity_field else None
    else:
        inten = next((arr[k] for k in intensity_names if k in names), None)
    ring = arr["ring"] if "ring" in names else None
    tm = next((arr[k] for k in time_names if k in names), None)
    return PointCloud(
        xyz=xyz[keep],
        intensity=None if inten is None else np.asarray(inten, dtype=np.float64)[keep],
        ring=None if ring is None else np.asarray(ring, dtype=np.int64)[keep],
        time=None if tm is None else np.asarray(tm, dtype=np.float64)[keep],
        stamp=stamp,
        frame=frame,
    )
