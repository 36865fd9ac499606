"""Basin of convergence of the differential method (seed 000 §4.2, issue 6 benchmark b).

For complex/simple scene x good/little texture, start the ``motion-differential`` method
from the true ``T_cam0_lrf`` rotated by an initial error of 2..30 deg about several random
axes (rotation only, plus a 2 cm translation offset) and count how often it converges.

Reference: the minimum that Levenberg–Marquardt alone from one start (``global_sigmas=[]``,
``multistart_deg=[]``) reaches from the true rotation with the same 2 cm offset, i.e. the
flow cost's minimum next to the truth.
A run *converged* when it ends at that minimum: rotation within ``ROT_TOL_DEG`` and
translation within ``TRANS_TOL_M`` of it. Runs that end elsewhere with a robust cost at or
below the reference's are counted apart (``lower``): the cost itself then prefers another
point, which no optimiser can fix. The basin is the largest angle up to which every start
converged.

Variants on the same data and starts (``--variants``): ``default`` (rotation-only global
stage on strongly smoothed images from the guess and from the guess rotated by 10 deg about
±x, ±y, ±z of the camera, then Levenberg–Marquardt coarse to fine at 3 and 1.5 px), ``single``
(the global stage from the guess alone, ``multistart_deg=[]``, the earlier default), ``lm``
(Levenberg–Marquardt alone, the seed's local method, ``global_sigmas=[]``,
``multistart_deg=[]``), ``keep3`` (the three best distinct minima of the global stage each
refined, the lowest objective kept, ``multistart_keep=3``), ``handeye`` (the guess's
rotation replaced by the closed-form hand-eye rotation of image and laser rotations,
``rotation_start=auto``) and ``fine321`` (fine scales ``sigmas=[3, 2, 1]``, the 1 px fit
started from the 3 px and from the 2 px result, the lower objective kept; ``--sigmas 3,2,1``
uses them for the reference too; ``--sigmas 3,1`` is the earlier default). The fiducial
motion is the dataset's given laser motion (truth + 0.05 deg / 2 mm noise per step). The
cost at the truth and at the reference is printed per scene (is the offset of the minimum
the cost's or the data's?).
The seed's table: complex/good 10 deg, complex/little 7 deg, simple/good 5 deg,
simple/little none.

    python benches/motion_differential.py [--quick] [--rate-hz 3] [--variants default,single,lm]
        [--scenes complex/little,...] [--angles 10,15] [--trials N] [--sigmas 3,2,1]
        [--scene-seed 12]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from camlidar.costs.flow_laser_plane import ImageDerivatives, camera_twist
from camlidar.data.extrinsic import Extrinsic
from camlidar.data.result import CalibrationResult
from camlidar.errors import CalibrationError
from camlidar.eval.errors import compare_results
from camlidar.geometry import se3
from camlidar.methods.motion_differential import build_problem, flow_score
from camlidar.methods.registry import get_method, resolve_config
from camlidar.sim.motion_lrf import simulate_motion_lrf

SCENES = [("complex", "good"), ("complex", "little"), ("simple", "good"), ("simple", "little")]
VARIANTS: dict[str, tuple[str, dict[str, Any]]] = {
    "default": ("default", {}),
    "single": ("single start", {"multistart_deg": []}),
    "lm": ("LM only", {"global_sigmas": [], "multistart_deg": []}),
    "keep3": ("keep 3", {"multistart_keep": 3}),
    "handeye": ("hand-eye rot.", {"rotation_start": "auto"}),
    "fine321": ("fine [3, 2, 1]", {"sigmas": [3.0, 2.0, 1.0]}),
}
ROT_TOL_DEG = 0.25
TRANS_TOL_M = 0.025


def _start(T: np.ndarray, angle_deg: float, rng: np.random.Generator) -> CalibrationResult:
    ax = rng.normal(size=3)
    ax /= np.linalg.norm(ax)
    dt = rng.normal(size=3)
    dt *= 0.02 / np.linalg.norm(dt)
    T0 = se3.make_transform(se3.so3_exp(np.radians(angle_deg) * ax) @ T[:3, :3], T[:3, 3] + dt)
    return CalibrationResult("init", (Extrinsic(T0, "cam0", "lrf"),))


def _basin(sel: list[dict[str, Any]]) -> float:
    basin = 0.0
    for r in sel:
        if r["converged"] < r["trials"] or r["trials"] == 0:
            break
        basin = r["angle_deg"]
    return basin


def _positions(camera: Any, T: np.ndarray, xi: np.ndarray,
               P_lrf: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixels (N, 2) of laser points in the pair's first and second image."""
    P0 = se3.transform_points(T, P_lrf)
    P1 = se3.transform_points(se3.se3_exp(-camera_twist(T, xi)), P0)
    return camera.project(P0), camera.project(P1)


