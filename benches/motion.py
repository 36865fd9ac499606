"""Motion-based camera-LRF calibration (seed 000): hand-eye accuracy, scan matching, pipeline.

(a) Hand-eye AX = XB on synthetic general 3D motions (20 motions, both sensors' motions
    perturbed by the same noise): median rotation / translation error over Monte-Carlo trials
    of camlidar's closed form (eq. 8-10), its refinement, and OpenCV's five calibrateHandEye
    methods on the very same motions; time per solve relative to OpenCV TSAI (same run).
(b) Planar motion: what each solver does with the unobservable camera height.
(c) Scan matching on synthetic 180-beam scans with 15 clutter points each: generalised
    Hausdorff (eq. 16, K = 160/180) versus trimmed point-to-line ICP (from the same rough
    guess), error and time.
(d) The motion-lrf scenario end to end, one row per source of ego-motions (given = truth +
    noise, scan matching, odometry, monocular images).
(e) The discrete epipolar method (motion-discrete) on the same scenario: mean symmetric
    epipolar distance before/after, rotation and translation error, joint and alternating
    (seed §4.1.2) schemes, per fiducial motion source.
(f) motion-discrete over several scenario seeds (general motion): error spread and NEES of
    the reported covariance (chi-square with 6 degrees of freedom when honest), for each
    translation noise per step of the fiducial motions given; ``--tracks`` replaces the
    method's image correspondences (truth-predicted warp, or exact partners plus iid noise)
    to tell what the tracks add from what the rest does.
(g) The Cramér-Rao bound of the same joint problem on the scenarios' true motions with
    idealised image points: what the fiducial noise alone leaves of the lever arm.
(h) One scene fixed, only the fiducial noise redrawn: the reported covariance against the
    spread of the estimates (with the range of eigenvalues an exact covariance gives at
    that many draws, ``honest_95``), and the offset the image tracks add.

    python benches/motion.py [--quick] [--sections abcdefgh] [--fiducial-noise-mm 0.5,1,2]
        [--tracks own|truth-predicted|exact] [--supersample K] [--track-affine]
        [--track-local-affine PX] [--track-errors]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from camlidar.errors import CalibrationError
from camlidar.eval.errors import compare_results
from camlidar.geometry import se3
from camlidar.methods.registry import get_method, resolve_config
from camlidar.optim.handeye_linear import solve_handeye_linear
from camlidar.optim.handeye_opencv import OPENCV_HANDEYE_METHODS, solve_handeye_opencv
from camlidar.optim.handeye_refine import refine_handeye
from camlidar.optim.scanmatch_hausdorff import match_scans_hausdorff
from camlidar.optim.scanmatch_icp import match_scans_icp
from camlidar.sim.handeye_motions import handeye_motions
from camlidar.sim.registry import get_scenario
from camlidar.sim.scan2d import add_outliers, cast_scan, relative_pose_2d, room_segments

OUT = Path(__file__).resolve().parent / "out"
X_TRUE = se3.make_transform(se3.so3_exp([1.2, -1.1, 1.0]), [0.1, -0.3, 0.05])


def _err(T: np.ndarray) -> tuple[float, float]:
    return (float(np.degrees(se3.rotation_angle(T[:3, :3] @ X_TRUE[:3, :3].T))),
            float(np.linalg.norm(T[:3, 3] - X_TRUE[:3, 3])))


def bench_handeye(trials: int) -> list[dict[str, Any]]:
    rows = []
    for sr_deg, st in ((0.0, 0.0), (0.05, 0.002), (0.1, 0.005), (0.3, 0.01), (1.0, 0.03)):
        rng = np.random.default_rng(0)
        sr = np.radians(sr_deg)
        res: dict[str, list[tuple[float, float, float]]] = {}
        for _ in range(trials):
            A, B = handeye_motions(rng, X_TRUE, 20, False, sr, st)
            solvers: dict[str, Any] = {
                "camlidar eq. 8-10": lambda A=A, B=B: solve_handeye_linear(A, B).T_cam0_lrf,
                "camlidar refined": lambda A=A, B=B, sr=sr, st=st: refine_handeye(
                    A, B, solve_handeye_linear(A, B).T_cam0_lrf,
                    sigma_rotation=max(sr, 1e-4), sigma_translation=max(st, 1e-3)).T_cam0_lrf,
            }
            for m in OPENCV_HANDEYE_METHODS:
                solvers[f"opencv {m}"] = lambda A=A, B=B, m=m: solve_handeye_opencv(A, B, m)
            for name, fn in solvers.items():
                t0 = time.perf_counter()
                T = fn()
                dt = time.perf_counter() - t0
                r, t = _err(T)
                res.setdefault(name, []).append((r, t, dt))
        base = float(np.median([x[2] for x in res["opencv tsai"]]))
        for name, vals in res.items():
            a = np.array(vals)
            rows.append({"noise_deg": sr_deg, "noise_m": st, "solver": name,
                         "rot_err_deg_median": float(np.median(a[:, 0])),
                         "trans_err_mm_median": float(np.median(a[:, 1]) * 1000),
                         "time_ms": float(np.median(a[:, 2]) * 1000),
                         "time_vs_tsai": float(np.median(a[:, 2]) / base)})
    return rows


def bench_planar() -> list[dict[str, Any]]:
    rng = np.random.default_rng(1)
    A, B = handeye_motions(rng, X_TRUE, 20, True, np.radians(0.05), 0.002)
    a_cam = X_TRUE[:3, :3] @ np.array([0.0, 0.0, 1.0])
    rows = []
    ref = refine_handeye(A, B, solve_handeye_linear(A, B).T_cam0_lrf,
                         sigma_rotation=np.radians(0.05), sigma_translation=0.002)
    e = se3.se3_log(ref.T_cam0_lrf @ se3.inverse(X_TRUE))
    perp = e[:3] - (e[:3] @ a_cam) * a_cam
    rows.append({"solver": "camlidar refined",
                 "rot_err_deg": float(np.degrees(np.linalg.norm(e[3:]))),
                 "trans_err_perp_mm": float(np.linalg.norm(perp) * 1000),
                 "reported": "; ".join(d.name for d in ref.unobservable) or "nothing"})
    h = -float((X_TRUE[:3, :3].T @ X_TRUE[:3, 3])[2])
    from camlidar.optim.handeye_refine import HandEyePrior

    ref2 = refine_handeye(A, B, ref.T_cam0_lrf, sigma_rotation=np.radians(0.05),
                          sigma_translation=0.002, prior=HandEyePrior(camera_height=h))
    r, t = _err(ref2.T_cam0_lrf)
    rows.append({"solver": "camlidar + camera_height prior", "rot_err_deg": r,
                 "trans_err_perp_mm": t * 1000, "reported": "nothing (prior fixes it)"})
    for m in OPENCV_HANDEYE_METHODS:
        try:
            T = solve_handeye_opencv(A, B, m)
            e = se3.se3_log(T @ se3.inverse(X_TRUE))
            perp = e[:3] - (e[:3] @ a_cam) * a_cam
            rows.append({"solver": f"opencv {m}",
                         "rot_err_deg": float(np.degrees(np.linalg.norm(e[3:]))),
                         "trans_err_perp_mm": float(np.linalg.norm(perp) * 1000),
                         "reported": "(no diagnostics)"})
        except Exception as exc:  # cv2.error on degenerate input
            rows.append({"solver": f"opencv {m}", "rot_err_deg": float("nan"),
                         "trans_err_perp_mm": float("nan"),
                         "reported": "raised: " + str(exc).strip().splitlines()[-1][:50]})
    return rows


def bench_scan_matching(trials: int) -> list[dict[str, Any]]:
    rng = np.random.default_rng(2)
    segs = room_segments()
    res: dict[str, list[tuple[float, float, float]]] = {}
    for _ in range(trials):
        p0 = np.array([rng.uniform(-1, 1), rng.uniform(-1, 0.5), rng.uniform(-np.pi, np.pi)])
        p1 = p0 + np.array([*rng.uniform(-0.3, 0.3, 2), rng.uniform(-0.25, 0.25)])
        truth = relative_pose_2d(p0, p1)
        P0 = add_outliers(cast_scan(p0, segs, range_noise=0.005, rng=rng), 15, rng)
        P1 = add_outliers(cast_scan(p1, segs, range_noise=0.005, rng=rng, offset=0.5), 15, rng)
        guess = truth + np.array([0.05, -0.05, np.radians(3.0)])  # odometry-like
        variants: tuple[tuple[str, Any, dict[str, Any]], ...] = (
            ("hausdorff eq. 16 (no guess)", match_scans_hausdorff, {"initial": None}),
            ("hausdorff eq. 16 (guess)", match_scans_hausdorff, {"initial": guess}),
            ("icp point-to-line (guess)", match_scans_icp, {"initial": guess}),
            ("icp point-to-point (guess)", match_scans_icp,
             {"initial": guess, "point_to_line": False}),
        )
        for name, fn, kw in variants:
            t0 = time.perf_counter()
            m = fn(P0, P1, **kw)
            dt = time.perf_counter() - t0
            res.setdefault(name, []).append(
                (float(np.hypot(*(m.xytheta[:2] - truth[:2]))),
                 float(np.degrees(abs(m.xytheta[2] - truth[2]))), dt))
    rows = []
    base = float(np.median([x[2] for x in res["icp point-to-line (guess)"]]))
    for name, vals in res.items():
        a = np.array(vals)
        rows.append({"matcher": name, "trans_err_mm_median": float(np.median(a[:, 0]) * 1000),
                     "trans_err_mm_p95": float(np.percentile(a[:, 0], 95) * 1000),
                     "rot_err_deg_median": float(np.median(a[:, 1])),
                     "rot_err_deg_p95": float(np.percentile(a[:, 1], 95)),
                     "time_ms": float(np.median(a[:, 2]) * 1000),
                     "time_vs_icp": float(np.median(a[:, 2]) / base)})
    return rows


def _run(m: Any, ds: Any, cfg: dict[str, Any], label: dict[str, Any],
         details: Callable[[dict[str, Any]], dict[str, Any]]) -> dict[str, Any]:
    """One row: ``m`` on ``ds`` with ``cfg``, its error against the truth, NEES and time, the
    ``details`` drawn from its diagnostics; a typed failure becomes a row saying why."""
    t0 = time.perf_counter()
    try:
        r = m.calibrate(ds.observations, resolve_config(m, cfg), None)
    except CalibrationError as exc:
        return {**label, "failed": str(exc)[:80]}
    dt = time.perf_counter() - t0
    e = compare_results(r, ds.truth)[0]
    d = r.diagnostics
    return {
        **label, **details(d),
        "rot_err_deg": e.rotation_deg, "trans_err_mm": e.translation_m * 1000,
        "nees": e.nees,
        "unobservable": "; ".join(u["name"] for u in d["unobservable"]),
        "time_s": dt,
    }


def bench_pipeline(steps: int) -> list[dict[str, Any]]:
    sc = get_scenario("motion-lrf")
    m = get_method("handeye")
    rows = []
    for motion in ("general", "planar"):
        ds = sc.simulate(seed=0, motion=motion, steps=steps, images=True)
        h = ds.meta["camera_height_above_lrf_m"]
        configs: list[tuple[str, dict[str, Any]]] = [
            ("given", {}),
            ("laser: hausdorff", {"laser_motion_source": "hausdorff"}),
            ("laser: icp", {"laser_motion_source": "icp"}),
            ("laser: odometry", {"laser_motion_source": "odometry"}),
            ("camera: images", {"camera_motion_source": "images"}),
        ]
        if motion == "planar":
            configs = [(n + " + height prior", {**c, "camera_height": h}) for n, c in configs]
            configs.insert(0, ("given, no prior", {}))
        for name, cfg in configs:
            rows.append(_run(m, ds, cfg, {"motion": motion, "sources": name}, lambda d: {
                "laser_source": d["laser_motion_source"],
                "camera_source": d["camera_motion_source"],
            }))
    return rows


def bench_discrete(steps: int) -> list[dict[str, Any]]:
    sc = get_scenario("motion-lrf")
    m = get_method("motion-discrete")
    rows = []
    for motion in ("general", "planar"):
        ds = sc.simulate(seed=0, motion=motion, steps=steps, images=True)
        h = ds.meta["camera_height_above_lrf_m"]
        configs: list[tuple[str, dict[str, Any]]] = [
            ("joint, fiducial: given (2 mm, 0.05 deg)",
             {"fiducial_sigma_m": 0.002, "fiducial_sigma_deg": 0.05}),
            ("alternate, fiducial: given", {"scheme": "alternate"}),
            ("joint, fiducial: odometry (1 cm, 0.6 deg)",
             {"laser_motion_source": "odometry", "fiducial_sigma_m": 0.01,
              "fiducial_sigma_deg": 0.6}),
        ]
        if motion == "planar":
            configs.append(("joint, fiducial: hausdorff", {"laser_motion_source": "hausdorff"}))
            configs = [(n + " + height prior", {**c, "camera_height": h}) for n, c in configs]
            configs.insert(0, ("joint, fiducial: given, no prior",
                               {"fiducial_sigma_m": 0.002, "fiducial_sigma_deg": 0.05}))
        for name, cfg in configs:
            rows.append(_run(m, ds, cfg, {"motion": motion, "setting": name}, lambda d: {
                "start": d["start"].split(" (")[0], "pairs": d["n_pairs"],
                "epi_px_before": d["mean_epipolar_px_initial"],
                "epi_px_after": d["mean_epipolar_px_final"],
            }))
    return rows


TRACKS = ("own", "truth-predicted", "exact")


def _scenario_cameras(seed: int, steps: int) -> tuple[Any, np.ndarray]:
    """The motion-lrf scene and camera poses ``T_world_cam0`` (steps, 4, 4) of a seed.

    Rebuilt with the scenario's own draws (the scene is its generator's first draw, the
    general-motion path its second); checked against the scenario's true motions, so a
    change of the scenario raises here instead of giving wrong correspondences.
    """
    from camlidar.sim.motion_lrf import T_BASE_CAM0, motion_lrf_scene
    from camlidar.sim.trajectories import general_motion

    rng = np.random.default_rng(seed)
    scene = motion_lrf_scene(rng, "complex", "good")
    traj = general_motion(rng, steps, rate_hz=3.0, radius=0.6, max_angle_deg=30.0,
                          max_hz=0.25, center=(0.0, 0.0, 0.6))
    T_wc = traj.T_world_body @ T_BASE_CAM0
    X, B = _true_steps(seed, steps)
    for k in range(steps - 1):
        A = se3.inverse(T_wc[k]) @ T_wc[k + 1]
        if not np.allclose(A, X @ B[k] @ se3.inverse(X), atol=1e-9):
            raise RuntimeError("the rebuilt motion-lrf camera path does not match the scenario")
    return scene, T_wc


def _exact_partners(p: Any, frames: list[int], scene: Any,
                    T_wc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A pair's exact partners of its first-image points: the surface point each one sees
    (ray cast), projected into the second camera (true relative pose). Returns ``(seen
    (N,) mask over p.x0 of the points visible in both, x1 (K, 2) their exact normalised
    partners)``; points hidden in the second camera are dropped."""
    from camlidar.sim.raycast import raycast

    Ta, Tb = T_wc[frames[p.span[0]]], T_wc[frames[p.span[1]]]
    rays = np.column_stack([p.x0, np.ones(len(p.x0))])
    d_w = se3.transform_points(se3.make_transform(Ta[:3, :3], np.zeros(3)), rays)
    hit = raycast(scene, Ta[:3, 3], d_w)
    P_w = np.asarray(hit.point)[hit.hit]
    back = P_w - Tb[:3, 3]
    seen = raycast(scene, Tb[:3, 3], back)
    P_b = se3.transform_points(se3.inverse(Tb), P_w)
    ok = (seen.hit & (np.abs(seen.range - np.linalg.norm(back, axis=1)) < 1e-3)
          & (P_b[:, 2] > 0.05))
    mask = np.zeros(len(p.x0), dtype=bool)
    mask[np.flatnonzero(hit.hit)[ok]] = True
    return mask, P_b[ok, :2] / P_b[ok, 2:3]


