"""Point Cloud Library ``.pcd`` files (DATA ascii, binary, binary_compressed) -> PointCloud.

The header names the fields; ``x y z`` are required, the intensity is taken from the first
of ``intensity, reflectivity, reflectance, i`` that is present, ``ring`` and ``time``
(or ``t``, ``timestamp``) when present. Points with a non-finite coordinate (the holes of an
organised cloud) are dropped. ``binary_compressed`` stores two uint32 (compressed and
uncompressed size) and an LZF stream of the fields one after another (column-major).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from camlidar.data.sensors import PointCloud
from camlidar.errors import InputFormatError
from camlidar.io.lzf import lzf_decompress
from camlidar.io.point_fields import PointTime, cloud_from_fields

__all__ = ["read_pcd"]

_INTENSITY = ("intensity", "reflectivity", "reflectance", "i")
_TIME = ("time", "t", "timestamp")
_TYPES = {
    ("F", 4): "f4",
    ("F", 8): "f8",
    ("I", 1): "i1",
    ("I", 2): "i2",
    ("I", 4): "i4",
    ("I", 8): "i8",
    ("U", 1): "u1",
    ("U", 2): "u2",
    ("U", 4): "u4",
    ("U", 8): "u8",
}


def _header(raw: bytes, p: Path) -> tuple[dict[str, list[str]], int]:
    fields: dict[str, list[str]] = {}
    pos = 0
    while True:
        end = raw.find(b"\n", pos)
        if end < 0:
            raise InputFormatError(f"{p}: PCD header has no DATA line")
        try:
            line = raw[pos:end].decode("ascii").strip()
        except UnicodeDecodeError:
            raise InputFormatError(f"{p}: PCD header is not ASCII (not a PCD file?)") from None
        pos = end + 1
        if not line or line.startswith("#"):
            continue
        key, *vals = line.split()
        fields[key.upper()] = vals
        if key.upper() == "DATA":
            return fields, pos
        if len(fields) > 20:
            raise InputFormatError(f"{p}: PCD header too long (not a PCD file?)")


def _dtype(h: dict[str, list[str]], p: Path) -> tuple[np.dtype, list[str]]:
    for key in ("FIELDS", "SIZE", "TYPE"):
        if key not in h:
            raise InputFormatError(f"{p}: PCD header lacks {key}")
    names = h["FIELDS"]
    sizes, types = h["SIZE"], h["TYPE"]
    counts = h.get("COUNT", ["1"] * len(names))
    if not len(names) == len(sizes) == len(types) == len(counts):
        raise InputFormatError(f"{p}: PCD FIELDS, SIZE, TYPE and COUNT differ in length")
    parts = []
    seen: dict[str, int] = {}
    for name, s, t, c in zip(names, sizes, types, counts, strict=False):
        try:
            code = _TYPES[(t.upper(), int(s))]
            count = int(c)
        except (KeyError, ValueError):
            raise InputFormatError(
                f"{p}: PCD field {name!r}: unsupported TYPE {t} SIZE {s}"
            ) from None
        # '_' padding fields may repeat; numpy needs unique names.
        uniq = name if name not in seen else f"{name}__{seen[name]}"
        seen[name] = seen.get(name, 0) + 1
        parts.append((uniq, "<" + code, (count,)) if count > 1 else (uniq, "<" + code))
    return np.dtype(parts), names


def _n_points(h: dict[str, list[str]], p: Path) -> int:
    try:
        if "POINTS" in h:
            return int(h["POINTS"][0])
        return int(h["WIDTH"][0]) * int(h.get("HEIGHT", ["1"])[0])
    except (KeyError, ValueError, IndexError):
        raise InputFormatError(f"{p}: PCD header lacks a valid POINTS or WIDTH/HEIGHT") from None


def read_pcd(path: str | Path, frame: str = "lidar", stamp: float = 0.0,
             intensity_field: str | None = None, point_time: PointTime = "auto") -> PointCloud:
    """Read a ``.pcd`` file into a :class:`PointCloud` (xyz (N, 3) metres in ``frame``;
    ``intensity_field``: the reflectivity's field, ``""`` none, None the first usual one;
    the time field as absolute seconds, ``point_time`` saying whether it counts from
    ``stamp``: :func:`~camlidar.io.point_fields.absolute_point_times`)."""
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise InputFormatError(f"{p}: cannot read ({exc})") from None
    h, start = _header(raw, p)
    dt, _ = _dtype(h, p)
    n = _n_points(h, p)
    if n < 0:
        raise InputFormatError(f"{p}: negative POINTS")
    mode = h["DATA"][0].lower() if h["DATA"] else ""
    body = raw[start:]
    if mode == "ascii":
        arr = _ascii(body, dt, n, p)
    elif mode == "binary":
        need = n * dt.itemsize
        if len(body) < need:
            raise InputFormatError(f"{p}: binary PCD truncated ({len(body)} of {need} bytes)")
        arr = np.frombuffer(body[:need], dtype=dt, count=n)
    elif mode == "binary_compressed":
        if len(body) < 8:
            raise InputFormatError(f"{p}: binary_compressed PCD truncated (no size words)")
        csize, usize = (int(v) for v in np.frombuffer(body[:8], dtype="<u4"))
        if usize != n * dt.itemsize:
            raise InputFormatError(
                f"{p}: uncompressed size {usize} does not match {n} points x {dt.itemsize} bytes"
            )
        if len(body) < 8 + csize:
            raise InputFormatError(f"{p}: binary_compressed PCD truncated")
        flat = lzf_decompress(body[8 : 8 + csize], usize, f"{p}") if usize else b""
        arr = np.zeros(n, dtype=dt)
        off = 0
        for name in dt.names or ():
            sub = dt.fields[name][0] if dt.fields else None
            assert sub is not None
            nbytes = sub.itemsize * n
            arr[name] = np.frombuffer(
                flat[off : off + nbytes], dtype=sub.base, count=n * int(np.prod(sub.shape) or 1)
            ).reshape(arr[name].shape)
            off += nbytes
    else:
        raise InputFormatError(f"{p}: PCD DATA {mode!r} is not ascii, binary or binary_compressed")
    return _cloud(arr, p, frame, stamp, intensity_field, point_time)


def _ascii(body: bytes, dt: np.dtype, n: int, p: Path) -> NDArray[np.void]:
    lines = [ln for ln in body.decode("ascii", errors="replace").splitlines() if ln.strip()]
    if len(lines) < n:
        raise InputFormatError(f"{p}: ascii PCD has {len(lines)} of {n} points")
    width = (
        sum(int(np.prod(dt.fields[k][0].shape) or 1) for k in dt.names or ()) if dt.fields else 0
    )
    try:
        vals = np.array([ln.split() for ln in lines[:n]], dtype=np.float64)
    except ValueError:
        raise InputFormatError(f"{p}: ascii PCD rows are not all {width} numbers") from None
    if n and vals.shape != (n, width):
        raise InputFormatError(f"{p}: ascii PCD rows are not all {width} numbers")
    arr = np.zeros(n, dtype=dt)
    col = 0
    for name in dt.names or ():
        sub = dt.fields[name][0] if dt.fields else None
        assert sub is not None
        k = int(np.prod(sub.shape) or 1)
        v = vals[:, col : col + k] if n else np.zeros((0, k))
        arr[name] = v.reshape(arr[name].shape)
        col += k
    return arr


def _cloud(arr: Any, p: Path, frame: str, stamp: float,
           intensity_field: str | None = None, point_time: PointTime = "auto") -> PointCloud:
    return cloud_from_fields(arr, f"{p}: PCD", _INTENSITY, _TIME, frame, stamp,
                             intensity_field, point_time)
