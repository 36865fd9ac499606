"""motion-discrete's cluster-robust covariance: lag window and leave-one-cluster-out form."""

from __future__ import annotations

import numpy as np
import pytest
from test_motion_discrete import START, X_TRUE, F, chain_scene

from camlidar.errors import InputFormatError
from camlidar.geometry import se3
from camlidar.methods import motion_discrete as md
from camlidar.methods.registry import get_method, resolve_config
from camlidar.optim.handeye_epipolar import (
    _sandwich_information,
    cluster_influences,
    joint_discrete,
    lag_window_meat,
)
from camlidar.sim.registry import get_scenario


def test_lag_window_meat_is_the_bartlett_sum_and_psd():
    rng = np.random.default_rng(0)
    firsts = [0, 1, 2, 4, 5, 9, 10]  # gaps: steps without a cluster
    V = rng.normal(size=(len(firsts), 5))
    assert np.allclose(lag_window_meat(firsts, V, 0), V.T @ V, atol=1e-12)
    for lag in (1, 2, 3, 6):
        S = np.zeros((5, 5))
        for a, fa in enumerate(firsts):
            for c, fc in enumerate(firsts):
                w = 1.0 - abs(fa - fc) / (lag + 1)
                if w > 0:
                    S += w * np.outer(V[a], V[c])
        got = lag_window_meat(firsts, V, lag)
        assert np.allclose(got, S, atol=1e-12)
        assert np.min(np.linalg.eigvalsh(got)) > -1e-12


def linear_clusters(rng, G, m, kx, nl, shared):
    """A linear least-squares problem in clusters along time: cluster ``g`` has ``m``
    observations of the global parameters (kx) and of ``nl`` local ones of its own (unit
    prior, as the fiducial steps have); its errors are unit noise plus ``shared`` times
    a term ``u_g + u_(g+1)`` common to neighbouring clusters.

    Returns ``(H, S_model, clusters, theta_hat, theta_true, per-cluster (A_g, b_g))``."""
    n = kx + G * nl
    H = np.zeros((n, n))
    H[kx:, kx:] = np.eye(G * nl)  # the local parameters' unit prior, modelled
    S_model = H.copy()
    theta = rng.normal(size=n) * 0.0
    u = rng.normal(size=G + 1)
    rows = []
    for g in range(G):
        idx = np.r_[np.arange(kx), kx + g * nl + np.arange(nl)]
        A = rng.normal(size=(m, idx.size))
        e = rng.normal(size=m) + shared * (u[g] + u[g + 1]) * A[:, 0]
        rows.append((idx, A, A @ theta[idx] + e))
        H[np.ix_(idx, idx)] += A.T @ A
    g_rhs = np.zeros(n)
    for idx, A, y in rows:
        g_rhs[idx] += A.T @ y
    theta_hat = np.linalg.solve(H, g_rhs)
    clusters = {}
    for g, (idx, A, y) in enumerate(rows):
        r = y - A @ theta_hat[idx]
        clusters[g] = (idx, A.T @ r, A.T @ A)
    return H, S_model, clusters, theta_hat, theta, rows


def test_cluster_influences_are_the_leave_one_cluster_out_changes():
    """In a linear problem the leave-one-out step is exact: refit without each cluster."""
    rng = np.random.default_rng(1)
    kx, nl, G = 2, 2, 6
    H, _, clusters, theta_hat, _, rows = linear_clusters(rng, G, 15, kx, nl, 0.5)
    firsts, D = cluster_influences(H, clusters, kx)
    assert firsts == list(range(G))
    for g in range(G):
        Hg = H.copy()
        rhs = np.zeros(H.shape[0])
        for k, (idx, A, y) in enumerate(rows):
            if k == g:
                Hg[np.ix_(idx, idx)] -= A.T @ A
            else:
                rhs[idx] += A.T @ y
        theta_g = np.linalg.solve(Hg, rhs)
        assert np.allclose(theta_g[:kx] - theta_hat[:kx], -D[g], atol=1e-10)


