"""What the kf and the ukf share: the problem, the measurement model, the
outlier gate, and a run over a whole record, as named steps.

:meth:`SpinFilter.run` checks the record's times, the available columns and
the memory the run needs (:meth:`~SpinFilter._prepare`), filters the rows
in blocks (``_filter_rows``, each filter's own predict and update), checks
that every estimate is finite, reports progress between blocks, completes
the arrays (``_finish``), estimates the small-angle model's error along the
estimated trajectory (:func:`spinaxis.validity.of_run`, warning with a
:class:`~spinaxis.errors.ValidityWarning` when it passes 1 % of the motion)
and returns an :class:`~spinaxis.estimators.result.Estimate`.

Telemetry faults
----------------
* **Gaps** (no sample for seconds): the next step predicts over the whole
  gap with the exact transition of its length (kf) or the closed form over
  it (ukf); the covariance grows with the process noise of the budget.
* **Repeated times** (several rows with one time stamp): each row is fused
  in file order, without a prediction between them (a zero-length step).
* **Outliers**: each sensor's samples are gated by a chi-square test on
  their innovation before the update
  (:meth:`~spinaxis.estimators.measurement.MeasurementModel.gate_sensors`);
  the rejected ones are never fused, and are counted in
  :attr:`RunInfo.outliers <spinaxis.estimators.result.RunInfo>` and marked
  in :attr:`Estimate.rejected <spinaxis.estimators.result.Estimate>`.  An
  outlier is isolated: a sensor that fails the gate at successive sample
  times (more than :data:`~spinaxis.estimators.measurement.GATE_RUN`) is
  fused again, the model and not the sensor being wrong then; those samples
  are counted in ``RunInfo.persistent`` and :meth:`SpinFilter.run` warns.
* A non-finite estimate is never returned: a step that produces one raises
  :class:`~spinaxis.errors.ModelError` naming its time.
"""

from __future__ import annotations

import time
import warnings
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from spinaxis import validity as small_angle
from spinaxis.errors import InputFileError, ModelError
from spinaxis.progress import Progress, report
from spinaxis.resources import check_memory

from .measurement import GATE_RUN, MeasurementModel
from .problem import EstimationProblem
from .result import Estimate, RunInfo
from .sensors import Measurements

__all__ = ["SpinFilter", "PROGRESS_EVERY", "trajectory_validity"]

#: Filter steps between two progress reports of :meth:`SpinFilter.run`.
PROGRESS_EVERY = 500


@dataclass(kw_only=True)
class _Run:
    """Arrays of one run, filled step by step."""

    t: np.ndarray
    z: np.ndarray
    codes: np.ndarray
    x: np.ndarray
    P: np.ndarray
    x_prior: np.ndarray
    P_prior: np.ndarray
    cross: np.ndarray
    nis: np.ndarray
    nis_dof: np.ndarray
    rejected: np.ndarray
    ignored: tuple[str, ...] = ()
    transitions: list[Any] = field(default_factory=list)


