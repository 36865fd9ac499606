"""Lidar depth against stereo disparity on KITTI raw: a cross-check of the reference extrinsic.

Not a registered method: an experiment on what a calibrated stereo pair says about the
lidar-camera extrinsic where the targetless statistics fail (drive 0048, 3 frames). Per
frame, OpenCV's semi-global matcher gives camera 2's disparity against camera 3 (rectified
pair, baseline ``b`` from ``P_rect``); every lidar point in view predicts ``f b / z`` at its
pixel, and an iteratively reweighted Gauss-Newton (Cauchy loss, scales 4, 2, 1, 0.5 px)
fits ``T_cam2_velo`` to the disparity sampled there (bilinear; cells whose four samples
differ by more than 1 px, depth edges, are left out). Two models: the disparity as measured,
and with one constant offset ``delta`` of the matcher's disparity as a seventh unknown (a
residual relative yaw of the rectified pair shifts every disparity alike). The table at the
reference shows why the offset is needed: far points' residuals do not go to zero.

Starts: the same uniform +-10 cm / +-5 deg perturbations as ``benches/targetless.py``
(rng 2024, drawn per trial in the same order), so rows compare with its table.

    python benches/stereo_check.py [--trials 10] [--perturb-cm 10 --perturb-deg 5] [--deskew]
        [--sim]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray
from threadpoolctl import threadpool_limits

from _output import output_path
from _shared_data import DATA
from camlidar.geometry import se3
from camlidar.io.kitti import read_kitti_raw
from camlidar.sim.spinning_lidar import simulate_spinning_lidar

F64 = NDArray[np.float64]

SETS: list[tuple[str, str, dict[str, Any]]] = [
    ("raw-0048 cam2+3 (3 fr)", "kitti_raw_2011_09_26_drive_0048_emmetz", {"cameras": "2,3"}),
    ("raw-0005 cam2+3 (10 fr)", "kitti_raw_2011_09_26_drive_0005_deepak3994",
     {"cameras": "2,3", "frames": "0:20:2"}),
]
SCALES_PX = (4.0, 2.0, 1.0, 0.5)
MIN_DEPTH_M = 3.0
MAX_JUMP_PX = 1.0


def disparity(left: F64, right: F64) -> F64:
    """(H, W) disparity of ``left`` against ``right`` in pixels, NaN where unmatched."""
    block = 5
    sgbm = cv2.StereoSGBM_create(  # type: ignore[attr-defined]
        minDisparity=0, numDisparities=128, blockSize=block, P1=8 * block * block,
        P2=32 * block * block, disp12MaxDiff=1, uniquenessRatio=10, speckleWindowSize=100,
        speckleRange=2, mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY,
    )
    d = sgbm.compute(left, right).astype(np.float64) / 16.0
    d[d <= 0] = np.nan
    return d


class DisparityFit:
    """Lidar points of each frame against that frame's disparity map (camera 2's pixels)."""

    def __init__(self, clouds: list[F64], disps: list[F64], K: F64, baseline: float) -> None:
        self.clouds = [P[P[:, 0] > 2.0] for P in clouds]  # ahead of the lidar only
        self.disps = disps
        self.K = K
        self.fb = float(K[0, 0]) * baseline

    def _sample(self, T: F64, k: int) -> tuple[F64, F64, F64, F64]:
        """Points in view with their camera coordinates, disparity and its gradient."""
        d = self.disps[k]
        H, W = d.shape
        q = se3.transform_points(T, self.clouds[k])
        q = q[q[:, 2] > MIN_DEPTH_M]
        fx, fy, cx, cy = self.K[0, 0], self.K[1, 1], self.K[0, 2], self.K[1, 2]
        u = fx * q[:, 0] / q[:, 2] + cx
        v = fy * q[:, 1] / q[:, 2] + cy
        inside = (u >= 0) & (u < W - 1) & (v >= 0) & (v < H - 1)
        q, u, v = q[inside], u[inside], v[inside]
        u0, v0 = np.floor(u).astype(int), np.floor(v).astype(int)
        a, c = u - u0, v - v0
        d00, d01 = d[v0, u0], d[v0, u0 + 1]
        d10, d11 = d[v0 + 1, u0], d[v0 + 1, u0 + 1]
        corners = np.stack([d00, d01, d10, d11])
        ok = np.all(np.isfinite(corners), axis=0)
        ok &= np.ptp(np.where(np.isfinite(corners), corners, 0.0), axis=0) < MAX_JUMP_PX
        val = (1 - a) * (1 - c) * d00 + a * (1 - c) * d01 + (1 - a) * c * d10 + a * c * d11
        du = (1 - c) * (d01 - d00) + c * (d11 - d10)
        dv = (1 - a) * (d10 - d00) + a * (d11 - d01)
        return q[ok], val[ok], du[ok], dv[ok]

    def residuals(self, T: F64, delta: float) -> tuple[F64, F64]:
        """(r, z): predicted minus measured disparity (px) and depth of every used point."""
        rs, zs = [], []
        for k in range(len(self.clouds)):
            q, val, _, _ = self._sample(T, k)
            rs.append(self.fb / q[:, 2] - val - delta)
            zs.append(q[:, 2])
        return np.concatenate(rs), np.concatenate(zs)

    def normal_equations(self, T: F64, delta: float, scale: float) -> tuple[F64, F64]:
        """Cauchy-weighted (7, 7) J^T W J and J^T W r over left perturbations of ``T``
        (camera frame) and the offset."""
        H7 = np.zeros((7, 7))
        g7 = np.zeros(7)
        fx, fy = self.K[0, 0], self.K[1, 1]
        for k in range(len(self.clouds)):
            q, val, du, dv = self._sample(T, k)
            x, y, z = q[:, 0], q[:, 1], q[:, 2]
            r = self.fb / z - val - delta
            # d r / d q: the prediction's depth term and the map's slope under the pixel.
            drdq = np.column_stack([
                -du * fx / z, -dv * fy / z,
                -self.fb / z**2 + du * fx * x / z**2 + dv * fy * y / z**2,
            ])
            # q' = q + rho + phi x q: d r / d phi = q x d r / d q.
            J = np.column_stack([drdq, np.cross(q, drdq), -np.ones(z.size)])
            w = 1.0 / (1.0 + (r / scale) ** 2)
            Jw = J * w[:, None]
            H7 += Jw.T @ J
            g7 += Jw.T @ r
        return H7, g7

    def fit(self, T: F64, with_offset: bool) -> tuple[F64, float]:
        delta = 0.0
        m = 7 if with_offset else 6
        for scale in SCALES_PX:
            for _ in range(15):
                H7, g7 = self.normal_equations(T, delta, scale)
                step = -np.linalg.solve(H7[:m, :m] + 1e-9 * np.eye(m), g7[:m])
                T = se3.se3_exp(step[:6]) @ T
                if with_offset:
                    delta += float(step[6])
                if np.linalg.norm(step) < 1e-7:
                    break
        return T, delta


def _errors(T: F64, T_ref: F64) -> tuple[float, float, list[float]]:
    e = se3.se3_log(T @ se3.inverse(T_ref))
    xyz_deg = [*(e[:3] * 100.0), *np.degrees(e[3:])]
    return float(np.degrees(np.linalg.norm(e[3:]))), float(np.linalg.norm(e[:3]) * 100), xyz_deg


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--trials", type=int, default=10)
    ap.add_argument("--perturb-cm", type=float, default=10.0)
    ap.add_argument("--perturb-deg", type=float, default=5.0)
    ap.add_argument("--deskew", action="store_true",
                    help="motion-compensate drive 0005's scans from its OXTS (0048 has none)")
    ap.add_argument("--sim", action="store_true",
                    help="also a simulated street with a stereo pair at 1242x375 (truth known)")
    ap.add_argument("--out", default="stereo_check.json",
                    help="JSON file name in benches/out, or a path with its folder")
    args = ap.parse_args()
    out_path = output_path(args.out)
    threadpool_limits(1)
    print("command: python benches/stereo_check.py " + " ".join(sys.argv[1:]))
    print(f"machine: {platform.machine()}, {os.cpu_count()} CPUs, python "
          f"{platform.python_version()}; load average at start: {os.getloadavg()[0]:.1f}")
    report: dict[str, Any] = {"command": sys.argv, "sets": {}}
    sets: list[tuple[str, Any, F64]] = []
    for label, folder, opts in SETS:
        if not (DATA / folder).is_dir():
            print(f"skip {label}: {DATA / folder} missing")
            continue
        if args.deskew and "0005" in folder:
            opts = {**opts, "deskew": True}
            label += " (deskewed)"
        obs = read_kitti_raw(DATA / folder, opts)
        sets.append((label, obs, np.asarray(obs.nominal)))
    if args.sim:
        # The simulator's street with a stereo pair at KITTI's image size: the matcher and
        # the fit against an exact truth (the reference of the table is the truth here).
        ds = simulate_spinning_lidar(0, cameras=2, width=1242, height=375, n_scans=3)
        obs = ds.observations
        sets.append(("simulated street, 2 cameras (3 fr)", obs,
                     ds.truth.get(obs.rig_frame, obs.lidar_frame).T))
    for label, obs, T_ref in sets:
        baseline = -float(obs.T_cam_rig[1][0, 3])
        t0 = time.perf_counter()
        disps = [
            disparity((fr.images[0].grey() * 255).astype(np.uint8),
                      (fr.images[1].grey() * 255).astype(np.uint8))
            for fr in obs.frames
        ]
        t_disp = (time.perf_counter() - t0) / len(disps)
        fit = DisparityFit([fr.cloud.xyz for fr in obs.frames], disps,
                           np.asarray(obs.cameras[0].K), baseline)
        print(f"\n{label}: baseline {baseline:.4f} m,"
              f" disparity {t_disp:.2f} s a frame")
        r, z = fit.residuals(T_ref, 0.0)
        print("  at the reference, predicted minus measured disparity (median, |r| < 2 px):")
        bins: list[dict[str, Any]] = []
        for lo, hi in ((3, 7), (7, 10), (10, 15), (15, 20), (20, 30), (30, 50), (50, 80)):
            sel = (z >= lo) & (z < hi) & (np.abs(r) < 2.0)
            if sel.any():
                med = float(np.median(r[sel]))
                bins.append({"depth_m": [lo, hi], "points": int(sel.sum()), "median_px": med})
                print(f"    {lo:2d}-{hi:2d} m  {int(sel.sum()):6d} points  {med:+.3f} px")
        rng = np.random.default_rng(2024)
        dm, ddeg = args.perturb_cm / 100.0, args.perturb_deg
        starts = [
            se3.se3_exp(np.r_[rng.uniform(-dm, dm, 3), np.radians(rng.uniform(-ddeg, ddeg, 3))])
            @ T_ref
            for _ in range(args.trials)
        ]
        rows: dict[str, Any] = {}
        for with_offset in (False, True):
            name = "with disparity offset" if with_offset else "disparity as measured"
            trials: list[dict[str, Any]] = []
            for Ts in starts:
                t0 = time.perf_counter()
                T, delta = fit.fit(Ts, with_offset)
                dt = time.perf_counter() - t0
                rot, trans, xyz_deg = _errors(T, T_ref)
                res, _ = fit.residuals(T, delta)
                trials.append({"rot_deg": rot, "trans_cm": trans, "xyz_cm_rpy_deg": xyz_deg,
                               "offset_px": delta, "median_abs_r_px": float(np.median(
                                   np.abs(res))), "seconds": dt})
            rots = np.array([t["rot_deg"] for t in trials])
            trs = np.array([t["trans_cm"] for t in trials])
            a = int(np.sum((rots <= 0.5) & (trs <= 5.0)))
            b = int(np.sum((rots <= 0.2) & (trs <= 3.0)))
            best = trials[int(np.argmin([t["median_abs_r_px"] for t in trials]))]
            print(f"  {name:24s} {a}/{len(trials)} within 0.5deg/5cm, {b}/{len(trials)} within"
                  f" 0.2deg/3cm; median {np.median(rots):.3f} deg {np.median(trs):.1f} cm;"
                  f" {np.mean([t['seconds'] for t in trials]):.2f} s a fit")
            print("    best-fitting trial: x y z (cm) "
                  + " ".join(f"{v:+.2f}" for v in best["xyz_cm_rpy_deg"][:3])
                  + ", rotation about x y z (deg) "
                  + " ".join(f"{v:+.3f}" for v in best["xyz_cm_rpy_deg"][3:])
                  + f", offset {best['offset_px']:+.3f} px, median |r| "
                  f"{best['median_abs_r_px']:.3f} px")
            rows[name] = trials
        report["sets"][label] = {"residual_by_depth": bins, "fits": rows}
    out_path.write_text(json.dumps(report, indent=1))
    print(f"\nwrote {out_path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
