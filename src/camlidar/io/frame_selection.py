"""Which frames of a recording to use: the ``frames`` and ``max_frames`` reader options.

Shared by the readers of multi-frame data (KITTI raw and object folders, ROS bags), so the
same text selects the same frames everywhere: ``frames`` is an index, a list, ``"a:b"`` /
``"a:b:step"`` (Python slice) or ``"i,j,k"``; ``max_frames`` keeps at most that many of the
selection, evenly spread over it with the first and last kept. Without either option a
reader keeps at most :data:`DEFAULT_MAX_FRAMES` spread over the recording, and
:func:`frames_note` is the line that says so.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping
from typing import Any

import numpy as np

from camlidar.errors import InputFormatError

__all__ = ["DEFAULT_MAX_FRAMES", "frames_note", "parse_index_list", "select_frames"]

# The frames used when neither frames nor max_frames is given, spread over the recording
# (docs/targetless.md, "Which frames": 10-20 frames spread over a drive reach the targets; every
# frame of a long drive or bag would cost minutes and gigabytes for nothing).
DEFAULT_MAX_FRAMES = 20


def parse_index_list(value: Any, n: int, what: str) -> list[int]:
    """Frame/camera selection from an option value: int, list, ``"a:b"`` or ``"a,b,c"``."""
    if isinstance(value, bool):
        raise InputFormatError(f"option {what}: expected indices, got {value!r}")
    if isinstance(value, int):
        return [value]
    if isinstance(value, (list, tuple)):
        try:
            return [int(v) for v in value]
        except (TypeError, ValueError):
            raise InputFormatError(f"option {what}: not a list of integers: {value!r}") from None
    s = str(value).strip()
    try:
        if ":" in s:
            parts = [int(v) if v else None for v in s.split(":")]
            if len(parts) > 3:
                raise ValueError
        else:
            return [int(v) for v in s.split(",") if v.strip()]
    except ValueError:
        raise InputFormatError(
            f"option {what}: {value!r} is not 'a:b', 'a:b:step' or 'i,j,k'"
        ) from None
    # A range past the end is a count the data does not have, not "to the end" (that is
    # 'a:'): cut short silently, it would calibrate on fewer frames than asked for.
    start, stop = parts[0], parts[1]
    for end in (start, stop):
        if end is not None and end > n:
            raise InputFormatError(
                f"option {what}: {s} reaches past the last of {n} (0..{n - 1}; 'a:' runs to "
                "the end)")
    if start is not None and start == n:
        raise InputFormatError(f"option {what}: {s} starts after the last of {n} (0..{n - 1})")
    if len(parts) == 3 and parts[2] == 0:
        raise InputFormatError(f"option {what}: {s}: a step of 0")
    return list(range(n))[slice(*parts)]


def select_frames(options: Mapping[str, Any], n: int,
                  default_max: int | None = None) -> list[int]:
    """Indices of the ``n`` frames that ``options["frames"]`` and ``options["max_frames"]``
    select (all of them by default; at most ``default_max`` when neither option is given).

    ``max_frames`` spreads over the selection, first and last kept: views that differ fix
    the extrinsic better than as many consecutive ones (docs/targetless.md, "Which frames": ten
    frames from one half of KITTI drive 0005 3-10 of 10 trials within 0.5 deg / 5 cm, ten spread
    over the whole drive 9-10).
    """
    frames = (parse_index_list(options["frames"], n, "frames") if "frames" in options
              else list(range(n)))
    for i in frames:
        if not 0 <= i < n:
            raise InputFormatError(f"option frames: index {i} out of range (0..{n - 1})")
    twice = sorted(i for i, c in Counter(frames).items() if c > 1)
    if twice:
        # a repeated frame would count as independent data (twice the votes, and the frame
        # jackknife would leave out one copy of it)
        raise InputFormatError(
            f"option frames: frame(s) {', '.join(map(str, twice))} selected more than once")
    m = options.get("max_frames")
    if m is None and "frames" not in options:
        m = default_max
    if m is not None:
        if isinstance(m, bool) or not isinstance(m, int) or m < 1:
            raise InputFormatError(f"option max_frames: expected a positive integer, got {m!r}")
        if m < len(frames):
            frames = [frames[int(i)] for i in np.linspace(0, len(frames) - 1, m).round()]
    if not frames:
        raise InputFormatError("option frames: selects no frame")
    return frames


def frames_note(options: Mapping[str, Any], used: int, available: int, unit: str) -> str | None:
    """One line on the frames chosen (``unit``: what a frame is, e.g. ``"sweeps"``), or
    None when all ``available`` ones are used."""
    if used == available:
        return None
    how = ("chosen by the frames / max_frames options" if "frames" in options
           or "max_frames" in options else
           f"max_frames={DEFAULT_MAX_FRAMES} by default; --data-option max_frames=N or frames=a:b")
    return f"using {used} of {available} {unit}, spread over the recording ({how})"
