"""A point cloud from a structured array of named fields (the vertex table of PCD and PLY)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from camlidar.data.sensors import PointCloud
from camlidar.errors import InputFormatError

__all__ = ["cloud_from_fields", "field_name_option", "pick_field"]


def pick_field(names: set[str], candidates: Sequence[str], override: str | None) -> str | None:
    """The field to read: ``override`` when given (``""``: none), else the first of
    ``candidates`` among ``names`` (None when there is none)."""
    if override is not None:
        return override or None
    return next((c for c in candidates if c in names), None)


def field_name_option(options: Mapping[str, Any], key: str, what: str) -> str | None:
    """Reader option ``key`` naming a field of ``what`` (``"PCD"``, ``"PointCloud2"``):
    the name, ``""`` for none, or None when not given. Raises InputFormatError."""
    v = options.get(key)
    if v is not None and not isinstance(v, str):
        raise InputFormatError(
            f"option {key}: expected a {what} field name ('' for none), got {v!r}")
    return v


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
    field = pick_field(names, intensity_names, intensity_field)
    if field is not None and field not in names:
        raise InputFormatError(f"{what} has no field {field!r} for the reflectivity "
                               f"(fields: {', '.join(sorted(names))})")
    inten = arr[field] if field is not None else None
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
