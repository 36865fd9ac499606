"""Method ``pushbroom``: camera rig ↔ push-broom 2D LRF, no target (seed 001).

Modes (config ``mode``), the comparisons of the paper's Fig. 7:

* ``alt`` — the hierarchical alternating method (:mod:`camlidar.optim.pushbroom_alt`).
* ``joint`` — one Nelder–Mead over ``T_cam0_lrf``, the cost summed over cameras, the rig's
  inter-camera transforms taken as exact.
* ``nid`` / ``mi`` — once-off registration of each camera on its own (no rig constraint).

Initial guess: the ``T_<camera>_<lrf>`` of ``initial`` (the first camera of the rig found
there; the others follow through the rig), else config ``init_xyz_rpy`` = ``T_cam0_lrf`` as
``x y z roll pitch yaw`` (m, rad; the CAD or tape-measure mount), optionally perturbed by
``init_perturb_cm`` / ``init_perturb_deg`` along a direction drawn from ``seed`` (for
simulation studies).

Distribution (config ``executor``): ``serial`` (in-process), ``local`` (a process pool of
``workers`` processes, spawn start method), or ``dask://HOST:PORT`` (the scheduler of a Dask
cluster; every lower-level task — one per camera–LRF pair — runs on a worker). Results are
identical bit for bit whichever executor runs them.

Covariance (:func:`nid_sandwich`): a sandwich ``H⁻¹ S H⁻¹`` of the mean-NID minimum over the
cost's images (``S`` from the spread of the per-image gradients), inflated by the number of
images each beam votes in, plus ``2 nid_floor H⁻¹`` for the error all images share. Votes are
far from independent samples (the earlier ``votes x Hessian`` information was hundreds of
times too confident), images nearly are. In ``alt`` and
``joint`` modes the cameras' covariances are averaged through the rig (they see the same
swathe), so every camera reports the same uncertainty in its own frame.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import time
from collections.abc import Iterator, Mapping, Sequence
from concurrent.futures import Executor, ProcessPoolExecutor
from typing import Any

import numpy as np
from numpy.typing import NDArray

from camlidar.costs.swathe_cost import (
    SwatheCostData,
    build_swathe_cost,
    swathe_image_statistics,
)
from camlidar.data.extrinsic import Extrinsic
from camlidar.data.pushbroom import PushbroomObservations
from camlidar.data.result import CalibrationResult
from camlidar.errors import InputFormatError, InsufficientDataError
from camlidar.geometry import se3
from camlidar.methods.registry import Method, check_ranges, option_int, register
from camlidar.optim.pushbroom_alt import (
    JointTask,
    LowerTask,
    NMOptions,
    alternating_optimisation,
    run_joint,
    run_lower,
)

__all__ = ["DEFAULTS", "RANGES", "calibrate_pushbroom", "camera_costs", "make_executor",
           "nid_sandwich"]

F64 = NDArray[np.float64]

DEFAULTS: dict[str, Any] = {
    "mode": "alt",
    "executor": "local",
    "workers": 2,
    "time_limit_s": 600.0,
    "iterations": 8,
    "omega": 0.1,
    "sigma_t_m": 5.0,
    "sigma_phi_rad": 5.0,
    "tol_mm": 0.1,
    "tol_deg": 0.005,
    "rig_sigma_mm": 0.5,
    "rig_sigma_deg": 0.01,
    "nm_evals": 300,
    "nm_restarts": 3,
    "restart_evals": 150,
    "simplex_cm": 3.0,
    "simplex_deg": 0.6,
    "bins": 32,
    "blur_px": 1.0,
    "max_images": 16,
    "image_stride": 1,
    "swathe_from_m": 1.5,
    "swathe_to_m": 12.0,
    "border_deg": 3.0,
    "intensity_correction": "incidence",
    "visibility": True,
    "max_points_per_image": 20000,
    "init_xyz_rpy": [],
    "init_perturb_cm": 0.0,
    "init_perturb_deg": 0.0,
    "seed": 0,
    "covariance": True,
    "nid_floor": 1e-4,
}
# The numeric options' ranges (registry.Method.ranges), refused before any work (and by
# option_int where the integer ones are read, for a config made in code).
RANGES: dict[str, str] = {
    "workers": "[1, inf)",
    # 0 stops after the first iteration; inf: no limit
    "time_limit_s": "[0, inf]",
    "iterations": "[1, inf)",
    # P shrinks by omega each iteration (alternating_optimisation's check)
    "omega": "(0, 1]",
    "sigma_t_m": "(0, inf)",
    "sigma_phi_rad": "(0, inf)",
    # 0: never stop on the step size, run every iteration
    "tol_mm": "[0, inf)",
    "tol_deg": "[0, inf)",
    # the rig's P_ab is inverted: 0 is singular, a negative sigma squares to a positive one
    "rig_sigma_mm": "(0, inf)",
    "rig_sigma_deg": "(0, inf)",
    "nm_evals": "[10, inf)",
    "nm_restarts": "[0, inf)",  # 0: plain Nelder-Mead
    "restart_evals": "[10, inf)",
    # an edge of 0 leaves those axes out of the first simplex (and divides the Newton step)
    "simplex_cm": "(0, inf)",
    "simplex_deg": "(0, inf)",
    # intensity bins are uint8: from 257 on the brightest beams wrap round to bin 0
    "bins": "[2, 256]",
    "blur_px": "[0, inf)",  # 0: no blur
    "max_images": "[1, inf)",
    "image_stride": "[1, inf)",
    # metres driven since the image, negative before it (a forward-looking LRF); their order
    # is checked by swathe_window
    "swathe_from_m": "(-inf, inf)",
    "swathe_to_m": "(-inf, inf)",
    # a margin inside the image; a negative one keeps beams outside it that vote or not as
    # the search moves, and tan() turns over at 90
    "border_deg": "[0, 90)",
    # images with fewer than 200 voting beams are dropped
    "max_points_per_image": "[200, inf)",
    # 0: no perturbation; a negative size would only flip the drawn direction
    "init_perturb_cm": "[0, inf)",
    "init_perturb_deg": "[0, inf)",
    "seed": "[0, inf)",
    "nid_floor": "[0, inf)",  # 0: no floor; negative makes the covariance indefinite
}
MODES = ("alt", "joint", "nid", "mi")


@contextlib.contextmanager
def make_executor(spec: str, workers: int = 2) -> Iterator[Executor | None]:
    """The executor named by ``spec``: ``serial`` (None), ``local`` or ``dask://HOST:PORT``.

    The local pool uses the ``spawn`` start method: numba's threading layer is not fork-safe.
    """
    if spec == "serial":
        yield None
    elif spec == "local":
        with ProcessPoolExecutor(max_workers=max(int(workers), 1),
                                 mp_context=mp.get_context("spawn")) as ex:
            yield ex
    elif spec.startswith(("dask://", "tcp://")):
        try:
            from dask.distributed import Client
        except ImportError:
            raise InputFormatError(
                "executor dask://...: install the 'dask' extra (pip install camlidar[dask])"
            ) from None
        address = "tcp://" + spec.split("://", 1)[1]
        try:
            client = Client(address, timeout=10, set_as_default=False)
        except OSError as exc:
            raise InputFormatError(f"executor {spec}: cannot reach the scheduler ({exc})") from None
        try:
            yield client.get_executor()
        finally:
            client.close()
    else:
        raise InputFormatError(
            f"option executor: 'serial', 'local' or 'dask://HOST:PORT', got {spec!r}"
        )


def _start(obs: PushbroomObservations, config: Mapping[str, Any],
           initial: CalibrationResult | None) -> tuple[F64, str]:
    """Start ``T_cam0_lrf`` (4, 4) and where it came from."""
    T_0 = None
    src = ""
    if initial is not None:
        for c, name in enumerate(obs.camera_frames):
            try:
                T = initial.get(name, obs.lrf_frame).T
            except InputFormatError:
                continue
            T_0 = obs.rig.T_cami_camj(obs.camera_frames[0], name).T @ T if c else T.copy()
            src = f"initial guess (T_{name}_{obs.lrf_frame})"
            break
        if T_0 is None:
            raise InputFormatError(
                f"initial guess holds no T_<camera>_{obs.lrf_frame} for cameras "
                f"{list(obs.camera_frames)}"
            )
    elif len(config["init_xyz_rpy"]):
        v = [float(x) for x in config["init_xyz_rpy"]]
        if len(v) != 6:
            raise InputFormatError(f"option init_xyz_rpy: expected 6 numbers, got {len(v)}")
        T_0 = se3.transform_from_xyz_rpy(v)
        src = "config init_xyz_rpy"
    elif obs.nominal is not None:
        T_0 = np.array(obs.nominal)
        src = f"nominal ({obs.nominal_source or 'from the data'})"
    else:
        raise InsufficientDataError(
            f"no initial guess: give --init (a result with T_{obs.camera_frames[0]}_"
            f"{obs.lrf_frame}) or init_xyz_rpy='[x, y, z, roll, pitch, yaw]' (m, rad) within "
            "about 10 cm / 3 deg, or record the LRF's mounting on /tf_static"
        )
    cm, deg = float(config["init_perturb_cm"]), float(config["init_perturb_deg"])
    if cm or deg:
        rng = np.random.default_rng(int(config["seed"]))
        a, b = rng.normal(size=3), rng.normal(size=3)
        xi = np.concatenate([a / np.linalg.norm(a) * cm / 100, b / np.linalg.norm(b)
                             * np.radians(deg)])
        T_0 = se3.se3_exp(xi) @ T_0
        src += f", perturbed by {cm} cm / {deg} deg (seed {config['seed']})"
    return T_0, src


def nid_sandwich(data: SwatheCostData, T: F64, floor: float = 1e-4, h_m: float = 0.004,
                 h_rad: float = 0.0015) -> F64 | None:
    """(6, 6) covariance of ``T_cam_lrf`` estimated by minimising mean NID, or ``None``.

    The sandwich ``H⁻¹ S H⁻¹ m`` over the cost's images, left perturbation in the camera
    frame: ``H`` the central-difference Hessian of the mean NID at ``T`` (4, 4), ``S`` the
    spread of the per-image gradients (the variance of their mean, images taken as the
    independent samples), and ``m`` = :attr:`SwatheCostData.multiplicity`, the number of
    images each beam votes in, because consecutive images see much the same swathe. Votes
    are not independent samples (neighbouring beams see the same texture; a vote-count
    Fisher information is hundreds of times too confident), images nearly are.

    The images share the scene, the swathe and the model's shortcomings, so part of the
    error is common to all of them and no spread between images shows it: ``2 floor H⁻¹``
    is added, the region within which the mean NID rises by less than ``floor``. The default
    1e-4 is the size of the cost's systematic error measured in simulation (the mean NID at
    the converged extrinsic was 0.1–1.8e-4 below its value at the truth). It dominates along
    the weakly observed direction (LRF pitch against along-track offset).
    ``H`` is tried with steps ``(h_m, h_rad)``, then twice those; ``None`` when neither
    gives a positive definite ``H`` or there are fewer than 3 images.
    """
    n_img = data.n_images
    if n_img < 3:
        return None

    def F(xi: F64) -> F64:
        return swathe_image_statistics(data, se3.se3_exp(xi) @ T)[0]

    f0 = F(np.zeros(6))
    # The NID is rough on the scale of a few beams' votes: along the weak direction its
    # curvature over the default steps can drown in that roughness (an indefinite H). Twice
    # the steps average over more of it before the covariance is given up.
    for scale in (1.0, 2.0):
        h = np.array([h_m] * 3 + [h_rad] * 3) * scale
        E = np.diag(h)
        fp = [F(E[i]) for i in range(6)]
        fm = [F(-E[i]) for i in range(6)]
        G = np.stack([(fp[i] - fm[i]) / (2 * h[i]) for i in range(6)], axis=1)  # (n_img, 6)
        H = np.zeros((6, 6))
        for i in range(6):
            H[i, i] = float(np.mean(fp[i] - 2 * f0 + fm[i])) / h[i] ** 2
            for j in range(i):
                v = (F(E[i] + E[j]) - F(E[i] - E[j]) - F(-E[i] + E[j]) + F(-E[i] - E[j]))
                H[i, j] = H[j, i] = float(np.mean(v)) / (4 * h[i] * h[j])
        H_inv = _inverse_pd(H)
        if H_inv is not None:
            break
    if H_inv is None:
        return None
    dG = G - G.mean(axis=0)
    S = dG.T @ dG / (n_img * (n_img - 1))
    cov = H_inv @ S @ H_inv * max(float(data.multiplicity), 1.0) + 2.0 * float(floor) * H_inv
    return np.asarray(0.5 * (cov + cov.T))


def _inverse_pd(info: F64) -> F64 | None:
    w, V = np.linalg.eigh(0.5 * (info + info.T))
    if w.min() <= 1e-9 * max(w.max(), 1e-300):
        return None
    return np.asarray((V / w) @ V.T)


def _covariances(data: list[SwatheCostData], T_out: list[F64], T_p0: list[F64],
                 tied: bool, floor: float) -> list[F64 | None]:
    """Per-camera covariance (:func:`nid_sandwich`). With ``tied`` (rig-consistent modes) the
    cameras' covariances are averaged in camera 0's frame (xi_p = Ad(T_p0) xi_0) and mapped
    back out: the cameras see the same swathe and scene, so their errors are nearly the same
    error and fusing them as independent would halve the variance without cause."""
    covs = [nid_sandwich(d, T, floor) for d, T in zip(data, T_out, strict=True)]
    if not tied:
        return covs
    if any(c is None for c in covs):
        return [None] * len(data)
    Ad = [se3.adjoint(T) for T in T_p0]
    Ad_inv = [np.linalg.inv(A) for A in Ad]
    cov0 = sum((Ai @ c @ Ai.T for Ai, c in zip(Ad_inv, covs, strict=True) if c is not None),
               np.zeros((6, 6))) / len(covs)
    return [np.asarray(A @ cov0 @ A.T) for A in Ad]


def camera_costs(obs: PushbroomObservations, config: Mapping[str, Any],
                 T_cam_lrf: Sequence[F64]) -> list[SwatheCostData]:
    """Each camera's swathe cost, prepared at its ``T_cam_lrf[c]`` (4, 4) with ``config``'s
    settings (images, beams, bins, blur, border, intensity correction, visibility)."""
    return [
        build_swathe_cost(
            obs, c, T_cam_lrf[c],
            distance_range=(float(config["swathe_from_m"]), float(config["swathe_to_m"])),
            image_stride=option_int(config, "image_stride", RANGES),
            max_images=option_int(config, "max_images", RANGES),
            bins=option_int(config, "bins", RANGES),
            blur_px=float(config["blur_px"]),
            border_deg=float(config["border_deg"]),
            intensity_correction=str(config["intensity_correction"]),
            visibility=bool(config["visibility"]),
            max_points_per_image=option_int(config, "max_points_per_image", RANGES),
        )
        for c in range(len(obs.camera_frames))
    ]


def calibrate_pushbroom(
    obs: PushbroomObservations,
    config: Mapping[str, Any],
    initial: CalibrationResult | None = None,
    executor: Executor | None = None,
) -> CalibrationResult:
    """Calibrate every camera of the rig to the LRF; one ``T_cam_lrf`` per camera.

    ``executor`` (any ``concurrent.futures.Executor``) overrides config ``executor``.
    """
    if not isinstance(obs, PushbroomObservations):
        raise InputFormatError(
            f"pushbroom: expects push-broom observations, got {type(obs).__name__}"
        )
    check_ranges(config, RANGES)  # resolve_config's check, for a config made in code
    t0 = time.perf_counter()
    mode = str(config["mode"])
    if mode not in MODES:
        raise InputFormatError(f"option mode: one of {', '.join(MODES)}, got {mode!r}")
    _check_overlap(obs)
    names = obs.camera_frames
    T_start0, src = _start(obs, config, initial)
    T_p0 = [obs.rig.T_cami_camj(n, names[0]).T for n in names]  # T_camp_cam0
    T_start = [T @ T_start0 for T in T_p0]
    data = camera_costs(obs, config, T_start)
    opts = NMOptions(float(config["simplex_cm"]) / 100, float(np.radians(config["simplex_deg"])),
                     0.01, option_int(config, "nm_evals", RANGES),
                     option_int(config, "nm_restarts", RANGES),
                     option_int(config, "restart_evals", RANGES))
    statistic = "mi" if mode == "mi" else "nid"
    diag: dict[str, Any] = {"mode": mode, "start": src, "images": [d.n_images for d in data]}
    spec = str(config["executor"])
    ctx = contextlib.nullcontext(executor) if executor is not None else make_executor(
        spec, option_int(config, "workers", RANGES))
    with ctx as ex:
        if mode == "alt":
            rig_cov = []
            for n in names:
                e = obs.rig.T_cami_camj(names[0], n)
                P = e.covariance if e.covariance is not None and n != names[0] else None
                if P is None or np.min(np.linalg.eigvalsh(P)) <= 0:
                    P = np.diag([(float(config["rig_sigma_mm"]) / 1000) ** 2] * 3
                                + [np.radians(float(config["rig_sigma_deg"])) ** 2] * 3)
                rig_cov.append(P)
            res = alternating_optimisation(
                data, T_start, [se3.inverse(T) for T in T_p0], rig_cov, statistic,
                sigma_t=float(config["sigma_t_m"]), sigma_phi=float(config["sigma_phi_rad"]),
                omega=float(config["omega"]),
                max_iterations=option_int(config, "iterations", RANGES),
                tol_m=float(config["tol_mm"]) / 1000, tol_rad=np.radians(float(config["tol_deg"])),
                time_limit_s=float(config["time_limit_s"]), options=opts, executor=ex,
            )
            T_out = res.T_upper
            diag.update(iterations=res.iterations, evaluations=res.evaluations,
                        converged=res.converged, stop_reason=res.stop_reason,
                        cost=[float(c) for c in res.costs], history=res.history,
                        lower_upper_gap_mm=[float(np.linalg.norm(a[:3, 3] - b[:3, 3]) * 1000)
                                            for a, b in zip(res.T_lower, res.T_upper,
                                                            strict=True)])
        elif mode == "joint":
            task = JointTask(tuple(data), np.stack(T_p0), T_start[0], statistic, opts)
            r = (run_joint(task) if ex is None else ex.submit(run_joint, task).result())
            T_out = [T @ r.T for T in T_p0]
            diag.update(iterations=1, evaluations=r.evaluations, converged=True,
                        cost=float(r.cost))
        else:
            tasks = [LowerTask(d, T_start[c], np.zeros((6, 6)), statistic, opts)
                     for c, d in enumerate(data)]
            rs = [run_lower(t) for t in tasks] if ex is None else list(ex.map(run_lower, tasks))
            T_out = [r.T for r in rs]
            diag.update(iterations=1, evaluations=sum(r.evaluations for r in rs),
                        converged=True, cost=[float(r.cost) for r in rs])
    notes = []
    covs: list[F64 | None] = [None] * len(names)
    if config["covariance"]:
        covs = _covariances(data, T_out, T_p0, tied=mode in ("alt", "joint"),
                            floor=float(config["nid_floor"]))
        notes = [f"{n}: NID Hessian not positive definite or < 3 images, no covariance"
                 for n, c in zip(names, covs, strict=True) if c is None]
    extr = [Extrinsic(T_out[c], n, obs.lrf_frame, covs[c]) for c, n in enumerate(names)]
    diag["covariance"] = ("sandwich over images of the mean-NID minimum, inflated by the "
                          "images each beam votes in, plus 2 nid_floor H^-1 for the error "
                          "common to all images; cameras averaged through the rig in "
                          "alt/joint" if config["covariance"] else "disabled")
    if notes:
        diag["covariance_notes"] = notes
    diag["seconds"] = round(time.perf_counter() - t0, 3)
    return CalibrationResult("pushbroom", tuple(extr), diag, dict(config))


def _check_overlap(obs: PushbroomObservations) -> None:
    """Typed error when a drive's trajectory does not cover its scans and images."""
    for di, d in enumerate(obs.drives):
        lo, hi = float(d.trajectory.stamps[0]), float(d.trajectory.stamps[-1])
        if not d.scans:
            raise InsufficientDataError(f"drive {di}: no LRF scans")
        s0, s1 = float(d.scans[0].stamp), float(d.scans[-1].stamp)
        if s1 < lo or s0 > hi:
            raise InputFormatError(
                f"drive {di}: the trajectory spans [{lo:.3f}, {hi:.3f}] s but the scans "
                f"[{s0:.3f}, {s1:.3f}] s — no overlap; check the trajectory file and its clock"
            )
        inside = [im for seq in d.images for im in seq if lo <= im.stamp <= hi]
        if not inside:
            raise InputFormatError(
                f"drive {di}: no image lies within the trajectory's [{lo:.3f}, {hi:.3f}] s"
            )


def _calibrate(obs: Any, config: Mapping[str, Any],
               initial: CalibrationResult | None) -> CalibrationResult:
    return calibrate_pushbroom(obs, config, initial)


# ``camlidar demo --quick`` starts from the simulated rig's T_cam0_lrf 3 cm / 0.9 deg off.
_DEMO_INIT = [0.15415, 0.69731, -1.96343, -0.01018, -0.16703, 1.58044]

METHOD = register(
    Method(
        name="pushbroom",
        summary="camera rig + push-broom 2D LRF on a vehicle, no target: NID swathes, "
        "alternating optimisation (seed 001)",
        observation_kinds=("pushbroom-rig",),
        calibrate=_calibrate,
        defaults=dict(DEFAULTS),
        scenario="pushbroom-rig",
        demo_config={"executor": "serial", "iterations": 3, "nm_evals": 150, "nm_restarts": 1,
                     "max_images": 4, "init_xyz_rpy": _DEMO_INIT},
        ranges=dict(RANGES),
    )
)