def _crlb(cx: str, tex: str, steps: int, rate_hz: float, sigma: float,
          image_noise: float = 0.01) -> dict[str, float]:
    """Cramér–Rao bound of ``T_cam0_lrf`` from the brightness residual at the laser points.

    Residual ``S1(uv1) - S0(uv0)`` of every pair (smoothing ``sigma`` px) at the truth with
    the true laser motions; its Jacobian from noise-free renderings of the same sequence,
    its covariance from white image noise ``image_noise`` (plus 8-bit quantisation) smoothed
    by the same Gaussian (correlated between points of one image, independent between
    images). Returns the worst-direction 1-sigma bounds without and with the method's 5 cm
    translation prior (degrees, mm).
    """
    ds = simulate_motion_lrf(seed=11, motion="general", steps=steps, rate_hz=rate_hz,
                             complexity=cx, texture=tex, image_noise=0.0,
                             motion_noise_deg=0.0, motion_noise_m=0.0)
    X = ds.truth.primary.T
    m = get_method("motion-differential")
    problem = build_problem(ds.observations, resolve_config(m, {"motion": "given"}))
    cam = problem.camera
    sig_n2 = image_noise ** 2 + (1.0 / 255.0) ** 2 / 12.0
    J_rows, samples = [], []  # samples: (image, u, v, sign, row)
    for k, p in enumerate(problem.pairs(sigma)):
        assert p.xi_lrf is not None and isinstance(p.derivatives, ImageDerivatives)
        uv0, uv1 = _positions(cam, X, p.xi_lrf, p.P_lrf)
        idx = np.flatnonzero(p.derivatives.brightness_change(uv0, uv1)[1])
        der, xi, P = p.derivatives, p.xi_lrf, p.P_lrf[idx]

        def e(d: np.ndarray, der: Any = der, xi: np.ndarray = xi,
              P: np.ndarray = P) -> np.ndarray:
            a, b = _positions(cam, se3.se3_exp(d) @ X, xi, P)
            return np.asarray(der.brightness_change(a, b)[0][:, 2])

        h = 1e-6
        J_rows.append(np.stack([(e(h * np.eye(6)[q]) - e(-h * np.eye(6)[q])) / (2 * h)
                                for q in range(6)], axis=1))
        row0 = sum(j.shape[0] for j in J_rows[:-1])
        # Pair k compares image k + 1 (sign +) with image k (sign -); gaps are 1 here.
        samples += [(k + 1, *uv1[i], 1.0, row0 + n) for n, i in enumerate(idx)]
        samples += [(k, *uv0[i], -1.0, row0 + n) for n, i in enumerate(idx)]
    J = np.vstack(J_rows)
    S = np.array(samples)
    same = S[:, 0][:, None] == S[:, 0][None, :]
    d2 = np.sum((S[:, None, 1:3] - S[None, :, 1:3]) ** 2, axis=2)
    # Autocovariance of white noise smoothed by a Gaussian of std sigma.
    K = np.where(same, sig_n2 * np.exp(-d2 / (4 * sigma**2)) / (4 * np.pi * sigma**2), 0.0)
    A = np.zeros((J.shape[0], S.shape[0]))
    A[S[:, 4].astype(int), np.arange(S.shape[0])] = S[:, 3]
    H = J.T @ np.linalg.solve(A @ K @ A.T, J)
    out: dict[str, float] = {"n_residuals": float(J.shape[0])}
    for name, Hp in (("", H), ("_prior", H + np.diag([1 / 0.05**2] * 3 + [0.0] * 3))):
        cov = np.linalg.inv(Hp)
        out["rotation_deg" + name] = float(np.degrees(np.sqrt(np.linalg.eigvalsh(cov[3:, 3:])[-1])))
        out["translation_mm" + name] = float(1000 * np.sqrt(np.linalg.eigvalsh(cov[:3, :3])[-1]))
    return out


