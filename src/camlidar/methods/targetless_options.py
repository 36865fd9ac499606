"""The targetless methods' options (``mi``, ``chi2``, ``nid``, ``edge``): their registered
defaults, the numeric options' ranges, and how the options that are not plain numbers are
read (true / false / auto, the initial guess's stated uncertainty)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from camlidar.data.rolling_shutter import MAX_READOUT_S
from camlidar.errors import InputFormatError
from camlidar.optim.ridge_scan import HALF_WIDTH

__all__ = ["DEFAULTS", "EDGE_DEFAULTS", "HISTOGRAM_DEFAULTS", "PEAK_FIT_HALF_WIDTH", "QUICK",
           "RANGES", "STATISTICS", "auto_option", "bool_option", "default_config",
           "estimate_option", "init_uncertainty_option"]

STATISTICS = ("mi", "chi2", "nid", "edge")

# The peak fit's box along the flat axes by default, chart units (docs/targetless.md "The fitted
# peak"): the ridge scan's reach
PEAK_FIT_HALF_WIDTH = HALF_WIDTH

DEFAULTS: dict[str, Any] = {
    "bins": 64,
    "contrast_px": 6.0,
    # the reflectivity's local contrast on the scan grid, at the image's contrast_px scale
    "reflectivity_contrast": True,
    "smoothing": True,
    "soft_binning": True,
    "visibility": False,
    "vertical_edges": True,
    "global_search": True,
    "coarse_statistic": "",
    "global_step_cm": 8.0,
    "blur_levels_px": [4.0, 2.0, 1.0],
    "optimizer": "bb",
    "max_iterations": 60,
    # smallest compass step (1 = 1 cm / 0.1 deg) of a final search after the ascent; 0 = off
    "final_step": 0.02,
    "restarts": 0,
    "coarse_restarts": 1,
    # how rough the initial guess is, [cm, deg] per axis (a tape-measure guess: [20, 10]);
    # [] = not stated. Sizes the global stage: more starts (global_spread, rotation_grid)
    # and wider bounds
    "init_uncertainty": [],
    # when init_uncertainty is not stated: after the plain search, one batched pass scores
    # the rotation grid of a tape-measure box (ROUGH_GUESS_BOX) against its result; if a
    # grid rotation scores higher, that box's extra starts are searched too
    "rough_guess_check": False,
    # a histogram candidate needs at least this fraction of the initial guess's votes
    # (points projected into the images); 0 = only the statistic's own floor of 10 votes
    "min_overlap": 0.25,
    "seed": 0,
    "fov_margin_deg": 15.0,
    "max_offset_m": 0.5,
    "max_offset_deg": 15.0,
    "covariance": True,
    "covariance_block_px": 64.0,
    "frames": "",
    # re-run the whole method without each frame in turn (n more runs): the spread of those
    # estimates is the scene-level uncertainty the CRLB cannot see (diagnostics and covariance)
    "frame_jackknife": False,
    # the cameras' rolling-shutter readout time, s (0: global shutter): row v of an H-row
    # image exposed v * readout / H after the image's time; needs the lidar's velocity
    "rolling_shutter_s": 0.0,
}
# The reflectivity-contrast statistics have a sharp optimum and no useful coarse level (blur
# brings the region bias back, see ``local_contrast``): one light blur, then none, with
# large compass steps for the basin. The edge score keeps its blur pyramid.
# On real streets their own global stage ends at secondary maxima about 1 deg / 15 cm off
# (KITTI drive 0005): the edge stage, whose basin is wide there, also starts their search,
# and the candidate they score best wins (in simulation, where the edge score is unreliable,
# their own candidate does).
HISTOGRAM_DEFAULTS: dict[str, Any] = {
    **DEFAULTS,
    "blur_levels_px": [1.0, 0.0],
    "global_step_cm": 16.0,
    "coarse_statistic": "own,edge",
    "rough_guess_check": True,
    # after the final search along the axes, the same search along the principal axes of
    # the statistic's Fisher information there (rounds until it stops moving): it climbs
    # the ridge of the coupled translation / pitch direction that axis steps stop on
    "information_polish": True,
    # with information_polish: then scan the ridge along the flattest axes of a quadratic
    # fitted to the statistic around the end (optim.ridge_scan), where the bumps stop the
    # steps above. true / false, or None (or "auto"), the default: on for clouds without
    # laser lines (the angular contrast grid), off otherwise (docs/targetless.md). On KITTI drive
    # 0005 in firing order it was no closer to the reference for 31 % more CPU time (in
    # simulation, 10 scans at 414 x 125, rho_y's std 2.06 -> 1.64 CRLB); on the same frames
    # shuffled it took the trials within 0.2 deg / 3 cm from 4-9 to 8-10 of 10
    "ridge_scan": None,
    # the estimate is the top of a quadratic fitted to the statistic about the final
    # search's end, along its two flattest axes (optim.quadratic_peak): on the flat ridge
    # the search ends on one of the statistic's bumps, and the best bump is a noisier
    # estimate than the top of the peak they sit on (docs/targetless.md, "The fitted peak"). true /
    # false, or None (or "auto"), the default: off where the laser lines lie more than
    # _SPARSE_LINES_PX apart in the images, on otherwise
    "peak_fit": None,
    # the peak fit's box along the flat axes, chart units (1 cm / 0.1 deg); a narrower one
    # is fitted first and the default box only where it leaves a flat direction's top
    # unresolved (docs/targetless.md, "A narrower box with a fallback")
    "peak_fit_half_width": PEAK_FIT_HALF_WIDTH,
    # with a narrower peak_fit_half_width and this above 0: the default box is fitted too,
    # and the narrower box's top taken only within this many chart units of its top
    # (docs/targetless.md, "A narrower box with a fallback"); 0: not compared
    "peak_fit_agree_units": 0.0,
    # with the default blur_levels_px: when the laser lines lie more than _SPARSE_LINES_PX
    # apart in the images (a 16-line head on a large image), blur levels of a half and a
    # quarter of their spacing first (docs/targetless.md, "A 16-line head")
    "sparse_lines_blur": True,
    # a camera-lidar clock offset within +-clock_offset_bound_s, estimated with the pose
    # (needs the lidar's velocity at each image and frames at different speeds or turns)
    "estimate_clock_offset": False,
    "clock_offset_bound_s": 0.05,
    # the rolling shutter's readout within 0..rolling_shutter_bound_s, estimated with the
    # pose (needs the lidar's velocity at each image; instead of rolling_shutter_s)
    "estimate_rolling_shutter": False,
    "rolling_shutter_bound_s": 0.1,
}
EDGE_DEFAULTS: dict[str, Any] = {**DEFAULTS, "restarts": 2}
# The numeric options' ranges (registry.Method.ranges; the same bounds calibrate_scan_image
# checks for callers that pass a config of their own).
RANGES: dict[str, str] = {
    "bins": "[2, 256]",
    # the local contrast's scale, px (6 by default; a Gaussian of 10^7 px exhausts memory)
    "contrast_px": "[0, 200]",
    "global_step_cm": "(0, 100]",
    "max_iterations": "[1, 10000]",
    "final_step": "[0, 0.5]",
    "restarts": "[0, 50]",
    "coarse_restarts": "[0, 50]",
    "min_overlap": "[0, 1)",
    "seed": "[0, inf)",
    "fov_margin_deg": "[0, 45]",
    "max_offset_m": "(0, inf)",
    "max_offset_deg": "(0, 180]",
    "covariance_block_px": "[1, inf)",
    "rolling_shutter_s": f"[0, {MAX_READOUT_S}]",
    "clock_offset_bound_s": "(0, 1]",
    "rolling_shutter_bound_s": f"(0, {MAX_READOUT_S}]",
    # below half a unit the box holds little more than the bumps
    "peak_fit_half_width": f"[0.5, {PEAK_FIT_HALF_WIDTH}]",
    "peak_fit_agree_units": f"[0, {PEAK_FIT_HALF_WIDTH}]",
}
QUICK = {"restarts": 0, "blur_levels_px": [2.0]}


def default_config(statistic: str) -> dict[str, Any]:
    """The registered defaults of method ``statistic`` (``mi``, ``chi2``, ``nid``, ``edge``)."""
    return dict(EDGE_DEFAULTS if statistic == "edge" else HISTOGRAM_DEFAULTS)


def init_uncertainty_option(config: Mapping[str, Any]) -> tuple[float, float] | None:
    """Option ``init_uncertainty`` as (metres, radians) per axis, or None when not stated."""
    raw = config.get("init_uncertainty", [])
    if raw is None or (isinstance(raw, (list, tuple)) and len(raw) == 0):
        return None
    ok = isinstance(raw, (list, tuple)) and len(raw) == 2
    vals = [v for v in raw if isinstance(v, (int, float)) and not isinstance(v, bool)] if ok else []
    if not ok or len(vals) != 2 or not all(np.isfinite(v) and v > 0 for v in vals):
        raise InputFormatError(
            "option init_uncertainty: expected [] (not stated) or [cm, deg], how far the "
            f"initial guess may be off per axis, both > 0 (e.g. [20, 10]), got {raw!r}"
        )
    cm, deg = float(vals[0]), float(vals[1])
    if cm > 100.0 or deg > 30.0:
        raise InputFormatError(
            f"option init_uncertainty: at most [100, 30] (cm, deg), got {raw!r}; a guess "
            "that rough needs a better one first (measure the mount, or a target-based method)"
        )
    return cm / 100.0, float(np.radians(deg))


def bool_option(config: Mapping[str, Any], name: str) -> bool:
    """Option ``name``: true or false (False when absent). Raises InputFormatError."""
    value = config.get(name, False)
    if not isinstance(value, bool):
        raise InputFormatError(f"option {name}: expected true or false, got {value!r}")
    return value


def auto_option(config: Mapping[str, Any], name: str, auto: bool) -> bool:
    """Option ``name``: true, false, or None / ``"auto"`` (absent: None), which gives
    ``auto``. Raises InputFormatError."""
    value = config.get(name)
    if value is None or value == "auto":
        return auto
    if not isinstance(value, bool):
        raise InputFormatError(f"option {name}: expected true, false or auto, got {value!r}")
    return value


def estimate_option(config: Mapping[str, Any], name: str, statistic: str) -> bool:
    """A timing parameter's ``estimate_...`` option: a boolean, and only for the histogram
    statistics, whose profile and information estimate it. Raises InputFormatError."""
    value = bool_option(config, name)
    if value and statistic == "edge":
        raise InputFormatError(f"option {name}: for mi, chi2 and nid (the histogram "
                               "statistics' profile and information)")
    return value
