"""Dong & Isler V-target calibration of a camera and a 2D LRF: analytic solve, then LM.

Constraints (point-to-plane, as in the paper): the returns on each triangle lie on its plane,
known in the camera frame from its checkerboard; the scan's exit points through the two outer
edges lie on those edges. One snapshot gives 2 + 2 line-on-plane rows and 2 edge rows: six
constraints for six unknowns. What we measured about them (tests/methods_lrf, benches):

* they are degenerate when the scan plane is parallel to the ridge (the two traces are
  parallel) — detected and refused;
* they are also singular when both boards are exactly perpendicular to the scan plane (ridge
  along the LRF's z): the planes then say nothing about height, roll and pitch, and two exit
  points cannot fix three directions. Tilting the target (15-30 deg) makes one snapshot
  solvable but weak out of plane; the result reports the weak direction with advice;
* one snapshot has, in general, **two exact solutions**, and no measurement of that snapshot
  separates them: the ridge and both outer edges pass through the ridge top ``V``, and the
  scan meets them in a triangle ``J E1 E2`` of known sides, so finding the scan plane is a
  P3P problem with its centre at ``V`` (two roots inside the boards, one on each side of the
  upright cut). Both put every return on its plane, both traces on the ridge and both exit
  points on their edges, with the LRF on the printed side of both boards
  (``tests/methods_lrf/test_lrf_vtarget_method.py`` checks this to 1e-9). The same holds for
  edges meeting the ridge at opposite ends. The two roots merge where the scan plane is
  perpendicular to the ridge (the "danger cylinder" of P3P), which is also where one snapshot
  is singular. Between them the data cannot choose; the sensor mounting can: the wrong root
  turns the scan plane by about twice the target's lean and moves the LRF by that angle times
  the target distance. Without a prior, one snapshot is solved by the **mounting rule**
  (:func:`choose_by_mounting`: the solution that is the squarer mounting by >= 2 deg *and*
  puts the LRF nearer the camera) and refused when the two tests disagree; a rough prior
  (``--init``) or a second snapshot (full-rank linear system) decides without the rule;
* one snapshot's covariance comes from the lean its own estimate measures, so the
  conditioning test is also made at the mounting the choice rests on (the prior, else the
  square mounting; :func:`mounting_check`).

Analytic solve
--------------
* **One snapshot.** The ridge and the two outer edges meet at the ridge top ``V``; the scan
  plane cuts these three lines at the ridge point ``J`` and the exit points ``E1``, ``E2``,
  whose mutual distances the scan measures. With ``a = |VJ|`` the law of cosines gives
  ``|VE_k| = a cos g_k ± sqrt(|JE_k|^2 - a^2 sin^2 g_k)`` (g_k the angle at V between the ridge
  and edge k): a quadratic per edge, so the rotation and translation reduce to one unknown
  ``a`` on the physical ridge, found as the roots of ``|E1 E2|(a)^2 - |E1 E2|_scan^2`` (grid +
  Brent). Each root gives J, E1, E2 in the camera frame; R and t follow in closed form
  (Kabsch on the three points, t linear once R is known). Candidates that leave the triangles
  are discarded and the remaining ones ranked by the point-to-plane cost of all returns; the
  two exact ones tie and go to the prior or the mounting rule.
* **Several snapshots.** The 9-unknown linear system in ``(r1, r2, t)`` (see
  :mod:`camlidar.methods.lrf_features`) has full rank: least squares, nearest rotation, then t
  by least squares with R fixed (t recovered linearly). Only when it is rank deficient are the
  per-snapshot solutions used as candidates (the lowest cost wins).

The LM refinement (:mod:`camlidar.optim.lrf_bundle`) then fits the extrinsic and every target
pose to corners, ranges and exit points jointly; its Jacobian gives the covariance.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import brentq

from camlidar.data.lrf_target import LrfTargetObservations
from camlidar.data.result import CalibrationResult
from camlidar.errors import DegenerateConfigurationError, InputFormatError, InsufficientDataError
from camlidar.geometry.se3 import make_transform, rotation_angle, transform_points
from camlidar.methods.lrf_features import (
    SNAPSHOT_DEFAULTS,
    SNAPSHOT_RANGES,
    PreparedSnapshot,
    bundle_snapshot,
    candidate_cost,
    kabsch,
    linear_solve,
    make_result,
    prepare_snapshots,
    refine_prepared,
    system_rows,
    worst_sigmas,
)
from camlidar.methods.registry import Method, register
from camlidar.optim.lrf_bundle import BundleResult, bundle_information
from camlidar.targets.model import BoardTarget

__all__ = [
    "choose_by_mounting",
    "mounting_check",
    "nearest_square_mounting",
    "ridge_target",
    "solve_single_snapshot",
    "squareness_deg",
    "vtarget_analytic",
    "vtarget_calibrate",
]

Array = NDArray[np.float64]

DEFAULTS: dict[str, Any] = {
    "use_edges": True,
    **SNAPSHOT_DEFAULTS,
    "min_ridge_angle_deg": 8.0,
    # one snapshot without a prior: choose between its two exact solutions by the mounting
    # rule (square and near, by this squareness margin; see choose_by_mounting), or refuse
    "single_snapshot_rule": True,
    "single_snapshot_rule_margin_deg": 2.0,
    # one snapshot: the conditioning test also at the mounting the choice rests on (the
    # initial guess, else the square mounting nearest the estimate; see mounting_check)
    "single_snapshot_mounting_check": True,
    # after calibrating, plan this many further snapshots' placements (lrf_placement; ~2 s
    # each) given the snapshots so far, and add them to the guidance; 0: none
    "suggest_next": 0,
}
RANGES: dict[str, str] = {
    **SNAPSHOT_RANGES,
    # a ridge this far from parallel to the scan line; 90 would refuse every snapshot
    "min_ridge_angle_deg": "[0, 90)",
    "single_snapshot_rule_margin_deg": "[0, 45]",
    "suggest_next": "[0, 50]",
}


def ridge_target(target: BoardTarget) -> tuple[Array, Array]:
    """(bottom (3,), top (3,)) of the ridge in the target frame: the boards' shared edge,
    the top being the vertex shared with both outer edges."""
    A0, B0 = target.outer_edge_target(0)
    A1, B1 = target.outer_edge_target(1)
    tops = [p for p in (A0, B0) if min(np.linalg.norm(p - A1), np.linalg.norm(p - B1)) < 1e-9]
    if not tops:
        raise DegenerateConfigurationError("target: the two outer edges do not meet at the ridge")
    top = tops[0]
    V0, V1 = target.boards[0].outline_target(), target.boards[1].outline_target()
    shared = [p for p in V0 if np.min(np.linalg.norm(V1 - p, axis=1)) < 1e-9]
    bottoms = [p for p in shared if np.linalg.norm(p - top) > 1e-9]
    if not bottoms:
        raise DegenerateConfigurationError("target: the two boards share no ridge edge")
    return bottoms[0], top


def _line_intersection(c0: Array, u0: Array, c1: Array, u1: Array) -> Array:
    M = np.column_stack([u0, -u1])
    s, _ = np.linalg.solve(M, c1 - c0)
    return c0 + s * u0


def _tls(P: Array) -> tuple[Array, Array]:
    c = P.mean(axis=0)
    _, _, Vt = np.linalg.svd(P - c, full_matrices=False)
    return c, Vt[0]


def solve_single_snapshot(
    target: BoardTarget, p: PreparedSnapshot, min_ridge_angle_deg: float = 8.0
) -> list[Array]:
    """Candidate ``T_cam_lrf`` of one V-target snapshot (closed form up to a 1-D root).

    Raises:
        DegenerateConfigurationError: the scan plane is (nearly) parallel to the ridge, so
            the two segments are (nearly) parallel.
    """
    assert p.vscan is not None
    (c0, u0), (c1, u1) = _tls(p.points[0]), _tls(p.points[1])
    cross = abs(u0[0] * u1[1] - u0[1] * u1[0])
    if cross < math.sin(math.radians(min_ridge_angle_deg)):
        raise DegenerateConfigurationError(
            "the scan plane is (nearly) parallel to the V-target's ridge: the two scan segments "
            f"are within {math.degrees(math.asin(min(cross, 1.0))):.1f} deg of parallel, so the "
            "height and tilt of the scan cannot be recovered; stand the target so that its ridge "
            "crosses the scan plane steeply (ridge vertical for a horizontal scanner)"
        )
    J = _line_intersection(c0, u0, c1, u1)
    # exit points moved onto their fitted lines
    E = [
        c + u * float(u @ (e - c))
        for c, u, e in ((c0, u0, p.vscan.outer_points[0]), (c1, u1, p.vscan.outer_points[1]))
    ]
    d1, d2 = float(np.linalg.norm(E[0] - J)), float(np.linalg.norm(E[1] - J))
    d12 = float(np.linalg.norm(E[0] - E[1]))
    T = p.pose.T_cam_target
    bot_t, top_t = ridge_target(target)
    bot, top = transform_points(T, np.array([bot_t, top_t]))
    H = float(np.linalg.norm(top - bot))
    down = (bot - top) / H
    edges, lengths = [], []
    for k in range(2):
        A_t, B_t = target.outer_edge_target(k)
        far = A_t if np.linalg.norm(A_t - top_t) > 1e-9 else B_t
        far_c = transform_points(T, far[None])[0]
        L = float(np.linalg.norm(far_c - top))
        edges.append((far_c - top) / L)
        lengths.append(L)
    cg = [float(down @ e) for e in edges]
    c12 = float(edges[0] @ edges[1])
    dk = (d1, d2)
    margin = 0.1

    def branch(a: Array, k: int, sign: float) -> Array:
        disc = dk[k] ** 2 - a**2 * (1.0 - cg[k] ** 2)
        with np.errstate(invalid="ignore"):
            return a * cg[k] + sign * np.sqrt(disc)

    def g(a: Array, s1: float, s2: float) -> Array:
        b, c = branch(a, 0, s1), branch(a, 1, s2)
        return b * b + c * c - 2.0 * b * c * c12 - d12 * d12

    grid = np.linspace(0.0, H * (1.0 + margin), 201)
    roots: list[tuple[float, float, float]] = []
    for s1 in (1.0, -1.0):
        for s2 in (1.0, -1.0):
            v = g(grid, s1, s2)
            ok = np.isfinite(v)
            cross = np.flatnonzero(ok[:-1] & ok[1:] & (np.sign(v[:-1]) != np.sign(v[1:])))
            for i in cross:
                a = brentq(
                    lambda x, s1=s1, s2=s2: float(g(np.array(x), s1, s2)),
                    grid[i],
                    grid[i + 1],
                    xtol=1e-15,
                    rtol=4 * np.finfo(float).eps,
                )
                roots.append((a, s1, s2))
            # with noise the curve can touch zero without crossing: keep near-zero minima
            # that are not next to a crossing
            vv = np.where(ok, np.abs(v), np.inf)
            mins = np.flatnonzero(
                (vv[1:-1] < vv[:-2]) & (vv[1:-1] < vv[2:]) & (vv[1:-1] < 0.05 * d12 * d12)
            ) + 1
            for i in mins:
                if not np.any(np.abs(cross - i) <= 1):
                    roots.append((float(grid[i]), s1, s2))
    cands = []
    for a, s1, s2 in roots:
        b = float(branch(np.array(a), 0, s1))
        c = float(branch(np.array(a), 1, s2))
        if not (-margin * lengths[0] <= b <= lengths[0] * (1 + margin)):
            continue
        if not (-margin * lengths[1] <= c <= lengths[1] * (1 + margin)):
            continue
        P_cam = np.array([top + a * down, top + b * edges[0], top + c * edges[1]])
        P_lrf = np.array([[J[0], J[1], 0.0], [E[0][0], E[0][1], 0.0], [E[1][0], E[1][1], 0.0]])
        cands.append(kabsch(P_lrf, P_cam))
    return cands


def _distinct(A: Array, B: Array, rot_deg: float = 0.5, trans_m: float = 0.01) -> bool:
    dR = A[:3, :3] @ B[:3, :3].T
    ang = math.degrees(math.acos(float(np.clip(0.5 * (np.trace(dR) - 1.0), -1.0, 1.0))))
    return ang > rot_deg or float(np.linalg.norm(A[:3, 3] - B[:3, 3])) > trans_m


def _gap(A: Array, B: Array) -> float:
    """Distance between two transforms: degrees + centimetres."""
    dR = A[:3, :3] @ B[:3, :3].T
    ang = math.degrees(math.acos(float(np.clip(0.5 * (np.trace(dR) - 1.0), -1.0, 1.0))))
    return ang + 100.0 * float(np.linalg.norm(A[:3, 3] - B[:3, 3]))


def _signed_permutations() -> Array:
    """(24, 3, 3) proper rotations that map axes onto axes (signed permutation matrices)."""
    out = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1.0, -1.0), repeat=3):
            M = np.zeros((3, 3))
            M[np.arange(3), perm] = signs
            if np.linalg.det(M) > 0:
                out.append(M)
    return np.array(out)


_AXIS_ALIGNED = _signed_permutations()


def squareness_deg(R: Array) -> float:
    """Angle (deg) from the rotation ``R`` (3, 3) to the nearest axis-aligned mounting.

    Sensors are bolted with their axes along each other's (LRF x along the optical axis, or
    sideways, upside down ...): the angle to the nearest of the 24 signed axis permutations is
    the mounting's deviation from square.
    """
    tr = np.einsum("kij,ij->k", _AXIS_ALIGNED, R)  # trace(P^T R) for every P
    c = float(np.clip(0.5 * (np.max(tr) - 1.0), -1.0, 1.0))
    return math.degrees(math.acos(c))


def choose_by_mounting(
    cands: Sequence[Array], margin_deg: float = 2.0
) -> tuple[int | None, dict[str, Any]]:
    """Pick one of several exact single-snapshot solutions ``T_cam_lrf`` by the mounting rule.

    One snapshot's data cannot tell its exact solutions apart (see the module notes); what
    tells them apart is how sensors are mounted. Rule: the chosen candidate must be (1) the
    most nearly *square* mounting (smallest :func:`squareness_deg`), by at least
    ``margin_deg`` over every other candidate, and (2) the one that puts the LRF *nearest the
    camera*. The wrong solution turns the scan plane by about twice the target's lean and
    moves the LRF by that angle times the target distance, so on a square rig both tests
    point at the same candidate; when they disagree or the squareness margin is small (a
    target leaning little, or a rig mounted at an angle) no candidate is chosen.

    Returns:
        (index or None, diagnostics: squareness and LRF offset of every candidate).
    """
    sq = [squareness_deg(T[:3, :3]) for T in cands]
    off = [float(np.linalg.norm(T[:3, 3])) for T in cands]
    i = int(np.argmin(sq))
    ok = all(sq[j] - sq[i] >= margin_deg for j in range(len(cands)) if j != i)
    ok = ok and int(np.argmin(off)) == i
    info = {"squareness_deg": [round(v, 3) for v in sq], "lrf_offset_m": [round(v, 4) for v in off]}
    return (i if ok else None), info


def nearest_square_mounting(T_cam_lrf: Array) -> Array:
    """``T_cam_lrf`` (4, 4) with its rotation replaced by the nearest axis-aligned one."""
    R = T_cam_lrf[:3, :3]
    P = _AXIS_ALIGNED[int(np.argmax(np.einsum("kij,ij->k", _AXIS_ALIGNED, R)))]
    return make_transform(P, T_cam_lrf[:3, 3])


def mounting_check(
    obs: LrfTargetObservations,
    prepared: Sequence[PreparedSnapshot],
    bundle: BundleResult,
    cfg: Mapping[str, Any],
    T_prior: Array | None,
) -> dict[str, Any]:
    """One snapshot: the conditioning test also at the mounting its solution rests on.

    One snapshot's uncertainty depends strongly on how far its scan plane is tilted from
    perpendicular to the ridge (the lean), and the lean comes from the estimate itself. At
    high range noise an estimate that overstates the lean also understates its covariance:
    with 20 mm of noise 5 of 100 single snapshots of one pose passed the conditioning test
    10-15 deg off (NEES 8-17), each fitting its data as well as the truth does (likelihood
    ratio 6-15 at the truth), so no test on that snapshot's data alone separates them from
    good estimates of a more leaning target; a test on the covariance near the estimate
    keeps exactly the overstated ones. What does separate them is the mounting that chose
    the solution: the rough initial guess, or, for the mounting rule, the square mounting it
    assumes. The information is evaluated there too (target poses as estimated) and the
    same limits applied: one snapshot cannot confirm that a smaller covariance comes from a
    tilt it alone measures. The reported covariance stays the one at the estimate (taking
    the larger of the two made one snapshot at 3 mm conservative: mean NEES 4.3, against
    5.5 and the chi-square band 5.1-6.9 for 100 draws).

    Returns the sigmas at that mounting (diagnostics); raises DegenerateConfigurationError
    when they exceed ``max_sigma_m`` / ``max_sigma_deg``.
    """
    T_ref = T_prior if T_prior is not None else nearest_square_mounting(bundle.T_cam_lrf)
    use_edges = bool(cfg["use_edges"])
    snaps = [
        dataclasses.replace(bundle_snapshot(p, obs.target, use_edges), T_cam_target=Tk)
        for p, Tk in zip(prepared, bundle.T_cam_targets, strict=True)
    ]
    try:
        info = bundle_information(snaps, obs.camera, T_ref, obs.pixel_sigma, obs.range_sigma)
        C_ref = np.asarray(np.linalg.inv(info), dtype=np.float64)
        C_ref = C_ref * max(bundle.variance_factor, 1.0)
        t_w, r_w = worst_sigmas(T_ref, C_ref[None])
    except (DegenerateConfigurationError, np.linalg.LinAlgError):
        t_w, r_w = math.inf, math.inf
    tilt = math.degrees(rotation_angle(T_ref[:3, :3] @ bundle.T_cam_lrf[:3, :3].T))
    ref = "the initial guess" if T_prior is not None else "the square mounting"
    lim_m, lim_deg = float(cfg["max_sigma_m"]), float(cfg["max_sigma_deg"])
    if not (t_w <= lim_m and r_w <= lim_deg):
        raise DegenerateConfigurationError(
            f"one snapshot: its solution is turned {tilt:.1f} deg from {ref}, and at that "
            f"mounting the snapshot leaves the extrinsic nearly undetermined (1-sigma "
            f"{t_w * 1e3:.0f} mm / {r_w:.1f} deg, limits {lim_m * 1e3:.0f} mm / "
            f"{lim_deg:.0f} deg); one snapshot cannot confirm the tilt that makes its own "
            "covariance small. Lean the target further (15-30 deg toward or away from the "
            "sensors), add a second snapshot at another distance or yaw"
            + (", or pass a rough initial guess (--init) if the rig is not mounted square"
               if T_prior is None else "")
        )
    diag = {
        "mounting_check": {
            "reference": ref,
            "turned_from_reference_deg": tilt,
            "sigma_trans_mm": t_w * 1e3,
            "sigma_rot_deg": r_w,
        }
    }
    return diag


def vtarget_analytic(
    target: BoardTarget,
    camera: Any,
    prepared: Sequence[PreparedSnapshot],
    range_sigma: float,
    min_ridge_angle_deg: float = 8.0,
    T_prior: Array | None = None,
    rule_margin_deg: float | None = 2.0,
) -> tuple[Array, dict[str, Any]]:
    """Analytic ``T_cam_lrf`` from V-target snapshots (best candidate by point-to-plane cost).

    One snapshot has, in general, two solutions that satisfy all six constraints exactly (the
    three target lines through the ridge top are cut by two different planes in congruent
    triangles; see the module notes). They are told apart by a second snapshot (the linear
    system of two or more snapshots has full rank), by a rough prior ``T_prior`` (the
    candidate nearest to it is taken) or, without a prior, by the mounting rule of
    :func:`choose_by_mounting` (``rule_margin_deg``; ``None`` turns the rule off).

    Raises:
        DegenerateConfigurationError: scan plane parallel to the ridge, or a single snapshot
            with two equally good solutions that neither a prior nor the rule separates.
    """
    bsnaps = [bundle_snapshot(p, target, True) for p in prepared]
    cands: list[tuple[str, Array]] = []
    degenerate: list[str] = []
    if len(prepared) >= 2:
        rows = [system_rows(p, target, range_sigma, True) for p in prepared]
        A = np.concatenate([r[0] for r in rows])
        b = np.concatenate([r[1] for r in rows])
        T_lin = linear_solve(A, b)
        if T_lin is not None:
            cands.append(("linear", T_lin))
    # the single-snapshot solutions: the answer for one snapshot, the fallback for several
    # when their linear system is rank deficient
    if not cands:
        for p in prepared:
            try:
                for T in solve_single_snapshot(target, p, min_ridge_angle_deg):
                    cands.append((f"single:{p.label}", T))
            except DegenerateConfigurationError as exc:
                if len(prepared) == 1:
                    raise
                degenerate.append(f"{p.label}: {exc}")
    if not cands:
        raise DegenerateConfigurationError(
            "no analytic solution: the scan exit points are inconsistent with the target "
            "geometry (wrong target dimensions in the target file?)"
        )
    costs = np.array([candidate_cost(bsnaps, camera, T, range_sigma) for _, T in cands])
    order = np.argsort(costs)
    best = int(order[0])
    info: dict[str, Any] = {"analytic_candidates": len(cands)}
    # equally good distinct solutions: chi-square difference below 3-sigma-ish
    # One snapshot: its two exact solutions are a real ambiguity. Several snapshots: the linear
    # system has a unique solution, candidates differ only by noise, the cheapest is taken.
    rivals = [
        int(i)
        for i in order[1:]
        if len(prepared) == 1
        and costs[i] <= costs[best] + max(9.0, 0.05 * costs[best])
        and _distinct(cands[i][1], cands[best][1])
    ]
    if rivals:
        pool = [best, *rivals]
        other = cands[rivals[0]][1]
        dR = other[:3, :3] @ cands[best][1][:3, :3].T
        ang = math.degrees(math.acos(float(np.clip(0.5 * (np.trace(dR) - 1.0), -1.0, 1.0))))
        if T_prior is not None:
            best = min(pool, key=lambda i: _gap(cands[i][1], T_prior))
            info["analytic_ambiguity_resolved_by"] = "initial guess"
        else:
            pick: int | None = None
            rule: dict[str, Any] = {}
            if rule_margin_deg is not None:
                pick, rule = choose_by_mounting([cands[i][1] for i in pool], rule_margin_deg)
            if pick is None:
                detail = ""
                if rule:
                    detail = (
                        " (squareness "
                        + " / ".join(f"{v:.1f}" for v in rule["squareness_deg"])
                        + " deg, LRF offset "
                        + " / ".join(f"{v:.2f}" for v in rule["lrf_offset_m"])
                        + " m: the mounting rule does not decide)"
                    )
                raise DegenerateConfigurationError(
                    f"the snapshot fits {len(pool)} different extrinsics equally well "
                    f"({ang:.1f} deg apart){detail}: one V-target snapshot does not tell them "
                    "apart; lean the target further (15-30 deg toward or away from the "
                    "sensors), add a second snapshot with the target at another distance or "
                    "yaw, or pass a rough initial guess (--init) of the sensor mounting"
                )
            best = pool[pick]
            info["analytic_ambiguity_resolved_by"] = "mounting rule"
            info["analytic_mounting_rule"] = rule
        info["analytic_rival_deg"] = ang
    info["analytic_choice"] = cands[best][0]
    info["analytic_cost"] = float(costs[best])
    if degenerate:
        info["ridge_parallel_snapshots"] = degenerate
    return cands[best][1], info


def vtarget_calibrate(
    obs: LrfTargetObservations,
    config: Mapping[str, Any],
    initial: CalibrationResult | None = None,
) -> CalibrationResult:
    """Calibrate ``T_cam_lrf`` from V-target snapshots (registered as ``vtarget``)."""
    cfg = {**DEFAULTS, **dict(config)}
    prepared, skipped = prepare_snapshots(obs, "vtarget", cfg)
    if not prepared:
        raise InsufficientDataError(
            "no usable V-target snapshot: " + "; ".join(skipped)
        )
    target = obs.target
    T_prior = None
    if initial is not None:
        T_prior = initial.get(obs.camera_frame, obs.lrf_frame).T
    T0, info = vtarget_analytic(
        target,
        obs.camera,
        prepared,
        obs.range_sigma,
        float(cfg["min_ridge_angle_deg"]),
        T_prior,
        float(cfg["single_snapshot_rule_margin_deg"]) if cfg["single_snapshot_rule"] else None,
    )
    try:
        bundle = refine_prepared(obs, prepared, T0, cfg, bool(cfg["use_edges"]))
    except DegenerateConfigurationError as exc:
        raise DegenerateConfigurationError(
            f"{exc}: with the boards upright (ridge perpendicular to the scan plane) the "
            "snapshots fix height, roll and pitch only through the scan's exit points; tilt "
            "the target 15-30 deg toward or away from the sensors, or add snapshots at other "
            "heights and bearings"
        ) from None
    extra = {**info, "snapshots_used": len(prepared), "snapshots_skipped": skipped}
    result = make_result("vtarget", obs, bundle, cfg, extra)
    if len(prepared) == 1 and cfg["single_snapshot_mounting_check"]:
        # after the conditioning test at the estimate, whose message comes first
        diag = {**result.diagnostics, **mounting_check(obs, prepared, bundle, cfg, T_prior)}
        result = dataclasses.replace(result, diagnostics=diag)
    n_next = cfg["suggest_next"]
    if isinstance(n_next, bool) or not isinstance(n_next, int) or not 0 <= n_next <= 50:
        raise InputFormatError(
            f"option suggest_next: the number of snapshots to plan, 0-50, got {n_next!r}"
        )
    if n_next:
        result = _add_next_placements(obs, bundle, result, n_next)
    return result


def _add_next_placements(
    obs: LrfTargetObservations, bundle: BundleResult, result: CalibrationResult, n: int
) -> CalibrationResult:
    """The result with ``n`` further snapshots, planned at the estimate given the snapshots
    so far, added to its guidance (``next_placements`` in the diagnostics)."""
    from camlidar.methods.lrf_placement import plan_placements

    try:
        plan = plan_placements(
            obs.target,
            obs.camera,
            bundle.T_cam_lrf,
            obs.snapshots[0].scan.angles,
            n,
            obs.pixel_sigma,
            obs.range_sigma,
            information=bundle.information,
        )
    except ValueError:
        return result
    diag = dict(result.diagnostics)
    diag["next_placements"] = [p.describe() for p in plan]
    diag["guidance"] = [*diag.get("guidance", []), *(
        f"next snapshot {k + 1} of {n}: {p.describe()}" for k, p in enumerate(plan))]
    return dataclasses.replace(result, diagnostics=diag)


register(
    Method(
        name="vtarget",
        summary="Dong & Isler V-target: analytic single/multi-snapshot solve + joint LM",
        observation_kinds=("lrf-target",),
        calibrate=vtarget_calibrate,
        defaults=DEFAULTS,
        scenario="vtarget",
        demo_config={},
        ranges=RANGES,
    )
)