def _exact_pairs(pairs: list[Any], frames: list[int], scene: Any, T_wc: np.ndarray,
                 noise_px: float, focal: float, rng: np.random.Generator) -> list[Any]:
    """Each pair's first-image points with their exact partners (``_exact_partners``),
    then iid Gaussian noise of ``noise_px`` on every coordinate of both."""
    from camlidar.optim.handeye_epipolar import EpipolarPair

    out = []
    for p in pairs:
        mask, x1 = _exact_partners(p, frames, scene, T_wc)
        x0 = p.x0[mask]
        s = noise_px / focal
        out.append(EpipolarPair(x0 + rng.normal(0.0, s, x0.shape),
                                x1 + rng.normal(0.0, s, x1.shape), p.span))
    return out


def _track_error_stats(pairs: list[Any], frames: list[int], scene: Any, T_wc: np.ndarray,
                       focal: float) -> dict[str, Any]:
    """The tracks of a run against their exact partners (as ``_exact_pairs`` finds them,
    without noise): the error across the true epipolar line, the part the epipolar distance
    sees, as the median over the pairs of its robust sigma (1.4826 x MAD, px) for pairs 1, 2,
    3 frames apart; and the correlation of one corner's 2D error (below 2 px) between the
    pairs (a, a + 1) and (a, a + 2), which share the first image and its corners."""
    by_gap: dict[int, list[float]] = {}
    errs: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}
    for p in pairs:
        a, b = frames[p.span[0]], frames[p.span[1]]
        ok, x1_exact = _exact_partners(p, frames, scene, T_wc)
        x0, e = p.x0[ok], (p.x1[ok] - x1_exact) * focal
        T_ba = se3.inverse(T_wc[b]) @ T_wc[a]
        line = np.column_stack([x0, np.ones(len(x0))]) @ (se3.hat(T_ba[:3, 3])
                                                           @ T_ba[:3, :3]).T
        e_perp = np.sum(e * line[:, :2], axis=1) / np.linalg.norm(line[:, :2], axis=1)
        by_gap.setdefault(b - a, []).append(
            float(1.4826 * np.median(np.abs(e_perp - np.median(e_perp)))))
        small = np.linalg.norm(e, axis=1) < 2.0
        errs[(a, b)] = (x0[small], e[small])
    num = d1 = d2 = 0.0
    for (a, b), (x0, e) in errs.items():
        if b - a != 1 or (a, a + 2) not in errs:
            continue
        x0b, eb = errs[(a, a + 2)]
        where = {tuple(v): i for i, v in enumerate(x0b)}
        idx = [(i, where[tuple(v)]) for i, v in enumerate(x0) if tuple(v) in where]
        if idx:
            i1, i2 = np.array(idx).T
            num += float(np.sum(e[i1] * eb[i2]))
            d1 += float(np.sum(e[i1] ** 2))
            d2 += float(np.sum(eb[i2] ** 2))
    return {"track_perp_px": " ".join(f"{np.median(by_gap[g]):.3f}" for g in sorted(by_gap)),
            "track_corr_1v2": num / np.sqrt(d1 * d2) if d1 * d2 > 0 else float("nan")}


