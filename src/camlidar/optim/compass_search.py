"""Coarse-to-fine compass (pattern) search: the global stage before a local ascent.

At each step the 12 axis neighbours ``s ± step * e_i`` are scored in one batch; the best
one is taken if it improves, else the step halves. Started with a large step (4 units: 4 cm /
0.4°... times ``start_step``) on a smoothed cost, it walks out of the ±20 cm / ±10° region a
rough initial guess leaves, without a gradient that the flat far field would not give.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from camlidar.optim.barzilai_borwein import AscentResult
from camlidar.optim.pose_search import BatchObjective, PoseChart

__all__ = ["compass_search", "information_directions"]

F64 = NDArray[np.float64]


def compass_search(
    f: BatchObjective,
    chart: PoseChart,
    s0: F64 | None = None,
    start_step: float = 16.0,
    min_step: float = 0.5,
    max_iter: int = 200,
    axis_weights: F64 | None = None,
    directions: F64 | None = None,
) -> AscentResult:
    """Maximise ``f`` from ``s0``; ``axis_weights`` (6,) scales the step per direction.

    ``directions`` (6, 6): its columns are the search directions in the chart's scaled
    coordinates (default: the six axes), e.g. the principal axes of the peak's curvature
    (:func:`information_directions`), along which a narrow diagonal ridge is climbed.
    """
    s = np.zeros(6) if s0 is None else np.asarray(s0, dtype=np.float64).copy()
    w = np.ones(6) if axis_weights is None else np.asarray(axis_weights, dtype=np.float64)
    dirs = np.eye(6) if directions is None else np.asarray(directions, dtype=np.float64)
    val = float(chart.evaluate(f, s[None])[0])
    evals = 1
    step = float(start_step)
    it = 0
    while step >= min_step and it < max_iter:
        it += 1
        S = np.repeat(s[None], 12, axis=0)
        for i in range(6):
            S[2 * i] += step * w[i] * dirs[:, i]
            S[2 * i + 1] -= step * w[i] * dirs[:, i]
        v = chart.evaluate(f, S)
        evals += 12
        b = int(np.argmax(v))
        if v[b] > val:
            s, val = S[b], float(v[b])
        else:
            step *= 0.5
    return AscentResult(s, val, it, evals, step < min_step)


def information_directions(info: F64, chart: PoseChart) -> F64:
    """(6, 6) unit columns: the principal axes of a (6, 6) Fisher information ``info`` (in
    the chart's unscaled tangent coordinates) in the chart's scaled coordinates, weakest
    first.

    An axis-aligned search on a peak whose weak direction couples axes (a camera's
    translation down against its pitch, which leaves points at one depth in place) finds
    every axis step downhill long before the top of the ridge; along these axes it is not.
    """
    D = np.diag(chart.scale)
    _, V = np.linalg.eigh(D @ np.asarray(info, dtype=np.float64) @ D)
    return np.asarray(V, dtype=np.float64)
