"""Scenario ``board-3d``: the ``spinning-lidar`` car rig and a hand-held checkerboard.

The car of ``spinning-lidar`` (the same KITTI-like mount of the lidar and camera 0, the same
seeded truth for the same seed, the same Velodyne-like lidar and pinhole camera models) is
parked in a yard facing a building wall ``wall_distance`` metres ahead; the ground and the
wall are the static planes every scan holds. A person holds a printed checkerboard on a
white board in front of the car at ``n_views`` poses (seed 002 Table 1 [c], as the CMU LCCT
sample's 15 views): distance 2.5–6 m, anywhere in the image (every inner corner at least
12 px inside it), turned and tilted by up to ``max_tilt_deg`` about the image axes and
rolled by up to 20 degrees about its normal. Each pose is also inside the lidar's elevation
span, so the scan crosses the whole board.

Per view the lidar scan is ray-cast through the scene (ground + wall + board) with Gaussian
range noise ``range_noise``, and the camera image is rendered with the board's checkerboard
texture: one ray per pixel, ``supersample`` x ``supersample`` over the board's bounding box
(what the corner detector reads), then Gaussian noise of ``image_noise`` (intensity units)
and uint8 quantisation. The truth is exact: the
``T_cam0_lidar`` the data were made with. ``max_tilt_deg = 0`` holds every board square to
the camera (all normals parallel: a degenerate set, for tests).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from camlidar.data.board_scan import BoardScanObservations, BoardScanView, CheckerboardSpec
from camlidar.data.extrinsic import Extrinsic
from camlidar.data.result import CalibrationResult
from camlidar.data.sensors import Image
from camlidar.errors import InputFormatError
from camlidar.geometry import se3
from camlidar.geometry.camera import PinholeCamera
from camlidar.sim.camera_sim import render
from camlidar.sim.lidar_sim import HEADS, SpinningLidarModel
from camlidar.sim.noise import add_pixel_noise, quantize_uint8
from camlidar.sim.registry import Option, Scenario, SimulatedDataset, register_scenario
from camlidar.sim.scene import Scene, quad
from camlidar.sim.spinning_lidar import kitti_mount
from camlidar.sim.targets import project_corners
from camlidar.sim.textures import CheckerTexture, ConstantTexture, NoiseTexture
from camlidar.targets.model import BoardTarget, make_checkerboard_target

__all__ = ["board_poses", "simulate_board_3d"]

F64 = NDArray[np.float64]

_LIDAR_HEIGHT_M = 1.73  # as spinning-lidar's street: the KITTI mount
_DISTANCE_M = (2.5, 6.0)  # board centre along the camera's optical axis
_ROLL_DEG = 20.0
_EDGE_PX = 12.0  # every inner corner this far inside the image, so the detector finds them
_ELEVATION_MARGIN_DEG = 0.5  # board corners this far inside the lidar's elevation span
_BOARD_ID = 2  # surface ids: ground 0, wall 1, board 2


def _static_scene(rng: np.random.Generator, wall_distance: float) -> Scene:
    """Ground (z = 0) and a building wall at world x = ``wall_distance`` facing the car."""
    ground = quad(np.eye(4), 120.0, 120.0, NoiseTexture(int(rng.integers(0, 2**62)),
                                                        scale=0.5, contrast=0.6), 0)
    # wall frame: x along world -y, y up, z = -x (towards the car)
    R_wall = np.column_stack([[0.0, -1.0, 0.0], [0.0, 0.0, 1.0], [-1.0, 0.0, 0.0]])
    T_world_wall = se3.make_transform(R_wall, [wall_distance, 0.0, 4.0])
    wall = quad(T_world_wall, 40.0, 8.0, NoiseTexture(int(rng.integers(0, 2**62)),
                                                      scale=0.8, contrast=0.8), 1)
    return Scene.merge(ground, wall)


def _board_scene(target: BoardTarget, T_world_board: F64) -> Scene:
    """The printed board: the checker pattern and its white margin, all in one plane.

    (:func:`camlidar.sim.targets.target_scene` lays the pattern 0.1 mm in front of the
    board, which is invisible at these ranges but would keep a noise-free laser from lying
    exactly on the camera's plane.)
    """
    b = target.boards[0]
    W, H = np.ptp(b.outline[:, :2], axis=0)
    x0, y0 = b.origin - b.square
    x1, y1 = x0 + (b.cols + 1) * b.square, y0 + (b.rows + 1) * b.square
    white = ConstantTexture(0.9)

    def piece(x: float, y: float, sx: float, sy: float, tex: Any) -> Scene:
        T = T_world_board @ se3.make_transform(np.eye(3), [x, y, 0.0])
        return quad(T, sx, sy, tex, _BOARD_ID, centered=False)

    return Scene.merge(
        piece(x0, y0, x1 - x0, y1 - y0, CheckerTexture(b.square, 0.08, 0.9)),
        piece(0.0, 0.0, W, y0, white),
        piece(0.0, y1, W, H - y1, white),
        piece(0.0, y0, x0, y1 - y0, white),
        piece(x1, y0, W - x1, y1 - y0, white),
    )


def _render_view(
    scene: Scene,
    cam: PinholeCamera,
    T_world_cam: F64,
    uv_board: F64,
    supersample: int,
    noise: float,
    rng: np.random.Generator,
    light: F64,
    stamp: float,
) -> Image:
    """The camera image: one ray per pixel, ``supersample``^2 per pixel over the board.

    The board's bounding box (``uv_board`` (K, 2), its outline's pixels, plus 3 px) is
    rendered again through a camera cropped to it (principal point shifted, so the rays are
    exactly those of the full camera's pixels) with ``supersample`` x ``supersample`` samples
    and pasted in: the corners the detector reads are anti-aliased as a real sensor's pixel
    integrates them, at a fraction of the cost of supersampling the whole image. Noise and
    uint8 quantisation come last, over the whole image.
    """
    shade: dict[str, Any] = {"light_dir_world": light, "ambient": 0.6}
    base, _ = render(scene, cam, T_world_cam, supersample=1, **shade)
    value = base.pixels.astype(np.float64) / 255.0
    lo = np.maximum(np.floor(uv_board.min(axis=0)) - 3, 0).astype(int)
    hi = np.minimum(np.ceil(uv_board.max(axis=0)) + 3, [cam.width - 1, cam.height - 1])
    hi = hi.astype(int)
    if supersample > 1 and np.all(hi > lo):
        K = np.array(cam.K, dtype=np.float64)
        K[0, 2] -= lo[0]
        K[1, 2] -= lo[1]
        crop = PinholeCamera(K, np.asarray(cam.dist), int(hi[0] - lo[0] + 1),
                             int(hi[1] - lo[1] + 1), cam.frame)
        patch, _ = render(scene, crop, T_world_cam, supersample=supersample, **shade)
        value[lo[1] : hi[1] + 1, lo[0] : hi[0] + 1] = patch.pixels.astype(np.float64) / 255.0
    value = add_pixel_noise(value, noise, rng)
    return Image(quantize_uint8(value), stamp=stamp, frame=cam.frame)


def board_poses(
    rng: np.random.Generator,
    n: int,
    target: BoardTarget,
    camera: Any,
    T_lidar_cam: F64,
    elevations_deg: tuple[float, float],
    max_tilt_deg: float = 40.0,
    wall_distance: float = 12.0,
) -> list[F64]:
    """``n`` board poses ``T_cam_board`` (4, 4) a hand-held set would have (module docstring).

    Args:
        rng: random source.
        n: number of poses.
        target: the board (one planar board; its frame has z out of the printed face).
        camera: the camera model; every inner corner must project into it.
        T_lidar_cam: (4, 4) camera pose in the lidar frame (for the elevation span check).
        elevations_deg: (lowest, highest) lidar beam elevation.
        max_tilt_deg: largest turn / tilt of the board about the image's y / x axes.
        wall_distance: the wall's distance from the lidar (the board stays 0.5 m before it).

    Raises:
        InputFormatError: no pose fits after many tries (a camera too narrow or a board too
            big for the distances).
    """
    board = target.boards[0]
    ext = np.ptp(board.outline[:, :2], axis=0)
    centre_board = np.array([0.5 * ext[0], 0.5 * ext[1], 0.0])
    # board facing the camera: board x = image x, board y = image up, board z = towards camera
    R_face = np.diag([1.0, -1.0, -1.0])
    n_corners = len(target.corners_target()[0])
    w, h = float(camera.width), float(camera.height)
    lo, hi = elevations_deg[0] + _ELEVATION_MARGIN_DEG, elevations_deg[1] - _ELEVATION_MARGIN_DEG
    tilt = math.radians(max_tilt_deg)
    out: list[F64] = []
    tries = 0
    while len(out) < n:
        tries += 1
        if tries > 5000 * max(n, 1):
            raise InputFormatError(
                "board-3d: could not place the board in view of both sensors; use a wider "
                "or larger camera image or a smaller board"
            )
        D = float(rng.uniform(*_DISTANCE_M))
        uv = np.array([rng.uniform(0.15 * w, 0.85 * w), rng.uniform(0.2 * h, 0.8 * h)])
        ray = np.asarray(camera.unproject(uv[None]), dtype=np.float64)[0]
        C_cam = ray * (D / ray[2])
        yaw, pitch = rng.uniform(-tilt, tilt, 2)
        roll = math.radians(float(rng.uniform(-_ROLL_DEG, _ROLL_DEG)))
        R = (
            se3.so3_exp(np.array([0.0, yaw, 0.0]))
            @ se3.so3_exp(np.array([pitch, 0.0, 0.0]))
            @ R_face
            @ se3.so3_exp(np.array([0.0, 0.0, roll]))
        )
        T_cam_board = se3.make_transform(R, C_cam - R @ centre_board)
        px, ids = project_corners(target, camera, T_cam_board)
        if len(ids) < n_corners:
            continue
        if np.any(px < _EDGE_PX) or np.any(px[:, 0] > w - 1 - _EDGE_PX) or np.any(
            px[:, 1] > h - 1 - _EDGE_PX
        ):
            continue
        V_lidar = se3.transform_points(T_lidar_cam @ T_cam_board, board.outline)
        elev = np.degrees(np.arctan2(V_lidar[:, 2], np.hypot(V_lidar[:, 0], V_lidar[:, 1])))
        z_world = V_lidar[:, 2] + _LIDAR_HEIGHT_M
        if np.any(elev < lo) or np.any(elev > hi) or np.any(z_world < 0.2):
            continue
        if np.any(V_lidar[:, 0] > wall_distance - 0.5):
            continue
        out.append(T_cam_board)
    return out


def simulate_board_3d(
    seed: int,
    n_views: int = 15,
    lidar: str = "hdl64e",
    width: int = 621,
    height: int = 188,
    hfov_deg: float = 81.0,
    range_noise: float = 0.02,
    image_noise: float = 0.01,
    supersample: int = 5,
    cols: int = 7,
    rows: int = 5,
    square: float = 0.12,
    max_tilt_deg: float = 40.0,
    wall_distance: float = 12.0,
) -> SimulatedDataset:
    """Simulate ``n_views`` board views by the car's camera 0 and lidar; see the module doc."""
    if not 1 <= n_views <= 200:
        raise InputFormatError(f"n_views: expected 1..200, got {n_views}")
    for name, v in (("range_noise", range_noise), ("image_noise", image_noise),
                    ("max_tilt_deg", max_tilt_deg)):
        if not (math.isfinite(v) and v >= 0):
            raise InputFormatError(f"{name}: must be a finite number >= 0, got {v}")
    if max_tilt_deg > 60.0:
        raise InputFormatError(f"max_tilt_deg: at most 60 (the pattern must stay readable), "
                               f"got {max_tilt_deg}")
    if not wall_distance > _DISTANCE_M[1] + 1.0:
        raise InputFormatError(f"wall_distance: must exceed {_DISTANCE_M[1] + 1.0} m, "
                               f"got {wall_distance}")
    rng = np.random.default_rng(seed)
    # The rig's truth comes first from the seed, as in spinning-lidar: same seed, same mount.
    T_lidar_cam0 = kitti_mount(rng)
    T_cam0_lidar = se3.inverse(T_lidar_cam0)
    model = SpinningLidarModel.named(lidar, range_sigma=float(range_noise))
    cam = PinholeCamera.from_fov(width, height, hfov_deg, frame="cam0")
    target = make_checkerboard_target(rows=rows, cols=cols, square=square, margin=square)
    static = _static_scene(rng, float(wall_distance))
    elev = (float(model.elevations_deg.min()), float(model.elevations_deg.max()))
    poses = board_poses(rng, n_views, target, cam, T_lidar_cam0, elev, float(max_tilt_deg),
                        float(wall_distance))
    T_world_lidar = se3.transform_from_xyz_rpy([0.0, 0.0, _LIDAR_HEIGHT_M, 0.0, 0.0, 0.0])
    T_world_cam = T_world_lidar @ T_lidar_cam0
    light = np.r_[rng.normal(0, 0.5, 2), 1.0]
    views = []
    for k, T_cam_board in enumerate(poses):
        scene = Scene.merge(static, _board_scene(target, T_world_cam @ T_cam_board))
        cloud = model.scan(scene, T_world_lidar, rng, stamp=float(k))
        V_cam = se3.transform_points(T_cam_board, target.boards[0].outline)
        img = _render_view(scene, cam, T_world_cam, np.asarray(cam.project(V_cam)),
                           int(supersample), float(image_noise), rng, light, float(k))
        views.append(BoardScanView(img, cloud, f"view{k:02d}"))
    b = target.boards[0]
    obs = BoardScanObservations(cam, CheckerboardSpec(b.cols, b.rows, b.square), tuple(views),
                                model.frame)
    truth = CalibrationResult("truth", (Extrinsic(T_cam0_lidar, cam.frame, model.frame),),
                              {}, {})
    meta = {
        "scenario": "board-3d",
        "seed": int(seed),
        "n_views": int(n_views),
        "lidar": lidar,
        "T_cam0_board": [np.round(T, 12).tolist() for T in poses],
    }
    return SimulatedDataset("board-scan", obs, truth, meta)


register_scenario(
    Scenario(
        name="board-3d",
        summary="the spinning-lidar car rig with a hand-held checkerboard in front of it, "
        "ground and a wall behind (checkerboard-3d)",
        options=(
            Option("n_views", int, 15, "number of board poses"),
            Option("lidar", str, "hdl64e", "the head: " + ", ".join(HEADS)),
            Option("width", int, 621, "image width in pixels"),
            Option("height", int, 188, "image height in pixels"),
            Option("range_noise", float, 0.02, "lidar range noise, metres (1-sigma)"),
            Option("image_noise", float, 0.01, "image noise, intensity units (1-sigma)"),
            Option("supersample", int, 5, "render samples per pixel side over the board"),
            Option("max_tilt_deg", float, 40.0, "largest board turn/tilt; 0: all parallel"),
        ),
        simulate=simulate_board_3d,
        quick={"n_views": 6, "supersample": 2},
    )
)
