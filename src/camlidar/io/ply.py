"""``.ply`` point clouds (ascii, binary_little_endian, binary_big_endian) -> PointCloud.

Only the ``vertex`` element is read; elements before it must have scalar properties only
(list properties, such as faces, may follow it). Intensity comes from the first of
``intensity, reflectivity, reflectance, scalar_intensity`` present, plus ``ring`` and
``time`` / ``timestamp``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from camlidar.data.sensors import PointCloud
from camlidar.errors import InputFormatError
from camlidar.io.point_fields import PointTime, cloud_from_fields

__all__ = ["read_ply"]

_T = {
    "char": "i1",
    "int8": "i1",
    "uchar": "u1",
    "uint8": "u1",
    "short": "i2",
    "int16": "i2",
    "ushort": "u2",
    "uint16": "u2",
    "int": "i4",
    "int32": "i4",
    "uint": "u4",
    "uint32": "u4",
    "float": "f4",
    "float32": "f4",
    "double": "f8",
    "float64": "f8",
}
_INTENSITY = ("intensity", "reflectivity", "reflectance", "scalar_intensity")


def read_ply(path: str | Path, frame: str = "lidar", stamp: float = 0.0,
             intensity_field: str | None = None, point_time: PointTime = "auto") -> PointCloud:
    """Read the vertices of a ``.ply`` file as a :class:`PointCloud` in ``frame``
    (``intensity_field``: the reflectivity's property, ``""`` none, None the first usual
    one; the time property as absolute seconds, ``point_time`` as for
    :func:`~camlidar.io.pcd.read_pcd`)."""
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise InputFormatError(f"{p}: cannot read ({exc})") from None
    if not raw.startswith(b"ply"):
        raise InputFormatError(f"{p}: not a PLY file (no 'ply' magic)")
    end = raw.find(b"end_header")
    if end < 0:
        raise InputFormatError(f"{p}: PLY header has no end_header")
    nl = raw.find(b"\n", end)
    body = raw[nl + 1 :] if nl >= 0 else b""
    try:
        header = raw[:end].decode("ascii").splitlines()
    except UnicodeDecodeError:
        raise InputFormatError(f"{p}: PLY header is not ASCII") from None
    fmt = ""
    elements: list[tuple[str, int, list[tuple[str, str]], bool]] = []
    for line in header[1:]:
        tok = line.split()
        if not tok or tok[0] in ("comment", "obj_info"):
            continue
        if tok[0] == "format" and len(tok) >= 2:
            fmt = tok[1]
        elif tok[0] == "element" and len(tok) == 3:
            try:
                elements.append((tok[1], int(tok[2]), [], False))
            except ValueError:
                raise InputFormatError(f"{p}: bad PLY element line {line!r}") from None
        elif tok[0] == "property" and elements:
            name, count, props, has_list = elements[-1]
            if tok[1] == "list":
                elements[-1] = (name, count, props, True)
                props.append((tok[-1], "list"))
            elif len(tok) == 3 and tok[1] in _T:
                props.append((tok[2], _T[tok[1]]))
            else:
                raise InputFormatError(f"{p}: unsupported PLY property {line!r}")
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise InputFormatError(f"{p}: PLY format {fmt!r} not supported")
    order = "<" if fmt == "binary_little_endian" else ">"
    offset = 0
    lines: list[str] | None = None
    if fmt == "ascii":
        lines = [ln for ln in body.decode("ascii", errors="replace").splitlines() if ln.strip()]
    for name, count, props, has_list in elements:
        if name != "vertex":
            if has_list:
                raise InputFormatError(f"{p}: PLY element {name!r} with lists precedes vertex")
            if fmt == "ascii":
                offset += count
            else:
                offset += count * np.dtype([(n, order + t) for n, t in props]).itemsize
            continue
        if has_list:
            raise InputFormatError(f"{p}: PLY vertex element has list properties")
        dt = np.dtype([(n, order + t) for n, t in props])
        if lines is not None:
            rows = lines[offset : offset + count]
            if len(rows) < count:
                raise InputFormatError(f"{p}: ascii PLY has {len(rows)} of {count} vertices")
            try:
                vals = np.array([r.split()[: len(props)] for r in rows], dtype=np.float64)
            except ValueError:
                raise InputFormatError(f"{p}: ascii PLY vertex rows are not numbers") from None
            if count and vals.shape != (count, len(props)):
                raise InputFormatError(f"{p}: ascii PLY vertex rows need {len(props)} values")
            arr = np.zeros(count, dtype=dt)
            for k, (n, _) in enumerate(props):
                arr[n] = vals[:, k] if count else []
        else:
            need = count * dt.itemsize
            if len(body) < offset + need:
                raise InputFormatError(f"{p}: binary PLY truncated")
            arr = np.frombuffer(body[offset : offset + need], dtype=dt, count=count)
        return _cloud(arr, p, frame, stamp, intensity_field, point_time)
    raise InputFormatError(f"{p}: PLY has no vertex element")


def _cloud(arr: Any, p: Path, frame: str, stamp: float,
           intensity_field: str | None, point_time: PointTime = "auto") -> PointCloud:
    return cloud_from_fields(arr, f"{p}: PLY", _INTENSITY, ("time", "timestamp"), frame, stamp,
                             intensity_field, point_time)
