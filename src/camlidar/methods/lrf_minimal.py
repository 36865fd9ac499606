"""Minimal solutions from three plane–line correspondences: Vasconcelos (RANSAC) and Zhou.

A correspondence is a board plane ``n · P = d`` (camera frame) and the line ``c + s u`` its
returns form in the scan (LRF frame). It gives ``n · R [u; 0] = 0`` (rotation only) and
``n · (R [c; 0] + t) = d`` (t linear once R is known). Three correspondences fix R, t up to a
finite set of solutions (up to eight) — the inherent ambiguity the V-target removes.

Each method uses its paper's own solver:

* ``vasconcelos`` (Vasconcelos, Barreto & Nunes, TPAMI 2012): the P3P reduction
  (:mod:`camlidar.optim.plane_line_p3p`): the three planes meet in a point, the scan lines'
  pairwise vertices form a triangle of known sides, each vertex lies on the intersection line
  of its two planes through that point; OpenCV's P3P on the four sign patterns of the lines,
  then t linear. Hypotheses from random triples of correspondences (RANSAC), each scored by
  how many correspondences it explains (point-to-plane RMS below ``inlier_sigmas`` times the
  range noise) and then by cost; the winner is refined by the joint LM on every snapshot.
* ``zhou`` (Zhou, IEEE Sensors J. 2014): the algebraic route
  (:mod:`camlidar.optim.plane_line_zhou`): the three rotation constraints are linear in the
  first two columns of R; their null space and the orthonormality conditions leave two conics,
  intersected through a quartic; t linear. The triple with the best-conditioned normals
  (largest |det[n1 n2 n3]|), all its solutions scored on every correspondence, the best
  refined by the joint LM.

Both solvers return the same solution set on every non-degenerate triple (tests); a numerical
1-D root search (:mod:`camlidar.optim.plane_line_arc`) is kept as an independent cross-check.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from camlidar.data.lrf_target import LrfTargetObservations
from camlidar.data.result import CalibrationResult
from camlidar.errors import DegenerateConfigurationError, InsufficientDataError
from camlidar.methods.lrf_features import (
    SNAPSHOT_DEFAULTS,
    SNAPSHOT_RANGES,
    PreparedSnapshot,
    make_result,
    prepare_snapshots,
    refine_prepared,
)
from camlidar.methods.registry import Method, register
from camlidar.optim.plane_line_common import PlaneLine
from camlidar.optim.plane_line_p3p import solve_plane_lines_p3p
from camlidar.optim.plane_line_zhou import solve_plane_lines_zhou
from camlidar.targets.board_pose import board_planes_camera

__all__ = [
    "Correspondence",
    "correspondences",
    "vasconcelos_calibrate",
    "zhou_calibrate",
]

Array = NDArray[np.float64]
Correspondence = PlaneLine  # n (3,), d, c (2,), u (2,), points (K, 2)


def correspondences(target: Any, prepared: Sequence[PreparedSnapshot]) -> list[Correspondence]:
    """Plane–line correspondences of every board of every snapshot."""
    out = []
    for p in prepared:
        planes = board_planes_camera(target, p.pose.T_cam_target)
        for (n, d), P in zip(planes, p.points, strict=True):
            c = P.mean(axis=0)
            _, _, Vt = np.linalg.svd(P - c, full_matrices=False)
            out.append((n, d, c, Vt[0], P))
    return out


def _corr_rms(T: Array, c: Correspondence) -> float:
    n, d, _, _, P = c
    Pc = P @ T[:3, :2].T + T[:3, 3]
    return float(np.sqrt(np.mean((Pc @ n - d) ** 2)))


def _score(T: Array, corr: Sequence[Correspondence], thr: float) -> tuple[int, float]:
    rms = np.array([_corr_rms(T, c) for c in corr])
    return int(np.sum(rms < thr)), float(np.sum(np.minimum(rms, thr) ** 2))


DEFAULTS: dict[str, Any] = {
    **SNAPSHOT_DEFAULTS,
    "ransac_iterations": 30,
    "inlier_sigmas": 3.0,
    "seed": 0,
}
RANGES: dict[str, str] = {
    **SNAPSHOT_RANGES,
    "ransac_iterations": "[1, inf)",
    "inlier_sigmas": "(0, inf)",
    "seed": "[0, inf)",
}


def _finish(
    name: str,
    obs: LrfTargetObservations,
    prepared: list[PreparedSnapshot],
    corr: list[Correspondence],
    T0: Array,
    cfg: Mapping[str, Any],
    extra: dict[str, Any],
    skipped: list[str],
) -> CalibrationResult:
    bundle = refine_prepared(obs, prepared, T0, cfg)
    extra = {**extra, "snapshots_used": len(prepared), "snapshots_skipped": skipped,
             "correspondences": len(corr)}
    return make_result(name, obs, bundle, cfg, extra)


def _prepare(obs: LrfTargetObservations, cfg: Mapping[str, Any]):
    prepared, skipped = prepare_snapshots(obs, "any", cfg)
    corr = correspondences(obs.target, prepared)
    if len(corr) < 3:
        raise InsufficientDataError(
            f"{len(corr)} board planes: a minimal solution needs 3 (three checkerboard views, "
            "or two V-target snapshots)"
        )
    return prepared, skipped, corr


def vasconcelos_calibrate(
    obs: LrfTargetObservations, config: Mapping[str, Any], initial: CalibrationResult | None = None
) -> CalibrationResult:
    """Minimal solution in RANSAC over plane–line correspondences, then joint LM."""
    cfg = {**DEFAULTS, **dict(config)}
    prepared, skipped, corr = _prepare(obs, cfg)
    rng = np.random.default_rng(int(cfg["seed"]))
    thr = float(cfg["inlier_sigmas"]) * obs.range_sigma
    triples = list(itertools.combinations(range(len(corr)), 3))
    if len(triples) > int(cfg["ransac_iterations"]):
        pick = rng.choice(len(triples), int(cfg["ransac_iterations"]), replace=False)
        triples = [triples[i] for i in pick]
    best: tuple[tuple[int, float], Array] | None = None
    hyps = 0
    reason = ""
    for tri in triples:
        try:
            sols = solve_plane_lines_p3p([corr[i] for i in tri])
        except DegenerateConfigurationError as exc:
            reason = str(exc)
            continue
        for T in sols:
            hyps += 1
            sc = _score(T, corr, thr)
            key = (sc[0], -sc[1])
            if best is None or key > (best[0][0], -best[0][1]):
                best = (sc, T)
    if best is None:
        raise DegenerateConfigurationError(
            f"none of the {len(triples)} triples of board planes tried gives a solution "
            f"(the last: {reason or 'no real solution'}); add views with the board turned "
            "and tilted differently"
        )
    extra = {"hypotheses": hyps, "inliers": best[0][0], "ambiguous_minimal_solutions": "scored"}
    return _finish("vasconcelos", obs, prepared, corr, best[1], cfg, extra, skipped)


def zhou_calibrate(
    obs: LrfTargetObservations, config: Mapping[str, Any], initial: CalibrationResult | None = None
) -> CalibrationResult:
    """Minimal solution of the best-conditioned triple, best of its solutions, joint LM."""
    cfg = {**DEFAULTS, **dict(config)}
    prepared, skipped, corr = _prepare(obs, cfg)
    ns = np.array([c[0] for c in corr])
    tri = max(
        itertools.combinations(range(len(corr)), 3),
        key=lambda t: abs(float(np.linalg.det(ns[list(t)]))),
    )
    sols = solve_plane_lines_zhou([corr[i] for i in tri])
    if not sols:
        raise DegenerateConfigurationError(
            "the three best-conditioned board planes admit no rotation (the scan lines do not "
            "match the boards): check that each scan segment belongs to its board"
        )
    thr = float(cfg["inlier_sigmas"]) * obs.range_sigma
    costs = [sum(_corr_rms(T, c) ** 2 for c in corr) for T in sols]
    T0 = sols[int(np.argmin(costs))]
    n_near = sum(1 for c in costs if c <= min(costs) + len(corr) * thr**2)
    extra = {"minimal_solutions": len(sols), "solutions_within_noise": n_near}
    return _finish("zhou", obs, prepared, corr, T0, cfg, extra, skipped)


register(
    Method(
        name="vasconcelos",
        summary="Vasconcelos et al.: 3 plane-line P3P minimal solution in RANSAC + joint LM",
        observation_kinds=("lrf-target",),
        calibrate=vasconcelos_calibrate,
        defaults=DEFAULTS,
        scenario="checkerboard-lrf",
        demo_config={"ransac_iterations": 10},
        ranges=RANGES,
    )
)
register(
    Method(
        name="zhou",
        summary="Zhou: 3 plane-line algebraic minimal solution (best triple) + joint LM",
        observation_kinds=("lrf-target",),
        calibrate=zhou_calibrate,
        defaults=DEFAULTS,
        scenario="checkerboard-lrf",
        ranges=RANGES,
    )
)
