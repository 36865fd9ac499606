"""Simulated camera and lidars: exact ranges and depths, cross-sensor consistency, determinism."""

from __future__ import annotations

import numpy as np
import pytest

from camlidar.data.sensors import PointCloud
from camlidar.data.trajectory import Trajectory
from camlidar.errors import InputFormatError
from camlidar.geometry import se3
from camlidar.geometry.camera import PinholeCamera
from camlidar.sim.camera_sim import pixel_hits, render
from camlidar.sim.lidar_sim import LrfModel, SpinningLidarModel, pushbroom_scans
from camlidar.sim.raycast import raycast
from camlidar.sim.scene import Scene, quad, street_scene
from camlidar.sim.textures import CheckerTexture, ConstantTexture, Texture

# Camera optical axes (x right, y down, z forward) expressed in a body frame (x fwd, z up).
R_BODY_CAM = np.column_stack([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])


def _wall_x(x: float, texture: Texture | None = None, size: float = 40.0) -> Scene:
    """Quad in the plane world x = ``x``, uv = (y, z)."""
    T = np.eye(4)
    T[:3, :3] = np.column_stack([[0, 1.0, 0], [0, 0, 1.0], [1.0, 0, 0]])
    T[:3, 3] = [x, 0, 0]
    return quad(T, size, size, texture or ConstantTexture(0.6), surface_id=3)


def _camera(w: int = 64, h: int = 48, f: float = 50.0) -> PinholeCamera:
    K = np.array([[f, 0, (w - 1) / 2], [0, f, (h - 1) / 2], [0, 0, 1.0]])
    return PinholeCamera(K, np.zeros(5), w, h, "cam0")


def test_lrf_recovers_wall_distance() -> None:
    lrf = LrfModel(fov_deg=90.0, step_deg=1.0, range_sigma=0.0)
    s = _wall_x(4.0)
    scan = lrf.scan(s, np.eye(4), np.random.default_rng(0), stamp=2.0)
    assert scan.angles.size == 91 and scan.frame == "lrf"
    np.testing.assert_allclose(scan.ranges, 4.0 / np.cos(scan.angles), rtol=0, atol=1e-12)
    np.testing.assert_allclose(scan.points()[:, 0], 4.0, atol=1e-12)
    assert scan.point_times is not None and scan.point_times[0] == 2.0
    np.testing.assert_allclose(np.diff(scan.point_times), 0.025 / 360.0, rtol=1e-9)
    # Intensity = albedo * cos(incidence).
    assert scan.intensities is not None
    np.testing.assert_allclose(scan.intensities, 0.6 * np.cos(scan.angles), atol=1e-12)
    noisy = LrfModel(fov_deg=90.0, step_deg=0.1, range_sigma=0.01).scan(
        s, np.eye(4), np.random.default_rng(1)
    )
    err = noisy.ranges - 4.0 / np.cos(noisy.angles)
    assert abs(err.mean()) < 0.002 and 0.008 < err.std() < 0.012


def test_lrf_misses_and_limits_are_nan() -> None:
    lrf = LrfModel.hokuyo_utm30lx()
    assert lrf.angles.size == 1081
    scan = lrf.scan(_wall_x(4.0, size=4.0), np.eye(4), np.random.default_rng(0))
    assert np.isnan(scan.ranges[np.abs(scan.angles) > np.pi / 2]).all()
    far = lrf.scan(_wall_x(40.0), np.eye(4), np.random.default_rng(0))
    assert np.isnan(far.ranges).all()  # beyond 30 m