class SpinFilter(ABC):
    """Base of :class:`~spinaxis.estimators.kf.KalmanEstimator` and
    :class:`~spinaxis.estimators.ukf.UnscentedEstimator`.

    Parameters
    ----------
    problem : EstimationProblem
        Parameters, state layout, prior and noise.

    Attributes
    ----------
    problem : EstimationProblem
    measurement : MeasurementModel
        ``H`` and ``R`` of each combination of available columns.
    names : tuple of str
        State names, length n.
    t : float
        Time of the current estimate, s (0 before the first step).
    outliers : dict of str to int
        Sample times at which each sensor was gated out since the prior
        (step-by-step use: :meth:`fuse`).
    persistent : dict of str to int
        Sample times at which each sensor failed the gate but was fused,
        having failed it at :data:`~spinaxis.estimators.measurement.GATE_RUN`
        successive times before.
    """

    kind = "base"

    def __init__(self, problem: EstimationProblem) -> None:
        self.problem = problem
        self.measurement = MeasurementModel(problem)
        self.names = problem.names
        self.t = 0.0
        self.outliers = dict.fromkeys(self.measurement.sensors, 0)
        self.persistent = dict.fromkeys(self.measurement.sensors, 0)
        self._streak = dict.fromkeys(self.measurement.sensors, 0)

    @property
    def columns(self) -> tuple[str, ...]:
        """Measurement columns this filter fuses."""
        return self.measurement.columns

    def run(self, measurements: Measurements, progress: Progress | None = None) -> Estimate:
        """Filter a whole measurement record, from the current estimate (the prior at t = 0).

        Parameters
        ----------
        measurements : Measurements
            Samples at times >= the filter's time (strictly increasing),
            within the load schedule.
        progress : callable, optional
            ``progress("steps", done, total)`` every :data:`PROGRESS_EVERY`
            steps (:mod:`spinaxis.progress`).

        Returns
        -------
        Estimate
            One row per sample time.

        Raises
        ------
        spinaxis.errors.InputFileError
            If a time is before the filter's current time or after the load
            schedule.
        spinaxis.errors.ScenarioError
            If the run's arrays would not fit in memory (field: the record's
            source, :func:`spinaxis.resources.check_memory`).
        spinaxis.errors.ModelError
            If a step gives a non-finite estimate.

        Warns
        -----
        spinaxis.errors.ValidityWarning
            When the small-angle model's error estimate along the estimated
            trajectory passes :data:`spinaxis.validity.THRESHOLD` of the
            motion (:attr:`RunInfo.validity <spinaxis.estimators.result.RunInfo>`).
        """
        run = self._prepare(measurements)
        persistent = dict(self.persistent)
        size = run.t.size
        block = size if progress is None else PROGRESS_EVERY
        start = time.perf_counter()
        report(progress, "steps", 0, size)
        for first in range(0, size, max(block, 1)):
            last = min(first + block, size)
            self._filter_rows(run, first, last)
            _check_finite(run, first, last)
            report(progress, "steps", last, size)
        self._finish(run)
        wall = time.perf_counter() - start
        guard = self._validity(run)
        if guard is not None:
            small_angle.warn(guard, stacklevel=2)
        persistent = {kind: self.persistent[kind] - persistent[kind] for kind in persistent}
        _warn_persistent(persistent)
        info = RunInfo(
            steps=size,
            wall_time_s=wall,
            ignored_columns=run.ignored,
            gate=self.measurement.gate,
            outliers=self.measurement.sensor_counts(run.rejected),
            persistent=persistent,
            validity=guard,
            **self._run_info(),
        )
        return Estimate(
            t=run.t,
            names=self.names,
            x=run.x,
            P=run.P,
            x_prior=run.x_prior,
            P_prior=run.P_prior,
            cross=run.cross,
            nis=run.nis,
            nis_dof=run.nis_dof,
            rejected=run.rejected,
            kind=self.kind,
            fixed=self._fixed(),
            info=info,
        )

    def fuse(self, zrow: np.ndarray, code: int, t: float) -> tuple[float, int, int]:
        """Gate, then fuse, the samples of one time (the filter is at ``t``).

        Parameters
        ----------
        zrow : ndarray, shape (len(columns),)
            Samples in :attr:`columns` order, NaN where missing.
        code : int
            Their available-column code
            (:meth:`~spinaxis.estimators.measurement.MeasurementModel.pattern_codes`).
        t : float
            Their time, s.

        Returns
        -------
        nis : float
            NIS of the fused samples (NaN when none was fused).
        dof : int
            Number of samples fused.
        rejected : int
            Code of the columns gated out as outliers.

        Notes
        -----
        A sensor failing the gate is an outlier unless it failed it at the
        :data:`~spinaxis.estimators.measurement.GATE_RUN` sample times
        before: it is then fused (counted in :attr:`persistent`) until one
        of its samples passes again.
        """
        x, P = self._moments()
        _kept, failed = self.measurement.gate_sensors(code, zrow, x, P, t)
        rejected = 0
        for kind, bits in self.measurement.sensor_bits.items():
            if not code & bits:
                continue
            if not failed & bits:
                self._streak[kind] = 0
            elif self._streak[kind] >= GATE_RUN:
                self.persistent[kind] += 1
            else:
                self._streak[kind] += 1
                self.outliers[kind] += 1
                rejected |= failed & bits
        kept = code & ~rejected
        if not kept:
            return float("nan"), 0, rejected
        nis, dof = self._update(zrow, kept, t)
        return nis, dof, rejected

    # -- the named steps of a run ------------------------------------------------

    def _prepare(self, measurements: Measurements) -> _Run:
        """Check the record's times and allocate the arrays of the run."""
        if not isinstance(measurements, Measurements):
            raise TypeError("measurements: must be a spinaxis.estimators.Measurements")
        t = measurements.t
        n = self.problem.n
        if t.size and t[0] < self.t:
            raise InputFileError(
                measurements.source,
                None,
                None,
                f"t: the first sample (t = {t[0]!r} s) is before the filter's time "
                f"{self.t!r} s (the prior holds at t = 0)",
            )
        limit = self.problem.t_limit
        if t.size and t[-1] > limit:
            k = int(np.flatnonzero(t > limit)[0])
            raise InputFileError(
                measurements.source,
                None,
                None,
                f"t: sample {k} at t = {t[k]!r} s is after the end of the scenario's load "
                f"schedule ({self.problem.t_end!r} s); extend time.duration",
            )
        size = t.size
        # x, P, x_prior, P_prior and cross (n + n^2 floats each), plus the samples.
        check_memory(
            measurements.source,
            size * 8.0 * (2 * n + 3 * n * n + len(self.columns) + 4),
            hint="filter the record in pieces (run() continues from the current estimate)",
        )
        z = measurements.matrix(self.columns)
        return _Run(
            t=t,
            z=z,
            codes=self.measurement.pattern_codes(np.isfinite(z)),
            x=np.empty((size, n)),
            P=np.empty((size, n, n)),
            x_prior=np.empty((size, n)),
            P_prior=np.empty((size, n, n)),
            cross=np.zeros((size, n, n)),
            nis=np.full(size, np.nan),
            nis_dof=np.zeros(size, dtype=int),
            rejected=np.zeros(size, dtype=np.int64),
            ignored=tuple(c for c in measurements.columns if c not in self.columns),
        )

    @abstractmethod
    def _filter_rows(self, run: _Run, first: int, last: int) -> None:
        """Predict to and update at the sample times ``run.t[first:last]``."""

    @abstractmethod
    def _moments(self) -> tuple[np.ndarray, np.ndarray]:
        """The current mean, shape (n,), and covariance, shape (n, n)."""

    @abstractmethod
    def _update(self, zrow: np.ndarray, code: int, t: float) -> tuple[float, int]:
        """Fuse the columns of ``code``; returns (NIS, number fused)."""

    def _validity(self, run: _Run):
        """:func:`spinaxis.validity.of_run` on the estimated trajectory (None for fewer than two times).

        The trajectory is the filter's posterior ``p, q, psi, phi``, the
        known spin ``r(t), theta(t)`` and a velocity that carries the
        linear model's ``w' = e^{i theta} (f - i f3 Gamma) / m``,
        ``v3' = (f3 - Im(conj(f) Gamma)) / m`` (docs/theory/linear.md,
        eq. (eq-linear-model)) along the
        estimated attitude (trapezoid rule); the estimated velocity
        ``e^{i theta} u`` replaces ``w`` when the filter has it.
        """
        t = run.t
        if t.size < 2 or not t[-1] > t[0]:
            return None
        return trajectory_validity(self.problem, t, run.x)

    def _finish(self, run: _Run) -> None:
        """Complete the arrays after the last row (nothing by default)."""
        return None

    def _fixed(self) -> dict[str, float]:
        """Parameters reported with a zero sigma (none by default)."""
        return {}

    def _run_info(self) -> dict[str, Any]:
        """Filter-specific fields of :class:`~spinaxis.estimators.result.RunInfo`."""
        return {}


