"""What each method optimises, as a function of its extrinsic: the values cost slices show.

Every builder prepares the data once, around a result (points picked, features found and
board poses estimated at the result's extrinsic), and returns an
:class:`~camlidar.methods.registry.Objective` whose ``evaluate`` scores any candidate
extrinsic with everything else held fixed. That is the method's own cost where the method
has one unknown (the targetless statistics, hand-eye); where the method also estimates
nuisance unknowns (target poses, a swathe's image selection) they stay at their values at
the result, and the ``note`` says so. Methods without a builder here have no slices.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from camlidar.data.result import CalibrationResult
from camlidar.errors import InputFormatError
from camlidar.geometry import se3
from camlidar.methods.registry import Objective, register_objective

__all__: list[str] = []

F64 = NDArray[np.float64]


def _batch(T: Any) -> F64:
    return np.asarray(T, dtype=np.float64).reshape(-1, 4, 4)


def _scan_image(obs: Any, config: Mapping[str, Any], result: CalibrationResult) -> Objective:
    from camlidar.costs.scan_image_cost import prepare_pairs, visibility_mask
    from camlidar.data.scan_image import ScanImageObservations
    from camlidar.methods.targetless import make_cost, selected_frames

    if not isinstance(obs, ScanImageObservations):
        raise InputFormatError(f"{result.method}: expects scan-image observations")
    obs = selected_frames(obs, config)
    clock = result.clock_offset_ms()
    offset = None if clock is None else clock[0] / 1000.0
    if offset is not None:  # the statistic as the method maximised it, at its clock offset
        obs = obs.at_clock_offset(offset)
    T_hat = result.get(obs.rig_frame, obs.lidar_frame).T
    pairs = prepare_pairs(obs, T_hat, fov_margin_deg=float(config["fov_margin_deg"]),
                          vertical_edges=bool(config["vertical_edges"]))
    readout = result.rolling_shutter_s()
    if readout > 0.0:  # the points at their rows' times, as the method's last search had them
        pairs = pairs.with_rolling_shutter(readout, T_hat)
    levels = [float(b) for b in config["blur_levels_px"]] or [0.0]
    mask = visibility_mask(pairs, T_hat) if config["visibility"] else None
    cost = make_cost(result.method, pairs, config, levels[-1], mask)
    names = {"mi": "mutual information", "chi2": "chi-square statistic",
             "nid": "negative normalised information distance",
             "edge": "edge alignment score"}
    return Objective(
        names.get(result.method, result.method), "higher", obs.rig_frame, obs.lidar_frame,
        lambda T: np.asarray(cost(_batch(T)), dtype=np.float64),
        f"the statistic at the finest blur level ({levels[-1]} px) over "
        f"{pairs.n_pairs} scan-image pairs"
        + ("" if offset is None else f", at the clock offset {1000 * offset:+.2f} ms")
        + ("" if readout == 0.0 else f", a rolling shutter of {1000 * readout:.1f} ms"),
    )


def _lrf_target(obs: Any, config: Mapping[str, Any], result: CalibrationResult) -> Objective:
    from camlidar.methods.lrf_features import (
        bundle_snapshot,
        candidate_cost,
        prepare_snapshots,
    )

    kind = "vtarget" if result.method == "vtarget" else "any"
    prepared, _ = prepare_snapshots(obs, kind, config)
    edges = bool(config.get("use_edges", False))
    snaps = [bundle_snapshot(p, obs.target, edges) for p in prepared]
    sigma = float(obs.range_sigma)

    def evaluate(T: Any) -> F64:
        return np.array([candidate_cost(snaps, obs.camera, Tk, sigma) for Tk in _batch(T)])

    return Objective(
        "whitened laser residual (sum of squares)", "lower", obs.camera_frame, obs.lrf_frame,
        evaluate,
        f"laser points of {len(snaps)} snapshots against the board planes"
        + (" and outer edges" if edges else "")
        + "; board poses held at their image (PnP) estimates",
    )


def _board_scan(obs: Any, config: Mapping[str, Any], result: CalibrationResult) -> Objective:
    from camlidar.methods.checkerboard_3d import board_plane_camera

    T_hat = result.get(obs.camera.frame, obs.lidar_frame).T
    thr = float(config["ransac_threshold_m"])
    planes: list[tuple[F64, float, F64]] = []
    for k, v in enumerate(obs.views):
        plane = board_plane_camera(obs, k)
        if plane is None:
            continue
        n, d = plane
        P = v.cloud.xyz
        # The board's points are those on the image's board plane at the result.
        near = np.abs(se3.transform_points(T_hat, P) @ n - d) < thr
        if near.sum() >= 10:
            planes.append((n, d, P[near]))
    if not planes:
        raise InputFormatError("checkerboard-3d: no view has board points at this result")

    def evaluate(T: Any) -> F64:
        out = []
        for Tk in _batch(T):
            r = np.concatenate([se3.transform_points(Tk, P) @ n - d for n, d, P in planes])
            out.append(float(np.sqrt(np.mean(r**2))))
        return np.array(out)

    return Objective(
        "RMS point-to-plane distance (m)", "lower", obs.camera.frame, obs.lidar_frame,
        evaluate,
        f"lidar points within {thr * 1000:.0f} mm of the image's board plane at the result, "
        f"{len(planes)} views",
    )


def _handeye(obs: Any, config: Mapping[str, Any], result: CalibrationResult) -> Objective:
    from camlidar.methods.handeye import collect_motions
    from camlidar.optim.handeye_refine import handeye_residuals

    A, B, notes = collect_motions(obs, config)
    metric = not notes.get("camera_scale_unknown", False)
    s_rot = float(np.radians(float(config["sigma_rotation_deg"])))
    s_t = float(config["sigma_translation_m"])

    def evaluate(T: Any) -> F64:
        out = []
        for Tk in _batch(T):
            r_rot, r_t = handeye_residuals(A, B, Tk, metric_camera=metric)
            out.append(float(np.sum((r_rot / s_rot) ** 2) + np.sum((r_t / s_t) ** 2)))
        return np.array(out)

    return Objective(
        "whitened AX = XB residual (sum of squares)", "lower", obs.camera_frame,
        obs.lrf_frame, evaluate,
        f"{A.shape[0]} motion pairs ({notes.get('laser_motion_source', 'laser motions')}), "
        "no priors",
    )


def _motion_discrete(obs: Any, config: Mapping[str, Any],
                     result: CalibrationResult) -> Objective:
    from camlidar.methods.motion_discrete import epipolar_objective

    X = result.get(obs.camera_frame, obs.lrf_frame).T
    score, n_pairs = epipolar_objective(obs, config, X)
    return Objective(
        "mean symmetric epipolar distance (px)", "lower", obs.camera_frame, obs.lrf_frame,
        lambda T: np.array([score(Tk) for Tk in _batch(T)]),
        f"{n_pairs} image pairs tracked at the result; fiducial motions held at their "
        "measured values (the joint scheme refines them)",
    )


def _motion_differential(obs: Any, config: Mapping[str, Any],
                         result: CalibrationResult) -> Objective:
    from camlidar.methods.motion_differential import build_problem, flow_score

    problem = build_problem(obs, config)
    score = flow_score(problem, config)
    return Objective(
        "mean robust optic-flow cost per laser point", "lower", obs.camera_frame,
        obs.lrf_frame, lambda T: np.array([score(Tk) for Tk in _batch(T)]),
        f"{problem.n_pairs} frame pairs at the finest smoothing scale; laser motions held at "
        "their measured values",
    )


def _pushbroom(obs: Any, config: Mapping[str, Any], result: CalibrationResult) -> Objective:
    from camlidar.costs.swathe_cost import swathe_statistics
    from camlidar.methods.pushbroom import camera_costs

    cam0 = obs.camera_frames[0]
    T_hat = result.get(cam0, obs.lrf_frame).T
    T_ci_c0 = [obs.rig.T_cami_camj(name, cam0).T for name in obs.camera_frames]
    data = camera_costs(obs, config, [T @ T_hat for T in T_ci_c0])
    use_mi = config["mode"] == "mi"

    def evaluate(T: Any) -> F64:
        out = []
        for Tk in _batch(T):
            stats = [swathe_statistics(d, Tc @ Tk) for d, Tc in zip(data, T_ci_c0, strict=True)]
            out.append(float(np.mean([s[1] if use_mi else s[0] for s in stats])))
        return np.array(out)

    return Objective(
        "mean mutual information" if use_mi else "mean normalised information distance",
        "higher" if use_mi else "lower", cam0, obs.lrf_frame, evaluate,
        f"over {len(data)} camera(s) with the rig's mounting fixed, swathes rebuilt per "
        "candidate, images and beams chosen at the result",
    )


register_objective(("mi", "chi2", "nid", "edge"), _scan_image)
register_objective(("vtarget", "zhang-pless", "vasconcelos", "zhou"), _lrf_target)
register_objective(("checkerboard-3d",), _board_scan)
register_objective(("handeye",), _handeye)
register_objective(("pushbroom",), _pushbroom)
register_objective(("motion-discrete",), _motion_discrete)
register_objective(("motion-differential",), _motion_differential)
