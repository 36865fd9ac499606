"""Discrete epipolar method (seed 000 §4.1, eq. 13-17) on synthetic correspondences."""

from __future__ import annotations

import numpy as np
import pytest

from camlidar.errors import InputFormatError, InsufficientDataError
from camlidar.eval.errors import compare_results
from camlidar.geometry import se3
from camlidar.methods.registry import get_method, resolve_config
from camlidar.optim.handeye_epipolar import (
    EpipolarPair,
    estimate_extrinsic_epipolar,
    iterate_discrete,
    joint_discrete,
    mean_epipolar_distance,
    symmetric_epipolar,
)
from camlidar.optim.handeye_refine import HandEyePrior
from camlidar.sim.motion_lrf import T_BASE_CAM0, T_BASE_LRF
from camlidar.sim.registry import get_scenario

X_TRUE = se3.inverse(T_BASE_CAM0) @ T_BASE_LRF
HEIGHT = -float((X_TRUE[:3, :3].T @ X_TRUE[:3, 3])[2])
F = 260.0


def scene(rng, planar, n=8, npts=60, px_noise=0.0):
    """Fiducial motions and the image correspondences they imply (points 2-8 m ahead)."""
    B, pairs = [], []
    for _ in range(n):
        if planar:
            Bj = se3.transform_from_xyz_rpy([rng.uniform(0.1, 0.3), rng.uniform(-0.1, 0.1), 0,
                                             0, 0, rng.uniform(-0.2, 0.2)])
        else:
            Bj = se3.se3_exp(np.r_[rng.uniform(-0.2, 0.2, 3), rng.uniform(-0.2, 0.2, 3)])
        A = X_TRUE @ Bj @ se3.inverse(X_TRUE)
        P = np.column_stack([rng.uniform(-3, 3, npts), rng.uniform(-2, 2, npts),
                             rng.uniform(2, 8, npts)])
        P1 = se3.transform_points(se3.inverse(A), P)
        x0 = P[:, :2] / P[:, 2:] + rng.normal(0, px_noise / F, (npts, 2))
        x1 = P1[:, :2] / P1[:, 2:] + rng.normal(0, px_noise / F, (npts, 2))
        B.append(Bj)
        pairs.append(EpipolarPair(x0, x1))
    return np.array(B), pairs


START = se3.se3_exp([0.03, -0.02, 0.02, 0.02, -0.02, 0.01]) @ X_TRUE


def test_residual_zero_at_truth():
    B, pairs = scene(np.random.default_rng(0), planar=False, n=2)
    d = symmetric_epipolar(X_TRUE @ B[0] @ se3.inverse(X_TRUE), pairs[0], F)
    assert np.max(np.abs(d)) < 1e-9
    d = symmetric_epipolar(START @ B[0] @ se3.inverse(START), pairs[0], F)
    assert np.max(np.abs(d)) > 0.1


def test_epipolar_extrinsic_noise_free_general():
    B, pairs = scene(np.random.default_rng(1), planar=False)
    sol = estimate_extrinsic_epipolar(pairs, B, START, F)
    assert np.max(np.abs(se3.se3_log(sol.T_cam0_lrf @ se3.inverse(X_TRUE)))) < 1e-8
    assert not sol.unobservable


def test_epipolar_planar_height_unobservable_then_fixed_by_prior():
    B, pairs = scene(np.random.default_rng(2), planar=True)
    sol = estimate_extrinsic_epipolar(pairs, B, START, F)
    assert [d.kind for d in sol.unobservable] == ["translation"]
    assert "height" in sol.unobservable[0].name
    e = se3.se3_log(sol.T_cam0_lrf @ se3.inverse(X_TRUE))
    a = X_TRUE[:3, 2]  # lrf z in cam0
    assert np.max(np.abs(e[3:])) < 1e-8
    assert np.linalg.norm(e[:3] - (e[:3] @ a) * a) < 1e-8
    sol = estimate_extrinsic_epipolar(pairs, B, START, F, prior=HandEyePrior(camera_height=HEIGHT))
    assert not sol.unobservable
    assert np.max(np.abs(se3.se3_log(sol.T_cam0_lrf @ se3.inverse(X_TRUE)))) < 1e-8


