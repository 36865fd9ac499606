"""track_features(local_affine_px=r): tracks re-fitted under their neighbours' patch warp."""

from __future__ import annotations

import numpy as np
import pytest


def _texture(rng: np.random.Generator) -> np.ndarray:
    cv2 = pytest.importorskip("cv2")
    g = cv2.GaussianBlur(rng.uniform(0, 255, (240, 320)).astype(np.float32), (0, 0), 1.5)
    return np.clip((g - g.mean()) * 4 + 128, 0, 255).astype(np.float32)


def _apply(H: np.ndarray, uv: np.ndarray) -> np.ndarray:
    q = np.column_stack([uv, np.ones(len(uv))]) @ H.T
    return q[:, :2] / q[:, 2:3]


def test_flow_jacobians_of_an_affine_flow_are_exact():
    """An affine flow field is its own local fit: the points with neighbours around get the
    field's Jacobian to round-off; an isolated point gets none (zero)."""
    from camlidar.optim.handeye_visual_odometry import _local_flow_jacobians

    rng = np.random.default_rng(3)
    uv = np.vstack([rng.uniform(0, 200, (300, 2)), [[600.0, 600.0]]])
    J_true = np.array([[0.04, -0.03], [0.02, 0.05]])
    flow = uv @ J_true.T + [1.5, -0.7]
    J = _local_flow_jacobians(uv, flow, 20.0)
    posed = np.any(J[:-1] != 0.0, axis=(1, 2))
    assert posed.sum() > 290
    assert np.max(np.abs(J[:-1][posed] - J_true)) < 1e-8
    assert np.array_equal(J[-1], np.zeros((2, 2)))


def test_flow_jacobians_resist_a_second_surface():
    """Half the neighbourhood moves differently (a depth edge, 3 px): the Cauchy reweighting
    keeps the Jacobian of the side each point is on within 0.01 (median over the points
    within 10 px of the edge: 0.007), where one pass with the first weights alone is off by
    0.04 (plain least squares: 0.08)."""
    from camlidar.optim.handeye_visual_odometry import _local_flow_jacobians

    rng = np.random.default_rng(4)
    uv = rng.uniform(0, 100, (400, 2))
    J_true = np.array([[0.05, 0.0], [0.0, 0.05]])
    flow = uv @ J_true.T
    far = uv[:, 0] > 50.0
    flow[far] += [3.0, 0.0]  # the far side shifted by 3 px more
    J = _local_flow_jacobians(uv, flow, 15.0)
    J_ls = _local_flow_jacobians(uv, flow, 15.0, iterations=1)
    near_edge = np.abs(uv[:, 0] - 50.0) < 10.0
    assert near_edge.sum() > 50
    err = np.abs(J[near_edge] - J_true).max(axis=(1, 2))
    err_ls = np.abs(J_ls[near_edge] - J_true).max(axis=(1, 2))
    assert float(np.median(err)) < 0.01
    assert float(np.median(err_ls)) > 5 * float(np.median(err))


def test_local_affine_follows_a_slanted_plane():
    """Image 1 is image 0 seen through a homography (a slanted plane seen from a step closer:
    6 % scale and shear plus perspective, so the local warp varies over the image):
    translational patches miss the corners by about a tenth of a pixel (RMS 0.095 px);
    re-fitted under their neighbours' warp they land within a few hundredths (0.028 px), as
    close as the six-parameter affine refinement (0.027 px)."""
    cv2 = pytest.importorskip("cv2")
    from camlidar.optim.handeye_visual_odometry import track_features

    rng = np.random.default_rng(5)
    t = _texture(rng)
    H = np.array([[1.06, 0.06, -8.0], [0.0, 1.06, -7.0], [2e-4, 1e-4, 1.0]])
    g0 = np.clip(t + 0.5, 0, 255).astype(np.uint8)
    g1 = np.clip(cv2.warpPerspective(t, H, (320, 240), flags=cv2.INTER_CUBIC,
                                     borderMode=cv2.BORDER_REFLECT) + 0.5,
                 0, 255).astype(np.uint8)

    def rms(uv0: np.ndarray, uv1: np.ndarray) -> float:
        return float(np.sqrt(np.mean(np.sum((uv1 - _apply(H, uv0)) ** 2, axis=1))))

    kw = {"window": 15, "max_fb_px": 0.25}
    uv0, uv1 = track_features(g0, g1, None, **kw)
    uv0l, uv1l = track_features(g0, g1, None, local_affine_px=20.0, **kw)
    uv0a, uv1a = track_features(g0, g1, None, affine=True, **kw)
    assert uv0l.shape[0] > 0.9 * uv0.shape[0] > 100
    assert rms(uv0, uv1) > 0.08
    assert rms(uv0l, uv1l) < 0.35 * rms(uv0, uv1)
    assert rms(uv0l, uv1l) < 1.5 * rms(uv0a, uv1a)


def test_local_affine_bad_values_raise():
    from camlidar.errors import InputFormatError
    from camlidar.optim.handeye_visual_odometry import track_features

    g = np.clip(_texture(np.random.default_rng(1)) + 0.5, 0, 255).astype(np.uint8)
    for bad in (0.0, -5.0, float("nan"), "wide"):
        with pytest.raises(InputFormatError, match="local_affine_px"):
            track_features(g, g, None, local_affine_px=bad)  # type: ignore[arg-type]
    with pytest.raises(InputFormatError, match="affine"):
        track_features(g, g, None, affine=True, local_affine_px=20.0)


def test_motion_discrete_option_reaches_the_tracker(monkeypatch: pytest.MonkeyPatch):
    """``track_local_affine`` of motion-discrete is the radius its pairs are tracked with
    (off by default), and bad values raise the typed error naming the option before any
    tracking."""
    import camlidar.optim.handeye_visual_odometry as hvo
    from camlidar.errors import InputFormatError
    from camlidar.methods import motion_discrete as md
    from camlidar.methods.registry import get_method, resolve_config
    from camlidar.sim.registry import get_scenario

    ds = get_scenario("motion-lrf").simulate(seed=0, motion="general", steps=4, images=True)
    m = get_method("motion-discrete")
    seen: list[object] = []
    real = hvo.track_features

    def spy(*args: object, **kwargs: object) -> tuple[np.ndarray, np.ndarray]:
        seen.append(kwargs.get("local_affine_px"))
        return real(*args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(hvo, "track_features", spy)
    got = {}
    for value in (None, 20.0):
        cfg = resolve_config(m, {} if value is None else {"track_local_affine": value})
        setup = md.discrete_setup(ds.observations, cfg)
        seen.clear()
        pairs, _ = md.track_pairs(ds.observations, cfg, setup, ds.truth.extrinsics[0].T,
                                  setup.B0)
        assert seen and all(s == value for s in seen)
        got[value] = pairs
    assert len(got[20.0]) == len(got[None]) > 0
    a, b = got[None][0], got[20.0][0]
    assert a.x1.shape != b.x1.shape or not np.array_equal(a.x1, b.x1)
    seen.clear()
    for bad in ({"track_local_affine": 0}, {"track_local_affine": True},
                {"track_local_affine": "wide"},
                {"track_local_affine": 20.0, "track_affine": True}):
        with pytest.raises(InputFormatError, match="track_local_affine"):
            m.calibrate(ds.observations, resolve_config(m, bad), None)
    assert not seen
