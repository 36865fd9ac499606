"""The sweep's motion in simulation: how far a turn through each lidar sweep moves the
targetless optimum, and what deskewing with the known motion leaves.

Per seed and turn rate: the street scenario with the car moving at ``--speed`` and turning
at +-``--yaw-rate`` through every sweep (``simulate_spinning_lidar(speed=, yaw_rate=)``);
``mi`` searched locally from the truth (no global stage, so the number is where the
statistic's optimum next to the truth lies, not whether a search finds it), on the raw
sweeps and on the sweeps deskewed with the known motion
(``data.sweep_motion.deskew_to_forward``, anticlockwise as the simulator sweeps), and on
the same street without motion. Errors: the left perturbation in camera 0's frame.

    python benches/sweep_motion.py [--seeds 0,1,2] [--scans 10] [--noise]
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
from camlidar.data.sweep_motion import deskew_to_forward
from camlidar.geometry import se3
from camlidar.methods.registry import get_method, resolve_config
from camlidar.sim.spinning_lidar import simulate_spinning_lidar


def _offset(ds: Any, obs: Any) -> list[float]:
    """mi's local optimum from the truth, as [rho cm x3, phi deg x3]."""
    m = get_method("mi")
    cfg = resolve_config(m, {"global_search": False, "covariance": False})
    T_true = ds.truth.primary.T
    res = m.calibrate(dataclasses.replace(obs, nominal=T_true), cfg, None)
    xi = se3.se3_log(res.primary.T @ se3.inverse(T_true))
    return [float(v) for v in np.r_[xi[:3] * 100, np.degrees(xi[3:])]]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--scans", type=int, default=10)
    ap.add_argument("--speed", type=float, default=4.0, help="m/s (default 4)")
    ap.add_argument("--yaw-rate", type=float, default=0.19, help="rad/s (default 0.19)")
    ap.add_argument("--noise", action="store_true",
                    help="the scenario's default reflectivity and image noise (default: none)")
    ap.add_argument("--out", default="sweep_motion.json",
                    help="JSON file name in benches/out, or a path with its folder")
    args = ap.parse_args()
    out_path = output_path(args.out)
    noise = {} if args.noise else {"reflectivity_noise": 0.0, "image_noise": 0.0}
    print("command: python benches/sweep_motion.py " + " ".join(sys.argv[1:]))
    print(f"load average at start: {os.getloadavg()[0]:.1f}")
    print("seed, yaw rate, sweeps: optimum's offset from the truth (rho cm | phi deg)")
    rows = []
    with threadpool_limits(1):
        for seed in (int(s) for s in args.seeds.split(",")):
            for w in (0.0, args.yaw_rate, -args.yaw_rate):
                t0 = time.perf_counter()
                v = args.speed if w else 0.0
                ds = simulate_spinning_lidar(seed, scene="street", n_scans=args.scans,
                                             speed=v, yaw_rate=w, **noise)
                obs = ds.observations
                cases = [("raw", obs)]
                if w:
                    cases.append(("deskewed", dataclasses.replace(obs, frames=tuple(
                        dataclasses.replace(f, cloud=deskew_to_forward(f.cloud, v, w,
                                                                       clockwise=False))
                        for f in obs.frames))))
                for label, o in cases:
                    off = _offset(ds, o)
                    rows.append({"seed": seed, "yaw_rate": w, "speed": v, "sweeps": label,
                                 "offset_cm_deg": off})
                    print(f"  {seed} {w:+.2f} rad/s {label:9s} "
                          + " ".join(f"{x:+.2f}" for x in off[:3]) + " | "
                          + " ".join(f"{x:+.3f}" for x in off[3:]), flush=True)
                print(f"    ({time.perf_counter() - t0:.0f} s)", flush=True)
    out_path.write_text(json.dumps({"args": vars(args), "rows": rows}, indent=1))
    print(f"wrote {out_path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
