"""One-to-one pairing of two sensors' message stamps (camera frames and lidar sweeps).

Each message of stream ``a`` (say the camera) claims the nearest message of stream ``b``
(the lidar) in time; a claim farther than ``tolerance`` is dropped. When several ``a``
messages claim the same ``b`` message, the closest one keeps it and the others are dropped
as duplicate claims, so no message is used twice. ``b`` messages that no ``a`` message
claimed are reported too. Ties go to the earlier message, so the result is deterministic.

Pure bookkeeping on stamps; no file access, usable on anything with a ``stamp``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from camlidar.errors import InputFormatError

__all__ = [
    "DROP_DUPLICATE",
    "DROP_NO_PARTNER",
    "DROP_UNCLAIMED",
    "MAX_CLOCK_OFFSET_S",
    "SyncReport",
    "clock_offset_option",
    "pair_messages",
    "pair_stamps",
]

# The largest camera-lidar clock offset a reader accepts: a larger one is a wrong clock or
# wrong units (ms given for s), not a camera's latency.
MAX_CLOCK_OFFSET_S = 1.0


def clock_offset_option(raw: Any) -> float:
    """Reader option ``clock_offset`` (seconds: an image stamped ``s`` by the camera was
    taken at lidar time ``s + offset``) as a float; 0 when not given (None or ``""``).
    Numbers and numeric text are read; anything else, a bool, a non-finite value or one
    beyond :data:`MAX_CLOCK_OFFSET_S` raises InputFormatError."""
    if raw is None or raw == "":
        return 0.0
    if isinstance(raw, bool):  # float(True) would be 1 s
        raise InputFormatError(f"option clock_offset: expected seconds, got {raw!r}")
    try:
        d = float(raw)
    except (TypeError, ValueError):
        raise InputFormatError(f"option clock_offset: expected seconds, got {raw!r}") from None
    if not (np.isfinite(d) and abs(d) <= MAX_CLOCK_OFFSET_S):
        raise InputFormatError(
            f"option clock_offset: expected a finite number of seconds within "
            f"+-{MAX_CLOCK_OFFSET_S:g}, got {raw!r}"
        )
    return d

DROP_NO_PARTNER = "no partner within tolerance"
DROP_DUPLICATE = "duplicate claim (a closer message took the partner)"
DROP_UNCLAIMED = "not the nearest of any partner"

T = TypeVar("T")
U = TypeVar("U")


@dataclass(frozen=True)
class SyncReport:
    """The pairs and every dropped message with its reason.

    Attributes:
        pairs: (K, 2) int indices ``(i_a, i_b)`` into the input stamp arrays, sorted by
            ``i_a``.
        dt: (K,) ``stamp_b + offset - stamp_a`` of each pair, seconds.
        dropped_a: index in ``a`` -> reason (:data:`DROP_NO_PARTNER` or
            :data:`DROP_DUPLICATE`).
        dropped_b: index in ``b`` -> reason (:data:`DROP_NO_PARTNER` or
            :data:`DROP_UNCLAIMED`).
        tolerance: the tolerance used, seconds.
        names: display names of the two streams.
        unit: what the streams hold, in :meth:`summary` (``messages`` of a bag, ``files``).
    """

    pairs: NDArray[np.int64]
    dt: NDArray[np.float64]
    dropped_a: dict[int, str] = field(default_factory=dict)
    dropped_b: dict[int, str] = field(default_factory=dict)
    tolerance: float = 0.0
    names: tuple[str, str] = ("camera", "lidar")
    unit: str = "messages"

    @property
    def kept(self) -> int:
        """Number of pairs."""
        return int(self.pairs.shape[0])

    def counts(self, stream: str) -> dict[str, int]:
        """Dropped messages of stream ``"a"`` or ``"b"`` per reason."""
        dropped = {"a": self.dropped_a, "b": self.dropped_b}[stream]
        out: dict[str, int] = {}
        for reason in dropped.values():
            out[reason] = out.get(reason, 0) + 1
        return out

    def summary(self) -> str:
        """Two or three lines a person reads: pairs kept, and what was dropped and why."""
        lines = [f"kept {self.kept} {self.names[0]}-{self.names[1]} pairs within "
                 f"{self.tolerance * 1e3:.3g} ms"]
        if self.kept:
            a = np.abs(self.dt)
            lines[0] += f" (|dt| mean {a.mean() * 1e3:.3g} ms, max {a.max() * 1e3:.3g} ms)"
        for key, name in zip(("a", "b"), self.names, strict=True):
            c = self.counts(key)
            if c:
                parts = ", ".join(f"{n} {reason}" for reason, n in sorted(c.items()))
                lines.append(f"dropped {sum(c.values())} {name} {self.unit}: {parts}")
        return "\n".join(lines)


def _stamps(values: ArrayLike, name: str) -> NDArray[np.float64]:
    try:
        a = np.asarray(values, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise InputFormatError(f"{name}: not a list of numbers ({exc})") from None
    if not np.all(np.isfinite(a)):
        raise InputFormatError(f"{name}: contains NaN or infinity")
    return a


def pair_stamps(
    stamps_a: ArrayLike,
    stamps_b: ArrayLike,
    tolerance: float,
    offset: float = 0.0,
    names: tuple[str, str] = ("camera", "lidar"),
) -> SyncReport:
    """Pair (N,) stamps ``a`` with (M,) stamps ``b`` one to one, nearest first.

    Args:
        stamps_a: (N,) seconds, any order (e.g. camera frames).
        stamps_b: (M,) seconds, any order (e.g. lidar sweeps).
        tolerance: largest accepted ``|stamp_b + offset - stamp_a|``, seconds, > 0.
        offset: known clock offset added to every ``b`` stamp before matching.
        names: stream names used in :meth:`SyncReport.summary`.
    """
    a = _stamps(stamps_a, f"{names[0]} stamps")
    b = _stamps(stamps_b, f"{names[1]} stamps") + float(offset)
    tol = float(tolerance)
    if not (np.isfinite(tol) and tol > 0):
        raise InputFormatError(f"tolerance: must be a positive number of seconds, got {tol}")
    if not np.isfinite(float(offset)):
        raise InputFormatError("offset: must be finite")
    dropped_a: dict[int, str] = {}
    dropped_b: dict[int, str] = {}
    if a.size == 0 or b.size == 0:
        dropped_a = dict.fromkeys(range(a.size), DROP_NO_PARTNER)
        dropped_b = dict.fromkeys(range(b.size), DROP_NO_PARTNER)
        return SyncReport(np.zeros((0, 2), np.int64), np.zeros(0), dropped_a, dropped_b, tol,
                          names)
    order_b = np.argsort(b, kind="stable")
    bs = b[order_b]
    # Nearest b of each a: the sorted neighbours on either side; the earlier wins a tie.
    k = np.clip(np.searchsorted(bs, a), 1, bs.size - 1) if bs.size > 1 else np.zeros(
        a.size, dtype=np.int64)
    if bs.size > 1:
        left, right = k - 1, k
        take_left = np.abs(a - bs[left]) <= np.abs(bs[right] - a)
        k = np.where(take_left, left, right)
    nearest = order_b[k]
    dist = np.abs(b[nearest] - a)
    claims: dict[int, int] = {}
    # Closest claims are served first; ties by the earlier a stamp, then the lower index.
    for i in np.lexsort((np.arange(a.size), a, dist)):
        i = int(i)
        j = int(nearest[i])
        if dist[i] > tol:
            dropped_a[i] = DROP_NO_PARTNER
        elif j in claims:
            dropped_a[i] = DROP_DUPLICATE
        else:
            claims[j] = i
    for j in range(b.size):
        if j not in claims:
            near = float(np.min(np.abs(a - b[j])))
            dropped_b[j] = DROP_NO_PARTNER if near > tol else DROP_UNCLAIMED
    pairs = np.array(sorted((i, j) for j, i in claims.items()), dtype=np.int64).reshape(-1, 2)
    dt = b[pairs[:, 1]] - a[pairs[:, 0]]
    return SyncReport(pairs, dt, dict(sorted(dropped_a.items())),
                      dict(sorted(dropped_b.items())), tol, names)


def _stamp_of(x: Any) -> float:
    return float(x.stamp)


def pair_messages(
    a: Sequence[T],
    b: Sequence[U],
    tolerance: float,
    offset: float = 0.0,
    stamp: Callable[[Any], float] = _stamp_of,
    names: tuple[str, str] = ("camera", "lidar"),
) -> tuple[list[tuple[T, U]], SyncReport]:
    """:func:`pair_stamps` on objects with a ``stamp`` (Image, PointCloud, LaserScan)."""
    report = pair_stamps([stamp(x) for x in a], [stamp(y) for y in b], tolerance, offset,
                         names)
    return [(a[i], b[j]) for i, j in report.pairs], report
