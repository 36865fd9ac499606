"""Accuracy of the targetless methods (mi, chi2, nid, edge): real KITTI and simulation.

(b) Real KITTI frames: from random uniform +-10 cm / +-5 deg perturbations of the KITTI
    reference (each axis; ``--perturb-cm``, ``--perturb-deg``), the fraction of trials
    within 0.5 deg / 5 cm and 0.2 deg / 3 cm of the reference, and the median errors, for
    plain MI and the other statistics on the same frames and the same perturbations.
(a) Simulation (``spinning-lidar``): error mean and sample std per axis against the number
    of scans, next to the CRLB the method reports (seed 002 Fig. 7c analogue).

    python benches/targetless.py [--quick] [--trials N] [--sim-trials N] [--skip-sim]
        [--skip-real] [--sets 0,1] [--variants 0,3] [--scans 5,10] [--stats mi,nid] [--verbose]
        [--streets 10] [--pool-scans 40] [--image-scale 1] [--perturb-cm 10 --perturb-deg 5]
        [--shuffle] [--start-seed 2024] [--option KEY=VALUE ...]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import sys
import time
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from _cpu import cpu_description
from _output import output_path
from _shared_data import DATA
from camlidar.cli.options import parse_key_values
from camlidar.costs.scan_image_cost import prepare_pairs
from camlidar.data.extrinsic import Extrinsic
from camlidar.data.result import CalibrationResult
from camlidar.errors import CalibrationError, InputFormatError
from camlidar.geometry import se3
from camlidar.io.kitti import read_kitti_object, read_kitti_raw
from camlidar.methods.targetless import (
    calibrate_scan_image,
    default_config,
    make_cost,
    reflectivity_contrast_observations,
)
from camlidar.optim.compass_search import compass_search
from camlidar.optim.pose_search import PoseChart
from camlidar.progress import progress
from camlidar.sim.lidar_sim import HEADS
from camlidar.sim.spinning_lidar import draw_spinning_lidar, spinning_lidar_scene

# (label, reader, path, reader options): <= 10 frames each.
REAL_SETS = [
    (
        "raw-0005 cam2 (10 fr)",
        read_kitti_raw,
        "kitti_raw_2011_09_26_drive_0005_deepak3994",
        {"cameras": "2", "frames": "0:20:2"},
    ),
    (
        "raw-0005 cam2+3 (10 fr)",
        read_kitti_raw,
        "kitti_raw_2011_09_26_drive_0005_deepak3994",
        {"cameras": "2,3", "frames": "0:20:2"},
    ),
    (
        "raw-0048 cam2+3 (3 fr)",
        read_kitti_raw,
        "kitti_raw_2011_09_26_drive_0048_emmetz",
        {"cameras": "2,3"},
    ),
    ("object cam2 (2 fr)", read_kitti_object, "kitti_object_kuixu", {"frames": "1,2"}),
]
# Pandey's plain objective and search as they were before the local-contrast image: grey level
# as is, a 4-2-1 px blur pyramid, 8 cm compass steps, its own global stage only.
PLAIN: dict[str, Any] = {
    "coarse_statistic": "",
    "contrast_px": 0.0,
    "blur_levels_px": [4.0, 2.0, 1.0],
    "global_step_cm": 8.0,
}
# (label, statistic, config overrides of the method's registered defaults)
# Edge-started: the global stage on the edge score only (its defaults, 2 random restarts),
# then the statistic's own search and ascent.
EDGE_START: dict[str, Any] = {"coarse_statistic": "edge", "coarse_restarts": 2}
VARIANTS: list[tuple[str, str, dict[str, Any]]] = [
    ("mi plain grey", "mi", PLAIN),
    ("nid plain grey", "nid", PLAIN),
    ("chi2 plain grey", "chi2", PLAIN),
    ("mi", "mi", {}),
    ("nid", "nid", {}),
    ("chi2", "chi2", {}),
    ("mi edge-started", "mi", EDGE_START),
    ("nid edge-started", "nid", EDGE_START),
    ("chi2 edge-started", "chi2", EDGE_START),
    ("mi edge-started + vis", "mi", {**EDGE_START, "visibility": True}),
    ("edge", "edge", {}),
    ("mi + visibility", "mi", {"visibility": True}),
    # 12-: the global stage from the statistic's own coarse stage alone (the default before
    # multi-start), and from both its own and the edge stage (edge starts: the initial guess,
    # the own stage's result and coarse_restarts random ones; 3 by default), the
    # candidate the statistic scores best kept.
    ("mi own-start", "mi", {"coarse_statistic": ""}),
    ("nid own-start", "nid", {"coarse_statistic": ""}),
    ("chi2 own-start", "chi2", {"coarse_statistic": ""}),
    ("mi own+edge", "mi", {"coarse_statistic": "own,edge"}),
    ("nid own+edge", "nid", {"coarse_statistic": "own,edge"}),
    ("chi2 own+edge", "chi2", {"coarse_statistic": "own,edge"}),
    ("mi own+edge, 2 edge starts", "mi", {"coarse_statistic": "own,edge", "coarse_restarts": 0}),
    ("mi own+edge, 3 edge starts", "mi", {"coarse_statistic": "own,edge", "coarse_restarts": 1}),
    ("mi own+edge, 5 edge starts", "mi", {"coarse_statistic": "own,edge", "coarse_restarts": 3}),
    ("mi own+edge, 4 own + 5 edge", "mi", {"restarts": 3, "coarse_restarts": 3}),
    ("nid own+edge, 4 edge starts", "nid", {"coarse_restarts": 2}),
    ("chi2 own+edge, 4 edge starts", "chi2", {"coarse_restarts": 2}),
    ("mi own+edge, 4 edge starts", "mi", {"coarse_restarts": 2}),
    # 25-: the raw reflectivity against the image's local contrast (the default before the
    # reflectivity's own local contrast, option reflectivity_contrast)
    ("mi raw reflectivity", "mi", {"reflectivity_contrast": False}),
    ("nid raw reflectivity", "nid", {"reflectivity_contrast": False}),
    ("chi2 raw reflectivity", "chi2", {"reflectivity_contrast": False}),
    # 28-: without the overlap floor (the default before min_overlap), and with a stated
    # initial-guess uncertainty (init_uncertainty [cm, deg]: 9 more starts a global stage,
    # the guess turned by +-deg about each axis and the 3 best points of a rotation grid
    # over the stated box, and bounds around it)
    ("mi min_overlap 0", "mi", {"min_overlap": 0.0}),
    ("nid min_overlap 0", "nid", {"min_overlap": 0.0}),
    ("mi init_uncertainty 20/10", "mi", {"init_uncertainty": [20.0, 10.0]}),
    ("nid init_uncertainty 20/10", "nid", {"init_uncertainty": [20.0, 10.0]}),
    ("mi init_uncertainty 10/5", "mi", {"init_uncertainty": [10.0, 5.0]}),
    ("nid init_uncertainty 10/5", "nid", {"init_uncertainty": [10.0, 5.0]}),
    ("chi2 init_uncertainty 20/10", "chi2", {"init_uncertainty": [20.0, 10.0]}),
]


def _err(T: np.ndarray, T_ref: np.ndarray) -> tuple[float, float, np.ndarray]:
    d = se3.se3_log(T @ se3.inverse(T_ref))
    return (
        float(np.degrees(np.linalg.norm(d[3:]))),
        float(np.linalg.norm(T[:3, 3] - T_ref[:3, 3])),
        d,
    )


def _cm_deg(xi: np.ndarray) -> list[float]:
    """A left perturbation (rho m, phi rad) as [cm x3, deg x3], for the JSON."""
    return [float(v) for v in np.r_[xi[:3] * 100, np.degrees(xi[3:])]]


def reference_peak(obs: Any, stat: str, cfg: dict[str, Any]) -> tuple[Any, float]:
    """The statistic at its finest level (no visibility mask) and its peak next to the
    reference: a 2 cm-step compass search from the KITTI reference. A trial off the
    reference whose end pose scores above that peak failed because of the objective, not
    the search. The histogram
    statistics see the reflectivity as the method scores it (its local contrast when
    ``reflectivity_contrast`` is on); only the statistic's own 10-vote floor applies."""
    pairs = prepare_pairs(
        obs if stat == "edge" else reflectivity_contrast_observations(obs, cfg),
        obs.nominal,
        fov_margin_deg=float(cfg["fov_margin_deg"]),
        vertical_edges=bool(cfg["vertical_edges"]),
    )
    levels = [float(b) for b in cfg["blur_levels_px"]] or [0.0]
    cost = make_cost(stat, pairs, cfg, levels[-1])
    chart = PoseChart(obs.nominal)
    return cost, compass_search(cost, chart, start_step=2.0, min_step=0.5).value