def test_alternating_scheme_noise_free():
    B, pairs = scene(np.random.default_rng(3), planar=False)
    sol, B_out, hist = iterate_discrete(pairs, B, B, START, F, planar=False, max_iterations=2)
    assert np.max(np.abs(se3.se3_log(sol.T_cam0_lrf @ se3.inverse(X_TRUE)))) < 1e-6
    assert hist[0]["mean_epipolar_px_before"] > 0.1 > hist[-1]["mean_epipolar_px_after_motions"]
    assert B_out.shape == B.shape


@pytest.mark.parametrize("planar", [False, True])
def test_joint_scheme_noise_free_and_noisy(planar):
    rng = np.random.default_rng(4)
    prior = HandEyePrior(camera_height=HEIGHT) if planar else None
    B, pairs = scene(rng, planar=planar)
    sol, _ = joint_discrete(pairs, B, START, F, planar=planar, prior=prior)
    assert np.max(np.abs(se3.se3_log(sol.T_cam0_lrf @ se3.inverse(X_TRUE)))) < 1e-7
    # Noisy fiducial motions (3 mm, 0.05 deg) and 0.3 px correspondences.
    B, pairs = scene(rng, planar=planar, n=10, px_noise=0.3)
    sr = np.radians(0.05)
    mask = np.array([1, 1, 0, 0, 0, 1]) if planar else np.ones(6)
    Bn = np.array([se3.se3_exp(np.r_[rng.normal(0, 0.003, 3), rng.normal(0, sr, 3)] * mask) @ b
                   for b in B])
    sol, _ = joint_discrete(pairs, Bn, START, F, planar=planar, prior=prior, sigma_px=0.3,
                            fiducial_sigma=(0.003, sr))
    e = se3.se3_log(sol.T_cam0_lrf @ se3.inverse(X_TRUE))
    # Planar: the rotation about the vertical is tied to the fiducial motions' translations
    # only (the images see no scale), so it is the weakest direction.
    assert np.degrees(np.linalg.norm(e[3:])) < (1.5 if planar else 0.5)
    assert np.linalg.norm(e[:3]) < 0.05
    assert float(e @ np.linalg.solve(sol.covariance, e)) < 22.5  # chi-square(6) 99.9 %


def test_too_few_pairs():
    B, pairs = scene(np.random.default_rng(5), planar=False, n=1)
    with pytest.raises(InsufficientDataError, match="at least 2 image pairs"):
        iterate_discrete(pairs, B, B, START, F)


def test_registered_method_on_scenario():
    ds = get_scenario("motion-lrf").simulate(seed=6, motion="general", steps=8)
    m = get_method("motion-discrete")
    assert m.scenario == "motion-lrf"
    r = m.calibrate(ds.observations, resolve_config(m, {}), None)
    d = r.diagnostics
    # 7 steps, pairs 1-3 frames apart: measured 18 pairs, 0.37 deg / 14 mm from the
    # hand-eye start of the given motions (0.5 deg / 6 mm off).
    assert d["scheme"] == "joint" and d["n_pairs"] >= 12
    assert d["mean_epipolar_px_final"] < d["mean_epipolar_px_initial"] + 1e-9
    e = compare_results(r, ds.truth)[0]
    assert e.rotation_deg < 0.75 and e.translation_m < 0.04
    assert e.nees is not None and e.nees < 22.5
    assert d["pair_steps"] == [1, 2, 3]
    with pytest.raises(InputFormatError, match="pair_steps"):
        m.calibrate(ds.observations, resolve_config(m, {"pair_steps": [0, 1]}), None)
    with pytest.raises(InputFormatError, match="fiducial_sigma_m"):
        m.calibrate(ds.observations, resolve_config(m, {"fiducial_sigma_m": 0.0}), None)
    with pytest.raises(InputFormatError, match="track_max_residual"):
        m.calibrate(ds.observations, resolve_config(m, {"track_max_residual": 0.5}), None)
    with pytest.raises(InputFormatError, match="epipolar_loss"):
        m.calibrate(ds.observations, resolve_config(m, {"epipolar_loss": "l1"}), None)
    with pytest.raises(InputFormatError, match="epipolar_loss_scale"):
        m.calibrate(ds.observations, resolve_config(m, {"epipolar_loss_scale": 0}), None)
    # The fiducial noise is estimated (from 5 mm / 0.1 deg given; 2 mm / 0.05 deg simulated).
    assert d["fiducial_sigma_estimated"] and d["fiducial_sigma_used_m"] < 0.005