def bench_discrete_trials(
    steps: int, seeds: list[int], fiducial_noise_m: float = 0.002, estimate: bool = True,
    image_scale: bool = True, told_m: float | None = None, tracks: str = "own",
    exact_noise_px: float = 0.1, options: dict[str, Any] | None = None,
    supersample: int = 1, track_affine: bool = False, track_errors: bool = False,
) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """motion-discrete (joint, given fiducial motions) over scenario seeds: error and NEES.

    The fiducial motions are the truth plus ``fiducial_noise_m`` / 0.05 deg per step, and the
    method is told that noise (``fiducial_sigma_*``), as a user with known odometry would;
    ``estimate`` is the method's ``estimate_fiducial_sigma``. ``fiducial_noise_m`` 0 gives exact
    fiducial motions (the method told 0.1 mm / 0.002 deg, its sigmas must be positive): what
    the images alone leave. ``told_m`` tells the method another translation noise than the
    simulated one (0.05 deg of rotation noise then too): exact motions told 2 mm show what
    the images add at the weights that 2 mm per step gives them.

    ``tracks`` (a diagnosis of the image part; the method's tracking replaced for the run):
    ``own`` the method as is; ``truth-predicted`` its tracker with the second image warped
    by the true camera rotation instead of the one the start and the noisy fiducial motions
    predict; ``exact`` the tracked first-image points with exact partners plus iid noise of
    ``exact_noise_px`` (``_exact_pairs``): image errors that are independent by construction.
    ``options``: further motion-discrete options (``track_max_residual``, ``track_window``,
    ``epipolar_loss``, ...). ``supersample``: the scenario's rays per pixel side (1 point
    samples the texture; the scenes, paths and noise draws are the same for every value).
    ``track_affine``: motion-discrete's ``track_affine`` (every track refined under an
    affine patch warp). ``track_errors``: each row also gets ``_track_error_stats`` of the pairs the
    method tracked.
    """
    from camlidar.methods import motion_discrete as md

    if tracks not in TRACKS:
        raise ValueError(f"tracks: one of {TRACKS}, got {tracks!r}")
    sc = get_scenario("motion-lrf")
    m = get_method("motion-discrete")
    exact = fiducial_noise_m == 0
    told_exact = exact and told_m is None
    cfg = resolve_config(m, {"fiducial_sigma_m": 1e-4 if told_exact else (
                                 fiducial_noise_m if told_m is None else told_m),
                             "fiducial_sigma_deg": 0.002 if told_exact else 0.05,
                             "fiducial_sigma_floor_m": 1e-4 if exact else 0.0002,
                             "fiducial_sigma_floor_deg": 0.002 if exact else 0.005,
                             "estimate_fiducial_sigma": estimate,
                             "estimate_image_scale": image_scale,
                             "track_affine": track_affine,
                             **(options or {})})
    rows = []
    own_tracker = md.track_pairs
    for seed in seeds:
        ds = sc.simulate(seed=seed, motion="general", steps=steps, images=True,
                         motion_noise_m=fiducial_noise_m,
                         motion_noise_deg=0.0 if exact else 0.05, supersample=supersample)
        if tracks != "own":
            X_t, B_t = _true_steps(seed, steps)
            focal = float(ds.observations.camera.K[0, 0])
            geometry = _scenario_cameras(seed, steps) if tracks == "exact" else None
            noise_rng = np.random.default_rng(1000 + seed)

            def replaced(obs: Any, cfg_: Any, setup: Any, X: Any, B: Any,
                         X_t: Any = X_t, B_t: Any = B_t, focal: float = focal,
                         geometry: Any = geometry, noise_rng: Any = noise_rng) -> Any:
                if geometry is None:  # truth-predicted
                    return own_tracker(obs, cfg_, setup, X_t, B_t)
                pairs, reasons = own_tracker(obs, cfg_, setup, X, B)
                return _exact_pairs(pairs, setup.frames, geometry[0], geometry[1],
                                    exact_noise_px, focal, noise_rng), reasons

            md.track_pairs = replaced
        caught: list[Any] = []
        if track_errors:
            inner = md.track_pairs

            def recording(obs: Any, cfg_: Any, setup: Any, X: Any, B: Any,
                          inner: Any = inner, caught: list[Any] = caught) -> Any:
                pairs, reasons = inner(obs, cfg_, setup, X, B)
                caught.append((pairs, setup.frames))
                return pairs, reasons

            md.track_pairs = recording
        t0 = time.perf_counter()
        try:
            r = m.calibrate(ds.observations, cfg, None)
        finally:
            md.track_pairs = own_tracker
        dt = time.perf_counter() - t0
        track_stats: dict[str, Any] = {}
        if caught:
            track_stats = _track_error_stats(caught[0][0], caught[0][1],
                                             *_scenario_cameras(seed, steps),
                                             float(ds.observations.camera.K[0, 0]))
        e = compare_results(r, ds.truth)[0]
        truth = ds.truth.extrinsics[0]
        est = r.get(truth.parent, truth.child)
        # Where the translation error lies, against the reported sigma of each axis (frame
        # of the truth's parent): whether the covariance knows the error's direction.
        err_xyz = 1000 * (est.T[:3, 3] - truth.T[:3, 3])
        sig_xyz = np.full(3, np.nan)
        if est.covariance is not None:
            # Left perturbation: the translation moves by rho + phi x t.
            J = np.hstack([np.eye(3), -se3.hat(est.T[:3, 3])])
            sig_xyz = 1000 * np.sqrt(np.diag(J @ est.covariance @ J.T))
        rows.append({"poses": steps, "fiducial_noise_mm": 1000 * fiducial_noise_m,
                     "tracks": tracks,
                     "told_mm": float(1000 * cfg["fiducial_sigma_m"]),
                     "estimated": estimate, "seed": seed,
                     "pairs": r.diagnostics["n_pairs"],
                     "image_variance_factor": r.diagnostics.get("image_variance_factor",
                                                                1.0),
                     # What the variance-component estimate made of the fiducial noise.
                     "fiducial_sigma_used_mm": 1000 * float(
                         r.diagnostics.get("fiducial_sigma_used_m", float("nan"))),
                     "rot_err_deg": e.rotation_deg, "trans_err_mm": e.translation_m * 1000,
                     "nees": e.nees, "time_s": dt,
                     "err_xyz_mm": " ".join(f"{v:.1f}" for v in err_xyz),
                     "sigma_xyz_mm": " ".join(f"{v:.1f}" for v in sig_xyz),
                     # The error in reported sigmas along each axis (|z| ~ 1 if honest).
                     "z_xyz": " ".join(f"{v:+.2f}" for v in err_xyz / sig_xyz),
                     **track_stats,
                     "_z": (err_xyz / sig_xyz).tolist()})
    a = np.array([[r["rot_err_deg"], r["trans_err_mm"], r["nees"]] for r in rows])
    z2 = np.mean(np.array([r.pop("_z") for r in rows]) ** 2, axis=0)
    summary = {"poses": steps, "fiducial_noise_mm": 1000 * fiducial_noise_m,
               "tracks": tracks, "estimated": estimate, "trials": len(rows),
               "supersample": supersample, "track_affine": track_affine,
               "rot_err_deg_median": float(np.median(a[:, 0])),
               "rot_err_deg_max": float(np.max(a[:, 0])),
               "trans_err_mm_median": float(np.median(a[:, 1])),
               "trans_err_mm_max": float(np.max(a[:, 1])),
               "nees_mean": float(np.mean(a[:, 2])),
               # chi-square(6) 95 % point: about 1 in 20 trials should exceed it.
               "nees_above_12.6": int(np.sum(a[:, 2] > 12.59)),
               # Mean square of the errors in sigmas per axis: 1 each if honest.
               "z2_mean_xyz": " ".join(f"{v:.2f}" for v in z2)}
    return rows, summary


