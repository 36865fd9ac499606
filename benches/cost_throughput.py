"""Throughput of the full MI evaluation: fused numba kernels vs plain vectorised numpy.

Full evaluation = transform + project + drop behind/outside + bilinear sample + soft-binned
joint histogram + KDE smoothing + entropy (images as uint16 fixed point in grey-bin units,
for the kernel and the numpy version alike), on real KITTI scans (drive 0005, both colour
cameras; frames repeated to reach 10^6 / 10^7 points, every frame with its own image
buffer). The cost is built by the targetless method's own ``make_cost`` with the ``mi``
defaults at the finest level, and timed through ``HistogramCost.__call__``, the call the
method's searches make; the plain numpy version is the same cost with ``use_numba=False``,
measured in the same run. Points are those the method hands the kernel: the scans' points
within 15 deg of the camera's view. BLAS is pinned to one thread. Also: 13 distinct
candidates per pass (a central-difference gradient: the estimate and +-1 cm / +-0.1 deg along
each axis) and whether memory grows with the number of evaluations. The machine is shared:
each row carries the 1-minute load average before and after it. Wall time there is mostly
waiting for a core, so the CPU time of this process per call (``time.process_time``) is the
one-core reading — "M points per CPU-second" — and the one the targets are read against;
it still carries the other jobs' pull on the shared caches and memory. The histogram pass
alone (``HistogramCost.histograms``: transform, project, sample, vote) is timed too, to show
what the smoothing, the entropies and the call itself add.

Quantisation: the kernel samples uint16 fixed-point images (2**-10 grey bin) with bilinear
weights rounded to 2**-8 pixel. At 10^5 points, along a sweep of each axis (+-5 cm,
+-0.5 deg, 21 steps) the benchmark sets the statistic of these histograms beside that of a
float32 image sampled in float32 (numpy, the same points and smoothing), and reports the
largest difference and how far the peak of each sweep moves.

    python benches/cost_throughput.py [--quick]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import sys
import time
from pathlib import Path

import cv2
import numba
import numpy as np
from threadpoolctl import threadpool_limits

from _shared_data import DATA
from camlidar.costs.reference import sample_points
from camlidar.costs.scan_image_cost import (
    HistogramCost,
    PreparedPairs,
    local_contrast,
    prepare_pairs,
)
from camlidar.costs.statistics import score
from camlidar.data.scan_image import ScanImageObservations
from camlidar.geometry import se3
from camlidar.io.kitti import read_kitti_raw
from camlidar.methods.targetless import default_config, make_cost

DRIVE = DATA / "kitti_raw_2011_09_26_drive_0005_deepak3994"


def _timed(fn, min_time: float) -> tuple[float, float]:  # type: ignore[no-untyped-def]
    """(wall seconds, CPU seconds of this process) per call, after a warm-up call.

    On a shared machine the wall time includes waiting for a core; the CPU time is what
    the call itself costs (the ratio of two CPU times measured together is the fairer one).
    """
    fn()  # warm-up (compilation, caches)
    n, t0, c0 = 0, time.perf_counter(), time.process_time()
    while True:
        fn()
        n += 1
        dt = time.perf_counter() - t0
        if dt >= min_time and n >= 2:
            return dt / n, (time.process_time() - c0) / n


def _obs_with_points(
    base: ScanImageObservations, n_points: int
) -> tuple[ScanImageObservations, int]:
    frames = list(base.frames)
    per = prepare_pairs(base, base.nominal).P.shape[0] / len(frames)
    reps = max(1, int(np.ceil(n_points / (per * len(frames)))))
    frames = (frames * reps)[: max(1, int(np.ceil(n_points / per)))]
    obs = ScanImageObservations(
        base.cameras,
        base.T_cam_rig,
        tuple(frames),
        base.lidar_frame,
        base.nominal,
        base.nominal_source,
    )
    return obs, len(frames)


def _gradient_candidates(T: np.ndarray) -> np.ndarray:
    """(13, 4, 4): ``T`` and the +-1 cm / +-0.1 deg left perturbations along each axis."""
    steps = np.r_[np.full(3, 0.01), np.full(3, np.radians(0.1))]
    out = [T]
    for i in range(6):
        for sign in (1.0, -1.0):
            xi = np.zeros(6)
            xi[i] = sign * steps[i]
            out.append(se3.se3_exp(xi) @ T)
    return np.stack(out)


def _float_histograms(
    cost: HistogramCost, pairs: PreparedPairs, cfg: dict, blur: float, T: np.ndarray
) -> np.ndarray:
    """(M, bins, bins) soft histograms of ``cost``'s points from float32 images, in float32.

    The cost's grey images (local contrast, blur) in grey-bin units plus one, bilinear in
    float32, the soft vote split at the float32 fraction: the statistic without the fixed
    point, for comparison.
    """
    ny = cost.bins
    imgs = []
    for g in pairs.grey:
        if float(cfg["contrast_px"]) > 0:
            g = local_contrast(g, float(cfg["contrast_px"]))
        if blur > 0:
            g = cv2.GaussianBlur(g, (0, 0), blur)
        imgs.append(np.asarray(g, dtype=np.float32) * np.float32(ny - 1) + np.float32(1.0))
    Tp = pairs.pair_transforms(T)
    P, xbin, starts = cost._P3.T, cost._xbin, cost._starts
    out = np.zeros((Tp.shape[0], ny, ny))
    top = np.nextafter(np.float32(ny), np.float32(0.0))
    for m in range(Tp.shape[0]):
        for k in range(pairs.n_pairs):
            a, b = starts[k], starts[k + 1]
            ok, _, _, g = sample_points(P[a:b], Tp[m, k], pairs.intr[k], imgs[k])
            g = np.clip(g, np.float32(1.0), top)
            j = g.astype(np.int64)
            f = (g - j.astype(np.float32)).astype(np.float64)
            row = xbin[a:b][ok].astype(np.int64) * ny
            h = np.bincount(row + j - 1, weights=1.0 - f, minlength=ny * ny)
            h += np.bincount(row + j, weights=f, minlength=ny * ny)
            out[m] += h.reshape(ny, ny)
    return out


def _peak(ts: np.ndarray, s: np.ndarray) -> float:
    """Abscissa of the parabola through the best sample of ``s`` and its two neighbours."""
    i = min(max(int(np.argmax(s)), 1), s.size - 2)
    den = s[i - 1] - 2 * s[i] + s[i + 1]
    return float(ts[i] + (0.5 * (s[i - 1] - s[i + 1]) / den if den != 0 else 0.0) * (ts[1] - ts[0]))


def _quantisation(cost: HistogramCost, pairs: PreparedPairs, cfg: dict, blur: float,
                  T0: np.ndarray) -> list[dict]:
    """Per axis: max |statistic difference|, its share of the sweep's range, peak shift."""
    steps = np.r_[np.full(3, 0.05), np.full(3, np.radians(0.5))]
    ts = np.linspace(-1.0, 1.0, 21)
    rows = []
    for ax in range(6):
        Ts = []
        for t in ts:
            xi = np.zeros(6)
            xi[ax] = t * steps[ax]
            Ts.append(se3.se3_exp(xi) @ T0)
        T = np.stack(Ts)
        s_fix = score(cost.smoothed(cost.histograms(T)), cost.statistic)
        s_flt = score(cost.smoothed(_float_histograms(cost, pairs, cfg, blur, T)), cost.statistic)
        shift = (_peak(ts, s_fix) - _peak(ts, s_flt)) * steps[ax]
        rows.append({
            "axis": "xyz"[ax] if ax < 3 else ("roll", "pitch", "yaw")[ax - 3],
            "max_abs_diff": float(np.max(np.abs(s_fix - s_flt))),
            "diff_over_range": float(np.max(np.abs(s_fix - s_flt)) / np.ptp(s_flt)),
            "peak_shift": float(shift * 1e3 if ax < 3 else np.degrees(shift)),
            "value": float(s_flt[10]),
        })
    return rows


