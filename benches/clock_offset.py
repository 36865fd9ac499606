"""Camera–lidar clock offset (``mi`` option ``estimate_clock_offset``): accuracy and honesty
of the estimate in simulation, and what it says on real KITTI frames.

(a) Simulation, one street a trial (seeds 0, 1, ...): the car at ``--speed`` +-
``--speed-spread`` m/s and ``--yaw-rate`` +- ``--yaw-rate-spread`` rad/s (uniform per
stop), sweeps as exact snapshots (``deskewed``), the
camera clock ``--delay`` seconds behind the lidar's (``image_delay``: every image taken that
much later than stamped), the scenario's noise, ``--scans`` stops at 414 x 125. ``mi`` with
its defaults from the data's nominal (5 cm / 2 deg off), once without and once with the
option. Per trial: the offset's error and its reported sigma (z = error / sigma), the pose's
error both ways, and the time of each.

(b) KITTI drive 0005 (``--kitti``), frames 0:20:2 of camera 2 (``--kitti-frames``,
``--kitti-cameras``), read with ``deskew=true`` (each
scan moved to the camera trigger instant by OXTS, which also gives the lidar's velocity):
``mi`` from the KITTI reference with the option, and the offset it finds. KITTI triggers the
cameras from the lidar, so the offset is the residual of that trigger model.

    python benches/clock_offset.py [--trials 20] [--delay 0.03] [--kitti [--kitti-frames F]
        [--kitti-cameras 2,3] [--jackknife]]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from _output import output_path
from _pose_error import pose_error
from _shared_data import DATA
from camlidar.errors import CalibrationError
from camlidar.methods.registry import get_method, resolve_config
from camlidar.sim.spinning_lidar import simulate_spinning_lidar

DRIVE = "kitti_raw_2011_09_26_drive_0005_deepak3994"


def _calibrate(obs: Any, **options: Any) -> tuple[Any, float]:
    m = get_method("mi")
    t0 = time.perf_counter()
    res = m.calibrate(obs, resolve_config(m, options), None)
    return res, time.perf_counter() - t0


def _simulation(args: argparse.Namespace) -> list[dict[str, Any]]:
    rows = []
    print(f"(a) simulation: delay {1000 * args.delay:+.1f} ms, speed {args.speed} +- "
          f"{args.speed_spread} m/s, turn rate {args.yaw_rate} +- {args.yaw_rate_spread} "
          f"rad/s, {args.scans} stops")
    print("  seed | offset ms +- sigma (z) | pose deg / cm with | without | s with / without")
    for seed in range(args.trials):
        ds = simulate_spinning_lidar(seed, scene="street", n_scans=args.scans, width=414,
                                     height=125, speed=args.speed,
                                     speed_spread=args.speed_spread, yaw_rate=args.yaw_rate,
                                     yaw_rate_spread=args.yaw_rate_spread, deskewed=True,
                                     image_delay=args.delay)
        T_true = ds.truth.primary.T
        plain, t_plain = _calibrate(ds.observations)
        try:
            est, t_est = _calibrate(ds.observations, estimate_clock_offset=True)
        except CalibrationError as exc:  # e.g. the offset's profile highest at its bound
            po = pose_error(plain.primary.T, T_true)
            rows.append({"seed": seed, "refused": str(exc), "pose_without": po,
                         "seconds_without": t_plain})
            print(f"  {seed:4d} | refused: {exc} | without {po[0]:.3f} / {po[1]:.2f}",
                  flush=True)
            continue
        d = est.diagnostics
        err_ms = d["clock_offset_ms"] - 1000 * args.delay
        sigma = d.get("clock_offset_sigma_ms", float("nan"))
        row = {"seed": seed, "offset_ms": d["clock_offset_ms"], "error_ms": err_ms,
               "sigma_ms": sigma, "crlb_sigma_ms": d.get("clock_offset_crlb_sigma_ms"),
               "pose_with": pose_error(est.primary.T, T_true),
               "pose_without": pose_error(plain.primary.T, T_true),
               "seconds_with": t_est, "seconds_without": t_plain}
        rows.append(row)
        pw, po = row["pose_with"], row["pose_without"]
        print(f"  {seed:4d} | {d['clock_offset_ms']:+7.2f} +- {sigma:5.2f} ({err_ms / sigma:+.2f})"
              f" | {pw[0]:.3f} / {pw[1]:.2f} | {po[0]:.3f} / {po[1]:.2f} | "
              f"{t_est:.1f} / {t_plain:.1f}", flush=True)
    refused = [r for r in rows if "refused" in r]
    if refused:
        seeds = ", ".join(str(r["seed"]) for r in refused)
        print(f"  refused: {len(refused)} / {len(rows)} (seed{'s' if len(refused) > 1 else ''} "
              f"{seeds}); the figures below are the others'")
    rows_all, rows = rows, [r for r in rows if "refused" not in r]
    if not rows:
        return rows_all
    err = np.array([r["error_ms"] for r in rows])
    sig = np.array([r["sigma_ms"] for r in rows])
    z = err / sig
    tr_w = np.array([r["pose_with"][1] for r in rows])
    tr_o = np.array([r["pose_without"][1] for r in rows])
    rot_w = np.array([r["pose_with"][0] for r in rows])
    rot_o = np.array([r["pose_without"][0] for r in rows])
    print(f"  offset error: mean {err.mean():+.2f} ms, std {err.std(ddof=1):.2f} ms, median "
          f"sigma {np.median(sig):.2f} ms; z mean {z.mean():+.2f}, std {z.std(ddof=1):.2f}, "
          f"|z| <= 2 in {int(np.sum(np.abs(z) <= 2))} / {z.size}")
    print(f"  pose: median {np.median(rot_w):.3f} deg / {np.median(tr_w):.2f} cm with, "
          f"{np.median(rot_o):.3f} deg / {np.median(tr_o):.2f} cm without; within 0.5 deg / "
          f"5 cm {int(np.sum((rot_w < 0.5) & (tr_w < 5)))} / {len(rows)} with, "
          f"{int(np.sum((rot_o < 0.5) & (tr_o < 5)))} / {len(rows)} without")
    print(f"  time: median {np.median([r['seconds_with'] for r in rows]):.1f} s with, "
          f"{np.median([r['seconds_without'] for r in rows]):.1f} s without")
    return rows_all


def _kitti(frames: str, cameras: str, jackknife: bool) -> dict[str, Any] | None:
    from camlidar.io.kitti import read_kitti_raw

    folder = DATA / DRIVE
    if not folder.is_dir():
        print(f"(b) skipped: {folder} missing")
        return None
    obs = read_kitti_raw(folder, {"cameras": cameras, "frames": frames, "deskew": True})
    T_ref = np.asarray(obs.nominal)
    est, t = _calibrate(obs, estimate_clock_offset=True, frame_jackknife=jackknife)
    plain, t0 = _calibrate(obs)
    d = est.diagnostics
    out = {"offset_ms": d["clock_offset_ms"], "sigma_ms": d.get("clock_offset_sigma_ms"),
           "crlb_sigma_ms": d.get("clock_offset_crlb_sigma_ms"),
           "motion_spread": d["motion_spread"],
           "pose_with": pose_error(est.primary.T, T_ref),
           "pose_without": pose_error(plain.primary.T, T_ref),
           "seconds_with": t, "seconds_without": t0}
    print(f"(b) KITTI drive 0005, cameras {cameras}, frames {frames}, deskew=true: offset "
          f"{out['offset_ms']:+.2f} +- {out['sigma_ms']} ms (CRLB {out['crlb_sigma_ms']}); "
          f"speeds within {d['motion_spread']['speed_m_s']} m/s, turn rates within "
          f"{d['motion_spread']['turn_rate_deg_s']} deg/s of their mean")
    if jackknife:
        jk = d["frame_jackknife"]
        out["jackknife_sigma_ms"] = jk["clock_offset_sigma_ms"]
        out["jackknife_offsets_ms"] = jk["clock_offsets_ms"]
        print(f"  frame jackknife: sigma {jk['clock_offset_sigma_ms']} ms, leave-one-out "
              f"offsets {min(jk['clock_offsets_ms']):+.2f} to {max(jk['clock_offsets_ms']):+.2f}"
              f" ms; reported sigma {out['sigma_ms']} ms")
    pw, po = out["pose_with"], out["pose_without"]
    print(f"  against the KITTI reference: {pw[0]:.3f} deg / {pw[1]:.2f} cm with the offset, "
          f"{po[0]:.3f} deg / {po[1]:.2f} cm without; {t:.1f} s / {t0:.1f} s")
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--trials", type=int, default=20, help="simulated streets (0: none)")
    ap.add_argument("--scans", type=int, default=10)
    ap.add_argument("--delay", type=float, default=0.03, help="camera clock behind, s")
    ap.add_argument("--speed", type=float, default=5.0, help="m/s")
    ap.add_argument("--speed-spread", type=float, default=3.0, help="m/s")
    ap.add_argument("--yaw-rate", type=float, default=0.0, help="rad/s")
    ap.add_argument("--yaw-rate-spread", type=float, default=0.0, help="rad/s")
    ap.add_argument("--kitti", action="store_true", help="also (b), KITTI drive 0005")
    ap.add_argument("--kitti-frames", default="0:20:2", help="(b): reader option frames")
    ap.add_argument("--kitti-cameras", default="2", help="(b): reader option cameras")
    ap.add_argument("--jackknife", action="store_true",
                    help="(b): with frame_jackknife=true (the frames' spread of the offset)")
    ap.add_argument("--out", default="clock_offset.json",
                    help="JSON file name in benches/out, or a path with its folder")
    args = ap.parse_args()
    out_path = output_path(args.out)
    print("command: python benches/clock_offset.py " + " ".join(sys.argv[1:]))
    print(f"load average at start: {os.getloadavg()[0]:.1f}")
    report: dict[str, Any] = {"command": sys.argv}
    with threadpool_limits(1):
        if args.trials > 0:
            report["simulation"] = _simulation(args)
        if args.kitti:
            report["kitti"] = _kitti(args.kitti_frames, args.kitti_cameras, args.jackknife)
    print(f"load average at end: {os.getloadavg()[0]:.1f}")
    out_path.write_text(json.dumps(report, indent=1))
    print(f"wrote {out_path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