def _warn_persistent(persistent: dict[str, int]) -> None:
    """Warn when a sensor failed the outlier gate for longer than an outlier does."""
    runs = {kind: n for kind, n in persistent.items() if n}
    if runs:
        counts = ", ".join(f"{kind} at {n}" for kind, n in runs.items())
        warnings.warn(
            f"samples failed the outlier gate at more than {GATE_RUN} successive sample time(s) and were fused "
            f"({counts} sample times): the filter is overconfident, its model differs from the data "
            "by more than its budget (estimator.inertia_uncertainty, torque_walk)",
            UserWarning,
            stacklevel=3,
        )


def _check_finite(run: _Run, first: int, last: int) -> None:
    """Refuse a non-finite estimate in rows ``first:last`` (naming the first such time)."""
    x, p = run.x[first:last], run.P[first:last]
    good = np.isfinite(x).all(axis=1) & np.isfinite(p).all(axis=(1, 2))
    if not good.all():
        k = first + int(np.flatnonzero(~good)[0])
        raise ModelError(
            f"the estimate is not finite at t = {float(run.t[k])!r} s (sample {k}): the filter diverged; "
            "check its prior and process noise (estimator.rate_sigma, estimator.angle_sigma, "
            "estimator.torque_sigma, estimator.torque_walk) against the sensor noise (sensors.gyro_noise, "
            "sensors.attitude_noise, sensors.velocity_noise)"
        )


