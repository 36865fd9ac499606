"""The targetless methods' global stage: coarse-to-fine compass searches on each stage's
statistic (option ``coarse_statistic``) from several starts, every candidate scored by the
method's own statistic at the finest level, the best kept (multi-start, chosen by the
objective); and the rough-guess check, which searches a tape-measure box's extra starts
when a rotation grid over it outscores that best. Poses are ``T_rig_lidar`` (4, 4); chart
units are :class:`~camlidar.optim.pose_search.PoseChart`'s (1 cm / 0.1 deg)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from camlidar.errors import InsufficientDataError
from camlidar.methods.targetless_costs import RunCosts, bounded_cost
from camlidar.methods.targetless_starts import (
    RACE_STEP,
    ROUGH_GUESS_BOX,
    SPREAD_KEEP,
    box_bounds,
    global_spread,
    grid_starts,
    rotation_grid,
)
from camlidar.optim.compass_search import compass_search
from camlidar.optim.pose_search import BatchObjective, PoseChart
from camlidar.progress import progress

__all__ = ["GlobalStage", "polish_candidate"]

F64 = NDArray[np.float64]


def polish_candidate(cost: BatchObjective, T: F64, best: float | None) -> tuple[F64, int]:
    """A short compass search on the method's statistic from another stage's candidate ``T``.

    From a good candidate it ends within a dozen moves (KITTI). A candidate scoring under
    half the best so far lies in another basin (the edge score misled by the simulator's
    textures scores 10x lower): a polish changes a score by a few per cent, so it is left
    as it is instead of walking for seconds without a chance to win.
    Returns the polished (4, 4) pose and the evaluations spent.
    """
    v = float(cost(T[None])[0])
    if best is not None and not v >= 0.5 * best:
        return T, 1
    chart = PoseChart(T)
    r = compass_search(cost, chart, start_step=2.0, min_step=0.5, max_iter=25)
    return chart.transform(r.s), r.evaluations + 1


class GlobalStage:
    """The global stage of one run.

    Each stage (``stages``: (statistic, config) pairs, the method's own first) searches from
    the start, from random restarts (``restarts`` for the own stage, ``coarse_restarts`` for
    each other) and, for every stage after the first, from the best candidate so far (a
    stage with a wider basin then also gets to widen that one's); a stated
    ``init_uncertainty`` adds the ``global_spread`` turns and the best separate points of a
    ``rotation_grid`` (:meth:`box_starts`). With ``search`` false (option ``global_search``)
    only the own stage's starts are scored, not searched. ``levels`` are the run's blur
    levels in px, coarsest first; every candidate is scored at the last.

    Attributes:
        best: (score, pose) of the best candidate so far, or None.
        candidates: each candidate's stage and score, in the order found.
        evaluations: cost evaluations so far.
        raced_out: spread starts dropped in the race on the coarsest level.
        skipped: a line for each other stage the data could not use.
    """

    def __init__(self, costs: RunCosts, stages: Sequence[tuple[str, Mapping[str, Any]]],
                 levels: Sequence[float], restarts: int, coarse_restarts: int, search: bool,
                 seed: int) -> None:
        self.costs = costs
        self.statistic = costs.statistic
        self.stages = list(stages) if search else [(costs.statistic, costs.config)]
        self.levels = list(levels)
        self.restarts = restarts
        self.coarse_restarts = coarse_restarts
        self.search_on = search
        self.chart0 = PoseChart(costs.T_start)
        self.rng = np.random.default_rng(seed)
        self.best: tuple[float, F64] | None = None
        self.candidates: list[dict[str, Any]] = []
        self.evaluations = 0
        self.raced_out = 0
        self.skipped: list[str] = []

    def _random_start(self) -> F64:
        return self.chart0.transform(
            np.concatenate([self.rng.uniform(-10, 10, 3), self.rng.uniform(-30, 30, 3)])
        )

    def _spread_starts(self, box: tuple[float, float], grid: F64, grid_scores: F64
                       ) -> list[F64]:
        # the guess turned about each axis and the grid's best separate points
        return [self.chart0.transform(g) for g in global_spread(box)
                + grid_starts(grid, grid_scores, count=3)]

    def box_starts(self, box: tuple[float, float]) -> list[F64]:
        """The extra starts of a stated ``init_uncertainty`` ``box`` (metres, radians per
        axis): a rotation grid over it, scored by the run's statistic at its coarsest level
        at the guess's translation; the guess turned about each axis and the grid's best
        separate points."""
        grid = rotation_grid(box)
        grid_scores = self.chart0.evaluate(
            self.costs.bounded(self.levels[0], self.costs.T_start, coarse=True), grid)
        self.evaluations += grid.shape[0]
        return self._spread_starts(box, grid, grid_scores)

    def search(self, spread: list[F64], plain_starts: bool, label: str) -> None:
        """Every stage from the spread starts (raced) and, with ``plain_starts``, from the
        guess, the best candidate so far and the random restarts; updates ``best``,
        ``candidates``, ``evaluations``, ``raced_out``, ``skipped``."""
        costs, statistic, T_start = self.costs, self.statistic, self.costs.T_start
        # The spread starts go to every stage: on KITTI the edge stage's candidate from one
        # of them won, on the simulated garage (whose textures mislead the edge score) the
        # own stage's.
        n_runs = sum(
            (1 + (k > 0) + (self.restarts if st == statistic else self.coarse_restarts)
             if plain_starts else 0) + len(spread)
            for k, (st, _) in enumerate(self.stages)
        )
        # Later stages' starts depend on earlier results: step the bar by hand.
        bar_it = iter(progress(range(n_runs), label, total=n_runs))
        for k, (global_stat, global_cfg) in enumerate(self.stages):
            n_random = self.restarts if global_stat == statistic else self.coarse_restarts
            n_plain = 1 + (k > 0) + n_random if plain_starts else 0
            blurs = [float(b) for b in global_cfg["blur_levels_px"]] or [0.0]
            if global_stat != statistic and len(self.stages) > 1:
                # An extra start, not the objective: data the other score cannot use (no
                # depth edges near the images) skips it, and the diagnostics say so.
                try:
                    costs.raw(blurs[0], T_start, global_stat, global_cfg, coarse=True)
                except InsufficientDataError as exc:
                    if plain_starts:
                        self.skipped.append(f"{global_stat} stage skipped: {exc}")
                    for _ in range(n_plain + len(spread)):
                        next(bar_it, None)
                    continue
            stage_starts = []
            if plain_starts:
                stage_starts = [T_start]
                if k > 0 and self.best is not None:
                    stage_starts.append(self.best[1])
                stage_starts += [self._random_start() for _ in range(n_random)]
            step0 = float(global_cfg["global_step_cm"])
            # (pose, chart coordinates on the coarsest level or None, start step there) of
            # each start this stage searches
            queue: list[tuple[F64, F64 | None, float]] = [
                (Tc, None, step0) for Tc in stage_starts
            ]
            n_dropped = 0
            race = bool(spread) and self.search_on and step0 >= RACE_STEP
            if race:
                # Race the spread starts: each searches the coarsest level down to steps of
                # RACE_STEP, and only the SPREAD_KEEP best of them go on from where they
                # stopped (the compass search's state is its point and step, so a kept
                # start follows the same path as without the race). Most end on the flanks
                # of false peaks that already score well below the true one there.
                raced = []
                for Tc in spread:
                    next(bar_it, None)
                    cost = costs.bounded(blurs[0], Tc, global_stat, global_cfg, coarse=True)
                    chart = PoseChart(Tc)
                    r = compass_search(cost, chart, start_step=step0, min_step=RACE_STEP)
                    self.evaluations += r.evaluations
                    raced.append((float(r.value), Tc, r.s))
                stopped = step0
                while stopped >= RACE_STEP:  # the step at which the race's searches stopped
                    stopped *= 0.5
                order = sorted(range(len(raced)), key=lambda i: -raced[i][0])[:SPREAD_KEEP]
                queue += [(raced[i][1], raced[i][2], stopped) for i in sorted(order)]
                n_dropped = len(raced) - len(order)
            else:
                queue += [(Tc, None, step0) for Tc in spread]
            for n_queued, (Tc, s0, step) in enumerate(queue):
                if n_queued < len(stage_starts) or not race:
                    next(bar_it, None)  # a raced start stepped the bar in the race
                if self.search_on:
                    for level, blur in enumerate(blurs):
                        cost = costs.bounded(blur, Tc, global_stat, global_cfg, coarse=True)
                        chart = PoseChart(Tc)
                        r = compass_search(cost, chart, s0=s0 if level == 0 else None,
                                           start_step=step, min_step=0.5)
                        self.evaluations += r.evaluations
                        Tc = chart.transform(r.s)
                        step = max((step0 if level == 0 else step) / 2.0, 2.0)
                    if global_stat != statistic:
                        best_v = None if self.best is None else self.best[0]
                        Tc, n_ev = polish_candidate(costs.bounded(self.levels[-1], Tc), Tc,
                                                    best_v)
                        self.evaluations += n_ev
                final_cost = costs.bounded(self.levels[-1], Tc)
                v = float(final_cost(Tc[None])[0])
                self.candidates.append({"stage": global_stat, "score": v})
                if self.best is None or v > self.best[0]:
                    self.best = (v, Tc)
            self.raced_out += n_dropped
        next(bar_it, None)  # let the bar finish

    def rough_guess_check(self, label: str) -> dict[str, Any]:
        """Option ``rough_guess_check``, after :meth:`search`: the rotation grid of a
        tape-measure box (ROUGH_GUESS_BOX), scored as a stated box's grid is (the
        statistic's coarsest level, at the guess's translation), against the best candidate
        on the same cost. If a grid point scores higher, that candidate is not the coarse
        peak it should be (from a guess 11-14 deg off on KITTI it was a false peak; a right
        one outscores every grid point, which misses a sharp peak by up to 1.7 deg per
        axis), and the box's extra starts are searched too, in the box's wider search
        region (the run's costs keep it). Returns the check's diagnostics."""
        assert self.best is not None
        costs = self.costs
        box_m, box_rad = box_bounds(ROUGH_GUESS_BOX, costs.max_m, costs.max_rad)
        check_cost = bounded_cost(costs.raw(self.levels[0], costs.T_start, coarse=True),
                                  costs.T_start, box_m, box_rad)
        grid = rotation_grid(ROUGH_GUESS_BOX)
        scores = self.chart0.evaluate(check_cost,
                                      np.vstack([grid, self.chart0.coords(self.best[1])]))
        self.evaluations += scores.shape[0]
        grid_scores, found = scores[:-1], float(scores[-1])
        finite = grid_scores[np.isfinite(grid_scores)]
        top = float(finite.max()) if finite.size else float("-inf")
        is_rough = top > found
        rough: dict[str, Any] = {
            "rough": bool(is_rough),
            "grid_best": round(top, 6) if np.isfinite(top) else None,
            "search_best": round(found, 6) if np.isfinite(found) else None}
        if finite.size:
            # the best grid rotation's angle from the guess (1 unit = 0.1 deg)
            g_best = grid[int(np.argmax(grid_scores))]
            rough["best_grid_rotation_deg"] = round(float(np.linalg.norm(g_best[3:])) / 10, 2)
        if is_rough:
            costs.max_m, costs.max_rad = box_m, box_rad
            self.search(self._spread_starts(ROUGH_GUESS_BOX, grid, grid_scores), False, label)
        return rough
