"""What the targetless methods say about how far to trust a result: the frame jackknife
(the whole method again without each frame in turn: the scene-level spread the CRLB cannot
see) and the advice lines the command prints (frames that disagree, too few frames, a
covariance that is the model's alone, clouds without laser lines)."""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from camlidar.data.result import CalibrationResult
from camlidar.errors import CalibrationError
from camlidar.geometry import se3

__all__ = ["ENOUGH_FRAMES", "FEW_FRAMES", "JACKKNIFE_DISAGREES", "guidance_lines",
           "jackknife_frames"]

F64 = NDArray[np.float64]


def jackknife_frames(
    n: int, T: F64, run_without: Callable[[Sequence[int]], CalibrationResult]
) -> tuple[F64, dict[str, Any]]:
    """Frame jackknife of the estimate ``T`` (T_rig_lidar) of ``n`` >= 2 frames: covariance
    (6, 6) and diagnostics. ``run_without(keep)`` runs the whole method on the frames
    ``keep`` (indices into the n), with the full run's preparation of them.

    The frames are the data's independent units (the scene changes between them), while the
    CRLB treats pixels as independent and sees only the curvature of the peak it sits on. The
    whole method (global stage included, from the same start) runs again on each of the n
    leave-one-frame-out subsets; with x_i = log(T_i T^-1) in the left-perturbation
    coordinates of ``T``, the jackknife covariance is (n-1)/n sum (x_i - mean)(x_i - mean)^T.
    Measured with ``mi`` on KITTI: with 2-3 frames (wrong by 1.7-13 deg) the subsets end up to
    12 deg from the estimate, a jackknife of 1.4-6.3 deg; with 10 frames of drive 0005 (right
    within 0.12 deg / 2.6 cm) within 0.13 deg / 3.5 cm, a jackknife of 0.17-0.23 deg.
    """
    t0 = time.perf_counter()
    T_inv = se3.inverse(T)
    xs = []
    offsets = []  # each subset's clock offset, ms (estimate_clock_offset)
    readouts = []  # each subset's readout, ms (estimate_rolling_shutter)
    for i in range(n):
        keep = [j for j in range(n) if j != i]
        try:
            sub = run_without(keep)
        except CalibrationError as exc:
            # Same type, but say that it is the jackknife's subset that failed.
            raise type(exc)(f"option frame_jackknife: without frame {i}: {exc}") from exc
        xs.append(se3.se3_log(sub.primary.T @ T_inv))
        if "clock_offset_ms" in sub.diagnostics:
            offsets.append(float(sub.diagnostics["clock_offset_ms"]))
        if sub.diagnostics.get("rolling_shutter_estimated"):
            readouts.append(1000.0 * float(sub.diagnostics["rolling_shutter_s"]))
    X = np.array(xs)
    d = X - X.mean(axis=0)
    cov = (n - 1) / n * (d.T @ d)
    sig = np.sqrt(np.diag(cov))
    diag: dict[str, Any] = {
        "frames": n,
        "sigma_mm": [round(float(v) * 1000, 3) for v in sig[:3]],
        "sigma_deg": [round(float(np.degrees(v)), 4) for v in sig[3:]],
        # root of the trace of the rotation / translation block: one number each
        "rotation_deg": round(float(np.degrees(np.sqrt(np.trace(cov[3:, 3:])))), 4),
        "translation_mm": round(float(np.sqrt(np.trace(cov[:3, :3])) * 1000), 3),
        # each leave-one-out estimate's offset from T: (rho mm, phi deg)
        "offsets_mm_deg": [
            [round(float(v) * 1000, 3) for v in x[:3]]
            + [round(float(np.degrees(v)), 4) for v in x[3:]]
            for x in X
        ],
        "seconds": round(time.perf_counter() - t0, 3),
    }
    for values, sigma_key, list_key in (
            (offsets, "clock_offset_sigma_ms", "clock_offsets_ms"),
            (readouts, "rolling_shutter_sigma_ms", "rolling_shutter_readouts_ms")):
        if len(values) == n:
            o = np.array(values)
            diag[sigma_key] = round(float(np.sqrt((n - 1) / n * np.sum((o - o.mean()) ** 2))), 3)
            diag[list_key] = [round(v, 3) for v in values]
    return cov, diag


