"""A ``dataset.yaml`` over a folder of a user's own clouds and images, paired by the stamps
in their file names (``camlidar index``; README, "Your own files").

Recorders name each file by its time (``1700000000.123456.pcd``, ``1700000000123456789.png``,
``cloud_1700000000.10.ply``, ``1700000000_123456789.png``) or by its frame number
(``000123.pcd`` beside ``000123.png``). :func:`stamp_from_name` reads the last number in a
file's stem: a decimal is seconds; an integer of 10, 13, 16 or 19 digits is seconds,
milliseconds, microseconds or nanoseconds since 1970; a shorter integer is a frame number;
seconds and nanoseconds written as two integers (ROS's ``sec`` and ``nanosec``, the second
with its 9 digits) are the time they make. :func:`index_files` pairs camera 0's images
with the clouds one to one, nearest stamp first within a tolerance
(:func:`~camlidar.data.time_sync.pair_stamps`, as a bag's messages are paired), each further
camera's images with camera 0's, and frame numbers by equality; and returns the document
the scan-image reader reads (:mod:`camlidar.io.scan_image_dataset`), with each frame's cloud
stamp and, where they differ, its images' stamps.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from camlidar.data.time_sync import SyncReport, pair_stamps
from camlidar.errors import InputFormatError
from camlidar.io.cloud_file import CLOUD_SUFFIXES

__all__ = ["FileIndex", "index_files", "stamp_from_name"]

_NUMBER = re.compile(r"\d+(?:\.\d+)?")
# ROS's (sec, nanosec) as the last two integers of a name, 1700000000_123456789: seconds of a
# stamp since 1970, one separator, then the nanoseconds (9 digits when zero-padded)
_SEC_NSEC = re.compile(r"(?<![\d.])(\d{10})[_-](\d{1,9})(?=\D*$)")
# digits of an integer stamp since 1970 (2001-2286) -> units per second
_EPOCH_UNITS = {10: 1, 13: 10**3, 16: 10**6, 19: 10**9}
# a frame number has at most this many digits (a stamp in seconds has 10)
_MAX_INDEX_DIGITS = 9


def stamp_from_name(path: str | Path) -> tuple[float, bool]:
    """``(value, is_time)`` from the last number in the file's stem: seconds when
    ``is_time``, else a frame number. Raises InputFormatError for a stem without a number or
    an integer whose length is no known unit."""
    stem = Path(path).stem
    sec_nsec = _SEC_NSEC.search(stem)
    if sec_nsec is not None:
        sec, nsec = sec_nsec.groups()
        if len(nsec) != 9:
            # unpadded nanoseconds (5000 ns written 5000) and padded ms / us read alike
            raise InputFormatError(
                f"{path}: {sec}{stem[sec_nsec.start(2) - 1]}{nsec}: seconds and "
                f"{len(nsec)} digits: write the nanoseconds with all 9 digits "
                f"({sec}_{int(nsec):09d} for {nsec} ns) or the time as a decimal "
                f"({sec}.{nsec} for that fraction of a second)")
        # int / int is correctly rounded: the double nearest the decimal stamp
        return (int(sec) * 10**9 + int(nsec)) / 10**9, True
    found = _NUMBER.findall(stem)
    if not found:
        raise InputFormatError(f"{path}: the file name holds no number to pair it by (name "
                               "files by their time, 1700000000.123456.pcd, or frame number)")
    text = found[-1]
    if "." in text:
        return float(text), True
    if len(text) <= _MAX_INDEX_DIGITS:
        return float(int(text)), False
    unit = _EPOCH_UNITS.get(len(text))
    if unit is None:
        raise InputFormatError(
            f"{path}: {text} has {len(text)} digits: not a frame number (at most "
            f"{_MAX_INDEX_DIGITS}) nor seconds, ms, us or ns since 1970 (10, 13, 16, 19)")
    # int / int is correctly rounded: the double nearest the decimal stamp
    return int(text) / unit, True


@dataclass(frozen=True)
class FileIndex:
    """What :func:`index_files` found.

    Attributes:
        frames: the scan-image reader's frame entries (paths relative to the folder).
        reports: the pairing of camera 0 with the clouds, then of each further camera
            with camera 0 (None where the files were paired by frame number).
        by_time: whether the names held times (else frame numbers).
    """

    frames: list[dict[str, Any]]
    reports: list[SyncReport | None]
    by_time: bool

    def summary(self) -> str:
        """Lines a person reads: frames kept and, per pairing, what was dropped."""
        lines = [f"{len(self.frames)} frames, paired by "
                 + ("the times in the file names" if self.by_time else "frame number")]
        for r in self.reports:
            if r is not None:
                lines += dataclasses.replace(r, unit="files").summary().splitlines()
        return "\n".join(lines)


def _files(folder: Path, pattern: str, what: str, suffixes: Sequence[str] | None
           ) -> tuple[list[Path], np.ndarray, bool]:
    """The files ``pattern`` matches (relative to ``folder``), sorted, and their stamps."""
    root = Path(folder)
    if Path(pattern).is_absolute() or ".." in Path(pattern).parts:
        raise InputFormatError(f"{what}: {pattern!r}: give a pattern inside {root} (the "
                               "dataset names its files relative to itself)")
    hits = sorted(p for p in root.glob(pattern) if p.is_file())
    if not hits:
        raise InputFormatError(f"{what}: no file matches {pattern!r} in {root}")
    if suffixes is not None:
        bad = [p for p in hits if p.suffix.lower() not in suffixes]
        if bad:
            raise InputFormatError(f"{what}: {bad[0]} is not a cloud file camlidar reads "
                                   f"({', '.join(suffixes)})")
    values, kinds = zip(*(stamp_from_name(p) for p in hits), strict=True)
    if len(set(kinds)) > 1:
        raise InputFormatError(f"{what}: {pattern!r} mixes names with times and frame numbers")
    stamps = np.asarray(values, dtype=np.float64)
    if len(np.unique(stamps)) != len(stamps):
        i = int(np.flatnonzero(np.diff(np.sort(stamps)) == 0)[0])
        raise InputFormatError(f"{what}: two files share the stamp {np.sort(stamps)[i]!r}")
    return hits, stamps, bool(kinds[0])


def _by_number(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(K, 2) indices of equal frame numbers in ``a`` and ``b``, in ``a``'s order."""
    where_b = {v: j for j, v in enumerate(b.tolist())}
    return np.array([(i, where_b[v]) for i, v in enumerate(a.tolist()) if v in where_b],
                    dtype=np.int64).reshape(-1, 2)