def _true_steps(seed: int, steps: int) -> tuple[Any, np.ndarray]:
    """The scenario's true extrinsic and per-step laser motions (no images rendered)."""
    ds = get_scenario("motion-lrf").simulate(seed=seed, motion="general", steps=steps,
                                             images=False, motion_noise_m=0.0,
                                             motion_noise_deg=0.0)
    return ds.truth.extrinsics[0].T, np.asarray(ds.observations.laser_motions)


def bench_discrete_crlb(
    steps_list: list[int], seeds: list[int], noises_mm: list[float],
    pair_steps: tuple[int, ...] = (1, 2, 3), px: float = 0.2, points: int = 400,
) -> list[dict[str, Any]]:
    """Cramér-Rao bound of the joint problem (X and every step) on the scenario's true steps.

    The images are idealised: per image pair ``points`` points spread over the first image
    at 1.5-6 m depth, kept where they stay in view of the second, with independent
    ``px``-pixel noise; the fiducial motions carry ``noise_mm`` / 0.05 deg per step. The
    bound is the inverse of the joint information at the truth with the steps
    marginalised (``joint_discrete``'s model covariance, no iterations).
    """
    from camlidar.optim.handeye_epipolar import EpipolarPair, joint_discrete

    f, cx, cy, w, h = 260.0, 160.0, 120.0, 320.0, 240.0
    rows = []
    for steps in steps_list:
        for seed in seeds:
            X, B = _true_steps(seed, steps)
            rng = np.random.default_rng(1000 + seed)
            pairs = []
            for k in pair_steps:
                for a in range(B.shape[0] - k + 1):
                    A = X @ se3.compose(*B[a:a + k]) @ se3.inverse(X)
                    uv = rng.uniform([0.0, 0.0], [w, h], (points, 2))
                    z = rng.uniform(1.5, 6.0, points)
                    P = np.column_stack([(uv - [cx, cy]) / f * z[:, None], z])
                    P1 = se3.transform_points(se3.inverse(A), P)
                    front = P1[:, 2] > 0.5
                    P, P1 = P[front], P1[front]
                    u1 = P1[:, :2] / P1[:, 2:] * f + [cx, cy]
                    seen = (u1[:, 0] > 0) & (u1[:, 0] < w) & (u1[:, 1] > 0) & (u1[:, 1] < h)
                    if seen.sum() < 30:
                        continue
                    x0 = P[seen, :2] / P[seen, 2:] + rng.normal(0, px / f, (int(seen.sum()), 2))
                    x1 = P1[seen, :2] / P1[seen, 2:] + rng.normal(0, px / f,
                                                                   (int(seen.sum()), 2))
                    pairs.append(EpipolarPair(x0, x1, (a, a + k)))
            for mm in noises_mm:
                sol, _ = joint_discrete(pairs, B, X, f, planar=False,
                                        fiducial_sigma=(max(mm, 1e-6) / 1000,
                                                        np.radians(0.05)),
                                        covariance="model", max_evaluations=0)
                C = sol.covariance
                # Translation of X under the left perturbation: rho + phi x t.
                J = np.hstack([np.eye(3), -se3.hat(X[:3, 3])])
                sd = 1000 * np.sqrt(np.diag(J @ C @ J.T))
                rows.append({"poses": steps, "seed": seed, "fiducial_noise_mm": mm,
                             "pairs": len(pairs),
                             "crlb_trans_mm": float(np.sqrt(np.sum(sd**2))),
                             "crlb_xyz_mm": " ".join(f"{v:.1f}" for v in sd),
                             "crlb_rot_deg": float(np.degrees(np.sqrt(np.trace(C[3:, 3:]))))})
    return rows


