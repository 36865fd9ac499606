"""Targetless camera(-rig) ↔ 3D lidar calibration: MI, χ², NID (seeds 002, 001) and edges.

Methods ``mi``, ``chi2``, ``nid`` maximise the dependence of lidar reflectivity and image grey
level in one joint histogram aggregated over every scan and camera (seed 002); ``edge``
maximises the image gradient under lidar range discontinuities (Levinson & Thrun; the
direction seed 002's conclusion points to) and needs no reflectivity.

Pipeline, all on ``T_rig_lidar`` (rig = first camera):
1. start: ``--init`` result, else the data's nominal extrinsic (design or file value);
2. global stage: coarse-to-fine compass searches from several starts and on one or more
   statistics (``coarse_statistic``; by default ``mi``/``chi2``/``nid`` run their own and
   the ``edge`` stage, whose basin is wide on real streets), optional random restarts, and
   for a stated ``init_uncertainty`` (how rough the guess is) the guess turned by that
   angle about each axis and the best points of a rotation grid over it, with bounds that
   hold the stated box; when none is stated, ``rough_guess_check`` (the histogram
   statistics' default) scores that grid for a +-20 cm / +-10 deg box against the search's
   result and, if a grid rotation scores higher, searches those extra starts too; the
   candidate the method's
   statistic scores best goes on (multi-start, chosen by the objective), and no histogram
   candidate with under ``min_overlap`` of the guess's votes can win
   (:mod:`~camlidar.methods.targetless_global`, its starts
   :mod:`~camlidar.methods.targetless_starts`, its costs
   :mod:`~camlidar.methods.targetless_costs`);
3. local stage: Barzilai–Borwein ascent (seed 002 eq. 10–11) or Nelder–Mead (seed 001),
   then the final search (:mod:`~camlidar.methods.targetless_local`);
4. covariance: the CRLB (seed 002 eq. 12–14) of the histogram model at the estimate, times
   the effective-sample-size factor of the votes' spatial correlation
   (:mod:`~camlidar.methods.targetless_covariance`), and with ``frame_jackknife`` the
   frames' spread (:mod:`~camlidar.methods.targetless_guidance`).

The options, their defaults and ranges are in :mod:`~camlidar.methods.targetless_options`.

With ``estimate_clock_offset`` (histogram statistics; data that carry the lidar's velocity at
each image) a camera–lidar clock offset is estimated after the local stage, as the peak of
the statistic's profile over offsets, and its uncertainty joins the pose's
(:mod:`camlidar.methods.targetless_clock`). With ``rolling_shutter_s`` (a rolling shutter's
readout time, from the camera's datasheet; data with the lidar's velocity) each point is
taken at the time its image row was exposed (:mod:`camlidar.data.rolling_shutter`), the rows
where the start, the global stage's result and the estimate put the points. With
``estimate_rolling_shutter`` instead the readout is estimated after the local stage (and
after the clock offset, which it shares the points' mean delay with), as the peak of its
profile over ``0..rolling_shutter_bound_s`` (:mod:`camlidar.methods.targetless_readout`).

The histogram statistics compare reflectivity with the image's *local contrast*
(``contrast_px``, :func:`camlidar.costs.scan_image_cost.local_contrast`), not its raw grey
level: on KITTI the raw grey level makes MI prefer a pose 4° / 55 cm from the truth. The
reflectivity gets the same treatment on the scan's own grid (option
``reflectivity_contrast``, :mod:`camlidar.costs.reflectivity_contrast`): a return's
intensity scales with the cosine of its incidence angle, which drifts smoothly with range
and surface orientation, and against the image's trend-free contrast that drift made the
statistic peak 5 mm / 0.03° off the truth in simulation, noise-free, along the coupled
translation-down / pitch direction. The global
stage's coarse searches keep the raw reflectivity (its region-scale dependence gives the
wider basin); the candidates are scored and refined on its local contrast.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping, Sequence
from functools import partial
from typing import Any

import numpy as np
from numpy.typing import NDArray

from camlidar.costs.reflectivity_contrast import (
    ContrastGrid,
    grid_summary,
    reflectivity_contrast_and_grid,
)
from camlidar.costs.scan_image_cost import (
    EdgeCost,
    HistogramCost,
    PrepCache,
    cached,
    prepare_pairs,
)
from camlidar.data.extrinsic import Extrinsic
from camlidar.data.result import CalibrationResult
from camlidar.data.rolling_shutter import readout_option
from camlidar.data.scan_image import MOTION_SOURCES, ScanImageObservations
from camlidar.errors import (
    InputFormatError,
    InsufficientDataError,
)
from camlidar.geometry import se3
from camlidar.methods.registry import CalibrateFn, Method, check_ranges, option_int, register
from camlidar.methods.targetless_clock import (
    check_motion_spread,
    fit_clock_offset,
)
from camlidar.methods.targetless_costs import RunCosts, make_cost
from camlidar.methods.targetless_covariance import ModelCovariance, model_covariance
from camlidar.methods.targetless_global import GlobalStage
from camlidar.methods.targetless_guidance import FEW_FRAMES, guidance_lines, jackknife_frames
from camlidar.methods.targetless_local import LocalStage
from camlidar.methods.targetless_options import (
    DEFAULTS,
    EDGE_DEFAULTS,
    HISTOGRAM_DEFAULTS,
    PEAK_FIT_HALF_WIDTH,
    QUICK,
    RANGES,
    auto_option,
    bool_option,
    default_config,
    estimate_option,
    init_uncertainty_option,
)
from camlidar.methods.targetless_profile import ProfileFit
from camlidar.methods.targetless_readout import (
    check_moving,
    fit_readout,
    fit_readout_and_offset,
    readout_bound_option,
)
from camlidar.methods.targetless_starts import (
    box_bounds,
    global_stages,
)
from camlidar.optim.compass_search import compass_search
from camlidar.optim.pose_search import PoseChart

__all__ = [
    "DEFAULTS",
    "EDGE_DEFAULTS",
    "HISTOGRAM_DEFAULTS",
    "calibrate_scan_image",
    "default_config",
    "make_cost",
    "reflectivity_contrast_observations",
    "selected_frames",
]

F64 = NDArray[np.float64]


def reflectivity_contrast_observations(
    obs: ScanImageObservations,
    config: Mapping[str, Any],
    grids: list[ContrastGrid] | None = None,
    cache: PrepCache | None = None,
) -> ScanImageObservations:
    """``obs`` with every cloud's reflectivity replaced by its :func:`reflectivity_contrast`.

    The scale is the image side's: ``contrast_px`` pixels of camera 0 (``contrast_px / fx``
    radians), so both sides see about the same neighbourhood. Off (``obs`` as it is) with
    ``reflectivity_contrast`` false or ``contrast_px`` 0 (Pandey's plain grey level).
    Each cloud's grid is its sweep's (laser lines × azimuth) when it is a spinning sweep in
    firing order or has ring indices, else an elevation × azimuth grid
    (:func:`~camlidar.costs.reflectivity_contrast.contrast_grid`); ``grids``, when given,
    receives each cloud's choice (for the result's diagnostics); ``cache`` keeps each
    cloud's contrast for calls on subsets of these frames.
    """
    px = float(config.get("contrast_px", 0.0))
    if not bool(config.get("reflectivity_contrast", False)) or not px > 0:
        return obs
    fx = float(np.asarray(obs.cameras[0].K)[0, 0])
    sigma = px / fx
    frames = []
    for fr in obs.frames:
        cl = fr.cloud
        if cl.intensity is None:
            frames.append(fr)
            continue
        # the contrast cloud itself is kept: the later steps' cache entries are keyed by it
        contrast, grid = cached(cache, "reflectivity contrast", (cl,), (sigma,),
                                partial(_contrast_cloud, cl, sigma))
        if grids is not None:
            grids.append(grid)
        frames.append(dataclasses.replace(fr, cloud=contrast))
    return dataclasses.replace(obs, frames=tuple(frames))


def _contrast_cloud(cl: Any, sigma: float) -> tuple[Any, ContrastGrid]:
    c, grid = reflectivity_contrast_and_grid(cl.xyz, cl.intensity, cl.ring, sigma)
    return dataclasses.replace(cl, intensity=c), grid


def _start(obs: ScanImageObservations, initial: CalibrationResult | None) -> tuple[F64, str]:
    if initial is not None:
        try:
            return initial.get(obs.rig_frame, obs.lidar_frame).T.copy(), "initial guess"
        except InputFormatError:
            for c, cam in enumerate(obs.cameras):
                try:
                    T = initial.get(cam.frame, obs.lidar_frame).T
                except InputFormatError:
                    continue
                return se3.inverse(obs.T_cam_rig[c]) @ T, "initial guess"
            raise InputFormatError(
                f"initial guess holds no T_<camera>_{obs.lidar_frame} for cameras "
                f"{[c.frame for c in obs.cameras]}"
            ) from None
    if obs.nominal is not None:
        return np.asarray(obs.nominal, dtype=np.float64).copy(), obs.nominal_source or "nominal"
    raise InsufficientDataError(
        "no initial guess: give --init (a result file with T_cam_lidar, within about "
        "20 cm / 10 deg) or data that ships a nominal extrinsic"
    )


# Laser lines more than this many pixels apart in the images get coarser blur levels first,
# these fractions of the spacing (simulated streets: a 16-line head 8 px apart at 414 x 125
# kept every trial with the default levels; 25 px apart at 1242 x 375 it lost 3 of 40, 1 of
# 40 with 4 and 2 px added; with a third and a sixth of the spacing mi lost none of 100 but
# chi2 1 of 40, with these no statistic lost any; a 32-line head 17 px apart lost 2 of 40
# without them, none with; a 64-line head is 2-6 px apart, real KITTI about 5).
_SPARSE_LINES_PX = 12.0
# The largest blur of a level (option blur_levels_px, and the levels added for sparse lines).
_MAX_BLUR_PX = 100.0
_SPARSE_COARSE_BLUR_FRACTIONS = (0.5, 0.25)


def sparse_lines_levels(line_px: float) -> list[float]:
    """The blur levels (px) the search starts with when the laser lines lie ``line_px``
    pixels apart (more than _SPARSE_LINES_PX): a half and a quarter of the spacing, rounded
    to 0.1 px for readable diagnostics, never above the largest blur a user may set."""
    return [min(round(line_px * f, 1), _MAX_BLUR_PX) for f in _SPARSE_COARSE_BLUR_FRACTIONS]


def _line_spacing_px(grids: list[ContrastGrid], cameras: tuple[Any, ...]) -> float | None:
    """The laser lines' median spacing over the clouds, in pixels of the camera with the
    longest focal length (None when no cloud's rows are laser lines)."""
    spacing = [g.line_spacing_rad for g in grids if g.line_spacing_rad is not None]
    if not spacing:
        return None
    fy = max(float(np.asarray(c.K)[1, 1]) for c in cameras)
    return float(np.median(spacing)) * fy


def selected_frames(obs: ScanImageObservations,
                    config: Mapping[str, Any]) -> ScanImageObservations:
    """The frames option ``config["frames"]`` applied to ``obs`` (all frames when empty)."""
    if not config["frames"]:
        return obs
    # the same 'a:b' / 'i,j' syntax as the readers' option
    from camlidar.io.frame_selection import parse_index_list

    return obs.subset(frames=parse_index_list(config["frames"], len(obs.frames), "frames"))


def calibrate_scan_image(
    obs: ScanImageObservations,
    statistic: str,
    config: Mapping[str, Any],
    initial: CalibrationResult | None,
    method: str,
    prep_cache: PrepCache | None = None,
) -> CalibrationResult:
    """Run the targetless pipeline with ``statistic`` (``mi``, ``chi2``, ``nid``, ``edge``).

    ``prep_cache`` keeps the per-frame and per-image preparation for later runs on subsets
    of the same frames (the frame jackknife's); the results are the same bits without it.
    A run without one keeps its own, so that its coarse-to-fine levels and its two
    reflectivities share each image's local contrast and edge magnitude.
    """
    if not isinstance(obs, ScanImageObservations):
        raise InputFormatError(
            f"{method}: expects scan-image observations, got {type(obs).__name__}"
        )
    if prep_cache is None:
        prep_cache = PrepCache()
    t0 = time.perf_counter()
    obs = selected_frames(obs, config)
    check_ranges(config, RANGES)  # resolve_config's check, for a config made in code
    option_int(config, "bins", RANGES)
    restarts = option_int(config, "restarts", RANGES)
    coarse_restarts = option_int(config, "coarse_restarts", RANGES)
    max_iter = option_int(config, "max_iterations", RANGES)
    final_step = float(config.get("final_step", 0.0))
    frame_jackknife = bool_option(config, "frame_jackknife")
    if frame_jackknife and len(obs.frames) < 2:
        raise InsufficientDataError(
            "option frame_jackknife: needs at least 2 frames (leaves one out in turn), "
            f"the data has {len(obs.frames)}"
        )
    unc = init_uncertainty_option(config)
    min_overlap = float(config.get("min_overlap", 0.0))
    levels = [float(b) for b in config["blur_levels_px"]] or [0.0]
    if any(not 0 <= b <= _MAX_BLUR_PX for b in levels):
        # (a Gaussian of millions of pixels exhausts the memory)
        raise InputFormatError(
            f"option blur_levels_px: each blur 0 .. {_MAX_BLUR_PX:g} px, got {levels}")
    if config["optimizer"] not in ("bb", "nelder-mead", "none"):
        raise InputFormatError(
            f"option optimizer: 'bb', 'nelder-mead' or 'none', got {config['optimizer']!r}"
        )
    seed = option_int(config, "seed", RANGES)
    estimate_clock = estimate_option(config, "estimate_clock_offset", statistic)
    clock_bound = float(config.get("clock_offset_bound_s", 0.05))
    readout = readout_option(config.get("rolling_shutter_s", 0.0))
    estimate_readout = estimate_option(config, "estimate_rolling_shutter", statistic)
    if estimate_readout and readout > 0.0:
        raise InputFormatError("options rolling_shutter_s and estimate_rolling_shutter: give "
                               "the readout or estimate it, not both")
    readout_bound = readout_bound_option(config.get("rolling_shutter_bound_s", 0.1))
    T_start, start_src = _start(obs, initial)
    bool_option(config, "reflectivity_contrast")
    grids: list[ContrastGrid] = []
    obs_c = (obs if statistic == "edge"
             else reflectivity_contrast_observations(obs, config, grids, prep_cache))
    line_px = _line_spacing_px(grids, obs.cameras)
    lines_far_apart = line_px is not None and line_px > _SPARSE_LINES_PX
    sparse = (bool_option(config, "sparse_lines_blur") and lines_far_apart
              and levels == [float(b) for b in HISTOGRAM_DEFAULTS["blur_levels_px"]])
    if sparse:
        # Laser lines far apart in the image (a 16-line head on a large image): at the
        # default blur the statistic has no slope between them, and from a 5 cm / 2 deg
        # start the search was lost in 3 of 40 simulated trials (docs/targetless.md, "A 16-line
        # head"). Coarser levels first widen the basin; they scale with the gap they must bridge
        # (a 2 deg start error on 2 deg lines is a whole line; 4 px first still lost 1 of 40
        # at 25 px, a third of the spacing 1 of 40 with chi2, a half none).
        assert line_px is not None
        levels = [*sparse_lines_levels(line_px), *levels]
        config = {**config, "blur_levels_px": levels}
    pairs = prepare_pairs(
        obs_c,
        T_start,
        fov_margin_deg=float(config["fov_margin_deg"]),
        vertical_edges=bool(config["vertical_edges"]),
        cache=prep_cache,
    )
    if (readout > 0.0 or estimate_readout) and pairs.twist is None:
        raise InputFormatError(
            ("estimate_rolling_shutter" if estimate_readout else "rolling_shutter_s")
            + ": the data do not carry the lidar's motion at each image; " + MOTION_SOURCES
        )
    if readout > 0.0:
        # each point at its row's time, the rows where the start projects them; taken
        # again at the global stage's result and at the estimate
        pairs = pairs.with_rolling_shutter(readout, T_start)
    # The global stage's coarse searches keep the raw reflectivity: its region-scale
    # dependence on the image widens the basin (KITTI drive 0005: one start of ten reaches
    # the right basin only so), while the candidates are scored, polished and refined on
    # the reflectivity's local contrast, whose peak is the unbiased one. Same points and
    # images, so only the reflectivity is swapped.
    coarse_pairs = pairs if obs_c is obs else pairs.with_intensity(obs)
    # before the search: data that cannot tell a clock offset fail in a moment, not after it
    motion_spread = check_motion_spread(pairs) if estimate_clock else None
    if estimate_readout:
        check_moving(pairs)
    if statistic != "edge":
        inten = pairs.intensity[np.isfinite(pairs.intensity)]
        if inten.size and float(np.ptp(inten)) == 0.0:
            raise InsufficientDataError(
                "reflectivity is constant over all points: MI/chi2/NID have nothing to match; "
                "use the 'edge' method"
            )
    max_m = float(config["max_offset_m"])
    max_rad = float(np.radians(float(config["max_offset_deg"])))
    information_polish = bool_option(config, "information_polish")
    # auto: clouds on the angular grid, where the final search stopped short of the
    # statistic's peak next to the reference (shuffled KITTI, docs/targetless.md)
    ridge = auto_option(config, "ridge_scan", pairs.frames_without_lines > 0)
    # the scan follows the information polish, on the histogram statistics' costs only
    ridge = ridge and information_polish and statistic != "edge"
    # auto: not where the laser lines lie far apart; on a simulated VLP-16 at 1242 x 375
    # (25 px) the fitted top lay 2 mm out along the ridge, and the RMS error was no smaller
    # (docs/targetless.md, "The fitted peak")
    peak_fit = auto_option(config, "peak_fit", not lines_far_apart) and statistic != "edge"
    local = LocalStage(
        optimizer=str(config["optimizer"]), max_iter=max_iter, final_step=final_step,
        information_polish=information_polish, ridge=ridge, peak_fit=peak_fit,
        peak_half_width=float(config.get("peak_fit_half_width", PEAK_FIT_HALF_WIDTH)),
        peak_agree=float(config.get("peak_fit_agree_units", 0.0)), seed=seed)
    bool_option(config, "rough_guess_check")
    # Not stated: the plain search's result may still be checked against a rotation grid
    # over a tape-measure guess's box. Not on few frames: there the statistic prefers wrong
    # poses, and on KITTI's 2-3-frame sets the extra starts found more of them (docs/targetless.md).
    wants_check = (unc is None and bool(config.get("rough_guess_check", False))
                   and bool(config["global_search"]))
    auto = wants_check and len(obs.frames) > FEW_FRAMES
    if unc is not None:
        max_m, max_rad = box_bounds(unc, max_m, max_rad)
    costs = RunCosts(statistic, config, pairs, coarse_pairs, T_start, max_m, max_rad,
                     min_overlap, prep_cache)

    glob = GlobalStage(costs, global_stages(statistic, config), levels, restarts,
                       coarse_restarts, bool(config["global_search"]), seed)
    spread = (glob.box_starts(unc) if unc is not None and config["global_search"] else [])
    glob.search(spread, True, f"{statistic} search")
    rough: dict[str, Any] | None = None
    if wants_check and not auto:
        rough = {"rough": False,
                 "skipped": f"{len(obs.frames)} frames (runs on more than {FEW_FRAMES})"}
    if auto and glob.best is not None:
        rough = glob.rough_guess_check(f"{statistic} search (rough guess)")
    assert glob.best is not None
    T = T_global = glob.best[1]
    if readout > 0.0:
        pairs = pairs.with_rolling_shutter(readout, T)
        costs.use_pairs(pairs)

    # Local stage on the finest level.
    raw_cost = costs.raw(levels[-1], T)
    cost = costs.bound(raw_cost)
    T = local.ascend(cost, T, raw_cost)

    def refine(c: HistogramCost, T0: F64) -> tuple[F64, float, int]:
        # a timing profile's pose search: the final search's compass steps, from a
        # neighbouring value's pose
        ch = PoseChart(T0)
        r = compass_search(costs.bound(c), ch, start_step=1.0,
                           min_step=max(final_step, 0.02))
        return ch.transform(r.s), float(r.value), r.evaluations

    timing_evals = 0  # the timing profiles' evaluations (the stages count their own)
    clock: ProfileFit | None = None
    if estimate_clock:
        assert isinstance(raw_cost, HistogramCost)
        raw_cost(T[None])  # the smoothing bandwidth fixed, shared by every offset
        # With the readout to estimate too, the offset at readout 0 also takes the rows'
        # mean delay, up to the readout's bound (measured: one street in 20 peaked at the
        # 50 ms bound for a 20 ms offset and a 30 ms readout)
        clock = fit_clock_offset(raw_cost, T, float(clock_bound), refine,
                                 readout_bound if estimate_readout else 0.0)
        timing_evals += clock.evaluations
        T = clock.T
    readout_fit: ProfileFit | None = None
    if estimate_readout:
        assert isinstance(raw_cost, HistogramCost)
        raw_cost(T[None])  # the bandwidth fixed (a no-op after the offset's profile)
        if clock is None:
            readout_fit = fit_readout(raw_cost, T, readout_bound, refine)
        else:
            # the points' mean row over H: how much of a readout the offset found took, to
            # start with
            pivot = pairs.with_clock_offset(clock.value_s).mean_row_fraction(T)
            readout_fit, clock = fit_readout_and_offset(
                raw_cost, T, readout_bound, refine, clock.value_s,
                pivot if np.isfinite(pivot) else 0.5, float(clock_bound))
            timing_evals += clock.evaluations
        timing_evals += readout_fit.evaluations
        readout = readout_fit.value_s
    # The fit the result goes on from: the offset's when there is one (with a readout, the
    # last of the alternating fits), else the readout's. Its pose and cost are what the
    # statistic is taken on when the readout found is 0 (one above 0 takes its rows again
    # below).
    timing_fit = clock if clock is not None else readout_fit
    if timing_fit is not None:
        T, cost = timing_fit.T, costs.bound(timing_fit.cost)
    if readout > 0.0:
        # The rows were taken at the global stage's result; at the estimate (and its clock
        # offset) they moved a little. Take them there and polish with the final search's
        # steps; the clock offset stays (a pixel's worth of readout is far below its sigma).
        # An estimated readout first gets what a given one had: the rows at the global
        # stage's result and the local stage from there. The profile's pose searches are
        # compass searches, which stop on the ridge of the coupled translation / pitch
        # direction (noise-free 0.38 cm / 0.024 deg off; 0.06 cm / 0.002 deg so).
        at = pairs if clock is None else pairs.with_clock_offset(clock.value_s)
        again = readout_fit is not None and config["optimizer"] != "none"
        for local_first in ([True, False] if again else [False]):
            T_rows = T_global if local_first else T
            pairs = at.with_rolling_shutter(readout, T_rows)
            if clock is not None:
                pairs = dataclasses.replace(pairs, pair_motion=None)
            costs.use_pairs(pairs)
            raw_cost = costs.raw(levels[-1], T_rows)
            at_offset: HistogramCost | EdgeCost = raw_cost
            if clock is not None or readout_fit is not None:
                assert isinstance(raw_cost, HistogramCost)
                raw_cost(T_rows[None])  # fixes the bandwidth, as for the profiles
            if clock is not None:
                assert isinstance(raw_cost, HistogramCost)
                at_offset = raw_cost.with_clock_offset(clock.value_s)
            cost = costs.bound(at_offset)
            if local_first:
                T = local.ascend(cost, T_global, at_offset)
            elif final_step > 0 and config["optimizer"] != "none":
                # without an optimizer the local stage polishes nothing either
                T = local.polish(cost, T, at_offset)
    elif timing_fit is not None and final_step > 0 and config["optimizer"] != "none":
        # A timing fit without a readout to take the rows again (a clock offset alone, or
        # a readout found at 0): its pose is a profile search's, along the axes only. The
        # final search, as every other result gets, at the fitted offset.
        T = local.polish(cost, T, timing_fit.cost)
    value = float(cost(T[None])[0])
    if not np.isfinite(value):
        raise InsufficientDataError(
            "no lidar point projects into any image at the estimate: the cameras and the "
            "lidar do not overlap at this extrinsic"
        )
    block_px = float(config.get("covariance_block_px", 64.0))
    model = (model_covariance(raw_cost, pairs, config, levels[-1], T, readout,
                              readout_fit is not None,
                              None if clock is None else clock.value_s, block_px)
             if config["covariance"] else ModelCovariance())
    cov, crlb = model.cov, model.crlb
    jk: dict[str, Any] | None = None
    if frame_jackknife:
        sub_cfg = {**config, "frame_jackknife": False, "covariance": False, "frames": ""}

        def run_without(keep: Sequence[int]) -> CalibrationResult:
            # every subset's frames are the data's: their preparation, done by this run, is
            # done once
            return calibrate_scan_image(obs.subset(frames=list(keep)), statistic, sub_cfg,
                                        initial, method, prep_cache=prep_cache)

        cov_jk, jk = jackknife_frames(len(obs.frames), T, run_without)
        if cov is not None:
            # How many model sigmas the frames' spread spans along its worst direction:
            # the square root of the largest eigenvalue of cov^-1 cov_jk.
            L = np.linalg.cholesky(np.linalg.inv(cov))
            jk["sigmas_of_model_covariance"] = round(
                float(np.sqrt(max(np.linalg.eigvalsh(L.T @ cov_jk @ L).max(), 0.0))), 2
            )
            # Never smaller than either: the model's (pixel noise) plus the frames' spread
            # (scene-level error; it repeats the noise part, a conservative sum).
            cov = cov + cov_jk
    extr = [Extrinsic(T, obs.rig_frame, obs.lidar_frame, cov)]
    for c in range(1, len(obs.cameras)):
        Tc = obs.T_cam_rig[c] @ T
        cc = None if cov is None else se3.compose_covariance(obs.T_cam_rig[c], None, cov)
        extr.append(Extrinsic(Tc, obs.cameras[c].frame, obs.lidar_frame, cc))
    diag: dict[str, Any] = {
        "cost": value,
        "statistic": statistic,
        "iterations": int(local.iterations),
        "evaluations": int(glob.evaluations + local.evaluations + timing_evals),
        "converged": bool(local.converged),
        "pairs": int(pairs.n_pairs),
        "points": int(raw_cost.n_points),
        "start": start_src,
        # the grid of the reflectivity's local contrast (sweep lines, ring lines, angular)
        "reflectivity_grid": grid_summary(grids) if obs_c is not obs else "none (raw reflectivity)",
        # the laser lines' spacing in the images, and whether it added coarse blur levels
        **({"line_spacing_px": round(line_px, 2)} if line_px is not None else {}),
        **({"blur_levels_px": levels} if sparse else {}),
        # Each global-stage candidate: the stage's statistic and this statistic's score there.
        "global_candidates": [
            {"stage": c["stage"], "score": round(c["score"], 6)} for c in glob.candidates
        ],
        "global_stages_skipped": glob.skipped,
        # whether the final search scans the ridge (option ridge_scan, auto: clouds
        # without laser lines; histogram statistics with information_polish)
        "ridge_scan": bool(ridge),
        # whether the estimate is the top of the quadratic fitted about the final search's
        # end (option peak_fit, auto: unless the laser lines lie far apart; histogram
        # statistics)
        "peak_fit": bool(peak_fit),
        # with peak_fit_half_width below the default: the peak fits whose narrower box left
        # a flat direction's top unresolved (or, with peak_fit_agree_units, lay further
        # from the default box's top), so that the default box's fit was taken
        "peak_fit_fallbacks": local.peak_fallbacks,
        # init_uncertainty's extra starts dropped in the race (all but SPREAD_KEEP a stage)
        "spread_starts_dropped": glob.raced_out,
        # rough_guess_check: whether a grid rotation outscored the plain search's result
        # (then init_uncertainty [20, 10]'s extra starts were searched too), both scores
        **({"rough_guess_check": rough} if rough is not None else {}),
        # the region around the start the searches stay in (max_offset_m / _deg, widened
        # to a stated init_uncertainty's box)
        "search_bounds_cm_deg": [round(costs.max_m * 100.0, 1),
                                 round(float(np.degrees(costs.max_rad)), 2)],
        "seconds": round(time.perf_counter() - t0, 3),
        "covariance": "CRLB (seed 002 eq. 14) times the effective-sample-size factor of "
        f"correlated votes (score scatter over {block_px:g} px image blocks)"
        + (", the pose's marginal of the joint (pose, "
           + ", ".join(n for n, on in (("clock offset", clock is not None),
                                       ("readout", readout_fit is not None)) if on)
           + ") information" if clock is not None or readout_fit is not None else "")
        + (" plus the frame jackknife's covariance" if jk is not None else "")
        if cov is not None
        else f"none: {model.note or 'disabled'}",
    }
    if jk is not None:
        diag["frame_jackknife"] = jk
    if readout > 0.0 or readout_fit is not None:
        # what the points were corrected for: the overlay, the report and the cost slices
        # apply it again (CalibrationResult.rolling_shutter_s)
        diag["rolling_shutter_s"] = readout
    if readout_fit is not None:
        diag["rolling_shutter_estimated"] = True
        # the profile at the clock offset of targetless_readout's docstring
        diag.update(_timing_diagnostics("rolling_shutter", readout_fit, model.readout_sigma,
                                        model.readout_sigma0, jk))
    if clock is not None and motion_spread is not None:
        # camera stamp + offset = the lidar clock's time of the image
        diag["clock_offset_ms"] = round(1000.0 * clock.value_s, 3)
        diag.update(_timing_diagnostics("clock_offset", clock, model.clock_sigma,
                                        model.clock_sigma0, jk))
        diag["motion_spread"] = {"speed_m_s": round(motion_spread[0], 3),
                                 "turn_rate_deg_s": round(float(np.degrees(motion_spread[1])),
                                                          3)}
    if rough is not None and rough["rough"]:
        diag["note"] = (
            "the initial guess looked rough: a rotation "
            f"{rough['best_grid_rotation_deg']:.1f} deg from it scored above "
            "the plain search's result, so the extra starts of init_uncertainty=[20, 10] were "
            "searched too (about twice the time); for a guess rougher than 20 cm / 10 deg per "
            "axis, state init_uncertainty"
        )
    guidance = guidance_lines(jk, len(obs.frames), pairs.frames_without_lines,
                         model_covariance=cov is not None)
    if guidance:
        diag["guidance"] = guidance
    if cov is not None and crlb is not None:
        sig = np.sqrt(np.diag(cov))
        sig0 = np.sqrt(np.diag(crlb))
        diag["sigma_mm"] = [round(float(v) * 1000, 3) for v in sig[:3]]
        diag["sigma_deg"] = [round(float(np.degrees(v)), 4) for v in sig[3:]]
        diag["crlb_sigma_mm"] = [round(float(v) * 1000, 3) for v in sig0[:3]]
        diag["crlb_sigma_deg"] = [round(float(np.degrees(v)), 4) for v in sig0[3:]]
        diag["covariance_inflation"] = round(model.inflation, 2)
    return CalibrationResult(method, tuple(extr), diag, dict(config))


def _timing_diagnostics(key: str, fit: ProfileFit, sigma_s: float, sigma0_s: float,
                        jk: dict[str, Any] | None) -> dict[str, Any]:
    """A timing parameter's ``{key}_sigma_ms`` (the model's sigma, plus the frame
    jackknife's spread when it ran, as for the pose), ``{key}_crlb_sigma_ms`` (without the
    correlation factor) and ``{key}_profile`` ([value ms, statistic] of every value tried)."""
    out: dict[str, Any] = {}
    if np.isfinite(sigma_s):
        sigma_ms = 1000.0 * sigma_s
        if jk is not None and f"{key}_sigma_ms" in jk:
            sigma_ms = float(np.hypot(sigma_ms, jk[f"{key}_sigma_ms"]))
        out[f"{key}_sigma_ms"] = round(sigma_ms, 3)
        out[f"{key}_crlb_sigma_ms"] = round(1000.0 * sigma0_s, 3)
    out[f"{key}_profile"] = [[round(1000.0 * d, 3), round(v, 6)] for d, v in sorted(fit.profile)]
    return out


def _calibrate_fn(statistic: str, name: str) -> CalibrateFn:
    def fn(
        obs: Any, config: Mapping[str, Any], initial: CalibrationResult | None
    ) -> CalibrationResult:
        return calibrate_scan_image(obs, statistic, config, initial, name)

    return fn


_SUMMARIES = {
    "mi": "camera(s) + 3D lidar, no target: reflectivity-grey mutual information (Pandey), CRLB",
    "chi2": "camera(s) + 3D lidar, no target: chi-square dependence statistic, CRLB",
    "nid": "camera(s) + 3D lidar, no target: normalised information distance, CRLB",
    "edge": "camera(s) + 3D lidar, no target: image edges vs lidar range discontinuities",
}

# Measured: docs/targetless.md (the simulator's textures, KITTI drive 0005).
_EDGE_DEMO_NOTE = (
    "the simulator's noise textures put strong image gradients everywhere, which mislead the "
    "edge score; on real streets (KITTI drive 0005, 10 frames spread over the drive) it ends "
    "within 0.5 deg / 5 cm in 9-10 of 10 trials"
)

for _name in ("mi", "chi2", "nid", "edge"):
    register(
        Method(
            name=_name,
            summary=_SUMMARIES[_name],
            observation_kinds=("scan-image",),
            calibrate=_calibrate_fn(_name, _name),
            # The edge cost has a narrower basin on real data: two restarts by default.
            defaults=dict(EDGE_DEFAULTS) if _name == "edge" else dict(HISTOGRAM_DEFAULTS),
            scenario="spinning-lidar",
            demo_config=dict(QUICK),
            demo_note=_EDGE_DEMO_NOTE if _name == "edge" else "",
            ranges={k: v for k, v in RANGES.items()
                    if k in (EDGE_DEFAULTS if _name == "edge" else HISTOGRAM_DEFAULTS)},
        )
    )
