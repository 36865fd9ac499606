"""Local-contrast image, block-corrected covariance, and the KITTI case they were made for."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from camlidar.costs.scan_image_cost import (
    HistogramCost,
    PrepCache,
    _edge_image,
    _histogram_image,
    local_contrast,
    prepare_pairs,
)
from camlidar.errors import DegenerateConfigurationError
from camlidar.geometry import se3
from camlidar.optim.crlb import block_inflation


def test_local_contrast_ignores_regions() -> None:
    rng = np.random.default_rng(3)
    tex = rng.uniform(0.0, 0.1, (60, 80)).astype(np.float32)
    c = local_contrast(tex, 4.0)
    assert c.shape == tex.shape and c.dtype == np.float32
    assert 0.0 <= float(c.min()) and float(c.max()) <= 1.0
    # A smooth brightness ramp (a region drifting over the image) hardly changes it.
    ramp = np.linspace(0.0, 0.8, 80, dtype=np.float32)[None, :]
    c2 = local_contrast(tex + ramp, 4.0)
    inner = (slice(12, -12), slice(12, -12))
    assert np.median(np.abs(c2[inner] - c[inner])) < 0.02
    # A flat image has no contrast at all.
    assert np.all(local_contrast(np.full((20, 20), 0.4, np.float32), 3.0) == 0.0)


def test_levels_share_the_blur_free_preparation_bit_for_bit() -> None:
    # The coarse-to-fine levels differ only in the blur: through a cache each image's
    # local contrast and edge magnitude are made once, and every level's image keeps its bits.
    rng = np.random.default_rng(4)
    grey = rng.uniform(0.0, 1.0, (60, 80)).astype(np.float32)
    cache = PrepCache()
    for blur in (0.0, 2.0, 8.0):
        warm = _histogram_image(grey, 4.0, blur, 64, cache)
        assert np.array_equal(warm, _histogram_image(grey, 4.0, blur, 64))
        e_warm = _edge_image(grey, blur, cache)
        assert np.array_equal(e_warm, _edge_image(grey, blur))
        assert len(cache) == 2  # one local contrast, one edge magnitude
    # a level's blur never writes into the kept magnitude
    assert np.array_equal(_edge_image(grey, 0.0, cache), _edge_image(grey, 0.0))
    assert not np.array_equal(_edge_image(grey, 2.0), _edge_image(grey, 0.0))


def test_block_inflation_independent_and_duplicated_votes() -> None:
    rng = np.random.default_rng(0)
    S = rng.normal(size=(20000, 6)) * np.array([1.0, 2.0, 0.5, 3.0, 1.0, 1.5])
    blocks = np.arange(20000) // 10
    info = S.T @ S
    assert abs(block_inflation(info, S, blocks) - 1.0) < 0.1  # independent: the CRLB itself
    # Every vote counted 4 times in its block: 4x the information, no new evidence.
    tau = block_inflation(4.0 * info, np.repeat(S, 4, axis=0), np.repeat(blocks, 4))
    assert abs(tau - 4.0) < 0.4
    with pytest.raises(DegenerateConfigurationError, match="blocks"):
        block_inflation(info, S, np.zeros(20000, dtype=np.int64))


def test_kitti_contrast_mi_prefers_reference_over_ground_tilt(shared_data: Path) -> None:
    from camlidar.io.kitti import read_kitti_raw

    drive = shared_data / "kitti_raw_2011_09_26_drive_0005_deepak3994"
    if not drive.is_dir():
        pytest.skip("drive 0005 not present")
    obs = read_kitti_raw(drive, {"cameras": "2", "frames": "0:20:4"})
    T_ref = obs.nominal
    assert T_ref is not None
    # The pose plain reflectivity-grey MI converged to from every start (about 4 deg about
    # the camera x axis and 55 cm down): the ground tilted and shifted under the image.
    d_bad = np.r_[0.03, -0.56, -0.02, np.radians([-4.1, -0.65, 0.63])]
    Ts = np.stack([T_ref, se3.se3_exp(0.5 * d_bad) @ T_ref, se3.se3_exp(d_bad) @ T_ref])
    pairs = prepare_pairs(obs, T_ref)
    plain = HistogramCost(pairs, "mi")(Ts)
    contrast = HistogramCost(pairs, "mi", contrast_px=6.0)(Ts)
    assert plain[2] > plain[0]  # the bias this guards against
    assert contrast[0] > contrast[1] > contrast[2]