# A frame jackknife above this (rotation deg, translation mm; root of the block's trace)
# means the frames disagree. Measured with mi on KITTI (docs/targetless.md): wrong results on 2-3
# frames 1.4-6.3 deg / 7-28 cm; right ones on 10 frames of drive 0005 0.17-0.23 deg / 2.9-6.5 cm.
JACKKNIFE_DISAGREES = (0.5, 100.0)
# Data of at most this many frames get a warning unless a jackknife found them agreeing
# (KITTI, docs/targetless.md: 0 of 10 trials within 0.5 deg / 5 cm on 2-3 frames, 10 of 10 on 10).
FEW_FRAMES = 4
# Below this many frames a milder advice line (KITTI drive 0005, docs/targetless.md: frames spread
# over its 14 s, 5 of them 7-8 of 10 trials within 0.5 deg / 5 cm, 7 of them 9-10, 10 of them 9-10).
ENOUGH_FRAMES = 7


def guidance_lines(jk: Mapping[str, Any] | None, n_frames: int,
              frames_without_lines: int, model_covariance: bool = False) -> list[str]:
    """Advice lines for the result (``camlidar calibrate`` prints them): frames that disagree
    (``jk``, the frame jackknife's diagnostics, or None), too few frames to trust without a
    jackknife, a covariance that is the model's alone (``model_covariance``: one was
    reported and no jackknife ran), clouds without laser lines."""
    out: list[str] = []
    if jk is not None and (jk["rotation_deg"] > JACKKNIFE_DISAGREES[0]
                           or jk["translation_mm"] > JACKKNIFE_DISAGREES[1]):
        offs = np.asarray(jk["offsets_mm_deg"], dtype=float)
        rot = float(np.max(np.linalg.norm(offs[:, 3:], axis=1)))
        tra = float(np.max(np.linalg.norm(offs[:, :3], axis=1))) / 10.0
        out.append(
            f"the frames disagree: leaving one out moves the result by up to {rot:.2g} deg / "
            f"{tra:.2g} cm, a frame jackknife of {jk['rotation_deg']:.2g} deg / "
            f"{jk['translation_mm'] / 10:.2g} cm (in the covariance): this result is likely a "
            "wrong peak; calibrate on more frames (10 or more, varied scenes)")
    elif jk is None and n_frames <= FEW_FRAMES:
        check = (f", or check it with frame_jackknife=true ({n_frames} more runs)"
                 if n_frames >= 2 else "")
        out.append(
            f"only {n_frames} frame(s): with so few the statistics often prefer a wrong pose "
            "that the reported covariance cannot show; calibrate on 10 or more frames of "
            f"varied scenes{check}")
    elif jk is None and n_frames < ENOUGH_FRAMES:
        out.append(
            f"{n_frames} frames: with fewer than {ENOUGH_FRAMES} the result is more often off "
            "by more than the reported covariance; calibrate on 10 or more frames spread over "
            f"the recording, or check it with frame_jackknife=true ({n_frames} more runs)")
    elif jk is None and model_covariance:
        # Measured with mi on KITTI drive 0005, 10 frames (docs/targetless.md, frame_jackknife
        # table): errors 1.1-2.6 cm / 0.05-0.12 deg from the reference against a reported sigma of
        # 1.6-2.4 mm / 0.013-0.016 deg (NEES 82-223); the jackknife brought it to 14-23. In
        # simulation the model's sigma holds (NEES about 3 at KITTI's image size).
        out.append(
            "the reported sigma is the model's (pixel noise at this peak) and does not include "
            "how the scene itself moves the peak: on KITTI drive 0005 (10 frames) the results "
            "were 1-3 cm / 0.05-0.12 deg from the reference with a sigma of about 2 mm / "
            f"0.015 deg; frame_jackknife=true ({n_frames} more runs) adds the frames' spread "
            "to the covariance")
    if frames_without_lines:
        # Measured on shuffled KITTI sweeps (docs/targetless.md): 8-10 / 10 within 0.5 deg / 5 cm,
        # fewer within 0.2 deg / 3 cm than the same sweeps in firing order.
        out.append(
            "the clouds have no laser lines to follow (no ring indices, not stored in firing "
            "order), so the contrast and the depth edges use angular neighbourhoods: if the "
            "recording has ring indices or the sweep order, keep them for a more precise result"
        )
    return out
