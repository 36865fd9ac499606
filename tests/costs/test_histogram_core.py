"""Joint-histogram core: hand-computed cases, fused kernel vs numpy reference, statistics."""

from __future__ import annotations

import numpy as np
import pytest

from camlidar.costs import projection_kernel as pk
from camlidar.costs.reference import edge_sums_numpy, joint_histogram_numpy
from camlidar.costs.scan_image_cost import (
    EdgeCost,
    HistogramCost,
    PreparedPairs,
    prepare_pairs,
    range_edge_weights,
)
from camlidar.costs.statistics import (
    chi_square,
    mutual_information,
    normalised_information_distance,
    silverman_bandwidth,
    smooth_histogram,
)
from camlidar.data.scan_image import ScanImageFrame, ScanImageObservations
from camlidar.data.sensors import Image, PointCloud
from camlidar.errors import InputFormatError, InsufficientDataError
from camlidar.geometry import se3
from camlidar.geometry.camera import PinholeCamera

I34 = np.eye(4, dtype=np.float32)[:3]
INTR = np.array([10.0, 10.0, 0.0, 0.0], dtype=np.float32)  # u = 10 x / z, v = 10 y / z


def _kernel(P, xb, img, T, nx, ny, soft):
    M = T.shape[0]
    hist = np.zeros((M, nx, ny))
    pk.scan_histogram_kernel(
        np.ascontiguousarray(P.T),
        xb,
        np.array([0, len(P)], dtype=np.int64),
        T[:, None],
        INTR[None],
        img.reshape(-1),
        np.array([0], dtype=np.int64),
        np.array([[img.shape[1], img.shape[0]]], dtype=np.int64),
        soft,
        hist,
    )
    return hist


def test_hand_computed_histogram() -> None:
    # Images are uint16 fixed point, 2**-k bin units (k = 10 at 2 bins).
    assert pk.image_frac_bits(2) == 10
    img = np.zeros((4, 4), dtype=np.uint16)
    img[:, 2] = 1024  # column u = 2 has grey bin 1
    # At z = 1: u = 10 x. Points at u = 1 (grey 0), u = 2 (grey 1), u = 1.5 (grey 0.5),
    # one behind the camera, one outside the image, one closer than ZMIN.
    P = np.array(
        [
            [0.1, 0.1, 1.0],
            [0.2, 0.1, 1.0],
            [0.15, 0.1, 1.0],
            [0.1, 0.1, -1.0],
            [0.9, 0.1, 1.0],
            [0.001, 0.001, 0.01],
        ],
        dtype=np.float32,
    )
    xb = np.array([0, 1, 1, 0, 0, 0], dtype=np.uint8)
    soft = joint_histogram_numpy(P, xb, I34, INTR, img, 2, 2, soft=True)
    assert np.array_equal(soft, [[1.0, 0.0], [0.5, 1.5]])
    hard = joint_histogram_numpy(P, xb, I34, INTR, img, 2, 2, soft=False)
    assert np.array_equal(hard, [[1.0, 0.0], [0.0, 2.0]])  # 0.5 rounds up
    for s, ref in ((True, soft), (False, hard)):
        assert np.array_equal(_kernel(P, xb, img, I34[None], 2, 2, s)[0], ref)


