"""Throughput of the full MI evaluation: fused numba kernels vs two vectorised numpy versions.

Full evaluation = transform + project + drop behind/outside + bilinear sample + soft-binned
joint histogram + KDE smoothing + entropy, on real KITTI scans (drive 0005, both colour
cameras; frames repeated to reach 10^6 / 10^7 points, every frame with its own image
buffer). The cost is built by the targetless method's own ``make_cost`` with the ``mi``
defaults at the finest level, and timed through ``HistogramCost.__call__``, the call the
method's searches make. Two numpy baselines, through the same points, timed in the same
run:

- "plain float numpy": the evaluation as written without the kernel in mind — float32
  images in grey-bin units, one (3, 3) @ (3, N) product per pair with K folded in, float32
  bilinear sampling, the soft vote as two ``np.bincount`` calls
  (:func:`camlidar.costs.reference.joint_histogram_float`), then the library's
  ``smooth_histogram`` and ``score``; the same statistic to the quantisation (checked here);
- "fixed-point numpy": the same cost with ``use_numba=False``, the kernel's uint16
  fixed-point arithmetic mirrored in numpy (integer bilinear weights, ``np.bincount``), the
  bit-exact reference the tests hold the kernel to (asserted here too).

Points are those the method hands the kernel: the scans' points within 15 deg of the
camera's view. BLAS is pinned to one thread, and numpy's temporaries come from the heap
(see ``_heap_temporaries``: otherwise the numpy versions' speed depends on what the process
imported first). Also: 13 distinct candidates per pass (a central-difference gradient: the
estimate and +-1 cm / +-0.1 deg along each axis) and whether memory grows with the number
of evaluations. The machine is shared:
each row carries the 1-minute load average before and after it. Wall time there is mostly
waiting for a core, so the CPU time of this process per call (``time.process_time``) is the
one-core reading — "M points per CPU-second" — and the one the targets are read against;
it still carries the other jobs' pull on the shared caches and memory. The histogram pass
alone (``HistogramCost.histograms``: transform, project, sample, vote) is timed too, to show
what the smoothing, the entropies and the call itself add.

The edge cost (the global stage's edge starts: image gradient at range discontinuities,
``EdgeCost`` built by ``make_cost("edge", ...)`` at the same level) is timed on the same pairs,
over the points it scores (those with an edge weight), for one and 13 candidates, against
its numpy version (``EdgeCost(use_numba=False)``, one pair and candidate at a time; the
same sums to rounding, checked here).

Quantisation: the kernel samples uint16 fixed-point images (2**-10 grey bin) with bilinear
weights rounded to 2**-8 pixel. At 10^5 points, along a sweep of each axis (+-5 cm,
+-0.5 deg, 21 steps) the benchmark sets the statistic of these histograms beside that of a
float32 image sampled in float32 (numpy, the same points and smoothing), and reports the
largest difference and how far the peak of each sweep moves (the float side is the plain
float numpy version's histogram).

    python benches/cost_throughput.py [--quick]
"""

from __future__ import annotations

import argparse
import ctypes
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

from _cpu import cpu_description
from _shared_data import DATA
from camlidar.costs.reference import joint_histogram_float
from camlidar.costs.scan_image_cost import (
    EdgeCost,
    HistogramCost,
    PreparedPairs,
    local_contrast,
    prepare_pairs,
)
from camlidar.costs.statistics import score, silverman_bandwidth, smooth_histogram
from camlidar.data.scan_image import ScanImageObservations
from camlidar.geometry import se3
from camlidar.io.kitti import read_kitti_raw
from camlidar.methods.targetless import default_config, make_cost

DRIVE = DATA / "kitti_raw_2011_09_26_drive_0005_deepak3994"
BASELINES = {
    "float_numpy": "plain float32 numpy: float images, K folded into one (3,3)@(3,N) product "
    "per pair, float bilinear sampling, soft vote by np.bincount "
    "(reference.joint_histogram_float), smooth_histogram + score; the same statistic to "
    "the quantisation",
    "fixed_numpy": "HistogramCost(use_numba=False): the kernel's uint16 fixed-point "
    "arithmetic mirrored in numpy (integer bilinear weights, np.bincount); bit-exact "
    "reference",
}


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