def _honest_eigen_range(draws: int, trials: int = 4000) -> str:
    """``"lo-hi"``: the 2.5 % point of the smallest and the 97.5 % point of the largest
    eigenvalue of the sample covariance of ``draws`` standard normal 6-vectors.

    Section (h)'s eigenvalues of spread / reported scatter this widely even when the
    reported covariance is exact (8 draws: 0.00-4.3), so a range is only evidence against
    the covariance when it leaves this one. Fixed seed: the same bits every run.
    """
    if draws < 2:
        return ""
    rng = np.random.default_rng(0)
    ev = np.array([np.linalg.eigvalsh(np.cov(rng.standard_normal((draws, 6)).T))
                   for _ in range(trials)])
    return f"{np.quantile(ev[:, 0], 0.025):.2f}-{np.quantile(ev[:, -1], 0.975):.2f}"


def bench_discrete_fixed_scene(
    steps: int, seed: int, draws: int, noise_mm: float, image_scale: bool,
    estimate_fiducial: bool = False, draw_seed: int = 1234, supersample: int = 1,
) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """Scene and images fixed, only the fiducial noise redrawn: does the covariance match?

    The image pairs are tracked once (rotation predicted by the truth), then the joint solve
    (the method's defaults, ``estimate_image_scale`` as given) runs on ``draws`` fiducial
    draws (truth + ``noise_mm`` / 0.05 deg per step, the method told that noise). The spread
    of the estimates about their mean is the fiducial noise's part of the error; their mean
    is what the images (tracking errors) add. ``draw_seed`` seeds the fiducial draws (another
    value gives an independent set on the same scene).
    """
    from camlidar.methods import motion_discrete as md
    from camlidar.optim.handeye_epipolar import joint_discrete
    from camlidar.sim.noise import perturb_pose

    ds = get_scenario("motion-lrf").simulate(seed=seed, motion="general", steps=steps,
                                             images=True, motion_noise_m=0.0,
                                             motion_noise_deg=0.0, supersample=supersample)
    X = ds.truth.extrinsics[0].T
    cfg = {**md.DEFAULTS}
    setup = md.discrete_setup(ds.observations, cfg)
    pairs, _ = md.track_pairs(ds.observations, cfg, setup, X, setup.B0)
    focal = float(ds.observations.camera.K[0, 0])
    st, sr = noise_mm / 1000, float(np.radians(0.05))
    X0 = se3.se3_exp([0.01, -0.01, 0.01, 0.01, -0.01, 0.005]) @ X
    rng = np.random.default_rng(draw_seed)
    rows, errs, covs = [], [], []
    for d in range(draws):
        Bm = np.array([perturb_pose(B, st, sr, rng) for B in setup.B0])
        sol, _ = joint_discrete(pairs, Bm, X0, focal, planar=False, fiducial_sigma=(st, sr),
                                estimate_fiducial_sigma=estimate_fiducial,
                                estimate_image_scale=image_scale)
        e = se3.se3_log(sol.T_cam0_lrf @ se3.inverse(X))
        errs.append(e)
        covs.append(sol.covariance)
        rows.append({"draw": d, "trans_err_mm": float(1000 * np.linalg.norm(e[:3])),
                     "nees": float(e @ np.linalg.solve(sol.covariance, e)),
                     "image_variance_factor": sol.image_variance_factor})
    E, C = np.array(errs), np.mean(covs, axis=0)
    mu = E.mean(axis=0)
    S = np.cov(E.T)
    L = np.linalg.cholesky(C)
    Li = np.linalg.inv(L)
    about = [float((e - mu) @ np.linalg.solve(c, e - mu)) for e, c in zip(errs, covs, strict=True)]
    summary = {
        "poses": steps, "seed": seed, "draws": draws, "draw_seed": draw_seed,
        "fiducial_noise_mm": noise_mm,
        "image_scale": image_scale, "fiducial_sigma_estimated": estimate_fiducial,
        "mean_err_rho_mm": " ".join(f"{v:.1f}" for v in 1000 * mu[:3]),
        "spread_rho_mm": " ".join(f"{v:.1f}" for v in 1000 * np.sqrt(np.diag(S)[:3])),
        "reported_rho_mm": " ".join(f"{v:.1f}" for v in 1000 * np.sqrt(np.diag(C)[:3])),
        "nees_mean": float(np.mean([r["nees"] for r in rows])),
        "nees_about_mean": float(np.mean(about)),
        # Eigenvalues of the spread in units of the reported covariance: all near 1 when
        # the covariance describes what the fiducial noise does.
        "spread_over_reported": " ".join(f"{v:.2f}"
                                         for v in np.linalg.eigvalsh(Li @ S @ Li.T)),
        # What an honest covariance gives with this few draws: the 95 % range of the
        # smallest and largest eigenvalue, and the mean of the NEES about the mean.
        "honest_95": _honest_eigen_range(draws),
        "nees_about_mean_honest": 6.0 * (draws - 1) / draws,
        "trans_err_mm_median": float(np.median([r["trans_err_mm"] for r in rows])),
    }
    return rows, summary


