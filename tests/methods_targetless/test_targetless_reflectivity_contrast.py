"""The reflectivity's local contrast (option reflectivity_contrast) and the bias it removes."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from camlidar.costs.reflectivity_contrast import reflectivity_contrast
from camlidar.costs.scan_image_cost import prepare_pairs
from camlidar.errors import InputFormatError
from camlidar.methods.registry import get_method, resolve_config
from camlidar.methods.targetless import (
    default_config,
    make_cost,
    reflectivity_contrast_observations,
)
from camlidar.optim.pose_search import PoseChart
from camlidar.sim.spinning_lidar import draw_spinning_lidar, spinning_lidar_scene


def _sweep_grid(n_rings: int = 16, n_az: int = 720) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3) points of a spinning-lidar sweep at 10 m and their (N,) ring indices."""
    el = np.radians(np.linspace(-15.0, 15.0, n_rings))
    az = 2.0 * np.pi * np.arange(n_az) / n_az
    A, E = np.meshgrid(az, el, indexing="xy")
    d = np.stack([np.cos(E) * np.cos(A), np.cos(E) * np.sin(A), np.sin(E)], axis=-1)
    ring = np.broadcast_to(np.arange(n_rings)[:, None], A.shape)
    return 10.0 * d.reshape(-1, 3), ring.reshape(-1).astype(np.int64)


def test_contrast_cancels_a_smooth_incidence_factor() -> None:
    xyz, ring = _sweep_grid()
    rng = np.random.default_rng(0)
    albedo = np.clip(0.5 + 0.2 * rng.normal(size=ring.size), 0.0, 1.0)
    az = np.arctan2(xyz[:, 1], xyz[:, 0])
    # cos(incidence)-like factor, smooth over the sweep: 0.15 .. 0.95
    factor = 0.55 + 0.2 * np.cos(az) + 0.2 * ring / ring.max()
    sigma = np.radians(1.5)
    c_albedo = reflectivity_contrast(xyz, albedo, ring, sigma)
    c_seen = reflectivity_contrast(xyz, albedo * factor, ring, sigma)
    assert np.all((c_seen >= 0) & (c_seen <= 1))
    # The raw intensity tracks the factor; its contrast tracks the albedo alone.
    assert np.corrcoef(albedo * factor, factor)[0, 1] > 0.4
    assert abs(np.corrcoef(c_seen, factor)[0, 1]) < 0.05
    assert np.corrcoef(c_seen, c_albedo)[0, 1] > 0.98
    # Independent of the intensity unit; the storage order's sweep lines stand in for rings.
    np.testing.assert_allclose(reflectivity_contrast(xyz, 255.0 * albedo * factor, ring, sigma),
                               c_seen, atol=1e-5)
    no_ring = reflectivity_contrast(xyz, albedo * factor, None, sigma)
    assert np.corrcoef(no_ring, c_seen)[0, 1] > 0.98


def test_contrast_keeps_nan_and_flat_and_rejects_unordered_clouds() -> None:
    xyz, ring = _sweep_grid(n_rings=8, n_az=90)
    r = np.full(ring.size, 0.3)
    r[5] = np.nan
    c = reflectivity_contrast(xyz, r, ring, np.radians(2.0))
    assert np.isnan(c[5]) and np.all(c[np.arange(c.size) != 5] == 0.0)
    # 600 lines: not a sweep stored line after line
    with pytest.raises(InputFormatError, match="ring indices"):
        reflectivity_contrast(xyz[:600], r[:600], np.arange(600), np.radians(2.0))


def test_option_is_checked_and_off_keeps_the_raw_reflectivity() -> None:
    m = get_method("mi")
    with pytest.raises(InputFormatError, match="reflectivity_contrast"):
        resolve_config(m, {"reflectivity_contrast": 1})
    assert default_config("mi")["reflectivity_contrast"] is True
    scene = spinning_lidar_scene(3, scene="garage", n_scans=1, width=160, height=48)
    obs = draw_spinning_lidar(scene, 0).observations
    off = reflectivity_contrast_observations(obs, {**default_config("mi"),
                                                   "reflectivity_contrast": False})
    plain = reflectivity_contrast_observations(obs, {**default_config("mi"), "contrast_px": 0.0})
    assert off is obs and plain is obs
    on = reflectivity_contrast_observations(obs, default_config("mi"))
    c = on.frames[0].cloud.intensity
    assert c is not None and c.min() == 0.0 and c.max() == 1.0
    np.testing.assert_array_equal(on.frames[0].cloud.xyz, obs.frames[0].cloud.xyz)


def test_noise_free_street_peaks_at_the_truth_along_the_ridge() -> None:
    # Noise-free street (no range, reflectivity or pixel noise): MI along the coupled
    # translation-down / pitch direction that keeps points ~10 m deep fixed in the image
    # (1 unit = 8.6 mm down and 0.051 deg pitch). Against the raw reflectivity its peak sits
    # 0.5 units (~5 mm / 0.03 deg) off the truth, the sign of the bias of the simulated
    # study; against the reflectivity's local contrast it sits at the truth.
    # (Noise switched off after the ray casting, which keeps the stream of draws, so the
    # street is the one of the default noise levels. Over streets 10000-10009 the peak is
    # at -0.11 .. +1.04 units, mean +0.41, against the raw reflectivity and at -0.17 ..
    # +0.38, mean +0.01, against its local contrast; this street is a typical one.)
    scene = spinning_lidar_scene(10001, scene="street", n_scans=10, width=414, height=125)
    rig = dataclasses.replace(scene.rig,
                              model=dataclasses.replace(scene.rig.model, range_sigma=0.0))
    quiet = dataclasses.replace(scene, rig=rig, reflectivity_noise=0.0, image_noise=0.0)
    obs = draw_spinning_lidar(quiet, 0).observations
    T_true = scene.T_cam0_lidar
    ridge = np.array([0.0, 0.857, 0.0, 0.514, 0.0, 0.0])
    ts = np.linspace(-1.2, 1.2, 25)
    peaks = {}
    for on in (True, False):
        cfg = {**default_config("mi"), "reflectivity_contrast": on}
        o = reflectivity_contrast_observations(obs, cfg)
        cost = make_cost("mi", prepare_pairs(o, T_true), cfg, 0.0)
        v = PoseChart(T_true).evaluate(cost, np.outer(ts, ridge))
        k = int(np.clip(np.argmax(v), 3, ts.size - 4))
        c = np.polyfit(ts[k - 3:k + 4], v[k - 3:k + 4], 2)
        peaks[on] = -c[1] / (2.0 * c[0])
    assert abs(peaks[True]) < 0.15 and peaks[False] > 0.4, peaks