class _PlainFloat:
    """The full evaluation in plain float32 numpy, through the points of ``cost``.

    Images: the cost's grey images (local contrast, blur) in grey-bin units, float32,
    made once. A call: the candidates' per-pair transforms, the soft-binned histogram of
    every pair (:func:`joint_histogram_float`), the KDE smoothing (bandwidth fixed at the
    first call, as the cost does) and the statistic — (M,) scores of (M, 4, 4) candidates.
    """

    def __init__(self, cost: HistogramCost, pairs: PreparedPairs, cfg: dict, blur: float):
        ny = cost.bins
        self.imgs = []
        for g in pairs.grey:
            if float(cfg["contrast_px"]) > 0:
                g = local_contrast(g, float(cfg["contrast_px"]))
            if blur > 0:
                g = cv2.GaussianBlur(g, (0, 0), blur)
            self.imgs.append(np.ascontiguousarray(np.asarray(g, np.float32) * np.float32(ny - 1)))
        self.cost, self.pairs = cost, pairs
        self.bandwidth: tuple[float, float] | None = None

    def histograms(self, T_rig_lidar: np.ndarray) -> np.ndarray:
        c, ny = self.cost, self.cost.bins
        Tp = self.pairs.pair_transforms(T_rig_lidar)
        out = np.zeros((Tp.shape[0], ny, ny))
        for m in range(Tp.shape[0]):
            for k in range(self.pairs.n_pairs):
                a, b = c._starts[k], c._starts[k + 1]
                out[m] += joint_histogram_float(
                    c._P3[:, a:b], c._xbin[a:b], Tp[m, k], self.pairs.intr[k], self.imgs[k],
                    ny, ny, c.soft,
                )  # fmt: skip
        return out

    def __call__(self, T_rig_lidar: np.ndarray) -> np.ndarray:
        hist = self.histograms(T_rig_lidar)
        if self.bandwidth is None:
            self.bandwidth = silverman_bandwidth(hist[0])
        return score(smooth_histogram(hist, self.bandwidth), self.cost.statistic)


def _peak(ts: np.ndarray, s: np.ndarray) -> float:
    """Abscissa of the parabola through the best sample of ``s`` and its two neighbours."""
    i = min(max(int(np.argmax(s)), 1), s.size - 2)
    den = s[i - 1] - 2 * s[i] + s[i + 1]
    return float(ts[i] + (0.5 * (s[i - 1] - s[i + 1]) / den if den != 0 else 0.0) * (ts[1] - ts[0]))


def _quantisation(cost: HistogramCost, plain: _PlainFloat, T0: np.ndarray) -> list[dict]:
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
        s_flt = score(cost.smoothed(plain.histograms(T)), cost.statistic)
        shift = (_peak(ts, s_fix) - _peak(ts, s_flt)) * steps[ax]
        rows.append({
            "axis": "xyz"[ax] if ax < 3 else ("roll", "pitch", "yaw")[ax - 3],
            "max_abs_diff": float(np.max(np.abs(s_fix - s_flt))),
            "diff_over_range": float(np.max(np.abs(s_fix - s_flt)) / np.ptp(s_flt)),
            "peak_shift": float(shift * 1e3 if ax < 3 else np.degrees(shift)),
            "value": float(s_flt[10]),
        })
    return rows


def _heap_temporaries() -> str:
    """Serve numpy's temporaries from the heap (glibc), whatever ran in this process before.

    A numpy version's temporaries here are 0.1-1 MB. With glibc's thresholds at their
    start values (128 kB) each is a fresh ``mmap`` and its pages fault in again at every
    evaluation: in a bare process (numpy only) the plain float version at 10^5 points ran
    at about 31 M points per CPU-second with 1.8 million minor faults, against about 58
    with the thresholds where glibc's own adaptive rule takes them once large blocks have
    been freed (which importing this benchmark's libraries happens to do, so the state would
    otherwise depend on the imports). Fixed here at those values: mmap threshold 32 MiB,
    trim threshold 64 MiB. Only speed changes, no result.
    """
    if not sys.platform.startswith("linux"):
        return "default"
    try:
        libc = ctypes.CDLL("libc.so.6")
    except OSError:
        return "default"
    libc.mallopt(-3, 1 << 25)  # M_MMAP_THRESHOLD
    libc.mallopt(-1, 1 << 26)  # M_TRIM_THRESHOLD
    return "glibc mmap threshold 32 MiB, trim threshold 64 MiB"


