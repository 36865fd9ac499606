"""Target-based yardstick beside the targetless methods, in simulation (seed 002 Table 1 analogue).

Per trial (seed s): ``checkerboard-3d`` on ``board-3d`` data (the car rig with a hand-held
board, ``--views`` poses) and ``mi``, ``nid``, ``chi2`` on ``spinning-lidar`` street data
(``--scans`` scan-image pairs) with the same seed, hence the same rig, the same true
extrinsic, the same camera model and size and the same lidar noise (HDL-64E, 2 cm). Every
method runs through its public calibrate path with its registered defaults (the targetless
ones from the data's nominal, the truth perturbed by 5 cm / 2 deg; checkerboard-3d needs
no initial guess). Per method: error mean and sample std per axis (rho mm, phi deg, left
perturbation in the camera frame), RMS, the mean of the 1-sigma the method reports, and the
NEES with its covariance (6 expected; 95 % of trials below 12.59 when it is honest).

    python benches/targetless_table1.py [--quick] [--trials N] [--views 15] [--scans 10]
        [--width 621 --height 188] [--board-full-res] [--skip-targetless]
        [--out targetless_table1.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from _output import output_path
from camlidar.errors import CalibrationError
from camlidar.geometry import se3
from camlidar.methods.registry import get_method, resolve_config
from camlidar.methods.targetless import calibrate_scan_image, default_config
from camlidar.sim.board_3d import simulate_board_3d
from camlidar.sim.spinning_lidar import simulate_spinning_lidar

SCALE = np.r_[1000.0, 1000.0, 1000.0, np.degrees(1.0), np.degrees(1.0), np.degrees(1.0)]
STATS = ("mi", "nid", "chi2")


def _record(rec: dict[str, list[Any]], res: Any, T_true: np.ndarray, secs: float) -> None:
    e = se3.se3_log(res.primary.T @ se3.inverse(T_true))
    rec["err"].append(e)
    rec["secs"].append(secs)
    cov = res.primary.covariance
    if cov is not None:
        rec["sigma"].append(np.sqrt(np.diag(cov)))
        rec["nees"].append(float(e @ np.linalg.solve(cov, e)))


def _summary(label: str, data: str, rec: dict[str, list[Any]], trials: int) -> dict[str, Any]:
    e = np.array(rec["err"]).reshape(-1, 6)
    sg = np.array(rec["sigma"]).reshape(-1, 6)
    ne = np.array(rec["nees"])
    return {
        "method": label,
        "data": data,
        "trials": trials,
        "failed": trials - len(e),
        "failures": rec["fail"],
        "mean_err_mm_deg": (e.mean(0) * SCALE).tolist() if len(e) else None,
        "std_mm_deg": (e.std(0, ddof=1) * SCALE).tolist() if len(e) > 1 else None,
        "rms_mm_deg": (np.sqrt((e**2).mean(0)) * SCALE).tolist() if len(e) else None,
        "median_trans_mm": float(np.median(np.linalg.norm(e[:, :3], axis=1)) * 1000)
        if len(e) else None,
        "median_rot_deg": float(np.degrees(np.median(np.linalg.norm(e[:, 3:], axis=1))))
        if len(e) else None,
        "mean_sigma_mm_deg": (sg.mean(0) * SCALE).tolist() if len(sg) else None,
        "nees_mean": float(ne.mean()) if len(ne) else None,
        "nees_median": float(np.median(ne)) if len(ne) else None,
        "nees_below_12.59": float(np.mean(ne < 12.59)) if len(ne) else None,
        "mean_s": float(np.mean(rec["secs"])) if rec["secs"] else None,
        "errors_mm_deg": (e * SCALE).round(4).tolist(),
    }


def _new() -> dict[str, list[Any]]:
    return {"err": [], "sigma": [], "nees": [], "secs": [], "fail": []}


def study(args: argparse.Namespace) -> list[dict[str, Any]]:
    board = get_method("checkerboard-3d")
    board_cfg = resolve_config(board, {})
    boards: list[tuple[str, int, int]] = [("checkerboard-3d", args.width, args.height)]
    if args.board_full_res:
        boards.append(("checkerboard-3d (2x image)", 2 * args.width, 2 * args.height))
    stats = () if args.skip_targetless else STATS
    recs = {label: _new() for label, _, _ in boards} | {s: _new() for s in stats}
    for k in range(args.trials):
        seed = args.seed0 + k
        t_sim = time.perf_counter()
        line = [f"  trial {k + 1:3d}/{args.trials} seed {seed}:"]
        for label, w, h in boards:
            ds = simulate_board_3d(seed, n_views=args.views, width=w, height=h)
            t0 = time.perf_counter()
            try:
                res = board.calibrate(ds.observations, board_cfg, None)
            except CalibrationError as exc:
                recs[label]["fail"].append(f"seed {seed}: {exc}")
                line.append(f"{label} failed")
                continue
            _record(recs[label], res, ds.truth.primary.T, time.perf_counter() - t0)
            line.append(f"{label} {np.linalg.norm(recs[label]['err'][-1][:3]) * 1000:.1f} mm")
        street = None if args.skip_targetless else simulate_spinning_lidar(
            seed, scene="street", n_scans=args.scans, width=args.width, height=args.height
        )
        for stat in stats:
            assert street is not None
            T_true = street.truth.primary.T
            t0 = time.perf_counter()
            try:
                res = calibrate_scan_image(
                    street.observations, stat, default_config(stat), None, stat
                )
            except CalibrationError as exc:
                recs[stat]["fail"].append(f"seed {seed}: {exc}")
                line.append(f"{stat} failed")
                continue
            _record(recs[stat], res, T_true, time.perf_counter() - t0)
            line.append(f"{stat} {np.linalg.norm(recs[stat]['err'][-1][:3]) * 1000:.1f} mm")
        line.append(f"({time.perf_counter() - t_sim:.0f} s, load {os.getloadavg()[0]:.1f})")
        print(" ".join(line), flush=True)
    rows = []
    for label, w, h in boards:
        rows.append(_summary(label, f"board-3d, {args.views} views, {w}x{h}", recs[label],
                             args.trials))
    for stat in stats:
        rows.append(_summary(stat, f"spinning-lidar street, {args.scans} scans, "
                             f"{args.width}x{args.height}", recs[stat], args.trials))
    return rows


def _fmt(v: Any, nd: int) -> str:
    return "-" if v is None else " ".join(f"{x:.{nd}f}" for x in v)


def print_table(rows: list[dict[str, Any]]) -> None:
    print()
    print("| method | data | ok / trials | mean error ρ x y z (mm) | std ρ (mm) | "
          "mean error φ x y z (°) | std φ (°) | mean σ ρ (mm) | mean σ φ (°) | "
          "NEES mean / median | NEES < 12.59 | mean time |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for r in rows:
        m, s, sg = r["mean_err_mm_deg"], r["std_mm_deg"], r["mean_sigma_mm_deg"]
        ok = r["trials"] - r["failed"]
        nees = (
            "-" if r["nees_mean"] is None else f"{r['nees_mean']:.1f} / {r['nees_median']:.1f}"
        )
        below = "-" if r["nees_below_12.59"] is None else f"{r['nees_below_12.59']:.0%}"
        t = "-" if r["mean_s"] is None else f"{r['mean_s']:.1f} s"
        print(
            f"| {r['method']} | {r['data']} | {ok} / {r['trials']} | "
            f"{_fmt(m and m[:3], 1)} | {_fmt(s and s[:3], 1)} | {_fmt(m and m[3:], 3)} | "
            f"{_fmt(s and s[3:], 3)} | {_fmt(sg and sg[:3], 1)} | {_fmt(sg and sg[3:], 3)} | "
            f"{nees} | {below} | {t} |"
        )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="2 trials")
    ap.add_argument("--trials", type=int, default=None, help="trials (default 20)")
    ap.add_argument("--views", type=int, default=15, help="board views per trial")
    ap.add_argument("--scans", type=int, default=10, help="street scan-image pairs per trial")
    ap.add_argument("--width", type=int, default=621, help="camera width (both data sets)")
    ap.add_argument("--height", type=int, default=188, help="camera height (both data sets)")
    ap.add_argument("--board-full-res", action="store_true",
                    help="also run checkerboard-3d with a camera image twice as large")
    ap.add_argument("--skip-targetless", action="store_true",
                    help="checkerboard-3d rows only (with --board-full-res: resolution study)")
    ap.add_argument("--seed0", type=int, default=30000, help="seed of the first trial")
    ap.add_argument("--out", default="targetless_table1.json",
                    help="JSON file name in benches/out, or a path with its folder")
    args = ap.parse_args()
    out_path = output_path(args.out)
    args.trials = args.trials or (2 if args.quick else 20)
    print("command: python benches/targetless_table1.py " + " ".join(sys.argv[1:]))
    print(f"machine: {platform.machine()}, {os.cpu_count()} CPUs, python {sys.version.split()[0]}")
    load0 = os.getloadavg()[0]
    print(f"load average at start: {load0:.1f}")
    t0 = time.perf_counter()
    with threadpool_limits(1):
        rows = study(args)
    print_table(rows)
    load1 = os.getloadavg()[0]
    print(f"\nload average at end: {load1:.1f}; wall time {time.perf_counter() - t0:.0f} s")
    out = {"command": "python benches/targetless_table1.py " + " ".join(sys.argv[1:]),
           "trials": args.trials, "load_average": [load0, load1], "rows": rows}
    out_path.write_text(json.dumps(out, indent=1))
    print(f"wrote {out_path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