def index_files(folder: str | Path, clouds: str, images: Sequence[str],
                tolerance: float = 0.05) -> FileIndex:
    """Pair the clouds matching glob ``clouds`` with the images matching ``images[k]`` (one
    glob per camera, camera 0 first), all relative to ``folder``.

    By time: each camera-0 image takes the cloud whose stamp is nearest within
    ``tolerance`` seconds, one to one; each further camera's image the camera-0 image
    nearest it. By frame number: equal numbers. A frame is kept when every camera has its
    image. Raises InputFormatError (no files, names without numbers, times mixed with
    frame numbers, no frame paired).
    """
    root = Path(folder)
    if not images:
        raise InputFormatError("images: give one pattern per camera, camera 0 first")
    cl_files, cl_stamps, cl_time = _files(root, clouds, "clouds", CLOUD_SUFFIXES)
    cams = [_files(root, pat, f"images of camera {k}", None) for k, pat in enumerate(images)]
    if any(t != cl_time for _, _, t in cams):
        raise InputFormatError("the clouds' and the images' names must both hold times or "
                               "both frame numbers")
    reports: list[SyncReport | None] = []
    if cl_time:
        r0 = pair_stamps(cams[0][1], cl_stamps, tolerance, names=("cam0", "lidar"))
        pairs0 = r0.pairs
        reports.append(r0)
    else:
        pairs0 = _by_number(cams[0][1], cl_stamps)
        reports.append(None)
    # frame -> [cloud index, camera 0's image index, further cameras' image indices]
    rows = [[int(j), int(i)] for i, j in pairs0]
    for k, (_, stamps_k, _) in enumerate(cams[1:], start=1):
        mine = cams[0][1][[r[1] for r in rows]]
        if cl_time:
            rk = pair_stamps(mine, stamps_k, tolerance, names=("cam0", f"cam{k}"))
            partner = {int(a): int(b) for a, b in rk.pairs}
            reports.append(rk)
        else:
            partner = {int(a): int(b) for a, b in _by_number(mine, stamps_k)}
            reports.append(None)
        rows = [[*r, partner[n]] for n, r in enumerate(rows) if n in partner]
    if not rows:
        raise InputFormatError(
            "no frame paired: " + ("no image within "
                                   f"{tolerance * 1e3:g} ms of a cloud (--tolerance)"
                                   if cl_time else "no frame number common to all"))
    frames = []
    for row in sorted(rows, key=lambda r: cl_stamps[r[0]]):
        cloud = cl_files[row[0]]
        files = [cams[k][0][i] for k, i in enumerate(row[1:])]
        entry: dict[str, Any] = {"label": cloud.stem,
                                 "cloud": cloud.relative_to(root).as_posix(),
                                 "images": [p.relative_to(root).as_posix() for p in files]}
        if cl_time:
            stamp = float(cl_stamps[row[0]])
            shots = [float(cams[k][1][i]) for k, i in enumerate(row[1:])]
            entry["stamp"] = stamp
            if any(t != stamp for t in shots):
                entry["image_stamps"] = shots
        frames.append(entry)
    return FileIndex(frames, reports, cl_time)
