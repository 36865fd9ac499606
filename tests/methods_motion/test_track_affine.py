"""track_features(affine=True): Lucas-Kanade under an affine patch warp."""

from __future__ import annotations

import numpy as np
import pytest


def _texture(rng: np.random.Generator) -> np.ndarray:
    cv2 = pytest.importorskip("cv2")
    g = cv2.GaussianBlur(rng.uniform(0, 255, (240, 320)).astype(np.float32), (0, 0), 1.5)
    return np.clip((g - g.mean()) * 4 + 128, 0, 255).astype(np.float32)


def test_affine_refine_follows_a_sheared_and_scaled_patch():
    """Image 1 is image 0 scaled by 6 % and sheared by 0.06 (a slanted surface seen from a
    step closer): translational patches miss the corners by about a tenth of a pixel where the
    texture's gradients are unbalanced (RMS 0.13 px), the affine refinement lands within a
    few hundredths (0.016 px)."""
    cv2 = pytest.importorskip("cv2")
    from camlidar.optim.handeye_visual_odometry import track_features

    rng = np.random.default_rng(5)
    t = _texture(rng)
    M = np.array([[1.06, 0.06, 0.0], [0.0, 1.06, 0.0]])
    c = np.array([160.0, 120.0])
    M[:, 2] = c - M[:, :2] @ c + [1.7, -0.8]
    g0 = np.clip(t + 0.5, 0, 255).astype(np.uint8)
    g1 = np.clip(cv2.warpAffine(t, M, (320, 240), flags=cv2.INTER_CUBIC,
                                borderMode=cv2.BORDER_REFLECT) + 0.5, 0, 255).astype(np.uint8)

    def err(uv0: np.ndarray, uv1: np.ndarray) -> np.ndarray:
        return np.linalg.norm(uv1 - (uv0 @ M[:, :2].T + M[:, 2]), axis=1)

    kw = {"window": 15, "max_fb_px": 0.25}
    uv0, uv1 = track_features(g0, g1, None, **kw)
    uv0a, uv1a = track_features(g0, g1, None, affine=True, **kw)
    e, ea = err(uv0, uv1), err(uv0a, uv1a)
    assert uv0a.shape[0] > 0.9 * uv0.shape[0] > 100
    assert float(np.sqrt(np.mean(ea**2))) < 0.3 * float(np.sqrt(np.mean(e**2)))
    assert float(np.median(ea)) < 0.05


def test_motion_discrete_option_reaches_the_tracker(monkeypatch: pytest.MonkeyPatch):
    """``track_affine`` of motion-discrete is what its pairs are tracked with, and it is
    checked like the method's other flags."""
    import camlidar.optim.handeye_visual_odometry as hvo
    from camlidar.errors import InputFormatError
    from camlidar.methods import motion_discrete as md
    from camlidar.methods.registry import get_method, resolve_config
    from camlidar.sim.registry import get_scenario

    ds = get_scenario("motion-lrf").simulate(seed=0, motion="general", steps=4, images=True)
    m = get_method("motion-discrete")
    seen: list[bool] = []
    real = hvo.track_features

    def spy(*args: object, **kwargs: object) -> tuple[np.ndarray, np.ndarray]:
        seen.append(bool(kwargs.get("affine", False)))
        return real(*args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(hvo, "track_features", spy)
    got = {}
    for flag in (False, True):
        cfg = resolve_config(m, {"track_affine": flag})
        setup = md.discrete_setup(ds.observations, cfg)
        X = ds.truth.extrinsics[0].T
        seen.clear()
        pairs, _ = md.track_pairs(ds.observations, cfg, setup, X, setup.B0)
        assert seen and all(s is flag for s in seen)
        got[flag] = pairs
    assert len(got[True]) == len(got[False]) > 0
    # The refinement moves the second-image points.
    a, b = got[False][0], got[True][0]
    assert not np.array_equal(a.x1, b.x1) or a.x1.shape != b.x1.shape
    with pytest.raises(InputFormatError, match="track_affine"):
        resolve_config(m, {"track_affine": "yes"})
