"""Cramér–Rao lower bound of a joint-histogram calibration (seed 002 §2.4, eq. 12–14).

The joint pdf ``p(x, y; Θ)`` is the normalised (smoothed) histogram. Its score
``∂ log p / ∂Θ_i`` is taken by central differences; the Fisher information of one
observation is ``Σ_xy p ∂_i log p ∂_j log p`` (eq. 13) and that of ``n`` votes is ``n``
times it. Its inverse (eq. 14) bounds the covariance of any unbiased estimate. The votes are
treated as independent, which neighbouring lidar points are not, so the bound is optimistic;
it does say which directions the data observe (a near-singular axis is reported, not hidden).
:func:`block_inflation` measures how much neighbouring votes' correlation widens it.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from camlidar.errors import DegenerateConfigurationError
from camlidar.optim.pose_search import PoseChart

__all__ = [
    "block_inflation",
    "crlb_covariance",
    "fisher_information",
    "information_inverse",
    "score_table",
]

F64 = NDArray[np.float64]


def score_table(
    pdf_batch: Callable[[F64], tuple[F64, F64]], chart: PoseChart, h: float = 1.0
) -> tuple[F64, F64, float]:
    """(p (nx, ny), d log p / d xi (6, nx, ny), votes) at the chart's centre.

    ``pdf_batch(T (M, 4, 4)) -> (pdfs (M, nx, ny) normalised, votes (M,))``; derivatives by
    central differences of step ``h`` (scaled units), returned per *unscaled* tangent unit.
    """
    S = np.zeros((13, 6))
    for i in range(6):
        S[1 + 2 * i, i] = h
        S[2 + 2 * i, i] = -h
    pdfs, votes = pdf_batch(chart.transforms(S))
    p = pdfs[0]
    dp = np.stack(
        [(pdfs[1 + 2 * i] - pdfs[2 + 2 * i]) / (2.0 * h * chart.scale[i]) for i in range(6)]
    )  # (6, nx, ny) d p / d xi_i
    mask = p > 1e-12
    score = np.where(mask[None], dp / np.where(mask, p, 1.0)[None], 0.0)  # d log p
    return np.where(mask, p, 0.0), score, float(votes[0])


def fisher_information(
    pdf_batch: Callable[[F64], tuple[F64, F64]], chart: PoseChart, h: float = 1.0
) -> F64:
    """(6, 6) Fisher information in the chart's *unscaled* tangent coordinates (rho, phi).

    ``pdf_batch(T (M, 4, 4)) -> (pdfs (M, nx, ny) normalised, votes (M,))``.
    """
    p, score, n = score_table(pdf_batch, chart, h)
    flat = score.reshape(6, -1)
    info = n * (flat * p.reshape(-1)[None]) @ flat.T
    return 0.5 * (info + info.T)


def block_inflation(
    info: F64, point_scores: F64, blocks: NDArray[np.int64], min_blocks: int = 30,
    info_inverse: F64 | None = None,
) -> float:
    """Effective-sample-size factor ``tau = trace(I^-1 J) / k`` of correlated votes (>= 0),
    ``k`` parameters (6 for the pose; ``info_inverse`` given when ``k`` is not 6 or the
    caller inverted ``info`` already).

    Eq. 13 multiplies one vote's information by the number of votes, as if votes were
    independent. Neighbouring lidar points sample overlapping, correlated pixels (bilinear
    sampling, blur, texture patches), so their scores ``d log p(x_i, y_i) / d xi``
    (``point_scores`` (n, k)) move together and the spread of the total score is larger
    than ``I``. Summing the scores over spatial ``blocks`` (n,) larger than that correlation
    and taking the scatter of the block sums (batch means) measures that spread, ``J``;
    ``tau`` is how many votes count as one (1 = independent), and ``tau * I^-1`` the
    covariance of an estimate from ``n / tau`` independent votes.

    Raises DegenerateConfigurationError when fewer than ``min_blocks`` blocks hold votes
    (the scatter would be unreliable) and, like :func:`crlb_covariance`, when ``I`` is
    singular.
    """
    S = np.asarray(point_scores, dtype=np.float64)
    ids, inv = np.unique(np.asarray(blocks), return_inverse=True)
    if ids.size < min_blocks:
        raise DegenerateConfigurationError(
            f"only {ids.size} image blocks hold lidar votes (need {min_blocks}): too little "
            "overlap between the clouds and the images to state an uncertainty"
        )
    S = S - S.mean(axis=0, keepdims=True)
    sums = np.zeros((ids.size, S.shape[1]))
    np.add.at(sums, inv, S)
    J = sums.T @ sums
    cov = crlb_covariance(info) if info_inverse is None else info_inverse
    return float(np.trace(cov @ J) / S.shape[1])


def information_inverse(info: F64, singular: str) -> F64:
    """(k, k) inverse of a symmetric Fisher information; DegenerateConfigurationError with
    the message ``singular`` when it is not positive definite."""
    w, V = np.linalg.eigh(info)
    if w[0] <= 0 or not np.all(np.isfinite(w)):
        raise DegenerateConfigurationError(singular)
    inv = (V / w) @ V.T
    return np.asarray(0.5 * (inv + inv.T), dtype=np.float64)


def crlb_covariance(info: F64, max_sigma: tuple[float, float] = (10.0, 1.0)) -> F64:
    """Inverse of the Fisher information (the CRLB, eq. 14) as a (6, 6) covariance.

    Raises DegenerateConfigurationError when the information is singular: some direction is
    not observed at all (sigma above ``max_sigma`` = (metres, radians)).
    """
    cov = information_inverse(
        info, "the Fisher information is singular: some pose direction is not observed by "
        "these scans (add scans with nearby structure and texture)")
    sig = np.sqrt(np.diag(cov))
    if np.any(sig[:3] > max_sigma[0]) or np.any(sig[3:] > max_sigma[1]):
        raise DegenerateConfigurationError(
            f"CRLB sigma {np.round(sig, 4).tolist()} (m, rad): the data do not constrain the pose"
        )
    return cov  # already symmetric (information_inverse)