def _load() -> float:
    return os.getloadavg()[0]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="10^5 and 10^6 points only")
    args = ap.parse_args()
    print("command: python benches/cost_throughput.py" + (" --quick" if args.quick else ""))
    print(
        f"machine: {platform.processor() or platform.machine()} ({cpu_description()}), "
        f"{os.cpu_count()} CPUs, python {sys.version.split()[0]}, numpy {np.__version__}, "
        f"numba {numba.__version__}"
    )
    if not DRIVE.is_dir():
        print(f"real data missing: {DRIVE}")
        return 1
    allocator = _heap_temporaries()
    print(f"allocator: {allocator}")
    load_start = _load()
    base = read_kitti_raw(DRIVE, {"cameras": "2,3", "frames": ":"})  # every frame of the drive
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
            fixed = HistogramCost(
                pairs,
                "mi",
                bins=int(cfg["bins"]),
                smoothing=bool(cfg["smoothing"]),
                soft=bool(cfg["soft_binning"]),
                blur_px=blur,
                use_numba=False,
                contrast_px=float(cfg["contrast_px"]),
            )
            plain = _PlainFloat(fused, pairs, cfg, blur)
            T1 = obs.nominal[None]
            T13 = _gradient_candidates(obs.nominal)
            npts = fused.n_points
            few = 1.0 if n < 10**7 else 0.1  # the numpy versions take 0.3-0.5 s a call at 10^7
            load0 = _load()
            t_f, c_f = _timed(lambda c=fused, T=T1: c(T), 1.0)
            t_x, c_x = _timed(lambda c=fixed, T=T1: c(T), few)
            t_p, c_p = _timed(lambda c=plain, T=T1: c(T), few)
            t_13, c_13 = _timed(lambda c=fused, T=T13: c(T), 1.0)
            _, c_h = _timed(lambda c=fused, T=T1: c.histograms(T), 1.0)
            edge = make_cost("edge", pairs, cfg, blur)
            assert isinstance(edge, EdgeCost) and edge.use_numba
            edge_np = EdgeCost(pairs, blur_px=edge.blur_px, use_numba=False)
            _, c_e = _timed(lambda c=edge, T=T1: c(T), 1.0)
            _, c_e13 = _timed(lambda c=edge, T=T13: c(T), 1.0)
            _, c_enp = _timed(lambda c=edge_np, T=T1: c(T), few)
            load1 = _load()
            d_edge = float(np.max(np.abs(edge(T13) - edge_np(T13))))
            assert d_edge < 1e-6, d_edge
            # The fixed-point mirror: same histograms bit for bit, same statistic to
            # rounding. The plain float version: the same statistic to the quantisation.
            Tc = T13 if n < 10**7 else T13[:2]
            s_fused = fused(Tc)
            assert np.array_equal(fused.histograms(Tc), fixed.histograms(Tc))
            assert np.max(np.abs(s_fused - fixed(Tc))) < 1e-9
            d_plain = float(np.max(np.abs(s_fused - plain(Tc))))
            assert d_plain < 1e-3 * float(np.min(np.abs(s_fused))), d_plain
            rows.append(
                {
                    "points": npts,
                    "pairs": pairs.n_pairs,
                    "frames": n_frames,
                    "load_before": load0,
                    "load_after": load1,
                    "fused_eval_s": t_f,
                    "float_numpy_eval_s": t_p,
                    "fixed_numpy_eval_s": t_x,
                    "fused_Mpts_s": npts / t_f / 1e6,
                    "float_numpy_Mpts_s": npts / t_p / 1e6,
                    "fixed_numpy_Mpts_s": npts / t_x / 1e6,
                    "speedup_vs_float_numpy": t_p / t_f,
                    "speedup_vs_fixed_numpy": t_x / t_f,
                    "13_candidates_eval_s": t_13,
                    "13_candidates_Mpt_cand_s": 13 * npts / t_13 / 1e6,
                    "cpu_fused_Mpts_s": npts / c_f / 1e6,
                    "cpu_float_numpy_Mpts_s": npts / c_p / 1e6,
                    "cpu_fixed_numpy_Mpts_s": npts / c_x / 1e6,
                    "cpu_speedup_vs_float_numpy": c_p / c_f,
                    "cpu_speedup_vs_fixed_numpy": c_x / c_f,
                    "cpu_13_candidates_Mpt_cand_s": 13 * npts / c_13 / 1e6,
                    "cpu_histogram_only_Mpts_s": npts / c_h / 1e6,
                    "edge_points": edge.n_points,
                    "cpu_edge_Mpts_s": edge.n_points / c_e / 1e6,
                    "cpu_edge_13_candidates_Mpt_cand_s": 13 * edge.n_points / c_e13 / 1e6,
                    "cpu_edge_numpy_Mpts_s": edge.n_points / c_enp / 1e6,
                    "edge_numpy_vs_fused_max_abs_diff": d_edge,
                    "mi_at_nominal": float(s_fused[0]),
                    "float_numpy_vs_fused_max_abs_diff": d_plain,
                }
            )
            print(f"  measured {npts:,} points (load {load0:.2f} -> {load1:.2f})", flush=True)
            if n == sizes[0]:
                quant = _quantisation(fused, plain, obs.nominal)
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
    print(
        "baselines, timed in the same run through the same points: float numpy = plain float32 "
        "numpy (what one writes\n  without the kernel; the same statistic to the "
        "quantisation); fixed numpy = the kernel's fixed-point\n  arithmetic mirrored in "
        "numpy (the bit-exact reference)"
    )
    print("wall clock:")
    print(
        f"{'points':>11} {'load':>11} {'fused eval':>11} {'float np eval':>14} "
        f"{'fixed np eval':>14} {'fused Mpt/s':>12} {'13-cand eval':>13} {'13-cand Mpt*c/s':>16}"
    )
    for r in rows:
        load = f"{r['load_before']:.2f}-{r['load_after']:.2f}"
        print(
            f"{r['points']:>11,} {load:>11} {r['fused_eval_s'] * 1e3:>9.2f}ms "
            f"{r['float_numpy_eval_s'] * 1e3:>12.1f}ms {r['fixed_numpy_eval_s'] * 1e3:>12.1f}ms "
            f"{r['fused_Mpts_s']:>12.1f} "
            f"{r['13_candidates_eval_s'] * 1e3:>11.2f}ms {r['13_candidates_Mpt_cand_s']:>16.1f}"
        )
    print("CPU time of this process, per CPU-second (the one-core reading):")
    print(
        f"{'points':>11} {'fused Mpt/s':>12} {'float np Mpt/s':>15} {'x float':>8} "
        f"{'fixed np Mpt/s':>15} {'x fixed':>8} {'13-cand Mpt*c/s':>16} "
        f"{'histogram only Mpt/s':>21} {'|mi float-fused|':>17}"
    )
    for r in rows:
        print(
            f"{r['points']:>11,} {r['cpu_fused_Mpts_s']:>12.1f} "
            f"{r['cpu_float_numpy_Mpts_s']:>15.1f} {r['cpu_speedup_vs_float_numpy']:>7.1f}x "
            f"{r['cpu_fixed_numpy_Mpts_s']:>15.1f} {r['cpu_speedup_vs_fixed_numpy']:>7.1f}x "
            f"{r['cpu_13_candidates_Mpt_cand_s']:>16.1f} "
            f"{r['cpu_histogram_only_Mpts_s']:>21.1f} "
            f"{r['float_numpy_vs_fused_max_abs_diff']:>17.2e}"
        )
    print("edge cost (points with an edge weight), per CPU-second:")
    print(
        f"{'points':>11} {'edge points':>12} {'fused Mpt/s':>12} {'13-cand Mpt*c/s':>16} "
        f"{'numpy Mpt/s':>12} {'x numpy':>8} {'|fused-numpy|':>14}"
    )
    for r in rows:
        print(
            f"{r['points']:>11,} {r['edge_points']:>12,} {r['cpu_edge_Mpts_s']:>12.1f} "
            f"{r['cpu_edge_13_candidates_Mpt_cand_s']:>16.1f} "
            f"{r['cpu_edge_numpy_Mpts_s']:>12.1f} "
            f"{r['cpu_edge_Mpts_s'] / r['cpu_edge_numpy_Mpts_s']:>7.1f}x "
            f"{r['edge_numpy_vs_fused_max_abs_diff']:>14.2e}"
        )
    print(
        f"quantisation ({rows[0]['points']:,} points, mi): the kernel's fixed-point histogram "
        "vs the plain float numpy one,\n  same smoothing; sweeps of +-5 cm / +-0.5 deg"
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
            {"cpu": cpu_description(), "baselines": BASELINES, "allocator": allocator,
             "rows": rows, "quantisation": quant, "rss_growth_kb": rss1 - rss0,
             "quick": args.quick},
            indent=1,
        )
    )
    print(f"wrote {out / 'cost_throughput.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
