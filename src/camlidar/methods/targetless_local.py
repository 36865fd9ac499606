"""The targetless methods' local stage on the finest level: the ascent (Barzilai–Borwein,
seed 002 eq. 10–11, or Nelder–Mead, seed 001) and the final search after it — the compass
search with sub-unit steps, along the Fisher information's principal axes, the ridge scan,
and the top of a quadratic fitted about the end (docs/targetless.md, "The fitted peak").

Every search here runs on a bounded cost ``c``
(:func:`~camlidar.methods.targetless_costs.bounded_cost`) and, where it needs the
statistic's model, on the raw cost ``raw`` that ``c`` bounds. Poses are ``T_rig_lidar``
(4, 4); chart units are :class:`~camlidar.optim.pose_search.PoseChart`'s (1 cm / 0.1 deg).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from camlidar.costs.scan_image_cost import EdgeCost, HistogramCost
from camlidar.methods.targetless_options import PEAK_FIT_HALF_WIDTH
from camlidar.optim.barzilai_borwein import AscentResult, barzilai_borwein_ascent
from camlidar.optim.compass_search import compass_search, information_directions
from camlidar.optim.crlb import fisher_information
from camlidar.optim.nelder_mead import nelder_mead_ascent
from camlidar.optim.pose_search import BatchObjective, PoseChart
from camlidar.optim.ridge_scan import QuadraticFit, RidgeScan, quadratic_peak, ridge_scan

__all__ = ["LocalStage"]

F64 = NDArray[np.float64]

# Rounds of the final search along the Fisher information's axes (each takes the axes again
# where the last one ended). On two simulated streets 10 rounds ended where 3 did.
_INFORMATION_ROUNDS = 3
# Ridge scans of the final search (each from where the last climb ended), and the rng stream
# of their quadratic's samples beside the option ``seed``.
_RIDGE_ROUNDS = 3
_RIDGE_STREAM = 1
# The peak fit's rng stream, and its samples per fit (two fits; 240 measured on simulated
# streets, docs/targetless.md "The fitted peak")
_PEAK_FIT_STREAM = 2
_PEAK_FIT_SAMPLES = 240


@dataclass
class LocalStage:
    """The local ascent and the final search of one run, with the run's options.

    Attributes:
        optimizer: ``"bb"``, ``"nelder-mead"`` or ``"none"`` (option ``optimizer``).
        max_iter: option ``max_iterations``.
        final_step: the final search's smallest compass step, chart units (0: no final
            search after the ascent).
        information_polish: then the search along the Fisher information's axes
            (histogram costs only).
        ridge: then the ridge scans (option ``ridge_scan`` resolved).
        peak_fit: then the top of the fitted quadratic (option ``peak_fit`` resolved).
        peak_half_width: the peak fit's box, chart units (option ``peak_fit_half_width``).
        peak_agree: option ``peak_fit_agree_units``.
        seed: option ``seed``; the ridge scans and the peak fits draw from their own streams
            of it, the same every call, so a result does not depend on how often the final
            search ran before.
        evaluations: cost evaluations so far (candidates scored).
        iterations: the ascents' iterations so far.
        converged: whether every ascent so far converged.
        peak_fallbacks: peak fits whose narrower box gave way to the default box's.
    """

    optimizer: str
    max_iter: int
    final_step: float
    information_polish: bool
    ridge: bool
    peak_fit: bool
    peak_half_width: float
    peak_agree: float
    seed: int
    evaluations: int = 0
    iterations: int = 0
    converged: bool = True
    peak_fallbacks: int = 0

    def ascend(self, c: BatchObjective, T0: F64, raw: HistogramCost | EdgeCost) -> F64:
        """The local ascent from ``T0``, then the final search (``polish``)."""
        chart = PoseChart(T0)
        local: AscentResult | None
        if self.optimizer == "bb":
            local = barzilai_borwein_ascent(c, chart, max_iter=self.max_iter)
        elif self.optimizer == "nelder-mead":
            local = nelder_mead_ascent(c, chart, max_evals=self.max_iter * 13)
        else:
            return T0
        self.evaluations += local.evaluations
        self.iterations += local.iterations
        self.converged = self.converged and local.converged
        T1 = chart.transform(local.s)
        # The ascent's gradient takes 1-unit central differences (1 cm, 0.1 deg), far wider
        # than the CRLB (~1 mm, ~0.005 deg on a 10-scan street), and stops short: in
        # simulation its end scored *below* the truth, on the ridge of the coupled
        # translation-down / pitch direction. A compass search with sub-unit steps climbs
        # to the peak (half the bias there; 85-230 more evaluations).
        return self.polish(c, T1, raw) if self.final_step > 0 else T1

    def polish(self, c: BatchObjective, T0: F64, raw: HistogramCost | EdgeCost) -> F64:
        """The final search from ``T0`` (``climb``); with ``ridge`` (option ``ridge_scan``,
        histogram statistics with ``information_polish``) then ridge scans
        (``optim.ridge_scan``), each higher point found climbed again (at most
        _RIDGE_ROUNDS); with ``peak_fit`` (option ``peak_fit``) then the top of the
        quadratic fitted about that end (``optim.quadratic_peak``)."""
        T1 = self.climb(c, T0, raw)
        # the last ridge scan's fit when it was made about T1 (it found nothing higher)
        fit_at_T1: QuadraticFit | None = None
        if self.ridge:
            # Then along the ridge as a quadratic over a wider box sees it, where the steps
            # above stop on its bumps; each move climbs again (the same rng every call, so
            # the result does not depend on how often the final search ran before).
            rng_ridge = np.random.default_rng((self.seed, _RIDGE_STREAM))
            for _ in range(_RIDGE_ROUNDS):
                ch = PoseChart(T1)
                r_scan = ridge_scan(c, ch, rng_ridge)
                self.evaluations += r_scan.evaluations
                if not np.any(r_scan.s):
                    fit_at_T1 = r_scan.fit
                    break
                T1 = self.climb(c, ch.transform(r_scan.s), raw)
        if self.peak_fit:
            T1 = self._fitted_peak(c, T1, fit_at_T1)
        return T1

    def _fitted_peak(self, c: BatchObjective, T1: F64, fit_at_T1: QuadraticFit | None) -> F64:
        # Not climbed again: the top of the fit is the estimate, not a start (measured
        # on simulated streets, 10 scans at 414 x 125: rho_y's spread 3.2 -> 1.7 mm).
        # After a ridge scan that stayed put, the top of its fit (about the same point;
        # 120 samples, which gave the 240's 10-scan row in simulation) instead of a new
        # one: a shuffled KITTI rig trial took 10.7 CPU s with a new fit, 8.9-9.8 s
        # with this, in 481 fewer evaluations (docs/targetless.md, "Reusing the ridge scan's
        # fit").
        ch = PoseChart(T1)
        narrow_box = self.peak_half_width < PEAK_FIT_HALF_WIDTH
        r_narrow: RidgeScan | None = None
        if narrow_box:
            # A narrower box first (option peak_fit_half_width): the default box's top
            # lay further out along the ridge (docs/targetless.md, "A narrower box with a
            # fallback"); it stands only where it resolves both flat directions' tops
            # (and, with peak_fit_agree_units, lies near the default box's top).
            r_narrow = quadratic_peak(
                c, ch, np.random.default_rng((self.seed, _PEAK_FIT_STREAM, 1)),
                samples=_PEAK_FIT_SAMPLES, half_width=self.peak_half_width)
            self.evaluations += r_narrow.evaluations
            if r_narrow.resolved < 2:
                r_narrow = None
        if r_narrow is not None and self.peak_agree <= 0.0:
            r_peak = r_narrow
        else:
            r_peak = quadratic_peak(c, ch, np.random.default_rng((self.seed, _PEAK_FIT_STREAM)),
                                    samples=_PEAK_FIT_SAMPLES,
                                    half_width=PEAK_FIT_HALF_WIDTH, fit=fit_at_T1)
            self.evaluations += r_peak.evaluations
            if (r_narrow is not None
                    and np.linalg.norm(r_narrow.s - r_peak.s) <= self.peak_agree):
                r_peak = r_narrow
            elif narrow_box:
                self.peak_fallbacks += 1
        return ch.transform(r_peak.s) if np.any(r_peak.s) else T1

    def climb(self, c: BatchObjective, T0: F64, raw: HistogramCost | EdgeCost) -> F64:
        """The compass search with sub-unit steps (``final_step``) from ``T0``; with
        ``information_polish`` (histogram statistics, ``raw`` the cost ``c`` bounds) then
        along the principal axes of the Fisher information (``climb_information_axes``)."""
        fchart = PoseChart(T0)
        fine = compass_search(c, fchart, start_step=0.5, min_step=self.final_step)
        self.evaluations += fine.evaluations
        T1 = fchart.transform(fine.s)
        if not (self.information_polish and isinstance(raw, HistogramCost)):
            return T1
        return self.climb_information_axes(c, T1, raw)

    def climb_information_axes(self, c: BatchObjective, T1: F64, raw: HistogramCost) -> F64:
        """The compass search along the Fisher information's principal axes at ``T1``,
        taken again where each round ended (at most _INFORMATION_ROUNDS)."""
        # Measured on simulated streets (docs/targetless.md, 10 stops at 414 x 125, 40 trials): the
        # axis search ended up to 0.7 units short of the peak along the ridge; these rounds
        # took rho_y's spread from 2.17 to 1.93 mm (1.50 to 1.32 CRLB) and rho_x's from 2.52
        # to 1.82 mm, for 60-372 more evaluations (0.1-0.5 s).
        for _ in range(_INFORMATION_ROUNDS):
            ch = PoseChart(T1)
            dirs = information_directions(fisher_information(raw.pdfs, ch), ch)
            r = compass_search(c, ch, start_step=0.5, min_step=self.final_step,
                               directions=dirs)
            self.evaluations += r.evaluations + 13  # and the information's 13 histograms
            if not np.any(r.s):
                break
            T1 = ch.transform(r.s)
        return T1