def test_kernel_matches_numpy_reference() -> None:
    rng = np.random.default_rng(1)
    n = 20000
    P = np.c_[rng.uniform(-3, 3, n), rng.uniform(-2, 2, n), rng.uniform(-1, 8, n)]
    P = P.astype(np.float32)
    grey = rng.uniform(0, 1, (30, 40)).astype(np.float32)
    grey[:4, :4] = 1.0  # the top value votes wholly into the top bin
    grey[4:8, :4] = 0.0
    img = pk.quantise_image(grey, 32)
    assert img.dtype == np.uint16 and img.max() == 31 << pk.image_frac_bits(32)
    xb = rng.integers(0, 32, n).astype(np.uint8)
    intr = np.array([12.0, 12.0, 20.0, 15.0], dtype=np.float32)
    T = np.stack([se3.se3_exp(rng.normal(0, 0.05, 6))[:3] for _ in range(5)]).astype(np.float32)
    for soft in (True, False):
        hist = np.zeros((5, 32, 32))
        pk.scan_histogram_kernel(
            np.ascontiguousarray(P.T),
            xb,
            np.array([0, n], dtype=np.int64),
            T[:, None],
            intr[None],
            img.reshape(-1),
            np.array([0], dtype=np.int64),
            np.array([[40, 30]], dtype=np.int64),
            soft,
            hist,
        )
        for m in range(5):
            ref = joint_histogram_numpy(P, xb, T[m], intr, img, 32, 32, soft)
            assert ref.sum() > 1000
            # Every vote is a multiple of 2**-26, so the sums are exact in any order.
            assert np.array_equal(hist[m], ref)
            assert ref[:, -1].sum() > 1 and ref[:, 0].sum() > 1
    w = rng.uniform(0, 1, n).astype(np.float32)
    w[::3] = 0

    def edge_sums(T_m: np.ndarray) -> np.ndarray:
        out = np.zeros((T_m.shape[0], 2))
        pk.edge_kernel(
            np.ascontiguousarray(P.T),
            w,
            np.array([0, n], dtype=np.int64),
            T_m[:, None],
            intr[None],
            grey.reshape(-1),
            np.array([0], dtype=np.int64),
            np.array([[40, 30]], dtype=np.int64),
            out,
        )
        return out

    out = edge_sums(T)
    for m in range(5):
        s, t = edge_sums_numpy(P, w, T[m], intr, grey)
        assert abs(out[m, 0] - s) < 1e-6 * max(1.0, abs(s)) and abs(out[m, 1] - t) < 1e-6 * t
        # each candidate's sums are its own, over chunks of points, whatever its company
        assert np.array_equal(edge_sums(T[m : m + 1])[0], out[m])
    # a non-finite candidate counts no point, and the others' sums keep their bits
    T_bad = np.concatenate([T[:2], np.full((1, 3, 4), np.nan, dtype=np.float32), T[2:]])
    with_bad = edge_sums(T_bad)
    assert np.array_equal(with_bad[2], [0.0, 0.0])
    assert np.array_equal(np.delete(with_bad, 2, axis=0), out)


@pytest.mark.parametrize("ny", [64, 128, 512])
def test_both_stage_2_paths_give_the_reference_votes(ny: int) -> None:
    # The scalar vote loop and the gathered stage 2 (which path a kernel version takes
    # depends on the CPU), for one candidate and several, soft and hard votes: the numpy
    # reference's histograms, bit for bit; 64 and 128 grey bins take constant-width
    # versions (fb 26, 25), 512 the general one.
    import numba

    @numba.njit(cache=False)
    def scan(P3, xb, starts, T, intr, img, off, wh, soft, hist, gathered, fbc):  # type: ignore[no-untyped-def]
        pk._scan_body(P3, xb, starts, T, intr, img, off, wh, soft, hist, gathered, fbc)

    rng = np.random.default_rng(4)
    n = 5000
    P = np.c_[rng.uniform(-3, 3, n), rng.uniform(-2, 2, n), rng.uniform(-1, 8, n)]
    P = P.astype(np.float32)
    img = pk.quantise_image(rng.uniform(0, 1, (30, 40)).astype(np.float32), ny)
    xb = rng.integers(0, 16, n).astype(np.uint8)
    intr = np.array([12.0, 12.0, 20.0, 15.0], dtype=np.float32)
    T = np.stack([se3.se3_exp(rng.normal(0, 0.05, 6))[:3] for _ in range(3)]).astype(np.float32)
    fb = pk.image_frac_bits(ny) + 2 * pk.WEIGHT_BITS
    fbc = fb if fb in (24, 25, 26) else 0
    assert (fbc == 0) == (ny > 256)
    for soft in (True, False):
        refs = [joint_histogram_numpy(P, xb, T[m], intr, img, 16, ny, soft) for m in range(3)]
        assert min(r.sum() for r in refs) > 500
        for Tm, want in ((T[:1], refs[:1]), (T, refs)):
            for gathered in (False, True):
                hist = np.zeros((len(Tm), 16, ny))
                scan(np.ascontiguousarray(P.T), xb, np.array([0, n], dtype=np.int64),
                     Tm[:, None], intr[None], img.reshape(-1), np.array([0], dtype=np.int64),
                     np.array([[40, 30]], dtype=np.int64), soft, hist, gathered, fbc)
                assert all(np.array_equal(h, r) for h, r in zip(hist, want, strict=True))


