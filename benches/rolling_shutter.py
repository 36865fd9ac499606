"""Rolling-shutter cameras on a moving car (``mi`` option ``rolling_shutter_s``): what a
readout does to the extrinsic when the method takes the camera as a global shutter, and how
much of it the option, or a clock-offset estimate, takes back. Simulation only (KITTI's
cameras have global shutters).

One street a trial (seeds 0, 1, ...): the car at ``--speed`` +- ``--speed-spread`` m/s and
``--yaw-rate`` +- ``--yaw-rate-spread`` rad/s (uniform per stop), sweeps as exact snapshots
(``deskewed``), every image row ``v`` of ``H`` rendered from where the car is ``v * readout
/ H`` after the image's time (``--readout`` s; ``rolling_shutter``), the camera clock
``--delay`` s behind the lidar's, the scenario's noise, ``--scans`` stops at 414 x 125.
``mi`` with its defaults from the data's nominal (5 cm / 2 deg off), four ways: as a global
shutter; with ``estimate_clock_offset`` only; with ``rolling_shutter_s`` (the true readout,
or ``--assumed`` s, a datasheet value that is off); with both. Per way: the pose's error,
the estimated clock offset, the time.

With ``--estimate`` the ways are instead: as a global shutter; the readout given; the readout
estimated (``estimate_rolling_shutter``); the readout and the clock offset estimated. Per way
also the estimated readout and its stated sigma: the summary sets the estimates' spread over
the streets beside the median sigma, and counts the streets whose readout error is within
three of its sigmas.

With ``--profile R1,R2,...`` it asks instead whether the data can tell the readout: on each
street, ``mi`` from the truth (no global stage) with each assumed readout, and the statistic
at its result (the report's cost slice at that readout): a peak at the true readout that
stands out of the others is what an estimate of the readout would need.

    python benches/rolling_shutter.py [--trials 20] [--readout 0.03] [--delay 0]
        [--assumed 0.024] [--speed 5 --speed-spread 3 --yaw-rate 0 --yaw-rate-spread 0.2]
        [--estimate] [--profile 0,0.01,0.02,0.025,0.03,0.035,0.04,0.05,0.06]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from _output import output_path
from _pose_error import pose_error
from camlidar.errors import CalibrationError
from camlidar.methods.registry import get_method, get_objective, resolve_config
from camlidar.sim.spinning_lidar import simulate_spinning_lidar


def _profile(ds: Any, readouts: list[float]) -> list[dict[str, float]]:
    """The statistic at ``mi``'s result from the truth, for each assumed readout."""
    m = get_method("mi")
    build = get_objective("mi")
    assert build is not None
    T_true = ds.truth.primary.T
    out = []
    for R in readouts:
        cfg = resolve_config(m, {"global_search": False, "covariance": False,
                                 "rolling_shutter_s": R})
        res = m.calibrate(dataclasses.replace(ds.observations, nominal=T_true), cfg, None)
        value = float(build(ds.observations, cfg, res).evaluate(res.primary.T[None])[0])
        rho_z = pose_error(res.primary.T, T_true)[2][2]
        out.append({"readout_s": R, "mi": value, "rho_z_cm": rho_z})
    return out