def shuffled_clouds(obs: Any, seed: int = 0) -> Any:
    """``obs`` with each cloud's points in a seeded random order and no ring indices: a
    cloud that is not a spinning sweep in firing order (as after voxel filtering, merging
    or sorting). Coordinates, reflectivity and times move together."""
    rng = np.random.default_rng(seed)
    frames = []
    for fr in obs.frames:
        cl = fr.cloud
        p = rng.permutation(len(cl))
        frames.append(dataclasses.replace(fr, cloud=dataclasses.replace(
            cl, xyz=cl.xyz[p], ring=None,
            intensity=None if cl.intensity is None else cl.intensity[p],
            time=None if cl.time is None else cl.time[p])))
    return dataclasses.replace(obs, frames=tuple(frames))


def rough_guess_searched(diagnostics: Mapping[str, Any]) -> bool:
    """Whether the method's rough-guess check searched the extra starts of a rough guess."""
    return bool(diagnostics.get("rough_guess_check", {}).get("rough", False))


def real_study(
    trials: int,
    quick: bool,
    set_ids: list[int] | None = None,
    variant_ids: list[int] | None = None,
    verbose: bool = False,
    perturb: tuple[float, float] = (0.1, 5.0),
    shuffle: bool = False,
    extra: dict[str, Any] | None = None,
    start_seed: int = 2024,
    data_options: dict[str, Any] | None = None,
) -> list[dict[str, Any]]:
    """(b): per set and variant, trials from uniform +-perturb[0] m / +-perturb[1] deg starts
    drawn with ``start_seed`` (``shuffle``: on :func:`shuffled_clouds` of each set, the same
    starts; ``extra``: method options set on top of every variant's; ``data_options``: reader
    options set on top of every set's, e.g. other frames or cameras of the same drive)."""
    dm, ddeg = perturb
    rows = []
    sets = REAL_SETS[:2] if quick else REAL_SETS
    if set_ids is not None:
        sets = [REAL_SETS[i] for i in set_ids]
    variants = VARIANTS if variant_ids is None else [VARIANTS[i] for i in variant_ids]
    for label, reader, folder, opts in sets:
        if not (DATA / folder).is_dir():
            print(f"skip {label}: {DATA / folder} missing")
            continue
        if data_options:
            opts = {**opts, **data_options}
            label += " [" + " ".join(f"{k}={v}" for k, v in data_options.items()) + "]"
        obs = reader(DATA / folder, opts)
        if shuffle:
            obs = shuffled_clouds(obs)
            label += " shuffled"
        T_ref = obs.nominal
        rng = np.random.default_rng(start_seed)
        starts = [
            se3.se3_exp(np.r_[rng.uniform(-dm, dm, 3), np.radians(rng.uniform(-ddeg, ddeg, 3))])
            @ T_ref
            for _ in range(trials)
        ]
        for vlabel, stat, over in variants:
            cfg = {**default_config(stat), **over, **(extra or {})}
            errs, secs, cpu, fails = [], [], [], 0
            sig = None
            grid = ""
            ref_cost, ref_peak = reference_peak(obs, stat, cfg)
            above = 0
            rough = 0  # trials whose guess the rough-guess check searched as [20, 10]
            for i_t, T0 in enumerate(starts):
                init = CalibrationResult("start", (Extrinsic(T0, obs.rig_frame, obs.lidar_frame),))
                t0, c0 = time.perf_counter(), time.process_time()
                try:
                    res = calibrate_scan_image(obs, stat, cfg, init, stat)
                except CalibrationError:
                    fails += 1
                    continue
                secs.append(time.perf_counter() - t0)
                # CPU seconds too: the wall time follows the machine's load (shared cores)
                cpu.append(time.process_time() - c0)
                errs.append(_err(res.primary.T, T_ref))
                # Only a trial off the reference counts: a good one's end may score a little
                # above the peak the coarse 2 cm-step search found.
                off = not (errs[-1][0] < 0.5 and errs[-1][1] < 0.05)
                above += int(off and float(ref_cost(res.primary.T[None])[0]) > ref_peak)
                if verbose:
                    cands = " ".join(
                        f"{c['stage']}:{c['score']:.5f}"
                        for c in res.diagnostics.get("global_candidates", [])
                    )
                    print(
                        f"    trial {i_t:2d}{' (off)' if off else ''}: {errs[-1][0]:.3f} deg "
                        f"{errs[-1][1] * 100:.1f} cm "
                        f"{secs[-1]:.1f} s  final {res.diagnostics['cost']:.5f}  {cands}",
                        flush=True,
                    )
                rough += int(rough_guess_searched(res.diagnostics))
                if res.primary.covariance is not None:
                    sig = res.primary.sigma()
                grid = str(res.diagnostics.get("reflectivity_grid", ""))
            rot = np.array([e[0] for e in errs]) if errs else np.array([np.inf])
            tr = np.array([e[1] for e in errs]) if errs else np.array([np.inf])
            axes = np.array([e[2] for e in errs]) if errs else np.zeros((1, 6))
            row = {
                "set": label,
                "variant": vlabel,
                "trials": trials,
                "failed": fails,
                "within_0.5deg_5cm": float(np.sum((rot < 0.5) & (tr < 0.05)) / trials),
                "within_0.2deg_3cm": float(np.sum((rot < 0.2) & (tr < 0.03)) / trials),
                "median_rot_deg": float(np.median(rot)),
                "median_trans_cm": float(np.median(tr) * 100),
                "median_abs_axis_cm_deg": _cm_deg(np.median(np.abs(axes), 0)),
                # signed: a shared offset of every trial from the reference shows here
                "median_axis_cm_deg": _cm_deg(np.median(axes, 0)),
                "trial_errors_cm_deg": [_cm_deg(a) for a in axes] if errs else [],
                "mean_s": float(np.mean(secs)) if secs else float("nan"),
                "mean_cpu_s": float(np.mean(cpu)) if cpu else float("nan"),
                "reference_peak_score": ref_peak,
                "reflectivity_grid": grid,
                # trials off by more than 0.5 deg / 5 cm whose end scores above the peak
                "off_trials_scored_above_reference_peak": above,
                "rough_guess_searched": rough,
                "crlb_sigma_mm_deg": None
                if sig is None
                else [float(v) for v in np.r_[sig[:3] * 1000, np.degrees(sig[3:])]],
            }
            rows.append(row)
            print(
                f"  {label:26s} {vlabel:22s} {row['within_0.5deg_5cm']:5.0%} "
                f"{row['within_0.2deg_3cm']:5.0%} "
                f"rot {row['median_rot_deg']:.3f} deg  trans {row['median_trans_cm']:.1f} cm  "
                f"{row['mean_s']:.1f} s ({row['mean_cpu_s']:.1f} CPU s)  "
                f"off and above ref. peak {above}/{trials}  rough guess {rough}/{trials}"
                + (f"  [{grid.split(':')[0]}]" if shuffle else ""),
                flush=True,
            )
    return rows


