"""Where the targetless methods' global stage starts: the initial guess turned about each
axis and the best separate points of a rotation grid over a stated ``init_uncertainty``
(or the rough-guess check's box), the search region such a box needs, and the stages named
by option ``coarse_statistic``. Scaled chart coordinates around the guess
(:class:`~camlidar.optim.pose_search.PoseChart`: 1 unit = 1 cm / 0.1 deg)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from camlidar.errors import InputFormatError
from camlidar.methods.targetless_options import STATISTICS, default_config

__all__ = ["RACE_STEP", "ROUGH_GUESS_BOX", "SPREAD_KEEP", "box_bounds", "global_spread",
           "global_stages", "grid_starts", "rotation_grid"]

F64 = NDArray[np.float64]


def global_spread(unc: tuple[float, float] | None) -> list[F64]:
    """Extra global-stage starts for a stated ``init_uncertainty`` (metres, radians).

    Scaled chart coordinates around the initial guess: the guess turned by plus and minus
    the stated angle about each rig axis (6 starts; every global stage gets them). On KITTI
    drive 0005 from uniform +-20 cm / +-10 deg guesses (30 trials) the four search failures
    were all rotations: 11-14 deg starts ending 12-15 deg off, at false peaks (chiefly in
    yaw and roll) that the statistic scores about a quarter of the true one; translation
    offsets up to 27 cm were recovered. Random restarts around the guess land farther from
    the truth as often as nearer; these starts bracket it on each axis.
    """
    if unc is None:
        return []
    units = float(np.degrees(unc[1])) * 10.0  # PoseChart: 1 unit = 0.1 deg
    out = []
    for axis in (3, 4, 5):
        for sign in (-1.0, 1.0):
            s = np.zeros(6)
            s[axis] = sign * units
            out.append(s)
    return out


def rotation_grid(unc: tuple[float, float] | None, per_side: int = 3) -> F64:
    """(K, 6) scaled chart coordinates: rotations of the guess over a stated
    ``init_uncertainty`` (metres, radians), a regular grid of ``2 per_side + 1`` angles per
    rig axis from minus to plus the stated angle, the guess itself left out; (0, 6) when
    none is stated."""
    if unc is None:
        return np.zeros((0, 6))
    units = float(np.degrees(unc[1])) * 10.0  # PoseChart: 1 unit = 0.1 deg
    a = np.linspace(-units, units, 2 * per_side + 1)
    g = np.stack(np.meshgrid(a, a, a, indexing="ij"), axis=-1).reshape(-1, 3)
    g = g[np.any(g != 0.0, axis=1)]
    return np.column_stack([np.zeros((g.shape[0], 3)), g])


# Spread starts (a stated init_uncertainty) that a stage searches to the end, the best by
# their score once the coarsest level's compass steps are below RACE_STEP (scaled units).
SPREAD_KEEP = 3
RACE_STEP = 2.0

# rough_guess_check: the box (metres, radians per axis) whose rotation grid is scored
# against the plain search's result: a tape-measure guess.
ROUGH_GUESS_BOX = (0.20, float(np.radians(10.0)))


def box_bounds(box: tuple[float, float], max_m: float, max_rad: float) -> tuple[float, float]:
    """The search region (metres, radians from the start) for a guess off by up to ``box``
    (metres, radians per axis), at least (``max_m``, ``max_rad``): the truth may sit at a
    corner of the box (sqrt(3) x per axis), and the region keeps a quarter more than that."""
    return (max(max_m, 1.25 * np.sqrt(3.0) * box[0]),
            max(max_rad, 1.25 * np.sqrt(3.0) * box[1]))


def grid_starts(grid: F64, scores: F64, count: int = 6) -> list[F64]:
    """The ``count`` best-scoring grid rotations (``rotation_grid``), at most one per
    neighbourhood: a point within one grid step (every axis; the grid's own spacing) of a
    better one already taken is skipped, so the starts go to separate hills, not the flanks
    of one.

    The axis turns (``global_spread``) miss a guess turned about a combined axis: on the
    simulated garage, 8 deg (4.6 deg about each axis) left them 2-6 deg off, while a grid
    point near the truth scores above the rest at the coarsest level and starts inside the
    basin.
    """
    step = float(np.min(np.diff(np.unique(grid[:, 3:]))))
    order = [i for i in np.argsort(-scores, kind="stable") if np.isfinite(scores[i])]
    taken: list[int] = []
    for i in order:
        if all(np.max(np.abs(grid[i, 3:] - grid[j, 3:])) > step * 1.01 for j in taken):
            taken.append(int(i))
        if len(taken) == count:
            break
    return [grid[i] for i in taken]


def global_stages(
    statistic: str, config: Mapping[str, Any]
) -> list[tuple[str, Mapping[str, Any]]]:
    """(statistic, config) of each global stage named by option ``coarse_statistic``.

    The option is a comma-separated list: ``own`` (or empty) is the method's own statistic
    with its own configuration; another name runs that method's global stage with its
    registered defaults (keeping this run's ``visibility``), e.g. ``edge`` for its wide
    basin on real streets. ``own,edge`` starts from both and keeps the candidate this
    statistic scores best.
    """
    raw = str(config.get("coarse_statistic", "") or "")
    names = [t.strip() for t in raw.split(",")] if raw.strip() else ["own"]
    stages: list[tuple[str, Mapping[str, Any]]] = []
    seen: set[str] = set()
    for name in names:
        stat = statistic if name in ("own", "", statistic) else name
        if stat not in STATISTICS:
            raise InputFormatError(
                "option coarse_statistic: a comma-separated list of 'own', 'edge', 'mi', "
                f"'chi2', 'nid', got {raw!r}"
            )
        if stat in seen:
            continue
        seen.add(stat)
        if stat == statistic:
            stages.append((statistic, config))
        else:
            stages.append((stat, {**default_config(stat), "visibility": config["visibility"]}))
    return stages