def _readout_summary(ran: list[dict[str, Any]], name: str, true_ms: float
                     ) -> dict[str, float] | None:
    """The estimated readouts of one way over the streets: mean, spread, median stated
    sigma, and how many are within three sigmas of the truth; None when not estimated."""
    got = [(r[name]["readout_ms"], r[name]["readout_sigma_ms"]) for r in ran
           if r[name]["readout_ms"] is not None and r[name]["readout_sigma_ms"] is not None]
    if len(got) < 2:
        return None
    ms, sig = np.array(got).T
    return {"mean_ms": float(ms.mean()), "std_ms": float(ms.std(ddof=1)),
            "median_sigma_ms": float(np.median(sig)),
            "within_3_sigma": int(np.sum(np.abs(ms - true_ms) < 3.0 * sig))}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--trials", type=int, default=20, help="simulated streets")
    ap.add_argument("--scans", type=int, default=10)
    ap.add_argument("--readout", type=float, default=0.03, help="true readout time, s")
    ap.add_argument("--assumed", type=float, default=None,
                    help="the readout the option is given, s (default: the true one)")
    ap.add_argument("--delay", type=float, default=0.0, help="camera clock behind, s")
    ap.add_argument("--speed", type=float, default=5.0, help="m/s")
    ap.add_argument("--speed-spread", type=float, default=3.0, help="m/s")
    ap.add_argument("--yaw-rate", type=float, default=0.0, help="rad/s")
    ap.add_argument("--yaw-rate-spread", type=float, default=0.2, help="rad/s")
    ap.add_argument("--estimate", action="store_true",
                    help="the readout estimated (alone and with the clock offset) instead")
    ap.add_argument("--profile", default=None,
                    help="comma-separated assumed readouts, s: the statistic's profile instead")
    ap.add_argument("--out", default="rolling_shutter.json",
                    help="JSON file name in benches/out, or a path with its folder")
    args = ap.parse_args()
    out_path = output_path(args.out)
    assumed = args.readout if args.assumed is None else args.assumed
    print("command: python benches/rolling_shutter.py " + " ".join(sys.argv[1:]))
    print(f"load average at start: {os.getloadavg()[0]:.1f}")
    ways: dict[str, dict[str, Any]] = (
        {
            "global shutter": {},
            "readout given": {"rolling_shutter_s": assumed},
            "readout est.": {"estimate_rolling_shutter": True},
            "readout+clock est.": {"estimate_rolling_shutter": True,
                                   "estimate_clock_offset": True},
        }
        if args.estimate
        else {
            "global shutter": {},
            "clock offset": {"estimate_clock_offset": True},
            "readout": {"rolling_shutter_s": assumed},
            "readout + clock": {"rolling_shutter_s": assumed, "estimate_clock_offset": True},
        }
    )
    print(f"readout {1000 * args.readout:.1f} ms (option {1000 * assumed:.1f} ms), delay "
          f"{1000 * args.delay:+.1f} ms, speed {args.speed} +- {args.speed_spread} m/s, turn "
          f"rate {args.yaw_rate} +- {args.yaw_rate_spread} rad/s, {args.scans} stops")
    m = get_method("mi")
    rows: list[dict[str, Any]] = []
    readouts = None if args.profile is None else [float(v) for v in args.profile.split(",")]
    with threadpool_limits(1):
        for seed in range(args.trials):
            ds = simulate_spinning_lidar(seed, scene="street", n_scans=args.scans, width=414,
                                         height=125, speed=args.speed,
                                         speed_spread=args.speed_spread, yaw_rate=args.yaw_rate,
                                         yaw_rate_spread=args.yaw_rate_spread, deskewed=True,
                                         image_delay=args.delay,
                                         rolling_shutter=args.readout)
            if readouts is not None:
                prof = _profile(ds, readouts)
                rows.append({"seed": seed, "profile": prof})
                best = max(prof, key=lambda p: p["mi"])
                print(f"  {seed:3d} | peak at {1000 * best['readout_s']:.1f} ms | " + " ".join(
                    f"{1000 * p['readout_s']:.0f} ms {p['mi']:.5f} ({p['rho_z_cm']:+.1f} cm)"
                    for p in prof), flush=True)
                continue
            T_true = ds.truth.primary.T
            row: dict[str, Any] = {"seed": seed}
            line = []
            for name, options in ways.items():
                t0 = time.perf_counter()
                try:
                    res = m.calibrate(ds.observations, resolve_config(m, options), None)
                except CalibrationError as exc:  # e.g. a clock offset the data cannot tell
                    row[name] = {"refused": str(exc)}
                    line.append("refused")
                    continue
                seconds = time.perf_counter() - t0
                rot, tr, axes = pose_error(res.primary.T, T_true)
                estimate = res.rolling_shutter_estimate_ms()
                row[name] = {"rot_deg": rot, "trans_cm": tr, "axes": axes, "seconds": seconds,
                             "clock_offset_ms": res.diagnostics.get("clock_offset_ms"),
                             "readout_ms": None if estimate is None else estimate[0],
                             "readout_sigma_ms": None if estimate is None else estimate[1]}
                clock = res.diagnostics.get("clock_offset_ms")
                line.append(f"{rot:.3f} / {tr:5.2f}"
                            + ("" if clock is None else f" ({clock:+.1f} ms)")
                            + ("" if estimate is None else f" [{estimate[0]:.1f} ms]"))
            rows.append(row)
            print(f"  {seed:3d} | " + " | ".join(line), flush=True)
    summary: dict[str, Any] = {}
    if readouts is not None:
        peaks = [max(r["profile"], key=lambda p: p["mi"])["readout_s"] for r in rows]
        summary["peaks_ms"] = [1000 * p for p in peaks]
        print(f"  peaks at {', '.join(f'{1000 * p:.1f}' for p in peaks)} ms (true "
              f"{1000 * args.readout:.1f} ms)")
        ways = {}
    for name in ways:
        ran = [r for r in rows if "refused" not in r[name]]
        if not ran:
            print(f"  {name:15s}: refused on every street: {rows[0][name]['refused']}")
            continue
        rot = np.array([r[name]["rot_deg"] for r in ran])
        tr = np.array([r[name]["trans_cm"] for r in ran])
        z = np.array([r[name]["axes"][2] for r in ran])
        clocks = [r[name]["clock_offset_ms"] for r in ran
                  if r[name]["clock_offset_ms"] is not None]
        summary[name] = {
            "median_rot_deg": float(np.median(rot)), "median_trans_cm": float(np.median(tr)),
            "within_0.5deg_5cm": int(np.sum((rot < 0.5) & (tr < 5))),
            "within_0.2deg_3cm": int(np.sum((rot < 0.2) & (tr < 3))),
            "mean_rho_z_cm": float(z.mean()),
            "median_seconds": float(np.median([r[name]["seconds"] for r in ran])),
            "refused": len(rows) - len(ran),
            "clock_offset_ms_mean_std": ([float(np.mean(clocks)), float(np.std(clocks, ddof=1))]
                                         if len(clocks) > 1 else None),
            "readout": _readout_summary(ran, name, 1000.0 * args.readout),
        }
        s = summary[name]
        print(f"  {name:15s}: median {s['median_rot_deg']:.3f} deg / {s['median_trans_cm']:.2f}"
              f" cm, within 0.5 deg / 5 cm {s['within_0.5deg_5cm']} / {len(rows)}, 0.2 deg / 3 "
              f"cm {s['within_0.2deg_3cm']}, mean rho_z {s['mean_rho_z_cm']:+.2f} cm, "
              f"{s['median_seconds']:.1f} s"
              + ("" if s["clock_offset_ms_mean_std"] is None else
                 ", clock offset {:+.2f} +- {:.2f} ms".format(*s["clock_offset_ms_mean_std"]))
              + ("" if s["readout"] is None else
                 ", readout {mean_ms:.2f} +- {std_ms:.2f} ms (median sigma {median_sigma_ms:.2f}"
                 " ms, {within_3_sigma} within 3 sigma)".format(**s["readout"])))
    print(f"load average at end: {os.getloadavg()[0]:.1f}")
    out_path.write_text(json.dumps({"command": sys.argv, "trials": rows, "summary": summary},
                                   indent=1))
    print(f"wrote {out_path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