def rig_consistency(trials: int, stat: str = "edge") -> list[dict[str, Any]]:
    """Seed 002 Fig. 8: calibrate cameras 2 and 3 alone, compare T_cam3_cam2 with the rig's."""
    folder = DATA / "kitti_raw_2011_09_26_drive_0005_deepak3994"
    if not folder.is_dir():
        return []
    rig = read_kitti_raw(folder, {"cameras": "2,3", "frames": "0:20:2"})
    T32_known = rig.T_cam_rig[1]
    rng = np.random.default_rng(7)
    rows = []
    for _ in range(trials):
        xi = np.r_[rng.uniform(-0.1, 0.1, 3), np.radians(rng.uniform(-5, 5, 3))]
        Ts = []
        for c in (0, 1):
            one = rig.subset(cameras=[c])
            T0 = se3.se3_exp(xi) @ one.nominal
            init = CalibrationResult("start", (Extrinsic(T0, one.rig_frame, one.lidar_frame),))
            cfg = default_config(stat)
            Ts.append(calibrate_scan_image(one, stat, cfg, init, stat).primary.T)
        T32 = Ts[1] @ se3.inverse(Ts[0])
        d = se3.se3_log(T32 @ se3.inverse(T32_known))
        rows.append(
            {
                "rot_deg": float(np.degrees(np.linalg.norm(d[3:]))),
                "trans_cm": float(np.linalg.norm(T32[:3, 3] - T32_known[:3, 3]) * 100),
                "baseline_m": float(np.linalg.norm(T32[:3, 3])),
            }
        )
        print(
            f"  rig check ({stat}): T_cam3_cam2 off by {rows[-1]['rot_deg']:.3f} deg, "
            f"{rows[-1]['trans_cm']:.1f} cm (baseline {rows[-1]['baseline_m']:.3f} m, "
            f"known {np.linalg.norm(T32_known[:3, 3]):.3f} m)",
            flush=True,
        )
    return rows