def _load() -> float:
    return os.getloadavg()[0]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="10^5 and 10^6 points only")
    args = ap.parse_args()
    print("command: python benches/cost_throughput.py" + (" --quick" if args.quick else ""))
    print(
        f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
        f"python {sys.version.split()[0]}, numpy {np.__version__}, numba {numba.__version__}"
    )
    if not DRIVE.is_dir():
        print(f"real data missing: {DRIVE}")
        return 1
    load_start = _load()
    base = read_kitti_raw(DRIVE, {"cameras": "2,3"})
    cfg = default_config("mi")
    blur = float(cfg["blur_levels_px"][-1])
    sizes = [10**5, 10**6] if args.quick else [10**5, 10**6, 10**7]
    rows = []
    with threadpool_limits(1):
        for n in sizes:
            obs, n_frames = _obs_with_points(base, n)
            pairs = prepare_pairs(obs, obs.nominal, fov_margin_deg=float(cfg["fov_margin_deg"]))
            fused = make_cost("mi", pairs, cfg, blur)
            assert isinstance(fused, HistogramCost) and fused.use_numba
            plain = HistogramCost(
                pairs,
                "mi",
                bins=int(cfg["bins"]),
                smoothing=bool(cfg["smoothing"]),
                soft=bool(cfg["soft_binning"]),
                blur_px=blur,
                use_numba=False,
                contrast_px=float(cfg["contrast_px"]),
            )
            T1 = obs.nominal[None]
            T13 = _gradient_candidates(obs.nominal)
            npts = fused.n_points
            load0 = _load()
            t_f, c_f = _timed(lambda c=fused, T=T1: c(T), 1.0)
            t_p, c_p = _timed(lambda c=plain, T=T1: c(T), 1.0 if n < 10**7 else 0.1)
            t_13, c_13 = _timed(lambda c=fused, T=T13: c(T), 1.0)
            _, c_h = _timed(lambda c=fused, T=T1: c.histograms(T), 1.0)
            load1 = _load()
            # Same histograms bit for bit, same statistic to rounding.
            Tc = T13 if n < 10**7 else T13[:2]
            assert np.array_equal(fused.histograms(Tc), plain.histograms(Tc))
            assert np.max(np.abs(fused(Tc) - plain(Tc))) < 1e-9
            rows.append(
                {
                    "points": npts,
                    "pairs": pairs.n_pairs,
                    "frames": n_frames,
                    "load_before": load0,
                    "load_after": load1,
                    "fused_eval_s": t_f,
                    "numpy_eval_s": t_p,
                    "fused_Mpts_s": npts / t_f / 1e6,
                    "numpy_Mpts_s": npts / t_p / 1e6,
                    "speedup": t_p / t_f,
                    "13_candidates_eval_s": t_13,
                    "13_candidates_Mpt_cand_s": 13 * npts / t_13 / 1e6,
                    "cpu_fused_Mpts_s": npts / c_f / 1e6,
                    "cpu_numpy_Mpts_s": npts / c_p / 1e6,
                    "cpu_speedup": c_p / c_f,
                    "cpu_13_candidates_Mpt_cand_s": 13 * npts / c_13 / 1e6,
                    "cpu_histogram_only_Mpts_s": npts / c_h / 1e6,
                }
            )
            print(f"  measured {npts:,} points (load {load0:.2f} -> {load1:.2f})", flush=True)
            if n == sizes[0]:
                quant = _quantisation(fused, pairs, cfg, blur, obs.nominal)
        # Memory: RSS after many evaluations vs after a few.
        obs, _ = _obs_with_points(base, 10**6)
        cost = make_cost("mi", prepare_pairs(obs, obs.nominal), cfg, blur)
        T13 = _gradient_candidates(obs.nominal)
        for _ in range(5):
            cost(T13)
        rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        for _ in range(200):
            cost(T13)
        rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    hdr = (
        f"{'points':>11} {'load':>11} {'fused eval':>11} {'numpy eval':>11} {'fused Mpt/s':>12} "
        f"{'numpy Mpt/s':>12} {'speedup':>8} {'13-cand eval':>13} {'13-cand Mpt*c/s':>16}"
    )
    print("wall clock:")
    print(hdr)
    for r in rows:
        load = f"{r['load_before']:.2f}-{r['load_after']:.2f}"
        print(
            f"{r['points']:>11,} {load:>11} {r['fused_eval_s'] * 1e3:>9.2f}ms "
            f"{r['numpy_eval_s'] * 1e3:>9.1f}ms "
            f"{r['fused_Mpts_s']:>12.1f} {r['numpy_Mpts_s']:>12.1f} {r['speedup']:>7.1f}x "
            f"{r['13_candidates_eval_s'] * 1e3:>11.2f}ms {r['13_candidates_Mpt_cand_s']:>16.1f}"
        )
    print("CPU time of this process, per CPU-second (the one-core reading):")
    print(
        f"{'points':>11} {'fused Mpt/s':>12} {'numpy Mpt/s':>12} {'speedup':>8} "
        f"{'13-cand Mpt*c/s':>16} {'histogram only Mpt/s':>21}"
    )
    for r in rows:
        print(
            f"{r['points']:>11,} {r['cpu_fused_Mpts_s']:>12.1f} {r['cpu_numpy_Mpts_s']:>12.1f} "
            f"{r['cpu_speedup']:>7.1f}x {r['cpu_13_candidates_Mpt_cand_s']:>16.1f} "
            f"{r['cpu_histogram_only_Mpts_s']:>21.1f}"
        )
    print(
        f"quantisation ({rows[0]['points']:,} points, mi): fixed-point image vs float32 image, "
        "sweeps of +-5 cm / +-0.5 deg"
    )
    print(f"{'axis':>6} {'mi':>10} {'max |diff|':>11} {'of range':>9} {'peak shift':>16}")
    for q in quant:
        unit = "mm" if q["axis"] in "xyz" else "deg"
        print(
            f"{q['axis']:>6} {q['value']:>10.6f} {q['max_abs_diff']:>11.2e} "
            f"{q['diff_over_range']:>9.2e} {q['peak_shift']:>12.5f} {unit}"
        )
    print(f"1-minute load average: {load_start:.2f} at the start, {_load():.2f} at the end")
    print(f"max RSS growth over 200 more 13-candidate evaluations: {(rss1 - rss0) / 1024:.1f} MB")
    out = Path(__file__).resolve().parent / "out"
    out.mkdir(exist_ok=True)
    (out / "cost_throughput.json").write_text(
        json.dumps(
            {"rows": rows, "quantisation": quant, "rss_growth_kb": rss1 - rss0,
             "quick": args.quick},
            indent=1,
        )
    )
    print(f"wrote {out / 'cost_throughput.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