def trajectory_validity(problem: EstimationProblem, t: np.ndarray, x: np.ndarray):
    """The small-angle model's error estimate along an estimated trajectory.

    Parameters
    ----------
    problem : EstimationProblem
        Body, spin, load schedule and burn; the state layout of ``x``.
    t : ndarray, shape (N,)
        Times, s, non-decreasing, with ``t[-1] > t[0]``.
    x : ndarray, shape (N, n)
        Estimates at ``t`` (``p, q`` rad/s, ``psi, phi`` rad, optionally
        ``u_re, u_im`` m/s).

    Returns
    -------
    spinaxis.validity.Validity

    Notes
    -----
    The states handed to :func:`spinaxis.validity.of_run` are ``p, q,
    psi, phi`` of ``x``, the known spin ``r(t)``, ``theta(t)``, and the
    velocity of the linear model along the estimated attitude (see
    :meth:`SpinFilter._validity`), from zero: the estimate compares errors
    with the change of each quantity, so its starting value does not
    matter.
    """
    from spinaxis.model import loads_at

    names = problem.names
    p, q, psi, phi = (x[:, names.index(k)] for k in ("p", "q", "psi", "phi"))
    r = np.asarray(problem.spin.rate(t), dtype=float) * np.ones_like(t)
    theta = np.asarray(problem.spin.angle(t), dtype=float) * np.ones_like(t)
    loads = loads_at(problem.segments, t)
    f1, f2, f3 = loads[:, 3], loads[:, 4], loads[:, 5]
    mass = np.full(t.shape, problem.body5[4])
    if problem.burn is not None:
        now = problem.burn.at(t)
        f1, f2, f3 = f1 + now.force[0], f2 + now.force[1], f3 + now.force[2]
        mass = np.asarray(now.mass, dtype=float) * np.ones_like(t)
    gamma = psi + 1j * phi
    force = f1 + 1j * f2
    turn = np.exp(1j * theta)
    dt = np.diff(t)
    w_rate = turn * (force - 1j * f3 * gamma) / mass
    v3_rate = (f3 - np.imag(np.conj(force) * gamma)) / mass
    w = np.concatenate(([0.0], np.cumsum(0.5 * (w_rate[1:] + w_rate[:-1]) * dt)))
    v3 = np.concatenate(([0.0], np.cumsum(0.5 * (v3_rate[1:] + v3_rate[:-1]) * dt)))
    if "u_re" in names:
        w = turn * (x[:, names.index("u_re")] + 1j * x[:, names.index("u_im")])
    zero = np.zeros_like(t)
    states = (p, q, r, psi, phi, theta, w.real, w.imag, v3, zero, zero, zero)
    return small_angle.of_run(t, states, problem.body5, problem.segments, burn=problem.burn)
