"""Zhang & Pless (2004) checkerboard calibration of a camera and a 2D LRF.

Each view gives the board plane in the camera frame (corners + PnP) and the board's returns
in the scan; every return must lie on its plane. It runs on checkerboard data and on V-target
data (each triangle of a snapshot is then one plane; the outer-edge constraints that make the
V-target method work from one snapshot are not used), so the two compare on equal data.
Linear initialisation: the point-to-plane system in ``h = (r1, r2, t)`` (9 unknowns, two rows
per board plane, so at least 5 planes with varied orientation), nearest rotation, t by least
squares. Then the same joint Levenberg–Marquardt refinement as the V-target method (corners +
ranges, all target poses), whose Jacobian gives the covariance.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from camlidar.data.lrf_target import LrfTargetObservations
from camlidar.data.result import CalibrationResult
from camlidar.errors import InputFormatError, InsufficientDataError
from camlidar.methods.lrf_features import (
    SNAPSHOT_DEFAULTS,
    SNAPSHOT_RANGES,
    linear_solve,
    make_result,
    prepare_snapshots,
    refine_prepared,
    system_rows,
)
from camlidar.methods.registry import Method, register

__all__ = ["zhang_pless_calibrate"]

DEFAULTS: dict[str, Any] = {
    **SNAPSHOT_DEFAULTS,
    "bearing_window_deg": None,
}


def _check_bearing_window(window: Any) -> None:
    """Option ``bearing_window_deg``: null, or [from, to] degrees of LRF bearing with from <
    to, each within +-180 (the board's segment is searched there)."""
    if window is None:
        return
    ok = (isinstance(window, (list, tuple)) and len(window) == 2
          and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in window)
          and -180.0 <= float(window[0]) < float(window[1]) <= 180.0)
    if not ok:
        raise InputFormatError(
            "option bearing_window_deg: expected null or [from, to] degrees of LRF bearing, "
            f"-180 <= from < to <= 180, got {window!r}")


def zhang_pless_calibrate(
    obs: LrfTargetObservations,
    config: Mapping[str, Any],
    initial: CalibrationResult | None = None,
) -> CalibrationResult:
    """Calibrate ``T_cam_lrf`` from checkerboard views (registered as ``zhang-pless``).

    ``initial`` is used only when the linear system is rank deficient (fewer than five
    well-spread views).
    """
    cfg = {**DEFAULTS, **dict(config)}
    _check_bearing_window(cfg["bearing_window_deg"])
    prepared, skipped = prepare_snapshots(obs, "any", cfg)
    if not prepared:
        raise InsufficientDataError("no usable checkerboard view: " + "; ".join(skipped))
    target = obs.target
    rows = [system_rows(p, target, obs.range_sigma, False) for p in prepared]
    import numpy as np

    A = np.concatenate([r[0] for r in rows])
    b = np.concatenate([r[1] for r in rows])
    T0 = linear_solve(A, b)
    info: dict[str, Any] = {"initialisation": "linear"}
    if T0 is None:
        if initial is None:
            n_planes = sum(len(p.points) for p in prepared)
            raise InsufficientDataError(
                "the linear Zhang-Pless initialisation needs at least 5 board planes with "
                f"different orientations; got {n_planes} in {len(prepared)} usable views; add "
                "views (tilt and turn the board between them) or pass a rough initial guess "
                "(--init)"
            )
        T0 = initial.get(obs.camera_frame, obs.lrf_frame).T
        info["initialisation"] = "initial guess (linear system rank deficient)"
    bundle = refine_prepared(obs, prepared, T0, cfg)
    extra = {**info, "snapshots_used": len(prepared), "snapshots_skipped": skipped}
    return make_result("zhang-pless", obs, bundle, cfg, extra)


register(
    Method(
        name="zhang-pless",
        summary="Zhang & Pless checkerboard: linear point-to-plane init + joint LM (>= 5 views)",
        observation_kinds=("lrf-target",),
        calibrate=zhang_pless_calibrate,
        defaults=DEFAULTS,
        scenario="checkerboard-lrf",
        demo_config={},
        ranges=SNAPSHOT_RANGES,
    )
)