def _print_crlb(scenes: list[tuple[str, ...]], steps: int, rate_hz: float) -> int:
    print("Cramer-Rao bound, worst direction, 1 sigma (image noise 0.01): rotation deg / "
          "translation mm, data alone | with the 5 cm translation prior")
    res = {}
    for cx, tex in scenes:
        for sigma in (1.0, 3.0):
            b = _crlb(cx, tex, steps, rate_hz, sigma)
            res[f"{cx}/{tex}/{sigma:g}px"] = b
            print(f"  {cx + '/' + tex:15s} {sigma:g} px, {b['n_residuals']:.0f} residuals: "
                  f"{b['rotation_deg']:.3f} deg / {b['translation_mm']:.1f} mm | "
                  f"{b['rotation_deg_prior']:.3f} deg / {b['translation_mm_prior']:.1f} mm",
                  flush=True)
    out = Path(__file__).resolve().parent / "out"
    out.mkdir(exist_ok=True)
    (out / "motion_differential_crlb.json").write_text(json.dumps(res, indent=1))
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--rate-hz", type=float, default=3.0,
                    help="frame rate of the simulated sequence (default 3: large motions)")
    ap.add_argument("--variants", default="default,single,lm",
                    help=f"comma-separated subset of {','.join(VARIANTS)}")
    ap.add_argument("--scenes", default=",".join(f"{c}/{t}" for c, t in SCENES),
                    help="comma-separated subset of complex|simple/good|little")
    ap.add_argument("--angles", default=None,
                    help="comma-separated initial rotation errors, degrees")
    ap.add_argument("--trials", type=int, default=None, help="start directions per angle")
    ap.add_argument("--sigmas", default=None,
                    help="comma-separated fine smoothing scales (px) for the reference and "
                         "every variant, e.g. 3,2,1 (default: the method's)")
    ap.add_argument("--scene-seed", type=int, default=11,
                    help="seed of the simulated room and motion (default 11, docs/motion.md's)")
    ap.add_argument("--crlb", action="store_true",
                    help="only the Cramér–Rao bound per scene at 1 and 3 px smoothing")
    args = ap.parse_args()
    threadpool_limits(1)
    angles = [2.0, 5.0, 10.0, 15.0, 20.0] if args.quick else [2.0, 5.0, 10.0, 15.0, 20.0, 30.0]
    if args.angles:
        angles = [float(a) for a in args.angles.split(",")]
    trials = args.trials or (2 if args.quick else 3)
    steps = 9 if args.quick else 13
    unknown = [v for v in args.variants.split(",") if v not in VARIANTS]
    scenes = [tuple(s.split("/")) for s in args.scenes.split(",")]
    if unknown or any(s not in SCENES for s in scenes):
        ap.error(f"unknown variant(s) {unknown} or scene(s) in {args.scenes}")
    variants = {VARIANTS[v][0]: VARIANTS[v][1] for v in args.variants.split(",")}
    print("command: python " + " ".join(sys.argv))
    print(f"machine: {platform.machine()} {platform.processor() or ''} cpus={os.cpu_count()} "
          f"python {sys.version.split()[0]} load {os.getloadavg()[0]:.1f}")
    print(f"data: motion-lrf general motion, {steps} frames at {args.rate_hz:g} Hz, given laser "
          f"motions; {trials} start direction(s) per angle; converged = within {ROT_TOL_DEG} deg "
          f"and {TRANS_TOL_M * 1000:.0f} mm of the minimum reached from the true rotation")
    if args.crlb:
        return _print_crlb(scenes, steps, args.rate_hz)
    m = get_method("motion-differential")
    rows: list[dict[str, Any]] = []
    refs: dict[str, Any] = {}
    t_start = time.perf_counter()
    for cx, tex in scenes:
        scene = f"{cx}/{tex}"
        ds = simulate_motion_lrf(seed=args.scene_seed, motion="general", steps=steps,
                                 rate_hz=args.rate_hz,
                                 complexity=cx, texture=tex)
        X = ds.truth.primary.T
        base = resolve_config(m, {"motion": "given", **(
            {"sigmas": [float(v) for v in args.sigmas.split(",")]} if args.sigmas else {})})
        T_ref: np.ndarray | None = None
        s_ref = -np.inf
        try:
            ref = m.calibrate(ds.observations, {**base, **VARIANTS["lm"][1]},
                              _start(X, 0.0, np.random.default_rng(1)))
        except CalibrationError as exc:
            # No reference, so no start can converge; the starts still run, to show whether
            # they refuse too or where they end.
            print(f"  {scene:14s} from the true rotation: {type(exc).__name__}: {exc}",
                  flush=True)
            refs[scene] = {"failure": f"{type(exc).__name__}: {exc}"}
        else:
            T_ref = ref.primary.T
            e_ref = compare_results(ref, ds.truth)[0]
            score = flow_score(build_problem(ds.observations, base), base)
            s_ref, s_truth = float(ref.diagnostics["score"]), score(X)
            refs[scene] = {"rotation_deg": e_ref.rotation_deg,
                           "translation_m": e_ref.translation_m,
                           "score": s_ref, "score_at_truth": s_truth}
            print(f"  {scene:14s} minimum from the true rotation: {e_ref.rotation_deg:.2f} deg, "
                  f"{e_ref.translation_m * 1000:.0f} mm off truth; robust cost there "
                  f"{s_ref:.4f}, at the truth {s_truth:.4f}", flush=True)
        for vname, vcfg in variants.items():
            cfg = {**base, **vcfg}
            for a in angles:
                # Seeded per angle, so a run of a subset of angles sees the same starts.
                rng = np.random.default_rng([5, round(10 * a)])
                ok = lower = 0
                errs, times, fails = [], [], []
                for _ in range(trials):
                    init = _start(X, a, rng)
                    t0 = time.perf_counter()
                    try:
                        r = m.calibrate(ds.observations, cfg, init)
                    except CalibrationError as exc:
                        fails.append(type(exc).__name__)
                        times.append(time.perf_counter() - t0)
                        continue
                    times.append(time.perf_counter() - t0)
                    e = compare_results(r, ds.truth)[0]
                    T = r.primary.T
                    d_rot: float | None = None
                    d_t: float | None = None
                    if T_ref is not None:
                        d_rot = float(np.degrees(se3.rotation_angle(T[:3, :3] @ T_ref[:3, :3].T)))
                        d_t = float(np.linalg.norm(T[:3, 3] - T_ref[:3, 3]))
                    same = d_rot is not None and d_t is not None \
                        and d_rot < ROT_TOL_DEG and d_t < TRANS_TOL_M
                    ok += int(same)
                    s = float(r.diagnostics["score"])
                    lower += int(not same and s <= s_ref)
                    errs.append({"rotation_deg": e.rotation_deg, "translation_m": e.translation_m,
                                 "from_reference_deg": d_rot, "from_reference_m": d_t,
                                 "score": s, "same": same})
                rows.append({"scene": scene, "variant": vname, "angle_deg": a, "trials": trials,
                             "converged": ok, "lower": lower, "errors": errs,
                             "failures": fails, "time_s": float(np.mean(times))})
                print(f"  {scene:14s} {vname:13s} {a:5.1f} deg: {ok}/{trials} "
                      + " ".join(f"({x['rotation_deg']:.2f} deg, "
                                 f"{x['translation_m'] * 1000:.0f} mm"
                                 + ("" if x["same"] else ", no reference" if T_ref is None
                                    else f", {'lower' if x['score'] <= s_ref else 'higher'} cost")
                                 + ")" for x in errs)
                      + (f" failed: {fails}" if fails else "") + f"  {np.mean(times):.1f} s",
                      flush=True)
    print()
    head = "scene          variant       " + " ".join(f"{a:>5.0f}" for a in angles) + "  basin"
    print(head)
    print("-" * len(head))
    summary = []
    for cx, tex in scenes:
        for vname in variants:
            sel = [r for r in rows if r["scene"] == f"{cx}/{tex}" and r["variant"] == vname]
            basin = _basin(sel)
            summary.append({"scene": f"{cx}/{tex}", "variant": vname, "basin_deg": basin})
            cells = " ".join(f"{r['converged']}/{r['trials']}".rjust(5) for r in sel)
            print(f"{cx + '/' + tex:14s} {vname:13s} {cells}  "
                  + (f"{basin:.0f} deg" if basin else "none"))
    print(f"total {time.perf_counter() - t_start:.0f} s")
    out = Path(__file__).resolve().parent / "out"
    out.mkdir(exist_ok=True)
    subset = len(scenes) < len(SCENES) or bool(args.angles) or args.trials is not None
    path = out / (f"motion_differential_{args.rate_hz:g}hz" + ("_quick" if args.quick else "")
                  + ("_subset" if subset else "")
                  + (f"_sigmas{args.sigmas.replace(',', '-')}" if args.sigmas else "")
                  + (f"_seed{args.scene_seed}" if args.scene_seed != 11 else "") + ".json")
    path.write_text(json.dumps({"quick": args.quick, "rate_hz": args.rate_hz,
                                "sigmas": args.sigmas, "scene_seed": args.scene_seed,
                                "angles_deg": angles, "trials": trials,
                                "variants": variants,
                                "tolerance": {"rotation_deg": ROT_TOL_DEG,
                                              "translation_m": TRANS_TOL_M},
                                "references": refs, "rows": rows, "summary": summary},
                               indent=1))
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
