"""The covariance a targetless result reports: the Cramér–Rao bound of the reflectivity-grey
histogram model at the estimate (seed 002 §2.4, eq. 12–14), times the effective-sample-size
factor of the votes' spatial correlation; with an estimated clock offset or readout, the
pose's marginal of the joint information (:mod:`camlidar.methods.targetless_clock`,
:mod:`camlidar.methods.targetless_readout`). Poses are ``T_rig_lidar`` (4, 4); covariances
are of the left perturbation (rho, phi), metres and radians."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from camlidar.costs.scan_image_cost import EdgeCost, HistogramCost, PreparedPairs
from camlidar.errors import DegenerateConfigurationError, InsufficientDataError
from camlidar.methods.targetless_clock import clock_offset_covariance
from camlidar.methods.targetless_costs import make_cost
from camlidar.methods.targetless_readout import readout_covariance
from camlidar.optim.crlb import block_inflation, crlb_covariance, score_table
from camlidar.optim.pose_search import PoseChart

__all__ = ["ModelCovariance", "model_covariance", "pose_covariance"]

F64 = NDArray[np.float64]


def pose_covariance(cost: HistogramCost, T: F64, block_px: float) -> tuple[F64, F64, float]:
    """(reported covariance, CRLB of independent votes, inflation ``tau``) at ``T``.

    The CRLB is seed 002's (eq. 12-14); the reported covariance is ``tau`` times it, with
    ``tau`` the effective-sample-size factor of the votes' spatial correlation
    (:func:`camlidar.optim.crlb.block_inflation`, ``block_px`` image tiles).
    """
    chart = PoseChart(T)
    p, score, n = score_table(cost.pdfs, chart, h=1.0)
    flat = score.reshape(6, -1)
    info = n * (flat * p.reshape(-1)[None]) @ flat.T
    info = 0.5 * (info + info.T)
    crlb = crlb_covariance(info)
    xb, yb, blocks = cost.point_votes(T, block_px)
    tau = max(block_inflation(info, score[:, xb, yb].T, blocks), 1.0)
    return tau * crlb, crlb, tau


@dataclass(frozen=True)
class ModelCovariance:
    """What :func:`model_covariance` found; the defaults are "none".

    Attributes:
        cov: (6, 6) reported covariance of the pose, or None.
        crlb: (6, 6) CRLB of independent votes, or None.
        inflation: the correlation factor ``cov / crlb`` (NaN without a covariance).
        clock_sigma, clock_sigma0: the clock offset's sigma, s, with and without the
            factor (NaN when not estimated).
        readout_sigma, readout_sigma0: the same for the rolling-shutter readout.
        note: why there is none (the data's degeneracy), "" otherwise.
    """

    cov: F64 | None = None
    crlb: F64 | None = None
    inflation: float = float("nan")
    clock_sigma: float = float("nan")
    clock_sigma0: float = float("nan")
    readout_sigma: float = float("nan")
    readout_sigma0: float = float("nan")
    note: str = ""


def model_covariance(cost: HistogramCost | EdgeCost, pairs: PreparedPairs,
                     config: Mapping[str, Any], blur_px: float, T: F64, readout_s: float,
                     readout_estimated: bool, clock_offset_s: float | None, block_px: float
                     ) -> ModelCovariance:
    """The covariance of the estimate ``T`` on the final cost ``cost`` (for ``edge``, an
    ``mi`` cost of the same ``pairs`` at ``blur_px``, when the clouds have reflectivity: it
    states what the data can observe); with ``readout_estimated`` the joint one with the
    readout ``readout_s`` (and the clock offset when given), with ``clock_offset_s`` alone
    the joint one with the offset. Data whose information is singular give no covariance
    and a ``note`` saying why."""
    try:
        hc = cost if isinstance(cost, HistogramCost) else make_cost("mi", pairs, config, blur_px)
        assert isinstance(hc, HistogramCost)
        if readout_estimated:
            cov, crlb, inflation, sig_t, sig_t0 = readout_covariance(
                hc, T, readout_s, clock_offset_s, block_px)
            if clock_offset_s is None:
                return ModelCovariance(cov, crlb, inflation, readout_sigma=float(sig_t[-1]),
                                       readout_sigma0=float(sig_t0[-1]))
            return ModelCovariance(cov, crlb, inflation, float(sig_t[0]), float(sig_t0[0]),
                                   float(sig_t[-1]), float(sig_t0[-1]))
        if clock_offset_s is None:
            return ModelCovariance(*pose_covariance(hc, T, block_px))
        cov, crlb, inflation, clock_sigma, clock_sigma0 = clock_offset_covariance(
            hc, T, clock_offset_s, block_px)
        return ModelCovariance(cov, crlb, inflation, clock_sigma, clock_sigma0)
    except (DegenerateConfigurationError, InsufficientDataError) as exc:
        return ModelCovariance(note=str(exc))
