"""Fused kernels against the plain numpy versions: exact histograms, statistics to rounding."""

from __future__ import annotations

import numpy as np
import pytest

from camlidar.costs import projection_kernel as pk
from camlidar.costs.reference import (
    fixed_point_samples,
    joint_histogram_float,
    joint_histogram_numpy,
    sample_points,
)
from camlidar.costs.statistics import (
    gaussian_kernel_weights,
    score,
    silverman_bandwidth,
    smooth_histogram,
)
from camlidar.geometry import se3


def _scene(n: int, n_pairs: int, seed: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    P = np.c_[rng.uniform(-3, 3, n), rng.uniform(-2, 2, n), rng.uniform(-1, 8, n)]
    # Runs of equal reflectivity, as along a lidar ring: many votes hit one cell in a row.
    xb = np.repeat(rng.integers(0, 16, n // 50 + 1), 50)[:n].astype(np.uint8)
    W, H = 40, 30
    greys = [rng.uniform(0, 1, (H, W)).astype(np.float32) for _ in range(n_pairs)]
    greys[0][:, :5] = 1.0  # the top grey value
    greys[0][:, 5:8] = 0.0  # the bottom one
    imgs = [pk.quantise_image(g, 16) for g in greys]
    starts = np.linspace(0, n, n_pairs + 1).astype(np.int64)
    return {
        "P": P.astype(np.float32),
        "xb": xb,
        "imgs": np.stack(imgs),
        "starts": starts,
        "intr": np.tile(np.array([12.0, 12.0, 20.0, 15.0], dtype=np.float32), (n_pairs, 1)),
    }


@pytest.mark.parametrize("soft", [True, False])
def test_kernel_bit_equal_across_flushes_and_pairs(soft: bool) -> None:
    # More points than the kernel packs between two flushes (2**18), over three pairs.
    n, n_pairs, M = 300_000, 3, 3
    s = _scene(n, n_pairs, 7)
    rng = np.random.default_rng(8)
    T = np.stack(
        [[se3.se3_exp(rng.normal(0, 0.05, 6))[:3] for _ in range(n_pairs)] for _ in range(M)]
    ).astype(np.float32)
    H, W = s["imgs"].shape[1:]
    hist = np.zeros((M, 16, 16))
    pk.scan_histogram_kernel(
        np.ascontiguousarray(s["P"].T),
        s["xb"],
        s["starts"],
        T,
        s["intr"],
        s["imgs"].reshape(-1),
        np.arange(n_pairs, dtype=np.int64) * W * H,
        np.tile(np.array([W, H], dtype=np.int64), (n_pairs, 1)),
        soft,
        hist,
    )
    for m in range(M):
        ref = np.zeros((16, 16))
        for k in range(n_pairs):
            a, b = s["starts"][k], s["starts"][k + 1]
            ref += joint_histogram_numpy(
                s["P"][a:b], s["xb"][a:b], T[m, k], s["intr"][k], s["imgs"][k], 16, 16, soft
            )
        assert ref.sum() > 50_000 and ref[:, -1].sum() > 100 and ref[:, 0].sum() > 100
        assert np.array_equal(hist[m], ref)


@pytest.mark.parametrize("ny", [100, 200, 300])
def test_kernel_bit_equal_for_other_fraction_widths(ny: int) -> None:
    # 100 grey bins: 25 fraction bits (the 65-128-bin version of the kernel); 200: 24 (the
    # 129-256-bin one); 300: 23, which no specialised version covers (the general one).
    # Non-square histograms, images of two sizes, odd point counts (the vote loop's
    # unrolled remainder), one and two candidates. Every point is in view, so each must
    # cast exactly one vote.
    rng = np.random.default_rng(11)
    sizes = [2049, 777, 1]
    n = sum(sizes)
    P = np.c_[rng.uniform(-1, 1, n), rng.uniform(-0.8, 0.8, n), rng.uniform(2, 8, n)]
    P = P.astype(np.float32)
    nx = 40
    xb = rng.integers(0, nx, n).astype(np.uint8)
    starts = np.r_[0, np.cumsum(sizes)].astype(np.int64)
    wh = np.array([[40, 30], [23, 17], [40, 30]], dtype=np.int64)
    imgs = [pk.quantise_image(rng.uniform(0, 1, (h, w)).astype(np.float32), ny) for w, h in wh]
    off = np.r_[0, np.cumsum([im.size for im in imgs])[:-1]].astype(np.int64)
    intr = np.array([[12.0, 12.0, 20.0, 15.0], [7.0, 7.0, 11.0, 8.0], [12.0, 12.0, 20.0, 15.0]],
                    dtype=np.float32)
    T = np.stack(
        [[se3.se3_exp(rng.normal(0, 0.05, 6))[:3] for _ in range(3)] for _ in range(2)]
    ).astype(np.float32)
    flat = np.concatenate([im.reshape(-1) for im in imgs])
    for soft in (True, False):
        for M in (1, 2):
            hist = np.zeros((M, nx, ny))
            pk.scan_histogram_kernel(np.ascontiguousarray(P.T), xb, starts, T[:M], intr, flat,
                                     off, wh, soft, hist)
            for m in range(M):
                ref = np.zeros((nx, ny))
                for k in range(3):
                    a, b = starts[k], starts[k + 1]
                    ref += joint_histogram_numpy(P[a:b], xb[a:b], T[m, k], intr[k], imgs[k],
                                                 nx, ny, soft)
                assert ref.sum() == n
                assert np.array_equal(hist[m], ref)


def test_several_candidates_vote_as_one_candidate_each() -> None:
    # Several candidates take another stage 2 (vector gathers where the CPU has them) than
    # one: every candidate's histogram must be the one it gets alone, bit for bit — for
    # each fixed-point width, soft and hard, an odd image width (unaligned pixel pairs up to
    # the last pixel) and point counts that leave partial 16-point blocks.
    rng = np.random.default_rng(13)
    sizes = [2048 + 2048 + 37, 5]
    n = sum(sizes)
    P = np.c_[rng.uniform(-3, 3, n), rng.uniform(-2, 2, n), rng.uniform(-1, 8, n)]
    P3 = np.ascontiguousarray(P.T.astype(np.float32))
    starts = np.r_[0, np.cumsum(sizes)].astype(np.int64)
    wh = np.array([[41, 31], [40, 30]], dtype=np.int64)
    intr = np.array([[12.0, 12.0, 20.5, 15.5], [12.0, 12.0, 20.0, 15.0]], dtype=np.float32)
    T = np.stack(
        [[se3.se3_exp(rng.normal(0, 0.05, 6))[:3] for _ in range(2)] for _ in range(5)]
    ).astype(np.float32)
    for ny in (16, 100, 300):
        xb = rng.integers(0, 8, n).astype(np.uint8)
        imgs = [pk.quantise_image(rng.uniform(0, 1, (h, w)).astype(np.float32), ny)
                for w, h in wh]
        flat = np.concatenate([im.reshape(-1) for im in imgs])
        off = np.array([0, imgs[0].size], dtype=np.int64)
        for soft in (True, False):
            many = np.zeros((5, 8, ny))
            pk.scan_histogram_kernel(P3, xb, starts, T, intr, flat, off, wh, soft, many)
            assert many[0].sum() > 2000
            for m in range(5):
                one = np.zeros((1, 8, ny))
                pk.scan_histogram_kernel(P3, xb, starts, T[m : m + 1], intr, flat, off, wh,
                                         soft, one)
                assert np.array_equal(many[m], one[0])


def test_non_finite_candidate_gets_no_votes_and_leaves_the_others_alone() -> None:
    # A NaN or infinite candidate (e.g. from a diverged search) must not read outside the
    # image in any stage 2: none of its points vote, and the other candidates are unchanged.
    rng = np.random.default_rng(17)
    n = 3000
    P3 = np.ascontiguousarray(
        np.c_[rng.uniform(-3, 3, n), rng.uniform(-2, 2, n), rng.uniform(1, 8, n)].T
    ).astype(np.float32)
    starts = np.array([0, n], dtype=np.int64)
    wh = np.array([[41, 31]], dtype=np.int64)
    intr = np.array([[12.0, 12.0, 20.5, 15.5]], dtype=np.float32)
    img = pk.quantise_image(rng.uniform(0, 1, (31, 41)).astype(np.float32), 32).reshape(-1)
    off = np.zeros(1, dtype=np.int64)
    xb = rng.integers(0, 8, n).astype(np.uint8)
    T = np.stack([[np.eye(4)[:3]]] * 3).astype(np.float32)
    T[1, 0, 0, 3] = np.nan
    T[2, 0, 0, 3] = np.inf  # every point at u = inf
    for soft in (True, False):
        many = np.zeros((3, 8, 32))
        pk.scan_histogram_kernel(P3, xb, starts, T, intr, img, off, wh, soft, many)
        one = np.zeros((1, 8, 32))
        pk.scan_histogram_kernel(P3, xb, starts, T[:1], intr, img, off, wh, soft, one)
        assert one[0].sum() > 1000
        assert np.array_equal(many[0], one[0])
        assert many[1].sum() == 0.0 and many[2].sum() == 0.0


@pytest.mark.parametrize("statistic", ["mi", "chi2", "nid"])
def test_statistic_kernel_matches_numpy(statistic: str) -> None:
    rng = np.random.default_rng(3)
    x = rng.normal(30, 8, 20000).clip(0, 63).astype(int)
    y = (0.5 * x + rng.normal(10, 6, 20000)).clip(0, 63).astype(int)
    h = np.zeros((64, 64))
    np.add.at(h, (x, y), 1.0)
    batch = np.stack([h, h[::-1], np.zeros((64, 64)), np.roll(h, 3, axis=1)])
    bw = silverman_bandwidth(h)
    assert min(bw) > 1e-3
    for weights, smoothed in (
        ((gaussian_kernel_weights(bw[0]), gaussian_kernel_weights(bw[1])),
         smooth_histogram(batch, bw)),
        ((np.ones(1), np.ones(1)), batch),
    ):
        out = np.empty(4)
        mass = np.full(4, np.nan)
        pk.statistic_kernel(batch, *weights, pk.STATISTIC_CODES[statistic], out, mass)
        ref = score(smoothed, statistic)
        assert np.all(np.abs(out - ref) <= 1e-12 * np.maximum(1.0, np.abs(ref)))
        # The raw totals (integer counts here, so exact in any order).
        assert np.array_equal(mass, batch.sum(axis=(1, 2)))
        assert out[2] == 0.0 and ref[2] == 0.0  # an empty histogram
    # A vanishing bandwidth is no smoothing, as in smooth_histogram.
    assert np.array_equal(gaussian_kernel_weights(1e-4), np.ones(1))


def test_packed_votes_do_not_overflow_between_flushes() -> None:
    # The worst case for the packed int64 votes: every point of more than one flush interval
    # (2**18 points) in one cell, each with a fraction close to the largest. The fraction
    # field (44 bits) must not carry into the count before the kernel flushes it: without
    # the flush these fractions would sum past 2**44.
    n = (1 << 18) + 3000
    k = pk.image_frac_bits(8)
    g = (1 << k) - 1  # grey bin 0 + (2**k - 1) / 2**k: lower bin 0, fraction 1 - 2**-k
    img = np.full((30, 40), g, dtype=np.uint16)
    P = np.tile(np.array([[0.1, 0.05, 2.0]], dtype=np.float32), (n, 1))
    xb = np.full(n, 3, dtype=np.uint8)
    intr = np.array([12.0, 12.0, 20.0, 15.0], dtype=np.float32)
    T = np.eye(4, dtype=np.float32)[:3]
    hist = np.zeros((1, 8, 8))
    pk.scan_histogram_kernel(
        np.ascontiguousarray(P.T), xb, np.array([0, n], dtype=np.int64), T[None, None],
        intr[None], img.reshape(-1), np.zeros(1, dtype=np.int64),
        np.array([[40, 30]], dtype=np.int64), True, hist,
    )  # fmt: skip
    assert n * (g << 2 * pk.WEIGHT_BITS) > 1 << 44
    ref = joint_histogram_numpy(P, xb, T, intr, img, 8, 8, True)
    assert hist[0, 3, 0] == n * 2.0**-k and hist[0, 3, 1] == n * (1.0 - 2.0**-k)
    assert hist.sum() == n and np.array_equal(hist[0], ref)


def test_quantised_image_and_fixed_point_samples() -> None:
    # The fixed-point image is the grey value in bins to half a quantum, and the integer
    # bilinear sample is the float one of the same image to the weight rounding (2**-8 px).
    rng = np.random.default_rng(5)
    for ny in (2, 64, 65, 256):
        k = pk.image_frac_bits(ny)
        assert ((ny - 1) << k) <= 65535 and (k == 10 or ((ny - 1) << (k + 1)) > 65535)
        grey = rng.uniform(-0.1, 1.1, (30, 40)).astype(np.float32)
        img = pk.quantise_image(grey, ny)
        err = img / 2.0**k - np.clip(grey, 0, 1) * (ny - 1)
        assert np.max(np.abs(err)) <= 2.0 ** -(k + 1) * 1.0001
        n = 5000
        P = np.c_[rng.uniform(-3, 3, n), rng.uniform(-2, 2, n), rng.uniform(1, 8, n)]
        P = P.astype(np.float32)
        intr = np.array([12.0, 12.0, 20.0, 15.0], dtype=np.float32)
        T = np.eye(4, dtype=np.float32)[:3]
        ok, u, v, g = fixed_point_samples(P, T, intr, img)
        ok2, u2, v2, gf = sample_points(P, T, intr, (img / 2.0**k).astype(np.float32))
        assert np.array_equal(ok, ok2) and ok.sum() > 1000
        assert np.array_equal(u, u2) and np.array_equal(v, v2)
        assert g.min() >= 0 and g.max() <= (ny - 1) << (k + 16)
        # Weight rounding moves the sample by at most 2**-9 px along each axis.
        slope = (ny - 1) * 2.0  # bins per pixel: bounds the image's steepest step
        assert np.max(np.abs(g / 2.0 ** (k + 16) - gf)) <= slope * 2.0**-8 + 1e-3


def test_plain_float_histogram_is_the_fixed_point_statistic() -> None:
    # The float32 baseline (no fixed point) against the kernel's reference on a smooth image
    # with reflectivity that follows it: the same votes, histograms that differ by the
    # quantisation only (2**-11 bin image step, 2**-9 px weight step), and the same smoothed
    # MI to 1e-5 of its value.
    rng = np.random.default_rng(21)
    ny, nx, n = 64, 32, 60_000
    H, W = 120, 160
    yy, xx = np.mgrid[0:H, 0:W].astype(np.float64)
    grey = 0.5 + 0.3 * np.sin(xx / 9.0) * np.cos(yy / 13.0) + 0.15 * np.sin((xx + yy) / 23.0)
    grey = grey.astype(np.float32)
    P = np.c_[rng.uniform(-4, 4, n), rng.uniform(-3, 3, n), rng.uniform(2, 10, n)]
    P = P.astype(np.float32)
    intr = np.array([80.0, 80.0, 80.0, 60.0], dtype=np.float32)
    T = se3.se3_exp(np.array([0.02, -0.01, 0.03, 0.01, -0.02, 0.015]))[:3].astype(np.float32)
    # Reflectivity: the grey value where the point projects, plus noise (MI well above 0).
    T4 = np.eye(4)
    T4[:3] = T
    Pc = se3.transform_points(T4, P.astype(np.float64))
    u = np.clip(80.0 * Pc[:, 0] / Pc[:, 2] + 80.0, 0, W - 1).astype(int)
    v = np.clip(80.0 * Pc[:, 1] / Pc[:, 2] + 60.0, 0, H - 1).astype(int)
    xb = np.clip((grey[v, u] + rng.normal(0, 0.1, n)) * nx, 0, nx - 1).astype(np.uint8)
    img_q = pk.quantise_image(grey, ny)
    img_f = grey * np.float32(ny - 1)
    P3 = np.ascontiguousarray(P.T)
    for soft in (True, False):
        hq = joint_histogram_numpy(P, xb, T, intr, img_q, nx, ny, soft)
        hf = joint_histogram_float(P3, xb, T, intr, img_f, nx, ny, soft)
        total = hq.sum()
        assert total > 50_000 and abs(hf.sum() - total) <= 2.0
        l1 = float(np.abs(hf - hq).sum())
        # Soft: 2e-4 of the mass measured (a sample 0.05 px off would move about 0.1 a
        # vote); hard: only samples within the quantisation of a bin boundary change bin.
        assert l1 <= (1e-3 if soft else 1e-2) * total
        bw = silverman_bandwidth(hq)
        mq = score(smooth_histogram(hq, bw), "mi")
        mf = score(smooth_histogram(hf, bw), "mi")
        assert mq > 0.5 and abs(mf - mq) <= 1e-5 * mq
