"""The costs a targetless run searches: one per statistic and coarse-to-fine level
(:func:`make_cost`), built once for the whole run (:class:`RunCosts`), and held inside the
region around the start that a perception engineer's guess allows (:func:`bounded_cost`).
Poses are ``T_rig_lidar`` (4, 4)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from camlidar.costs.scan_image_cost import (
    EdgeCost,
    HistogramCost,
    PreparedPairs,
    PrepCache,
    visibility_mask,
)
from camlidar.geometry import se3
from camlidar.optim.pose_search import BatchObjective

__all__ = ["RunCosts", "bounded_cost", "make_cost"]

F64 = NDArray[np.float64]


def make_cost(
    statistic: str,
    pairs: PreparedPairs,
    config: Mapping[str, Any],
    blur_px: float,
    mask: NDArray[np.bool_] | None = None,
    cache: PrepCache | None = None,
) -> HistogramCost | EdgeCost:
    """The cost a method optimises at one coarse-to-fine level (``statistic`` or ``edge``)."""
    if statistic == "edge":
        # Edges need more blur than intensities for the same basin: x2, at least 1 px.
        return EdgeCost(pairs, blur_px=max(2.0 * blur_px, 1.0), mask=mask, cache=cache)
    return HistogramCost(
        pairs,
        statistic,
        bins=int(config["bins"]),
        smoothing=bool(config["smoothing"]),
        soft=bool(config["soft_binning"]),
        blur_px=blur_px,
        mask=mask,
        contrast_px=float(config.get("contrast_px", 0.0)),
        cache=cache,
    )


def bounded_cost(cost: BatchObjective, T_start: F64, max_m: float, max_rad: float
                 ) -> BatchObjective:
    """``cost`` with candidates farther than (max_m, max_rad) from the start scored -inf.

    Along weakly observed directions (the optical axis) a statistic can keep rising far from
    any plausible mount; a perception engineer knows the mount to a few decimetres and
    degrees, so the search stays inside that region instead of running away.
    """
    T_inv = se3.inverse(T_start)

    def f(T: F64) -> F64:
        T = np.asarray(T, dtype=np.float64).reshape(-1, 4, 4)
        v = np.asarray(cost(T), dtype=np.float64).copy()
        # one vectorised log for the batch: a loop over se3_log took about 0.15 s of a
        # 3 s run (some 4000 candidates)
        d = se3.se3_log_many(T @ T_inv)
        out = ((np.sqrt(np.einsum("ij,ij->i", d[:, :3], d[:, :3])) > max_m)
               | (np.sqrt(np.einsum("ij,ij->i", d[:, 3:], d[:, 3:])) > max_rad))
        v[out] = -np.inf
        return v

    return f


class RunCosts:
    """The costs of one run, by statistic, level and reflectivity, each built once.

    Args:
        statistic: the method's statistic; ``config``: its resolved options (the object
            itself keys the cache, with each other stage's own config).
        pairs: the scan-image pairs the estimate is scored on (the reflectivity's local
            contrast); ``coarse_pairs``: the same with the raw reflectivity, which the global
            stage's coarse searches take (the same object when there is no contrast).
        T_start: the start, centre of the search region; ``max_m``, ``max_rad``: its
            half-sizes, which a stated or suspected rough guess widens.
        min_overlap: a histogram candidate needs this fraction of the start's votes.
        prep_cache: each image's and frame's preparation, shared with other runs.
    """

    def __init__(self, statistic: str, config: Mapping[str, Any], pairs: PreparedPairs,
                 coarse_pairs: PreparedPairs, T_start: F64, max_m: float, max_rad: float,
                 min_overlap: float, prep_cache: PrepCache) -> None:
        self.statistic = statistic
        self.config = config
        self.pairs = pairs
        self.coarse_pairs = coarse_pairs
        self.T_start = T_start
        self.max_m = max_m
        self.max_rad = max_rad
        self.min_overlap = min_overlap
        self.prep_cache = prep_cache
        self._cache: dict[tuple[str, float, int, bool], HistogramCost | EdgeCost] = {}

    def use_pairs(self, pairs: PreparedPairs) -> None:
        """Score on ``pairs`` from now on (the points moved, e.g. to their image rows'
        times); the costs built on the earlier pairs are dropped."""
        self.pairs = pairs
        self._cache.clear()

    def _overlap_floor(self, c: HistogramCost | EdgeCost) -> HistogramCost | EdgeCost:
        # A statistic of a few votes is noise: on KITTI drive 0005, from a guess 17 cm /
        # 11 deg off (mostly pitch), the own search climbed to a pose 20 deg off where 10 of
        # 2e5 points still project, and its MI (0.079) beat the true peak's (0.005). From
        # +-20 cm / +-10 deg guesses the truth kept at least 0.75 of the guess's votes on
        # every KITTI set (30 guesses each).
        if isinstance(c, HistogramCost) and self.min_overlap > 0:
            c.min_votes = max(c.min_votes,
                              int(np.ceil(self.min_overlap * c.votes(self.T_start))))
        return c

    def raw(self, level_blur: float, T_ref: F64, stat: str | None = None,
            cfg: Mapping[str, Any] | None = None, coarse: bool = False
            ) -> HistogramCost | EdgeCost:
        """The cost of statistic ``stat`` (default: the run's, with its config) at blur
        ``level_blur`` px, on the raw reflectivity when ``coarse``; ``T_ref`` is where the
        visibility mask is taken (option ``visibility``)."""
        stat = self.statistic if stat is None else stat
        cfg = self.config if cfg is None else cfg
        pp = self.coarse_pairs if coarse else self.pairs
        if cfg["visibility"]:  # the mask depends on the pose: no reuse
            return self._overlap_floor(make_cost(stat, pp, cfg, level_blur,
                                                 visibility_mask(pp, T_ref), self.prep_cache))
        # Without visibility a level's cost does not depend on the pose: build it once (the
        # blurred images, bins and compacted points) for every start and stage.
        key = (stat, level_blur, id(cfg), coarse and pp is not self.pairs)
        if key not in self._cache:
            self._cache[key] = self._overlap_floor(make_cost(stat, pp, cfg, level_blur, None,
                                                             self.prep_cache))
        return self._cache[key]

    def bound(self, cost: BatchObjective) -> BatchObjective:
        """``cost`` held inside the run's search region (:func:`bounded_cost`)."""
        return bounded_cost(cost, self.T_start, self.max_m, self.max_rad)

    def bounded(self, level_blur: float, T_ref: F64, stat: str | None = None,
                cfg: Mapping[str, Any] | None = None, coarse: bool = False) -> BatchObjective:
        """:meth:`raw` held inside the run's search region."""
        return self.bound(self.raw(level_blur, T_ref, stat, cfg, coarse))