def _table(rows: list[dict[str, Any]], cols: list[str]) -> None:
    w = {c: max(len(c), *(len(_fmt(r.get(c, ""))) for r in rows)) for c in cols}
    print("  ".join(c.rjust(w[c]) for c in cols))
    for r in rows:
        print("  ".join(_fmt(r.get(c, "")).rjust(w[c]) for c in cols))
    print()


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="fewer trials and steps")
    ap.add_argument("--sections", default="abcdefgh",
                    help="which sections to run (default abcdefgh)")
    ap.add_argument("--fiducial-noise-mm", default="2",
                    help="section (f): comma-separated translation noise per step of the "
                         "fiducial motions, mm (default 2)")
    ap.add_argument("--poses", default="",
                    help="section (f): comma-separated sequence lengths (default: 30, or 12 "
                         "with --quick), e.g. 30,60,120 to see how the error falls with the "
                         "length of the drive")
    ap.add_argument("--seeds", default="",
                    help="section (f): comma-separated scenario seeds (default 0..7, 0..1 with "
                         "--quick)")
    ap.add_argument("--no-image-scale", action="store_true",
                    help="sections (f), (h): estimate_image_scale=false (the image pairs' "
                         "motions as certain as their point residuals say, the earlier model)")
    ap.add_argument("--fiducial-sigma-mm", type=float, default=None,
                    help="section (f): the translation noise per step the method is told, "
                         "mm (default: the simulated one)")
    ap.add_argument("--draws", type=int, default=0,
                    help="section (h): fiducial-noise draws (default 30, 5 with --quick)")
    ap.add_argument("--draw-seed", type=int, default=1234,
                    help="section (h): seed of the fiducial-noise draws (default 1234)")
    ap.add_argument("--pair-steps", default="1,2,3",
                    help="section (g): comma-separated frames apart of the image pairs")
    ap.add_argument("--tracks", default="own", choices=TRACKS,
                    help="section (f): the image correspondences: the method's own (default), "
                         "its tracker warped by the true rotation (truth-predicted), or exact "
                         "partners of the tracked points plus iid noise (exact)")
    ap.add_argument("--exact-noise-px", type=float, default=0.1,
                    help="section (f) with --tracks exact: iid noise per coordinate, px "
                         "(default 0.1)")
    ap.add_argument("--track-max-residual", type=float, default=None,
                    help="section (f): motion-discrete's track_max_residual (drop tracks above "
                         "this factor on the pair's median Lucas-Kanade residual; default off)")
    ap.add_argument("--track-window", type=int, default=None,
                    help="section (f): motion-discrete's track_window (Lucas-Kanade patch, px)")
    ap.add_argument("--epipolar-loss", default=None, choices=("huber", "cauchy"),
                    help="section (f): motion-discrete's epipolar_loss (joint solve)")
    ap.add_argument("--epipolar-loss-scale", type=float, default=None,
                    help="section (f): motion-discrete's epipolar_loss_scale (sigmas)")
    ap.add_argument("--supersample", type=int, default=1,
                    help="sections (f), (h): the scenario's rays per pixel side, averaged "
                         "(default 1: one ray per pixel centre, point-sampled texture)")
    ap.add_argument("--covariance", default=None, metavar="KIND[:LAG]",
                    help="section (f): motion-discrete's covariance (sandwich, jackknife, "
                         "model) and optionally its covariance_lag, e.g. jackknife or "
                         "sandwich:3")
    ap.add_argument("--track-affine", action="store_true",
                    help="section (f): motion-discrete's track_affine (each track refined "
                         "under an affine patch warp)")
    ap.add_argument("--track-local-affine", type=float, default=None, metavar="PX",
                    help="section (f): motion-discrete's track_local_affine (each track "
                         "re-fitted under the patch warp of its neighbours' flow within about "
                         "PX pixels; default off)")
    ap.add_argument("--track-errors", action="store_true",
                    help="section (f): also measure the tracks against their exact partners "
                         "(robust sigma across the epipolar line by frames apart, px; one "
                         "corner's error correlation between pairs sharing the first image)")
    ap.add_argument("--fixed-fiducial-sigma", action="store_true",
                    help="section (f): estimate_fiducial_sigma=false (the method takes the "
                         "fiducial noise as given)")
    args = ap.parse_args()
    noises_mm = [float(v) for v in args.fiducial_noise_mm.split(",")]
    if any(not np.isfinite(v) or v < 0 for v in noises_mm):
        ap.error("--fiducial-noise-mm: non-negative numbers (0: exact motions), e.g. 0.5,1,2")
    try:
        poses = [int(v) for v in args.poses.split(",")] if args.poses else []
    except ValueError:
        ap.error("--poses: whole numbers, e.g. 30,60,120")
    if any(v < 3 for v in poses):
        ap.error("--poses: at least 3 poses per sequence")
    try:
        seed_list = [int(v) for v in args.seeds.split(",")] if args.seeds else []
    except ValueError:
        ap.error("--seeds: whole numbers, e.g. 0,3,7")
    if args.supersample < 1:
        ap.error("--supersample: a whole number >= 1")
    run = set(args.sections)
    print("command: python " + " ".join(sys.argv))
    print(f"machine: {platform.machine()} {platform.processor() or ''} cpus={os.cpu_count()} "
          f"python {platform.python_version()} numpy {np.__version__}")
    import cv2

    print(f"opencv {cv2.__version__}; BLAS pinned to 1 thread")
    trials = 5 if args.quick else 30
    out: dict[str, Any] = {"quick": args.quick}
    steps = 12 if args.quick else 30
    with threadpool_limits(1):
        if "a" in run:
            print(f"\n(a) hand-eye, 20 general motions, {trials} trials, noise per motion on "
                  "both sensors (rotation deg, translation m)")
            out["handeye"] = bench_handeye(trials)
            _table(out["handeye"], ["noise_deg", "noise_m", "solver", "rot_err_deg_median",
                                    "trans_err_mm_median", "time_ms", "time_vs_tsai"])
        if "b" in run:
            print("(b) planar motion (rotation about lrf z only), 0.05 deg / 2 mm noise: error "
                  "outside the unobservable height, and what is reported")
            out["planar"] = bench_planar()
            _table(out["planar"], ["solver", "rot_err_deg", "trans_err_perp_mm", "reported"])
        if "c" in run:
            print(f"(c) scan matching, 180 beams, 5 mm range noise, 15 clutter points, "
                  f"{trials * 2} pairs")
            out["scan_matching"] = bench_scan_matching(trials * 2)
            _table(out["scan_matching"], ["matcher", "trans_err_mm_median",
                                          "trans_err_mm_p95", "rot_err_deg_median",
                                          "rot_err_deg_p95", "time_ms", "time_vs_icp"])
        if "d" in run:
            print(f"(d) motion-lrf scenario, {steps} poses, handeye method by motion source")
            out["pipeline"] = bench_pipeline(steps)
            _table(out["pipeline"], ["motion", "sources", "laser_source", "camera_source",
                                     "rot_err_deg", "trans_err_mm", "nees", "unobservable",
                                     "time_s", "failed"])
        if "e" in run:
            print(f"(e) motion-discrete on the motion-lrf scenario, {steps} poses")
            out["discrete"] = bench_discrete(steps)
            _table(out["discrete"], ["motion", "setting", "start", "pairs", "epi_px_before",
                                     "epi_px_after", "rot_err_deg", "trans_err_mm", "nees",
                                     "unobservable", "time_s", "failed"])
        if "f" in run:
            seeds = seed_list or list(range(2 if args.quick else 8))
            f_options = {k: v for k, v in (("track_max_residual", args.track_max_residual),
                                           ("track_window", args.track_window),
                                           ("epipolar_loss", args.epipolar_loss),
                                           ("epipolar_loss_scale", args.epipolar_loss_scale),
                                           ("track_local_affine", args.track_local_affine))
                         if v is not None}
            if args.covariance is not None:
                kind, _, lag = args.covariance.partition(":")
                f_options["covariance"] = kind
                if lag:
                    f_options["covariance_lag"] = lag if lag == "auto" else int(lag)
            out["discrete_trials"], out["discrete_trials_summary"] = [], []
            for n_poses in poses or [steps]:
                for mm in noises_mm:
                    print(f"(f) motion-discrete (joint, given fiducial motions {mm:g} mm / "
                          f"{0.05 if mm else 0:g} deg per step) over scenario seeds {seeds}, "
                          f"general motion, {n_poses} poses")
                    rows, summary = bench_discrete_trials(
                        n_poses, seeds, mm / 1000, estimate=not args.fixed_fiducial_sigma,
                        image_scale=not args.no_image_scale,
                        told_m=None if args.fiducial_sigma_mm is None
                        else args.fiducial_sigma_mm / 1000, tracks=args.tracks,
                        exact_noise_px=args.exact_noise_px, options=f_options,
                        supersample=args.supersample, track_affine=args.track_affine,
                        track_errors=args.track_errors)
                    out["discrete_trials"] += rows
                    out["discrete_trials_summary"].append(summary)
                    _table(rows, ["poses", "fiducial_noise_mm", "tracks", "told_mm",
                                  "estimated", "seed",
                                  "pairs",
                                  "image_variance_factor", "fiducial_sigma_used_mm",
                                  "rot_err_deg", "trans_err_mm", "nees", "err_xyz_mm",
                                  "sigma_xyz_mm", "z_xyz", "time_s"]
                           + (["track_perp_px", "track_corr_1v2"] if args.track_errors
                              else []))
            _table(out["discrete_trials_summary"], list(out["discrete_trials_summary"][0]))
        if "g" in run:
            seeds = seed_list or list(range(2 if args.quick else 8))
            ks = tuple(int(v) for v in args.pair_steps.split(","))
            print(f"(g) Cramér-Rao bound of motion-discrete's joint problem (1 sigma), "
                  f"scenario seeds {seeds}, general motion, image pairs {list(ks)} frames "
                  "apart with 400 ideal points at 0.2 px, fiducial noise per step as given "
                  "/ 0.05 deg")
            out["discrete_crlb"] = bench_discrete_crlb(poses or [steps], seeds, noises_mm,
                                                       pair_steps=ks)
            _table(out["discrete_crlb"], ["poses", "seed", "fiducial_noise_mm", "pairs",
                                          "crlb_trans_mm", "crlb_xyz_mm", "crlb_rot_deg"])
            summ = []
            for n_poses in poses or [steps]:
                for mm in noises_mm:
                    v = [r["crlb_trans_mm"] for r in out["discrete_crlb"]
                         if r["poses"] == n_poses and r["fiducial_noise_mm"] == mm]
                    summ.append({"poses": n_poses, "fiducial_noise_mm": mm,
                                 "crlb_trans_mm_median": float(np.median(v)),
                                 "crlb_trans_mm_min": float(np.min(v)),
                                 "crlb_trans_mm_max": float(np.max(v))})
            out["discrete_crlb_summary"] = summ
            _table(summ, list(summ[0]))
        if "h" in run:
            seed = (seed_list or [0])[0]
            draws = args.draws or (5 if args.quick else 30)
            out["fixed_scene"], out["fixed_scene_summary"] = [], []
            for n_poses in poses or [steps]:
                for mm in noises_mm:
                    print(f"(h) motion-discrete joint solve, scene seed {seed} fixed "
                          f"({n_poses} poses, pairs tracked once), {draws} draws of the "
                          f"fiducial noise {mm:g} mm / 0.05 deg per step")
                    rows, summary = bench_discrete_fixed_scene(
                        n_poses, seed, draws, mm, image_scale=not args.no_image_scale,
                        estimate_fiducial=not args.fixed_fiducial_sigma,
                        draw_seed=args.draw_seed, supersample=args.supersample)
                    out["fixed_scene"] += rows
                    out["fixed_scene_summary"].append(summary)
                    _table([summary], list(summary))
    OUT.mkdir(exist_ok=True)
    # A partial run writes its own file, so it never overwrites the full run's.
    part = "" if run >= set("abcdefgh") else "_" + "".join(sorted(run))
    if poses:
        part += "_poses" + "-".join(str(v) for v in poses)
    if seed_list:
        part += "_seeds" + "-".join(str(v) for v in seed_list)
    if args.fixed_fiducial_sigma:
        part += "_fixedsigma"
    if args.no_image_scale:
        part += "_noimagescale"
    if args.fiducial_sigma_mm is not None:
        part += f"_told{args.fiducial_sigma_mm:g}"
    if "f" in run and args.tracks != "own":
        part += "_tracks" + args.tracks
        if args.tracks == "exact" and args.exact_noise_px != 0.1:
            part += f"{args.exact_noise_px:g}px"
    if "f" in run and args.track_max_residual is not None:
        part += f"_trackres{args.track_max_residual:g}"
    if "f" in run and args.track_window is not None:
        part += f"_window{args.track_window}"
    if "f" in run and args.epipolar_loss is not None:
        part += "_" + args.epipolar_loss
    if "f" in run and args.epipolar_loss_scale is not None:
        part += f"_loss{args.epipolar_loss_scale:g}"
    if "f" in run and args.covariance is not None:
        part += "_cov" + args.covariance.replace(":", "-")
    if ("f" in run or "h" in run) and args.supersample != 1:
        part += f"_ss{args.supersample}"
    if "f" in run and args.track_affine:
        part += "_affine"
    if "f" in run and args.track_local_affine is not None:
        part += f"_localaffine{args.track_local_affine:g}"
    if "f" in run and args.track_errors:
        part += "_trackerrors"
    if "g" in run and args.pair_steps != "1,2,3":
        part += "_pairs" + args.pair_steps.replace(",", "-")
    if "g" in run or "h" in run:
        part += "_noise" + args.fiducial_noise_mm.replace(",", "-")
    if "h" in run:
        part += f"_draws{args.draws or (5 if args.quick else 30)}"
        if args.draw_seed != 1234:
            part += f"_drawseed{args.draw_seed}"
    path = OUT / (f"motion{part}_quick.json" if args.quick else f"motion{part}.json")
    path.write_text(json.dumps(out, indent=1))
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