def chain_scene(rng, n_steps=8, spans=(1, 2, 3), npts=60, px_noise=0.0):
    """Per-step fiducial motions along a path and image pairs spanning 1-3 steps."""
    B = np.array([se3.se3_exp(np.r_[rng.uniform(-0.15, 0.15, 3), rng.uniform(-0.12, 0.12, 3)])
                  for _ in range(n_steps)])
    pairs = []
    for s in spans:
        for j in range(n_steps - s + 1):
            C = np.eye(4)
            for k in range(j, j + s):
                C = C @ B[k]
            A = X_TRUE @ C @ se3.inverse(X_TRUE)
            P = np.column_stack([rng.uniform(-3, 3, npts), rng.uniform(-2, 2, npts),
                                 rng.uniform(2, 8, npts)])
            P1 = se3.transform_points(se3.inverse(A), P)
            x0 = P[:, :2] / P[:, 2:] + rng.normal(0, px_noise / F, (npts, 2))
            x1 = P1[:, :2] / P1[:, 2:] + rng.normal(0, px_noise / F, (npts, 2))
            pairs.append(EpipolarPair(x0, x1, (j, j + s)))
    return B, pairs


def test_joint_cauchy_loss_noise_free_and_against_gross_outliers():
    """A redescending loss recovers ``X`` exactly without noise, and with a tenth of every
    pair's correspondences 8 px off it stays closer to the truth than Huber's."""
    B, pairs = chain_scene(np.random.default_rng(7))
    sol, _ = joint_discrete(pairs, B, START, F, planar=False, loss="cauchy")
    assert np.max(np.abs(se3.se3_log(sol.T_cam0_lrf @ se3.inverse(X_TRUE)))) < 1e-8
    rng = np.random.default_rng(17)
    B, pairs = chain_scene(rng, px_noise=0.2)
    bad = []
    for p in pairs:
        x1 = p.x1.copy()
        k = rng.choice(len(x1), len(x1) // 10, replace=False)
        x1[k] += rng.choice([-1.0, 1.0], (len(k), 2)) * 8.0 / F
        bad.append(EpipolarPair(p.x0, x1, p.span))
    err = {}
    for loss in ("huber", "cauchy"):
        sol, _ = joint_discrete(bad, B, START, F, planar=False, loss=loss)
        e = se3.se3_log(sol.T_cam0_lrf @ se3.inverse(X_TRUE))
        err[loss] = (np.linalg.norm(e[:3]), np.degrees(np.linalg.norm(e[3:])))
    # Measured 42 mm / 0.16 deg against Huber's 241 mm / 1.79 deg (seeds 18, 19 alike).
    assert err["cauchy"][0] < 0.5 * err["huber"][0]
    assert err["cauchy"][1] < 0.5 * err["huber"][1]
    with pytest.raises(InputFormatError, match="loss"):
        joint_discrete(pairs, B, START, F, planar=False, loss="l1")


def test_joint_pairs_spanning_several_steps_noise_free():
    B, pairs = chain_scene(np.random.default_rng(7))
    assert mean_epipolar_distance(X_TRUE, B, pairs, F) < 1e-9
    sol, B_out = joint_discrete(pairs, B, START, F, planar=False)
    assert np.max(np.abs(se3.se3_log(sol.T_cam0_lrf @ se3.inverse(X_TRUE)))) < 1e-8
    assert np.max(np.abs(B_out - B)) < 1e-8
    with pytest.raises(InputFormatError, match="span"):
        joint_discrete([EpipolarPair(pairs[0].x0, pairs[0].x1, (7, 9)), *pairs], B, START, F,
                       planar=False)


def test_joint_covariance_consistent_over_trials():
    """NEES of the joint solution with the image noise estimated per pair (not given)."""
    rng = np.random.default_rng(8)
    st, sr = 0.003, np.radians(0.1)
    nees = []
    for _ in range(12):
        B, pairs = chain_scene(rng, n_steps=6, spans=(1, 2), npts=40, px_noise=0.3)
        Bn = np.array([se3.se3_exp(np.r_[rng.normal(0, st, 3), rng.normal(0, sr, 3)]) @ b
                       for b in B])
        sol, _ = joint_discrete(pairs, Bn, START, F, planar=False, sigma_px=1.0,
                                fiducial_sigma=(st, sr))
        e = se3.se3_log(sol.T_cam0_lrf @ se3.inverse(X_TRUE))
        nees.append(float(e @ np.linalg.solve(sol.covariance, e)))
        # The per-pair estimate finds the distance noise (0.3 px per coordinate, two points).
        assert 0.3 < float(np.median(sol.sigma_px)) < 0.55
    # Sum of 12 chi-square(6): 99 % interval [44, 109] for the sum, so [3.7, 9.1] for the mean.
    assert 3.7 < float(np.mean(nees)) < 9.1


def test_joint_fixed_sigma_px_misstated_keeps_fiducial_share():
    """``estimate_sigma=False`` with ``sigma_px`` told 2.4x too large or 2x too small (the
    distance noise is 0.42 px): the pairs' common scale is estimated and the NEES stays
    about 6. Scaling the whole covariance by the images' residual factor (the earlier
    model) also scaled the fiducial share: NEES 20 and 1.7 on these draws (5.4 and 5.5 now)."""
    st, sr = 0.003, np.radians(0.1)
    for told in (1.0, 0.2):
        rng = np.random.default_rng(8)
        nees = []
        for _ in range(8):
            B, pairs = chain_scene(rng, n_steps=6, spans=(1, 2), npts=40, px_noise=0.3)
            Bn = np.array([se3.se3_exp(np.r_[rng.normal(0, st, 3), rng.normal(0, sr, 3)]) @ b
                           for b in B])
            sol, _ = joint_discrete(pairs, Bn, START, F, planar=False, sigma_px=told,
                                    fiducial_sigma=(st, sr), estimate_sigma=False,
                                    covariance="model")
            e = se3.se3_log(sol.T_cam0_lrf @ se3.inverse(X_TRUE))
            nees.append(float(e @ np.linalg.solve(sol.covariance, e)))
            # One factor for all pairs: the distance noise found, 0.42 px.
            assert np.ptp(sol.sigma_px) < 1e-12
            assert 0.3 < sol.sigma_px[0] < 0.55
        # 99 % interval of the mean of 8 chi-square(6): [3.3, 9.5].
        assert 3.3 < float(np.mean(nees)) < 9.5, (told, nees)


def test_rotation_prediction_removes_roll_bias():
    """A camera rolling 8 deg: tracking with the predicted rotation is exact to a few
    hundredths of a pixel, and the points come back in the second image's pixels."""
    cv2 = pytest.importorskip("cv2")
    from camlidar.optim.handeye_visual_odometry import track_features

    rng = np.random.default_rng(9)
    g = cv2.GaussianBlur(rng.uniform(0, 255, (240, 320)).astype(np.float32), (0, 0), 2.0)
    g0 = np.clip((g - g.mean()) * 4 + 128, 0, 255).astype(np.uint8)
    K = np.array([[260.0, 0, 160], [0, 260, 120], [0, 0, 1]])
    R_c1_c0 = se3.so3_exp([0.0, 0.0, np.radians(8.0)])
    H = K @ R_c1_c0 @ np.linalg.inv(K)  # pixels of image 0 -> image 1 (pure rotation)
    g1 = cv2.warpPerspective(g0, H, (320, 240), flags=cv2.INTER_LINEAR)

    def err(uv0, uv1):
        q = np.column_stack([uv0, np.ones(len(uv0))]) @ H.T
        return np.linalg.norm(uv1 - q[:, :2] / q[:, 2:], axis=1)

    uv0, uv1 = track_features(g0, g1, H, window=15, max_fb_px=0.25)
    e = err(uv0, uv1)
    assert uv0.shape[0] > 100 and float(np.median(e)) < 0.05
    uv0p, uv1p = track_features(g0, g1, None, window=15, max_fb_px=0.25)
    assert float(np.median(err(uv0p, uv1p))) > 2 * float(np.median(e))


def test_residual_cut_drops_tracks_straddling_a_depth_edge():
    """A near strip moving 4.6 px in front of a background moving 1.3 px (grey noise 2
    levels): the patches that straddle the strip's edges fit neither shift. Cutting tracks
    above 3x the median Lucas-Kanade residual removes nearly all of them and keeps the rest."""
    cv2 = pytest.importorskip("cv2")
    from camlidar.optim.handeye_visual_odometry import track_features

    rng = np.random.default_rng(3)

    def texture() -> np.ndarray:
        g = cv2.GaussianBlur(rng.uniform(0, 255, (240, 320)).astype(np.float32), (0, 0), 2.0)
        return np.clip((g - g.mean()) * 4 + 128, 0, 255).astype(np.float32)

    bg, fg = texture(), texture()
    lo, hi, d_bg, d_fg = 120, 200, 1.3, 4.6

    def image(s_bg: float, s_fg: float) -> np.ndarray:
        def shifted(t: np.ndarray, d: float) -> np.ndarray:
            M = np.float32([[1, 0, d], [0, 1, 0]])
            return cv2.warpAffine(t, M, (320, 240), borderMode=cv2.BORDER_REFLECT)
        cols = np.arange(320)
        out = shifted(bg, s_bg)
        near = (cols >= lo + s_fg) & (cols < hi + s_fg)
        out[:, near] = shifted(fg, s_fg)[:, near]
        return np.clip(out + rng.normal(0.0, 2.0, out.shape) + 0.5, 0, 255).astype(np.uint8)

    g0, g1 = image(0.0, 0.0), image(d_bg, d_fg)

    def tracks(k: float | None) -> tuple[np.ndarray, np.ndarray]:
        uv0, uv1 = track_features(g0, g1, None, window=15, max_fb_px=0.25, max_residual=k)
        u = uv0[:, 0]
        shift = np.where((u >= lo) & (u < hi), d_fg, d_bg)
        e = np.hypot(uv1[:, 0] - u - shift, uv1[:, 1] - uv0[:, 1])
        return e, np.minimum(np.abs(u - lo), np.abs(u - hi))

    e_all, d_all = tracks(None)
    e_cut, d_cut = tracks(3.0)
    # Without the cut: 32 tracks within 7 px of an edge, some of them off by pixels.
    assert int(np.sum(d_all < 7)) >= 20 and float(np.max(e_all[d_all < 7])) > 2.0
    # With it: at most 6 of those are left, and all kept tracks are within 0.5 px.
    assert int(np.sum(d_cut < 7)) <= 6 and float(np.max(e_cut)) < 0.5
    # The tracks on one surface (over 12 px from an edge) are kept: 568 of 581.
    assert np.sum(d_cut > 12) >= 0.95 * np.sum(d_all > 12)




def test_joint_estimates_misstated_fiducial_sigma():
    """Fiducial motions 3 mm / 0.1 deg per step, told 0.5 mm / 0.02 deg or 15 mm / 0.5 deg:
    the variance-component estimate finds the noise from either side, and the NEES is then
    about what telling the truth gives."""
    rng = np.random.default_rng(10)
    st, sr = 0.003, np.radians(0.1)
    told = ((0.0005, np.radians(0.02)), (0.015, np.radians(0.5)))
    nees: dict[str, list[float]] = {"estimated": [], "truth told": [], "0.5 mm told": []}
    est = []

    def solve(pairs, Bn, fs, on):
        sol, _ = joint_discrete(pairs, Bn, START, F, planar=False, sigma_px=1.0,
                                fiducial_sigma=fs, estimate_fiducial_sigma=on)
        e = se3.se3_log(sol.T_cam0_lrf @ se3.inverse(X_TRUE))
        return sol, float(e @ np.linalg.solve(sol.covariance, e))

    for _ in range(3):
        B, pairs = chain_scene(rng, n_steps=12, spans=(1, 2), npts=40, px_noise=0.3)
        Bn = np.array([se3.se3_exp(np.r_[rng.normal(0, st, 3), rng.normal(0, sr, 3)]) @ b
                       for b in B])
        found = []
        for fs in told:
            sol, q = solve(pairs, Bn, fs, True)
            nees["estimated"].append(q)
            found.append(sol.fiducial_sigma)
            # The images check the rotation rows and part of the translation rows (across
            # the direction of travel; X takes its share).
            assert sol.fiducial_redundancy[0] > 5 and sol.fiducial_redundancy[1] > 20
        # The same fixed point from a sigma 6x too small and from one 5x too large.
        assert np.allclose(found[0], found[1], rtol=0.15), found
        est += found
        nees["truth told"].append(solve(pairs, Bn, (st, sr), False)[1])
        sol, q = solve(pairs, Bn, told[0], False)
        assert sol.fiducial_sigma == pytest.approx(told[0])  # used as given
        nees["0.5 mm told"].append(q)
    a = np.array(est)
    # Each estimate within a factor 2 of the simulated noise (redundancy about 10-20 for
    # the translation rows, 30 for the rotation rows).
    assert np.all((a[:, 0] > st / 2) & (a[:, 0] < 2 * st)), a[:, 0]
    assert np.all((a[:, 1] > sr / 2) & (a[:, 1] < 2 * sr)), np.degrees(a[:, 1])
    m = {k: float(np.mean(v)) for k, v in nees.items()}
    # Measured: estimated 10.2, truth told 9.0, 0.5 mm told (no estimate) far above.
    assert m["estimated"] < 1.3 * m["truth told"], m
    assert m["0.5 mm told"] > 2.0 * m["estimated"], m


def shared_error_scene(rng, c, n_steps=8, npts=100, px_noise=0.2):
    """Like ``chain_scene``, but every pair's tracks share a camera-motion error ``c`` times
    the covariance its independent point noise gives (as rendered tracks do: a pair's
    motion is less certain than its point residuals say)."""
    B = np.array([se3.se3_exp(np.r_[rng.uniform(-0.2, 0.2, 3), rng.uniform(-0.2, 0.2, 3)])
                  for _ in range(n_steps)])
    pairs = []
    h = 1e-6
    for s in (1, 2, 3):
        for j in range(n_steps - s + 1):
            A = X_TRUE @ se3.compose(*B[j:j + s]) @ se3.inverse(X_TRUE)
            P = np.column_stack([rng.uniform(-3, 3, npts), rng.uniform(-2, 2, npts),
                                 rng.uniform(2, 8, npts)])
            x0 = P[:, :2] / P[:, 2:] + rng.normal(0, px_noise / F, (npts, 2))
            P1 = se3.transform_points(se3.inverse(A), P)
            exact = EpipolarPair(x0, P1[:, :2] / P1[:, 2:], (j, j + s))
            J = np.stack([(symmetric_epipolar(se3.se3_exp(h * e) @ A, exact, F)[:npts]
                           - symmetric_epipolar(se3.se3_exp(-h * e) @ A, exact, F)[:npts])
                          / (2 * h) for e in np.eye(6)], axis=1)
            # Information of the pair's motion: each distance has the noise of both images.
            lam, V = np.linalg.eigh(J.T @ J / (2 * px_noise**2))
            keep = lam > 1e-9 * lam[-1]
            eta = V[:, keep] @ (rng.normal(size=int(keep.sum())) * np.sqrt(c / lam[keep]))
            P1 = se3.transform_points(se3.inverse(se3.se3_exp(eta) @ A), P)
            x1 = P1[:, :2] / P1[:, 2:] + rng.normal(0, px_noise / F, (npts, 2))
            pairs.append(EpipolarPair(x0, x1, (j, j + s)))
    return B, pairs


def test_joint_image_scale_finds_shared_track_errors():
    """Image pairs whose motions carry 8x the error their points say: the motion-level
    variance factor finds most of it and the NEES falls to about what an honest covariance
    gives, while the point-level model alone is several times over-confident. Noise-free
    data keep the factor at 1 and the exact solution."""
    B, pairs = chain_scene(np.random.default_rng(7))
    sol, _ = joint_discrete(pairs, B, START, F, planar=False, estimate_image_scale=True)
    assert np.max(np.abs(se3.se3_log(sol.T_cam0_lrf @ se3.inverse(X_TRUE)))) < 1e-8
    assert sol.image_variance_factor == pytest.approx(1.0)

    rng = np.random.default_rng(5)
    st, sr = 0.0005, np.radians(0.02)
    nees: dict[bool, list[float]] = {False: [], True: []}
    factors = []
    for _ in range(3):
        B, pairs = shared_error_scene(rng, c=8.0)
        Bn = np.array([se3.se3_exp(np.r_[rng.normal(0, st, 3), rng.normal(0, sr, 3)]) @ b
                       for b in B])
        for on in (False, True):
            sol, _ = joint_discrete(pairs, Bn, X_TRUE, F, planar=False, fiducial_sigma=(st, sr),
                                    estimate_image_scale=on, covariance="model")
            e = se3.se3_log(sol.T_cam0_lrf @ se3.inverse(X_TRUE))
            nees[on].append(float(e @ np.linalg.solve(sol.covariance, e)))
            if on:
                factors.append(sol.image_variance_factor)
                assert sol.image_redundancy > 50  # 21 pairs x 5 motion dof, less X's and steps'
            else:
                assert sol.image_variance_factor == 1.0
    # The point noise absorbs a share of the shared error (100 points a pair), so the factor
    # comes out below the simulated 9.
    assert all(4.0 < f < 11.0 for f in factors), factors
    m = {k: float(np.mean(v)) for k, v in nees.items()}
    assert m[True] < 12.6, m  # chi-square(6) 95 % point
    assert m[False] > 2.0 * m[True], m