# A simulated trial farther than 2 cm or 0.2 deg from the truth ended in another basin.
GROSS = (0.02, np.radians(0.2))


def _axes_table(v: np.ndarray) -> list[float]:
    """(6,) tangent vector (m, rad) -> [mm, mm, mm, deg, deg, deg]."""
    return [float(x) for x in np.r_[v[:3] * 1000.0, np.degrees(v[3:])]]


def _sim_row(n: int, stat: str, recs: list[dict[str, Any]], fails: int,
             t_n: float) -> dict[str, Any]:
    """Summary of the simulated trials ``recs`` of one scan count and statistic."""
    e = np.array([r["err"] for r in recs]).reshape(-1, 6)
    withc = [r for r in recs if "cov" in r]
    cr = np.array([r["crlb_sigma"] for r in withc]).reshape(-1, 6)
    sg = np.array([np.sqrt(np.diag(r["cov"])) for r in withc]).reshape(-1, 6)
    ne = np.array([float(np.asarray(r["err"]) @ np.linalg.solve(r["cov"], r["err"]))
                   for r in withc])
    sid = np.array([r["scene"] for r in recs])
    means = {s: e[sid == s].mean(0) for s in np.unique(sid)}
    within = e - np.array([means[s] for s in sid]) if len(e) else e
    n_sc = len(means)
    street_std = np.std(np.array(list(means.values())), 0, ddof=1) if n_sc > 1 else None
    # Gross failures (another basin, far outside any stated sigma): counted apart, and
    # the spread also given without them.
    gross = (np.linalg.norm(e[:, :3], axis=1) > GROSS[0]) | (
        np.linalg.norm(e[:, 3:], axis=1) > GROSS[1]
    ) if len(e) else np.zeros(0, bool)
    ein = e[~gross]
    row = {
        "scans": n,
        "statistic": stat,
        "trials": len(e),
        "failed": fails,
        "streets": n_sc,
        "mean_err_mm_deg": _axes_table(e.mean(0)) if len(e) else None,
        "std_mm_deg": _axes_table(e.std(0, ddof=1)) if len(e) > 1 else None,
        "rms_mm_deg": _axes_table(np.sqrt((e**2).mean(0))) if len(e) else None,
        # pooled within-street std (ddof per street) and the street means' std
        "within_street_std_mm_deg": _axes_table(
            np.sqrt((within**2).sum(0) / max(len(e) - n_sc, 1))) if len(e) else None,
        "street_mean_std_mm_deg": _axes_table(street_std) if street_std is not None else None,
        "gross_failures": int(gross.sum()),
        "inlier_mean_mm_deg": _axes_table(ein.mean(0)) if len(ein) else None,
        "inlier_std_mm_deg": _axes_table(ein.std(0, ddof=1)) if len(ein) > 1 else None,
        "inlier_mean_nees": float(ne[~gross].mean()) if len(ne) == len(e) and len(ein)
        else None,
        "crlb_mm_deg": _axes_table(np.median(cr, 0)) if len(cr) else None,
        # the deliverable's ratio: sample std over the median CRLB, per axis
        "std_over_crlb": [float(v) for v in e.std(0, ddof=1) / np.median(cr, 0)]
        if len(cr) and len(e) > 1 else None,
        # standard error of the mean error (is the bias resolved from 0?)
        "mean_err_sem_mm_deg": _axes_table(e.std(0, ddof=1) / np.sqrt(len(e)))
        if len(e) > 1 else None,
        # the same over the streets: a street's trials share its offset of the statistic's
        # peak, so the street means are the independent draws of that offset
        "mean_err_sem_streets_mm_deg": _axes_table(street_std / np.sqrt(n_sc))
        if street_std is not None else None,
        # the ridge: how tightly rho_y and phi_x move together, and on which side the trials lie
        "corr_rho_y_phi_x": float(np.corrcoef(e[:, 1], e[:, 3])[0, 1]) if len(e) > 2 else None,
        "frac_phi_x_positive": float(np.mean(e[:, 3] > 0)) if len(e) else None,
        "sigma_mm_deg": _axes_table(np.median(sg, 0)) if len(sg) else None,
        "median_tau": float(np.median([r["tau"] for r in withc])) if withc else None,
        "mean_nees": float(ne.mean()) if len(ne) else None,
        "median_nees": float(np.median(ne)) if len(ne) else None,
        "nees_below_12.59": float(np.mean(ne < 12.59)) if len(ne) else None,
        "mean_s": float(np.mean([r["seconds"] for r in recs])) if recs else None,
        # trials whose guess the rough-guess check searched as init_uncertainty [20, 10]
        "rough_guess_searched": int(sum(bool(r.get("rough_guess")) for r in recs)),
        "wall_s": time.perf_counter() - t_n,
        "per_trial": recs,
    }
    return row


