"""A point cloud from a structured array of named fields (the vertex table of PCD and PLY)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, Literal, cast

import numpy as np
from numpy.typing import NDArray

from camlidar.data.sensors import PointCloud
from camlidar.errors import InputFormatError

__all__ = ["POINT_TIMES", "PointTime", "absolute_point_times", "cloud_from_fields",
           "field_name_option", "pick_field", "point_time_option"]

PointTime = Literal["auto", "relative", "absolute"]
POINT_TIMES: tuple[PointTime, ...] = ("auto", "relative", "absolute")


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


def point_time_option(value: Any, what: str) -> PointTime:
    """``value`` (None: ``auto``) as a :data:`PointTime`; ``what`` names where it was given.
    Raises InputFormatError."""
    if value is None:
        return "auto"
    if value not in POINT_TIMES:
        raise InputFormatError(
            f"{what}: point_time: expected 'auto', 'relative' or 'absolute', got {value!r}")
    return cast(PointTime, value)


def absolute_point_times(raw: NDArray[Any], stamp: float, mode: PointTime, what: str
                         ) -> NDArray[np.float64]:
    """(N,) absolute per-point times in seconds from a cloud's raw time field.

    Drivers disagree: Velodyne writes float seconds since the sweep stamp, Ouster and Livox
    integer nanoseconds since it, Hesai and RoboSense float absolute seconds. Floats are read
    as seconds (or nanoseconds above 1e12, which no clock in seconds reaches) and integers
    as nanoseconds; ``auto`` takes values above 1e6 s (11 days) as absolute, smaller ones as
    offsets from ``stamp``. ``what`` names the field in errors. Raises InputFormatError.
    """
    mode = point_time_option(mode, what)
    v = raw.astype(np.float64)
    if raw.dtype.kind == "f":
        big = v.size > 0 and float(np.nanmax(np.abs(v))) > 1e12
        t = v * 1e-9 if big else v
    else:
        t = v * 1e-9
    if mode == "auto":
        absolute = t.size > 0 and float(np.nanmax(np.abs(t))) > 1e6
    else:
        absolute = mode == "absolute"
    out = t if absolute else stamp + t
    if not np.all(np.isfinite(out)):
        raise InputFormatError(f"{what} has non-finite times")
    return out


def cloud_from_fields(
    arr: Any,
    what: str,
    intensity_names: Sequence[str],
    time_names: Sequence[str],
    frame: str,
    stamp: float,
    intensity_field: str | None = None,
    point_time: PointTime = "auto",
) -> PointCloud:
    """``x, y, z`` (required), the first present of ``intensity_names`` / ``time_names`` and
    ``ring`` of the structured array ``arr`` (N,); points with a non-finite coordinate are
    dropped. ``what`` names the source in errors (``"file.pcd: PCD"``). ``intensity_field``
    names the reflectivity's field instead (``""``: none). The time field becomes absolute
    seconds (:func:`absolute_point_times`, ``point_time``, offsets counted from
    ``stamp``)."""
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
    time_name = next((k for k in time_names if k in names), None)
    times = (None if time_name is None else
             absolute_point_times(np.asarray(arr[time_name])[keep], stamp, point_time,
                                  f"{what} field {time_name!r}"))
    return PointCloud(
        xyz=xyz[keep],
        intensity=None if inten is None else np.asarray(inten, dtype=np.float64)[keep],
        ring=None if ring is None else np.asarray(ring, dtype=np.int64)[keep],
        time=times,
        stamp=stamp,
        frame=frame,
    )
