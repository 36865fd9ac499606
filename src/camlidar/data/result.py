"""The one result type every calibration method returns."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from camlidar.data.extrinsic import Extrinsic
from camlidar.errors import InputFormatError

__all__ = ["CalibrationResult"]


@dataclass(frozen=True)
class CalibrationResult:
    """Extrinsic(s) found by one method, with diagnostics and the config that produced them.

    Attributes:
        method: registered method name (``camlidar methods`` lists them).
        extrinsics: one :class:`Extrinsic` per calibrated sensor pair.
        diagnostics: plain scalars and short lists: ``cost``, ``iterations``, ``converged``,
            residual statistics, weak directions... Everything must be YAML-serialisable.
        config: the method's configuration, as given.
    """

    method: str
    extrinsics: tuple[Extrinsic, ...]
    diagnostics: Mapping[str, Any] = field(default_factory=dict)
    config: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "extrinsics", tuple(self.extrinsics))
        if not self.extrinsics:
            raise InputFormatError("extrinsics: a result needs at least one extrinsic")
        seen = set()
        for e in self.extrinsics:
            if (e.parent, e.child) in seen:
                raise InputFormatError(f"extrinsics: {e.name} appears twice")
            seen.add((e.parent, e.child))

    def get(self, parent: str, child: str) -> Extrinsic:
        """``T_parent_child``, inverting a stored ``T_child_parent`` if that is what is held."""
        for e in self.extrinsics:
            if (e.parent, e.child) == (parent, child):
                return e
        for e in self.extrinsics:
            if (e.parent, e.child) == (child, parent):
                return e.inverse()
        names = ", ".join(e.name for e in self.extrinsics)
        raise InputFormatError(f"no extrinsic T_{parent}_{child} in this result (has {names})")

    @property
    def primary(self) -> Extrinsic:
        """The first extrinsic (the only one for single-pair methods)."""
        return self.extrinsics[0]

    def clock_offset_ms(self) -> tuple[float, float | None] | None:
        """The camera-lidar clock offset the result holds (``estimate_clock_offset``, or a
        simulated truth's), ms, with its 1-sigma (None when not stated), read from the
        diagnostics ``clock_offset_ms`` / ``clock_offset_sigma_ms``; None without one. An
        image stamped ``s`` by the camera was taken at lidar time ``s + offset``."""
        offset = _number(self.diagnostics.get("clock_offset_ms"))
        if offset is None:
            return None
        sigma = _number(self.diagnostics.get("clock_offset_sigma_ms"))
        return offset, sigma if sigma is not None and sigma > 0 else None

    def rolling_shutter_estimate_ms(self) -> tuple[float, float | None] | None:
        """The readout time the method estimated (``estimate_rolling_shutter``), ms, with
        its 1-sigma (None when not stated), from the diagnostics ``rolling_shutter_s`` /
        ``rolling_shutter_sigma_ms``; None when the readout was given or there is none."""
        readout = _number(self.diagnostics.get("rolling_shutter_s"))
        if readout is None or self.diagnostics.get("rolling_shutter_estimated") is not True:
            return None
        sigma = _number(self.diagnostics.get("rolling_shutter_sigma_ms"))
        return 1000.0 * readout, sigma if sigma is not None and sigma > 0 else None

    def rolling_shutter_s(self) -> float:
        """The rolling-shutter readout time (s) the result's points were corrected for
        (method option ``rolling_shutter_s``, or a simulated truth's), from the diagnostics
        ``rolling_shutter_s``; 0 without one (a global shutter)."""
        v = self.diagnostics.get("rolling_shutter_s")
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            return 0.0
        return float(v) if float(v) > 0 else 0.0


def _number(v: Any) -> float | None:
    """A diagnostics value as a float; None for anything but a number (booleans too)."""
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else None