def sim_study(
    trials: int,
    scans: list[int],
    stats: list[str],
    n_scenes: int = 10,
    pool_scans: int = 40,
    checkpoint: Callable[[list[dict[str, Any]]], None] | None = None,
    image_scale: int = 1,
    extra: dict[str, Any] | None = None,
    lidar: str = "hdl64e",
    reflectivity_noise: float = 0.03,
) -> list[dict[str, Any]]:
    """Error spread against the reported uncertainty on a pool of simulated streets.

    ``n_scenes`` streets of ``pool_scans`` stops each (``spinning_lidar_scene``, seeds
    10000...) are ray cast once. Trial ``t`` of a scan count ``n`` takes street
    ``t % n_scenes``, a random subset of ``n`` of its stops (all of them for
    ``n = pool_scans``) and a fresh draw of the sensor noise (range, reflectivity, pixels) and
    of the nominal's 5 cm / 2 deg perturbation (``draw_spinning_lidar``), then runs the
    method as users do (``calibrate_scan_image`` with ``default_config``). So the spread
    mixes noise, start and which stops (as seed 002 drew random scan subsets of one
    recording), over ten streets rather than one. The spread is also split into the part
    within a street (each trial minus its street's mean error) and the street means' spread.

    The images are 414x125 pixels times ``image_scale`` over the same field of view (3:
    KITTI's 1242x375); the method keeps its defaults, so ``contrast_px`` stays 6 pixels, a
    third of the angle at scale 3, as on KITTI. ``extra``: method options set on top of the
    defaults. ``lidar``: the simulated head (``hdl64e``; ``hdl32e``: 32 lines 4/3 deg apart;
    or ``vlp16``: 16 lines 2 deg apart, 0.2 deg azimuth steps, 3 cm range noise; the same
    streets). ``reflectivity_noise``: the lidar's reflectivity noise (std, reflectivity in
    [0, 1]; the simulator's default 0.03; 0 for none), to tell its share of the error.

    NEES = e^T C^-1 e with C the reported covariance (the CRLB of independent votes times
    the inflation tau); 6 expected, 95 % of trials below 12.59 when C is honest.
    ``checkpoint(rows)`` is called after each scan count and every 10 trials (then with the
    current scan count's trials so far, marked ``partial``), so a long run keeps what it has.
    """
    if image_scale < 1:
        raise SystemExit(f"--image-scale: expected an integer >= 1, got {image_scale}")
    if not 0.0 <= reflectivity_noise <= 1.0:
        raise SystemExit(f"--reflectivity-noise: expected 0 .. 1, got {reflectivity_noise:g}")
    rows = []
    t0 = time.perf_counter()
    pool = [
        spinning_lidar_scene(10000 + s, scene="street", n_scans=pool_scans,
                             width=414 * image_scale, height=125 * image_scale, lidar=lidar)
        for s in progress(range(n_scenes), "ray-cast streets", total=n_scenes)
    ]
    print(f"  {n_scenes} streets x {pool_scans} stops ray cast in {time.perf_counter() - t0:.0f} s",
          flush=True)
    # The same ray cast and stops at any reflectivity noise (the draws then differ).
    pool = [dataclasses.replace(p, reflectivity_noise=float(reflectivity_noise)) for p in pool]
    for n in scans:
        if not 1 <= n <= pool_scans:
            raise SystemExit(f"--scans: 1..{pool_scans}, got {n}")
        per: dict[str, list[dict[str, Any]]] = {s: [] for s in stats}
        fails = dict.fromkeys(stats, 0)
        rng = np.random.default_rng(500 + n)
        t_n = time.perf_counter()
        for k in progress(range(trials), f"{n} scans", total=trials):
            sid = k % n_scenes
            stops = sorted(int(i) for i in rng.choice(pool_scans, size=n, replace=False))
            ds = draw_spinning_lidar(pool[sid], 100000 * n + k, frames=stops)
            T_true = ds.truth.primary.T
            for stat in stats:
                try:
                    res = calibrate_scan_image(
                        ds.observations, stat, {**default_config(stat), **(extra or {})},
                        None, stat
                    )
                except CalibrationError:
                    fails[stat] += 1
                    continue
                e = se3.se3_log(res.primary.T @ se3.inverse(T_true))
                cov = res.primary.covariance
                dg = res.diagnostics
                rec: dict[str, Any] = {"scene": sid, "stops": stops, "err": e.tolist(),
                                       "seconds": dg["seconds"],
                                       "rough_guess": rough_guess_searched(dg)}
                if cov is not None:
                    rec["cov"] = np.asarray(cov).tolist()
                    rec["tau"] = dg["covariance_inflation"]
                    rec["crlb_sigma"] = np.r_[np.asarray(dg["crlb_sigma_mm"]) / 1000.0,
                                              np.radians(dg["crlb_sigma_deg"])].tolist()
                per[stat].append(rec)
            if checkpoint is not None and (k + 1) % 10 == 0 and k + 1 < trials:
                # rows so far plus this scan count's trials so far (a long run keeps them)
                checkpoint(rows + [_sim_row(n, st, per[st], fails[st], t_n) | {"partial": True}
                                   for st in stats])
        for stat in stats:
            row = _sim_row(n, stat, per[stat], fails[stat], t_n)
            rows.append(row)

            def fmt(v: Any) -> Any:
                return np.round(v, 3) if v else "-"

            print(
                f"  sim street {n:3d} scans {stat:5s} trials {row['trials']:3d} "
                f"(failed {fails[stat]})\n"
                f"    mean(mm,deg) {fmt(row['mean_err_mm_deg'])}\n"
                f"    std          {fmt(row['std_mm_deg'])}\n"
                f"    gross failures {row['gross_failures']}; without them: mean "
                f"{fmt(row['inlier_mean_mm_deg'])} std {fmt(row['inlier_std_mm_deg'])} "
                f"NEES {row['inlier_mean_nees']}\n"
                f"    within       {fmt(row['within_street_std_mm_deg'])}\n"
                f"    street means {fmt(row['street_mean_std_mm_deg'])}  the mean's sem over "
                f"streets {fmt(row['mean_err_sem_streets_mm_deg'])}\n"
                f"    CRLB         {fmt(row['crlb_mm_deg'])}\n"
                f"    std / CRLB   {fmt(row['std_over_crlb'])}  mean's sem "
                f"{fmt(row['mean_err_sem_mm_deg'])}\n"
                f"    sigma        {fmt(row['sigma_mm_deg'])}  tau {row['median_tau']}\n"
                f"    NEES mean {row['mean_nees']:.1f} median {row['median_nees']:.1f} "
                f"below 12.59 {row['nees_below_12.59']:.0%}  {row['mean_s']:.1f} s/trial  "
                f"rough guess {row['rough_guess_searched']}/{row['trials']}",
                flush=True,
            )
        if checkpoint is not None:
            checkpoint(rows)
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--trials", type=int, default=None, help="real-data trials per set")
    ap.add_argument("--sim-trials", type=int, default=None)
    ap.add_argument("--skip-sim", action="store_true")
    ap.add_argument("--skip-real", action="store_true")
    ap.add_argument("--sets", default=None, help="comma-separated indices into REAL_SETS")
    ap.add_argument("--variants", default=None, help="comma-separated indices into VARIANTS")
    ap.add_argument("--skip-rig-check", action="store_true")
    ap.add_argument("--perturb-cm", type=float, default=10.0,
                    help="(b): starts uniform within +- this many cm per axis (default 10)")
    ap.add_argument("--perturb-deg", type=float, default=5.0,
                    help="(b): and +- this many degrees per axis (default 5)")
    ap.add_argument("--verbose", action="store_true", help="print every real-data trial")
    ap.add_argument("--start-seed", type=int, default=2024,
                    help="seed of the real-data trials' random starts (b)")
    ap.add_argument("--shuffle", action="store_true",
                    help="(b): shuffle each cloud's points (seeded) and drop its ring indices")
    ap.add_argument("--scans", default=None, help="comma-separated scan counts for (a)")
    ap.add_argument("--stats", default="mi,nid,chi2", help="comma-separated statistics for (a)")
    ap.add_argument("--streets", type=int, default=None, help="streets in the pool (a); 10")
    ap.add_argument("--pool-scans", type=int, default=None, help="stops per street (a); 40")
    ap.add_argument("--image-scale", type=int, default=1,
                    help="simulated images (a) at this multiple of 414x125 (3: KITTI's 1242x375)")
    ap.add_argument("--lidar", default="hdl64e", choices=HEADS,
                    help="(a): the simulated lidar head")
    ap.add_argument("--reflectivity-noise", type=float, default=0.03,
                    help="(a): the lidar's reflectivity noise, std in [0, 1] units (0.03; 0: none)")
    ap.add_argument("--option", action="append", default=[], metavar="KEY=VALUE",
                    help="a method option on top of the defaults (every variant, both studies), "
                         "read as the calibrate command's KEY=VALUE, e.g. "
                         "init_uncertainty=[20,10]; repeatable")
    ap.add_argument("--data-option", action="append", default=[], metavar="KEY=VALUE",
                    help="(b): a reader option on top of each set's, e.g. frames=1:21:2 or "
                         "cameras=3 (the calibrate command's --data-option); repeatable")
    ap.add_argument("--out", default="targetless.json",
                    help="JSON file name in benches/out, or a path with its folder")
    args = ap.parse_args()
    try:  # read as the calibrate command reads them (YAML scalars, ranges kept as text)
        extra = parse_key_values(args.option, "--option")
        data_options = parse_key_values(args.data_option, "--data-option")
    except InputFormatError as exc:
        ap.error(str(exc))
    trials = args.trials or (6 if args.quick else 20)
    sim_trials = args.sim_trials or (3 if args.quick else 20)
    print("command: python benches/targetless.py " + " ".join(sys.argv[1:]))
    print(f"machine: {platform.machine()} ({cpu_description()}), {os.cpu_count()} CPUs, "
          f"python {sys.version.split()[0]}")
    print(f"load average at start: {os.getloadavg()[0]:.1f}")
    out: dict[str, Any] = {"trials": trials, "options": extra, "cpu": cpu_description()}
    out_path = output_path(args.out)
    with threadpool_limits(1):
        if not args.skip_real:
            print("(b) real KITTI: set, variant, within 0.5deg/5cm, within 0.2deg/3cm, medians")
            sets = [int(v) for v in args.sets.split(",")] if args.sets else None
            variants = [int(v) for v in args.variants.split(",")] if args.variants else None
            out["real"] = real_study(trials, args.quick, sets, variants, args.verbose,
                                     (args.perturb_cm / 100.0, args.perturb_deg),
                                     args.shuffle, extra, args.start_seed, data_options)
            out["data_options"] = data_options
            out["perturb_cm_deg"] = [args.perturb_cm, args.perturb_deg]
            out["start_seed"] = args.start_seed
            if not args.skip_rig_check:
                out["rig_consistency"] = rig_consistency(2 if args.quick else 5)
        if not args.skip_sim:
            print("(a) simulation: error std vs scans, next to the CRLB")
            scans = [5, 10] if args.quick else [5, 10, 20, 40]
            if args.scans:
                scans = [int(v) for v in args.scans.split(",")]
            streets = args.streets or (2 if args.quick else 10)
            pool_scans = args.pool_scans or max(max(scans), 10 if args.quick else 40)
            def keep(rows: list[dict[str, Any]]) -> None:
                out_path.write_text(json.dumps({**out, "sim": rows}, indent=1))

            out["sim"] = sim_study(
                sim_trials, scans, args.stats.split(","), streets, pool_scans, keep,
                image_scale=args.image_scale, extra=extra, lidar=args.lidar,
                reflectivity_noise=args.reflectivity_noise,
            )
            out["lidar"] = args.lidar
            out["reflectivity_noise"] = args.reflectivity_noise
    out["load_average_end"] = os.getloadavg()[0]
    print(f"load average at end: {out['load_average_end']:.1f}")
    out_path.write_text(json.dumps(out, indent=1))
    print(f"wrote {out_path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