def test_render_depth_and_values_of_frontal_plane() -> None:
    cam = _camera()
    T_world_cam = se3.make_transform(R_BODY_CAM, [0.0, 0.0, 0.0])
    s = _wall_x(5.0, ConstantTexture(0.4))
    img, depth = render(s, cam, T_world_cam)
    np.testing.assert_allclose(depth, 5.0, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(img.pixels, round(0.4 * 255))
    assert img.frame == "cam0" and img.pixels.dtype == np.uint8
    # Light along the normal: full shading; light at 90 deg: ambient only.
    lit, _ = render(s, cam, T_world_cam, light_dir_world=[-1.0, 0, 0], ambient=0.3)
    np.testing.assert_array_equal(lit.pixels, round(0.4 * 255))
    side, _ = render(s, cam, T_world_cam, light_dir_world=[0, 1.0, 0], ambient=0.3, gain=2.0)
    np.testing.assert_array_equal(side.pixels, round(2.0 * 0.4 * 0.3 * 255))
    empty, d_empty = render(Scene.empty(), cam, T_world_cam, background=0.2)
    assert np.isinf(d_empty).all() and (empty.pixels == round(0.2 * 255)).all()


def test_render_checker_and_supersampled_edge() -> None:
    cam = _camera(w=65, h=49, f=50.0)  # principal point on the centre pixel (32, 24)
    T_world_cam = se3.make_transform(R_BODY_CAM, [0.0, 0.0, 0.0])
    # Squares of 1 m at 5 m: 10 px each; one corner on the optical axis.
    s = _wall_x(5.0, CheckerTexture(1.0, dark=0.0, light=1.0))
    img, _ = render(s, cam, T_world_cam)
    p = img.pixels.astype(int)
    # Wall uv = (world y, world z); image u grows with -y, v with -z.
    # Pixel (u=36, v=28): y = -0.4, z = -0.4 -> cell (-1, -1) light.
    assert p[28, 36] == 255 and p[28, 28] == 0 and p[20, 28] == 255
    # The centre column straddles the edge y = 0: 2x2 samples split half and half.
    ss, _ = render(s, cam, T_world_cam, supersample=2)
    assert ss.pixels[28, 32] in (127, 128)
    assert ss.pixels[28, 36] == 255


def test_lidar_points_land_on_pixels_with_same_depth_and_surface() -> None:
    rng = np.random.default_rng(5)
    scene = street_scene(rng, length=40.0)
    T_world_body = se3.transform_from_xyz_rpy([15.0, 0.3, 0.0, 0.01, -0.02, 0.05])
    T_body_cam = se3.make_transform(
        se3.so3_exp([0, np.radians(5.0), 0]) @ R_BODY_CAM, [0.3, 0.1, 1.6]
    )
    T_body_lidar = se3.transform_from_xyz_rpy([-0.2, 0.0, 1.8, 0.0, 0.0, 0.02])
    T_cam_lidar = se3.inverse(T_body_cam) @ T_body_lidar
    lidar = SpinningLidarModel.vlp16(range_sigma=0.0, n_azimuth=720)
    cloud = lidar.scan(scene, T_world_body @ T_body_lidar, rng)
    cam = PinholeCamera(np.array([[300.0, 0, 320], [0, 300.0, 240], [0, 0, 1]]), np.zeros(5),
                        640, 480, "cam0")
    P_cam = se3.transform_points(T_cam_lidar, cloud.xyz)
    uv = cam.project(P_cam)
    vis = cam.visible(uv)
    assert vis.sum() > 1000
    P_cam, uv = P_cam[vis], uv[vis]
    # The lidar's surface ids, re-derived by casting the lidar beams again.
    T_wl = T_world_body @ T_body_lidar
    d_w = se3.transform_points(se3.make_transform(T_wl[:3, :3], np.zeros(3)), cloud.xyz[vis])
    sid_lidar = raycast(scene, T_wl[:3, 3], d_w).surface_id
    # 1) Exact: the camera ray through the sub-pixel projection meets the lidar point.
    T_wc = T_world_body @ T_body_cam
    rays = cam.unproject(uv)
    d_cam = se3.transform_points(se3.make_transform(T_wc[:3, :3], np.zeros(3)), rays)
    h = raycast(scene, T_wc[:3, 3], d_cam)
    r_point = np.linalg.norm(P_cam, axis=1)
    assert np.all(h.range <= r_point + 1e-9)  # nothing is seen behind the lidar surface
    same = np.abs(h.range - r_point) < 1e-9
    assert same.mean() > 0.9  # the rest is occluded from the camera's viewpoint
    np.testing.assert_array_equal(h.surface_id[same], sid_lidar[same])
    # 2) On the rendered pixel grid: the nearest pixel's depth matches the lidar point depth.
    _, depth = render(scene, cam, T_wc)
    hits = pixel_hits(scene, cam, T_wc)
    u = np.minimum(np.rint(uv[:, 0]).astype(int), cam.width - 1)
    v = np.minimum(np.rint(uv[:, 1]).astype(int), cam.height - 1)
    rel = np.abs(depth[v, u] - P_cam[:, 2]) / P_cam[:, 2]
    sid_pix = hits.surface_id.reshape(cam.height, cam.width)[v, u]
    assert np.median(rel[same]) < 2e-3
    assert (sid_pix[same] == sid_lidar[same]).mean() > 0.97


def test_spinning_lidar_rings_times_and_response() -> None:
    m = SpinningLidarModel.hdl64e()
    assert m.n_rings == 64 and m.n_azimuth == 2000
    assert m.elevations_deg.min() == pytest.approx(-24.8)
    assert m.elevations_deg.max() == pytest.approx(2.0)
    ground = quad(np.eye(4), 200.0, 200.0, ConstantTexture(0.5), surface_id=1)
    small = SpinningLidarModel(np.array([-30.0, -20.0, 10.0]), 360, range_sigma=0.0,
                               reflectivity_response="nonmonotone")
    T = se3.make_transform(np.eye(3), [0.0, 0.0, 2.0])
    pc = small.scan(ground, T, np.random.default_rng(0), stamp=1.0)
    assert len(pc) == 720  # the upward ring sees nothing
    assert pc.ring is not None and set(pc.ring.tolist()) == {0, 1}
    assert pc.time is not None and pc.time.min() == 1.0 and pc.time.max() < 1.1
    np.testing.assert_allclose(pc.xyz[:, 2], -2.0, atol=1e-12)
    el = np.radians(np.where(pc.ring == 0, -30.0, -20.0))
    expected = small.response(0.5 * np.sin(-el))  # cos(incidence) = sin(depression)
    assert pc.intensity is not None
    np.testing.assert_allclose(pc.intensity, expected, atol=1e-12)
    with pytest.raises(InputFormatError):
        SpinningLidarModel(np.array([0.0]), 10, reflectivity_response="cubic")


def test_named_heads() -> None:
    for name, rings, spacing in (("hdl64e", 64, None), ("hdl32e", 32, 4.0 / 3.0),
                                 ("vlp16", 16, 2.0)):
        m = SpinningLidarModel.named(name)
        assert m.n_rings == rings
        if spacing is not None:  # evenly spaced lines (the 64-line head has two blocks)
            np.testing.assert_allclose(np.diff(m.elevations_deg), spacing, atol=1e-3)
    assert SpinningLidarModel.named("hdl32e").elevations_deg[[0, -1]].tolist() == [-30.67, 10.67]
    with pytest.raises(InputFormatError, match="lidar: one of hdl64e, hdl32e, vlp16"):
        SpinningLidarModel.named("os1")


def test_pushbroom_beams_use_their_own_pose() -> None:
    # Driving at 10 m/s straight at a wall 20 m ahead; the LRF looks forward, scan plane level.
    stamps = np.linspace(0.0, 1.0, 11)
    poses = np.stack([se3.make_transform(np.eye(3), [10.0 * t, 0, 0]) for t in stamps])
    traj = Trajectory(stamps, poses)
    lrf = LrfModel(fov_deg=60.0, step_deg=1.0, range_sigma=0.0, scan_period=0.1)
    scans = pushbroom_scans(_wall_x(20.0), lrf, traj, np.eye(4), [0.0, 0.5],
                            np.random.default_rng(0))
    assert [s.stamp for s in scans] == [0.0, 0.5]
    for s in scans:
        assert s.point_times is not None
        x_body = 10.0 * s.point_times
        np.testing.assert_allclose(s.ranges, (20.0 - x_body) / np.cos(s.angles), atol=1e-9)
    with pytest.raises(InputFormatError):  # beams past the trajectory's end
        pushbroom_scans(_wall_x(20.0), lrf, traj, np.eye(4), [0.99], np.random.default_rng(0))


def test_same_seed_same_bytes() -> None:
    def run(seed: int) -> tuple[bytes, bytes, bytes]:
        rng = np.random.default_rng(seed)
        scene = street_scene(rng, length=20.0)
        T = se3.make_transform(R_BODY_CAM, [5.0, 0.0, 1.5])
        img, depth = render(scene, _camera(), T, noise_sigma=0.02, rng=rng, supersample=2)
        pc = SpinningLidarModel.vlp16(n_azimuth=200, reflectivity_sigma=0.01).scan(
            scene, se3.make_transform(np.eye(3), [5.0, 0, 1.8]), rng
        )
        return img.pixels.tobytes(), depth.tobytes(), pc.xyz.tobytes() + pc.intensity.tobytes()

    assert run(3) == run(3)
    assert run(3)[0] != run(4)[0]


def test_spinning_lidar_moving_sweep_is_distorted_by_the_motion() -> None:
    # Moving at 10 m/s along +x past a wall at x = 20 m; ring 0 level, facing azimuth 0 at
    # the start of the sweep. Each firing's range reflects the body position at its time.
    stamps = np.linspace(0.0, 0.2, 21)
    poses = np.stack([se3.make_transform(np.eye(3), [10.0 * t, 0, 0]) for t in stamps])
    traj = Trajectory(stamps, poses)
    m = SpinningLidarModel(np.array([0.0]), 360, range_sigma=0.0, min_range=0.1)
    pc = m.scan_moving(_wall_x(20.0), traj, np.eye(4), np.random.default_rng(0), stamp=0.0)
    assert pc.time is not None
    az = np.arctan2(pc.xyz[:, 1], pc.xyz[:, 0])
    r = np.linalg.norm(pc.xyz, axis=1)
    np.testing.assert_allclose(r, (20.0 - 10.0 * pc.time) / np.cos(az), atol=1e-9)
    static = m.scan(_wall_x(20.0), np.eye(4), np.random.default_rng(0))
    np.testing.assert_allclose(np.linalg.norm(static.xyz, axis=1)[0], 20.0, atol=1e-12)


def test_fisheye_render_depth_matches_plane() -> None:
    from camlidar.geometry.camera import FisheyeCamera

    K = np.array([[40.0, 0, 39.5], [0, 40.0, 29.5], [0, 0, 1.0]])
    cam = FisheyeCamera(K, np.array([0.01, -0.002, 0.0, 0.0]), 80, 60, "cam0")
    T_world_cam = se3.make_transform(R_BODY_CAM, [0.0, 0.0, 0.0])
    _, depth = render(_wall_x(3.0, size=200.0), cam, T_world_cam)
    seen = np.isfinite(depth)
    assert seen.mean() > 0.9
    np.testing.assert_allclose(depth[seen], 3.0, atol=1e-9)


def _beam_index(cloud: PointCloud, n_azimuth: int, n_rings: int, stamp: float) -> np.ndarray:
    """Index into ``SpinningLidarModel.beam_grid()`` of each point (10 Hz sweep)."""
    assert cloud.time is not None and cloud.ring is not None
    az = np.rint((cloud.time - stamp) / 0.1 * n_azimuth).astype(np.int64)
    return np.asarray(az * n_rings + cloud.ring)


def test_spinning_lidar_scene_is_the_drive_of_simulate_without_its_noise() -> None:
    from camlidar.sim.noise import quantize_uint8
    from camlidar.sim.spinning_lidar import simulate_spinning_lidar, spinning_lidar_scene

    kw = {"scene": "street", "n_scans": 2, "width": 160, "height": 48}
    ds = simulate_spinning_lidar(5, **kw)  # type: ignore[arg-type]
    sc = spinning_lidar_scene(5, **kw)  # type: ignore[arg-type]
    assert np.array_equal(sc.T_cam0_lidar, ds.truth.primary.T)
    quiet = simulate_spinning_lidar(5, reflectivity_noise=0.0, image_noise=0.0, **kw)  # type: ignore[arg-type]
    sc0 = spinning_lidar_scene(5, reflectivity_noise=0.0, image_noise=0.0, **kw)  # type: ignore[arg-type]
    model = sc.rig.model
    for k in range(2):
        # Noise-free shading: exactly render's image; with noise, the same stops and lights
        # (the scene's stream mirrors simulate's draws), so only pixel noise (0.01) differs.
        assert np.array_equal(quiet.observations.frames[k].images[0].pixels,
                              quantize_uint8(sc0.intensity[k][0]))
        diff = ds.observations.frames[k].images[0].pixels / 255.0 - sc.intensity[k][0]
        assert 0.008 < diff.std() < 0.012
        cloud = ds.observations.frames[k].cloud
        beam = _beam_index(cloud, model.n_azimuth, model.n_rings, 0.1 * k)
        assert set(beam.tolist()) <= set(sc.beams[k].tolist())
        assert len(beam) > 0.99 * len(sc.beams[k])
        pos = np.searchsorted(sc.beams[k], beam)
        dr = np.linalg.norm(cloud.xyz, axis=1) - sc.ranges[k][pos]
        assert abs(dr.mean()) < 0.001 and 0.019 < dr.std() < 0.021  # hdl64e: 2 cm
        q = quiet.observations.frames[k].cloud
        np.testing.assert_array_equal(
            q.intensity, np.clip(sc0.reflectivity[k], 0, 1)[
                np.searchsorted(sc0.beams[k], _beam_index(q, model.n_azimuth, model.n_rings,
                                                          0.1 * k))])


def test_draw_spinning_lidar_redraws_only_the_noise() -> None:
    from camlidar.sim.spinning_lidar import draw_spinning_lidar, spinning_lidar_scene

    sc = spinning_lidar_scene(6, scene="street", n_scans=3, width=160, height=48)
    a = draw_spinning_lidar(sc, 1)
    b = draw_spinning_lidar(sc, 1)
    c = draw_spinning_lidar(sc, 2, frames=[2, 0])
    fa, fb = a.observations.frames[0], b.observations.frames[0]
    assert np.array_equal(fa.cloud.xyz, fb.cloud.xyz)  # same seed, same bits
    assert np.array_equal(fa.images[0].pixels, fb.images[0].pixels)
    assert np.array_equal(a.truth.primary.T, c.truth.primary.T)
    assert [f.label for f in c.observations.frames] == ["0002", "0000"]
    assert c.observations.frames[0].cloud.stamp == pytest.approx(0.2)
    model = sc.rig.model
    f2 = c.observations.frames[1]
    beam = _beam_index(f2.cloud, model.n_azimuth, model.n_rings, 0.0)
    pos = np.searchsorted(sc.beams[0], beam)
    dr = np.linalg.norm(f2.cloud.xyz, axis=1) - sc.ranges[0][pos]
    assert 0.019 < dr.std() < 0.021
    dref = f2.cloud.intensity - np.clip(sc.reflectivity[0][pos], 0, 1)
    assert 0.025 < dref.std() < 0.031  # 0.03, a little less where clipped
    dimg = f2.images[0].pixels / 255.0 - sc.intensity[0][0]
    assert 0.008 < dimg.std() < 0.012
    assert not np.array_equal(f2.images[0].pixels, fa.images[0].pixels)
    d_nom = se3.se3_log(c.observations.nominal @ se3.inverse(c.truth.primary.T))
    assert np.linalg.norm(d_nom[:3]) == pytest.approx(0.05)
    assert np.degrees(np.linalg.norm(d_nom[3:])) == pytest.approx(2.0)
    assert not np.array_equal(a.observations.nominal, c.observations.nominal)
    with pytest.raises(InputFormatError):
        draw_spinning_lidar(sc, 0, frames=[3])


def test_moving_spinning_lidar_faces_forward_at_the_stop() -> None:
    from camlidar.sim.spinning_lidar import simulate_spinning_lidar

    kw = dict(scene="garage", n_scans=1, width=64, height=24)
    still = simulate_spinning_lidar(3, **kw)  # type: ignore[arg-type]
    moving = simulate_spinning_lidar(3, speed=5.0, yaw_rate=0.3, **kw)  # type: ignore[arg-type]
    a, b = still.observations.frames[0].cloud, moving.observations.frames[0].cloud
    # The sweep starts and ends behind the car: it faces forward half a revolution in.
    az = np.degrees(np.arctan2(b.xyz[:, 1], b.xyz[:, 0]))
    assert abs(az[0]) > 170.0 and abs(az[-1]) > 170.0
    mid = np.argmin(np.abs(b.time - (b.stamp + 0.05)))
    assert abs(az[mid]) < 1.0
    assert moving.observations.frames[0].images[0].stamp == pytest.approx(0.05)
    # Forward, fired at the stop's pose, the two sweeps see the same walls.
    def forward_range(c: PointCloud) -> float:
        """Median horizontal range of the points within 2 deg of forward, |z| < 0.5 m."""
        deg = np.degrees(np.arctan2(c.xyz[:, 1], c.xyz[:, 0]))
        sel = (np.abs(deg) <= 2.0) & (np.abs(c.xyz[:, 2]) < 0.5)
        return float(np.median(np.linalg.norm(c.xyz[sel, :2], axis=1)))
    assert forward_range(a) == pytest.approx(forward_range(b), abs=0.01)
    with pytest.raises(InputFormatError, match="finite"):
        simulate_spinning_lidar(0, speed=float("nan"))


def test_scenarios_refuse_images_too_small_to_match() -> None:
    from camlidar.sim.pushbroom_rig import simulate as simulate_pushbroom_rig
    from camlidar.sim.spinning_lidar import simulate_spinning_lidar

    with pytest.raises(InputFormatError, match="at least 16 pixels, got 1 x 188"):
        simulate_spinning_lidar(0, width=1)
    with pytest.raises(InputFormatError, match="at least 16 pixels, got 640 x 8"):
        simulate_pushbroom_rig(0, height=8)