@pytest.mark.parametrize("avx512", [True, False])
def test_vector_gathers_read_the_indexed_pixels(avx512: bool, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    # The kernels' 16-lane gathers: hardware gathers where the CPU has AVX-512, else 16
    # scalar reads (forced here by compiling as if the CPU had none); the same pixels.
    import numba

    if avx512:
        if not pk.kernels_use_avx512():
            pytest.skip("this CPU has no AVX-512: only the scalar reads can run")
    else:
        monkeypatch.setattr(pk, "_target_has_avx512", lambda context: False)

    @numba.njit(cache=False)
    def floats(im, Q, d, out):  # type: ignore[no-untyped-def]
        for r in range(0, Q.shape[0], 16):
            pk._gather_floats(im, Q, r, d, out)

    @numba.njit(cache=False)
    def pairs(im, Q, W, below):  # type: ignore[no-untyped-def]
        for r in range(0, Q.shape[0], 16):
            pk._gather_pixel_pairs(im, Q, r, W, below)

    rng = np.random.default_rng(5)
    im = rng.uniform(0, 1, 500).astype(np.float32)
    Q = rng.integers(0, 490, 64).astype(np.int32)
    for d in (0, 1, 9):
        out = np.full(64, -1.0, dtype=np.float32)
        floats(im, Q, d, out)
        assert np.array_equal(out, im[Q + d])
    # uint16 pixel pairs: the 32 bits at pixel q are pixels q (low half) and q + 1
    im16 = rng.integers(0, 1 << 16, 500).astype(np.uint16)
    top = Q.copy()
    below = np.zeros(64, dtype=np.uint32)
    pairs(im16, top, 9, below)
    pair = im16[:-1].astype(np.uint32) | (im16[1:].astype(np.uint32) << 16)
    assert np.array_equal(top.view(np.uint32), pair[Q])
    assert np.array_equal(below, pair[Q + 9])
    for f in (floats, pairs):
        llvm = next(iter(f.inspect_llvm().values()))
        assert ("llvm.x86.avx512.gather" in llvm) == avx512


def test_statistics_hand_values() -> None:
    diag = np.array([[1.0, 0.0], [0.0, 1.0]])
    flat = np.ones((2, 2))
    assert abs(mutual_information(diag) - np.log(2)) < 1e-12
    assert abs(mutual_information(flat)) < 1e-12
    assert abs(normalised_information_distance(diag)) < 1e-12
    assert abs(normalised_information_distance(flat) - 1.0) < 1e-12
    assert abs(chi_square(diag) - 1.0) < 1e-12
    assert abs(chi_square(flat)) < 1e-12
    h = np.array([[3.0, 1.0, 0.0], [1.0, 2.0, 2.0]])
    p = h / h.sum()
    px, py = p.sum(1), p.sum(0)
    mi = sum(
        p[i, j] * np.log(p[i, j] / (px[i] * py[j]))
        for i in range(2)
        for j in range(3)
        if p[i, j] > 0
    )
    hxy = -sum(v * np.log(v) for v in p.ravel() if v > 0)
    assert abs(mutual_information(h) - mi) < 1e-12
    assert abs(normalised_information_distance(h) - (hxy - mi) / hxy) < 1e-12
    batch = np.stack([h, diag[:, [0, 1, 1]], np.zeros((2, 3))])
    assert np.allclose(mutual_information(batch)[:1], mi) and mutual_information(batch)[2] == 0


def test_smoothing_keeps_mass_and_bandwidth_follows_data() -> None:
    rng = np.random.default_rng(2)
    x = rng.normal(16, 3, 5000).clip(0, 31).astype(int)
    y = rng.normal(10, 1, 5000).clip(0, 31).astype(int)
    h = np.zeros((32, 32))
    np.add.at(h, (x, y), 1.0)
    bx, by = silverman_bandwidth(h)
    assert abs(bx / by - 3.0) < 0.5  # proportional to the spread of each axis
    assert abs(bx - 1.06 * 3 * 5000**-0.2) < 0.3
    s = smooth_histogram(h)
    assert abs(s.sum() - h.sum()) < 1e-6 and s.max() < h.max()


def _plane_obs(
    reflectivity: bool = True, behind: bool = False
) -> tuple[ScanImageObservations, np.ndarray]:
    """A textured wall 6 m ahead seen by a 80x60 camera; the cloud samples the same texture."""
    rng = np.random.default_rng(4)
    cam = PinholeCamera.from_fov(80, 60, 70.0, "cam0")
    v, u = np.mgrid[0:60, 0:80]
    tex = lambda a, b: 0.5 + 0.4 * np.sin(a * 1.3) * np.cos(b * 1.7)  # noqa: E731
    xs = (u - 40) / cam.fx * 6.0
    ys = (v - 30) / cam.fy * 6.0
    img = Image((tex(xs, ys) * 255).astype(np.uint8), frame="cam0")
    pts_cam = np.c_[rng.uniform(-4, 4, 6000), rng.uniform(-3, 3, 6000), np.full(6000, 6.0)]
    refl = tex(pts_cam[:, 0], pts_cam[:, 1]) + rng.normal(0, 0.02, 6000)
    T_cam_lidar = se3.transform_from_xyz_rpy([0.1, -0.2, 0.05, -1.57, 0.0, -1.57])
    P_lidar = se3.transform_points(se3.inverse(T_cam_lidar), pts_cam)
    if behind:
        P_lidar = se3.transform_points(se3.inverse(T_cam_lidar), pts_cam * [1, 1, -1])
    cloud = PointCloud(P_lidar, refl if reflectivity else None)
    obs = ScanImageObservations(
        (cam,), (np.eye(4),), (ScanImageFrame(cloud, (img,), "0"),), nominal=T_cam_lidar
    )
    return obs, T_cam_lidar


@pytest.mark.parametrize("statistic", ["mi", "chi2", "nid"])
def test_costs_peak_at_truth(statistic: str) -> None:
    obs, T = _plane_obs()
    pairs = prepare_pairs(obs, T)
    cost = HistogramCost(pairs, statistic, bins=32)
    ref = HistogramCost(pairs, statistic, bins=32, use_numba=False)
    shifts = [se3.se3_exp(np.r_[d, 0, 0, 0, 0, 0]) @ T for d in (0.0, 0.1, -0.1, 0.3)]
    Ts = np.stack(shifts)
    s = cost(Ts)
    assert np.max(np.abs(s - ref(Ts))) < 1e-6
    assert np.argmax(s) == 0 and s[0] > s[3]


@pytest.mark.parametrize(("bins", "soft"), [(2, True), (256, True), (256, False)])
def test_fused_cost_equals_numpy_cost(bins: int, soft: bool) -> None:
    obs, T = _plane_obs()
    pairs = prepare_pairs(obs, T)
    Ts = np.stack([se3.se3_exp(np.r_[d, 0, 0, 0, 0.01, 0]) @ T for d in (0.0, 0.1, -0.3)])
    for stat in ("mi", "chi2", "nid"):
        fused = HistogramCost(pairs, stat, bins=bins, soft=soft, blur_px=1.0)
        plain = HistogramCost(pairs, stat, bins=bins, soft=soft, blur_px=1.0, use_numba=False)
        assert np.array_equal(fused.histograms(Ts), plain.histograms(Ts))
        assert np.allclose(fused(Ts), plain(Ts), rtol=1e-11, atol=1e-13)


def test_bad_inputs_raise() -> None:
    obs, T = _plane_obs(behind=True)
    with pytest.raises(InsufficientDataError, match="no lidar point"):
        prepare_pairs(obs, T)
    obs, T = _plane_obs(reflectivity=False)
    with pytest.raises(InsufficientDataError, match="reflectivity"):
        HistogramCost(prepare_pairs(obs, T), "mi")
    # A flat wall sampled along sweep lines has no range jumps: nothing for the edge cost.
    gx, gy = np.meshgrid(np.linspace(-4, 4, 200), np.linspace(-3, 3, 30))
    wall = np.c_[gx.ravel(), gy.ravel(), np.full(gx.size, 6.0)]
    flat = PointCloud(se3.transform_points(se3.inverse(T), wall))
    obs2 = ScanImageObservations(
        obs.cameras, obs.T_cam_rig, (ScanImageFrame(flat, obs.frames[0].images, "0"),)
    )
    with pytest.raises(InsufficientDataError, match="discontinuities"):
        EdgeCost(prepare_pairs(obs2, T))
    # The kernels sample 2 x 2 neighbourhoods: a one-row image is refused, not read past.
    row = Image(np.full((1, 80), 128, dtype=np.uint8), frame="cam0")
    obs3 = ScanImageObservations(
        (PinholeCamera.from_fov(80, 1, 70.0, "cam0"),), obs.T_cam_rig,
        (ScanImageFrame(obs.frames[0].cloud, (row,), "0"),),
    )
    with pytest.raises(InputFormatError, match="at least 2 x 2 pixels"):
        prepare_pairs(obs3, T)


def test_range_edge_weights() -> None:
    # One sweep line: a near object (2 m) in front of a far wall (10 m).
    az = np.radians(np.arange(-10, 10, 0.5))
    r = np.where(np.abs(az) < np.radians(2.1), 2.0, 10.0)
    xyz = np.c_[r * np.cos(az), r * np.sin(az), np.zeros_like(r)]
    w = range_edge_weights(xyz)
    near_edges = np.flatnonzero(w > 0)
    assert np.allclose(r[near_edges], 2.0) and len(near_edges) == 2
    assert np.allclose(w[near_edges], np.sqrt(8.0), atol=1e-5)
    order = np.random.default_rng(0).permutation(len(r))
    w2 = range_edge_weights(xyz[order], ring=np.zeros(len(r), dtype=np.int64))
    assert np.allclose(w2, w[order])


def test_pair_transforms_compose_camera_and_candidate() -> None:
    # Each pair's float32 T_cam_lidar is T_cam_rig of its camera times the candidate.
    obs, T = _plane_obs()
    pairs = prepare_pairs(obs, T)
    rng = np.random.default_rng(4)
    T_cam_rig = np.stack([se3.se3_exp(rng.normal(0, 0.2, 6)) for _ in range(2)])
    two_cams = PreparedPairs(
        pairs.P, pairs.intensity, pairs.weight, np.array([0, 5, 9, 12]), np.array([1, 0, 1]),
        np.tile(pairs.intr, (3, 1)), [pairs.grey[0]] * 3, T_cam_rig, ["a", "b", "c"],
    )  # fmt: skip
    cands = np.stack([se3.se3_exp(rng.normal(0, 0.3, 6)) for _ in range(4)])
    got = two_cams.pair_transforms(cands)
    assert got.shape == (4, 3, 3, 4) and got.dtype == np.float32
    for m in range(4):
        for k, c in enumerate((1, 0, 1)):
            want = (T_cam_rig[c] @ cands[m])[:3].astype(np.float32)
            assert np.array_equal(got[m, k], want)


def test_with_intensity_swaps_the_reflectivity_of_the_same_points() -> None:
    # Two frames, part of each cloud outside the view: the swapped reflectivity belongs to
    # the kept points, and a second preparation of the other observations gives the same.
    import dataclasses

    from camlidar.errors import InputFormatError

    obs, T = _plane_obs()
    fr = obs.frames[0]
    far = se3.transform_points(se3.inverse(T), np.array([[50.0, 0.0, 6.0], [0.0, 0.0, -6.0]]))
    cloud = PointCloud(np.r_[far, fr.cloud.xyz], np.r_[0.1, 0.2, fr.cloud.intensity])
    two = dataclasses.replace(obs, frames=(fr, dataclasses.replace(fr, cloud=cloud)))
    pairs = prepare_pairs(two, T)
    assert pairs.source is not None and pairs.P.shape[0] < 2 * 6000 + 2
    flipped = [dataclasses.replace(f.cloud, intensity=1.0 - f.cloud.intensity) for f in two.frames]
    other = dataclasses.replace(two, frames=tuple(
        dataclasses.replace(f, cloud=c) for f, c in zip(two.frames, flipped, strict=True)))
    swapped = pairs.with_intensity(other)
    assert np.array_equal(swapped.intensity, prepare_pairs(other, T).intensity)
    assert np.array_equal(swapped.intensity, 1.0 - pairs.intensity)
    assert swapped.P is pairs.P
    with pytest.raises(InputFormatError):
        pairs.with_intensity(obs)  # one frame: fewer points than the pairs