def test_lag_window_grows_with_errors_shared_by_neighbouring_clusters():
    """Global parameters seen by 60 time-ordered clusters whose errors share a term with
    the neighbouring cluster's: the lag window grows the covariance and lowers the NEES of
    the first-frame sandwich; with independent errors it leaves both about as they were.
    (Fitted scores sum to zero, so a lag window recovers only part of a shared error; in the
    joint solve the fiducial steps absorb most of it, see docs/motion.md.)"""
    Bc = np.eye(2)
    out = {}
    for shared in (0.0, 0.6):
        rng = np.random.default_rng(2)
        nees: dict[tuple[str, int], list[float]] = {}
        ratio = []
        for _ in range(150):
            H, S_model, clusters, th, th0, _ = linear_clusters(rng, 60, 6, 2, 0, shared)
            e = th[:2] - th0[:2]
            info = {}
            for kind, lag in (("sandwich", 0), ("sandwich", 2), ("jackknife", 2)):
                info[kind, lag] = _sandwich_information(H, S_model, clusters, 2, Bc, lag, kind)
                nees.setdefault((kind, lag), []).append(float(e @ info[kind, lag] @ e))
            # Mean variance ratio lag 2 / lag 0 over the two directions.
            ratio.append(0.5 * np.trace(np.linalg.solve(info["sandwich", 2], info["sandwich", 0])))
        out[shared] = ({k: float(np.mean(v)) for k, v in nees.items()}, float(np.mean(ratio)))
    (m0, r0), (m1, r1) = out[0.0], out[0.6]
    # Measured: independent 1.93 / 1.91 / 1.88 (lag 0, lag 2, jackknife lag 2), variance
    # ratio 1.02; shared 3.38 / 2.90 / 2.79, ratio 1.17.
    assert 1.6 < m0["sandwich", 0] < 2.5 and abs(m0["sandwich", 2] / m0["sandwich", 0] - 1) < 0.05
    assert abs(r0 - 1.0) < 0.05
    assert m1["sandwich", 2] < 0.9 * m1["sandwich", 0] and m1["jackknife", 2] < 0.9 * m1[
        "sandwich", 0]
    assert r1 > 1.1


def test_independent_errors_lag_and_jackknife_near_the_current_covariance():
    """On image pairs with independent noise the lag window leaves the covariance about as
    it was (exactly with lag 0), and the leave-one-out form grows it only by the leverage
    of each first frame's steps."""
    rng = np.random.default_rng(8)
    st, sr = 0.003, np.radians(0.1)
    B, pairs = chain_scene(rng, n_steps=8, npts=40, px_noise=0.3)
    Bn = np.array([se3.se3_exp(np.r_[rng.normal(0, st, 3), rng.normal(0, sr, 3)]) @ b
                   for b in B])
    kw = {"planar": False, "sigma_px": 1.0, "fiducial_sigma": (st, sr)}
    base, _ = joint_discrete(pairs, Bn, START, F, **kw)
    lag0, _ = joint_discrete(pairs, Bn, START, F, covariance_lag=0, **kw)
    assert np.array_equal(base.covariance, lag0.covariance)
    s0 = np.sqrt(np.diag(base.covariance))
    for kind, lag, hi in (("sandwich", 3, 1.15), ("jackknife", 0, 1.5), ("jackknife", 3, 1.5)):
        sol, _ = joint_discrete(pairs, Bn, START, F, covariance=kind, covariance_lag=lag, **kw)
        # The same solution; only the covariance differs.
        assert np.allclose(sol.T_cam0_lrf, base.T_cam0_lrf, atol=1e-12)
        # Measured: lag 3 0.98-1.03 of the current sigmas, jackknife 1.03-1.21.
        r = np.sqrt(np.diag(sol.covariance)) / s0
        assert np.all(r > 0.85) and np.all(r < hi), (kind, lag, r)
    e = se3.se3_log(base.T_cam0_lrf @ se3.inverse(X_TRUE))
    assert float(e @ np.linalg.solve(base.covariance, e)) < 22.5


def test_covariance_options_validated():
    B, pairs = chain_scene(np.random.default_rng(7))
    for bad in (-1, 1.5, True, "2"):
        with pytest.raises(InputFormatError, match="covariance_lag"):
            joint_discrete(pairs, B, START, F, planar=False, covariance_lag=bad)
    with pytest.raises(InputFormatError, match="jackknife"):
        joint_discrete(pairs, B, START, F, planar=False, covariance="cluster")
    assert md._covariance_lag({"covariance_lag": "auto"}, [1, 2, 3]) == 3
    assert md._covariance_lag({"covariance_lag": 2.0}, [1, 2, 3]) == 2
    ds = get_scenario("motion-lrf").simulate(seed=6, motion="general", steps=5, images=True)
    m = get_method("motion-discrete")
    for bad in (-1, 0.5, "many", True):
        with pytest.raises(InputFormatError, match="covariance_lag"):
            m.calibrate(ds.observations, resolve_config(m, {"covariance_lag": bad}), None)
    with pytest.raises(InputFormatError, match="covariance"):
        m.calibrate(ds.observations, resolve_config(m, {"covariance": "cluster"}), None)
    assert md._covariance_lag({"covariance_lag": None}, [1, 2, 3]) == 0
    r = m.calibrate(ds.observations, resolve_config(m, {"covariance": "jackknife",
                                                        "covariance_lag": "auto"}), None)
    assert r.diagnostics["covariance"] == "jackknife" and r.diagnostics["covariance_lag"] == 3
    cov = r.extrinsics[0].covariance
    assert cov is not None and np.min(np.linalg.eigvalsh(cov)) > 0
