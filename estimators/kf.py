r"""Linear Kalman filter on the exact discretisation of the linear model.

The filter is :class:`filterpy.kalman.KalmanFilter`; this module supplies
its matrices at every step and keeps the record of the run.

* **Predict**: ``x^- = F x + c``, ``P^- = F P F^T + Q`` with ``F, c, Q``
  from :class:`~spinaxis.estimators.process.LinearProcessModel` (the exact
  Van Loan discretisation of the LTI model of docs/theory/linear.md over the
  step, eq. (eq-van-loan), cached per dt; in a burn, the time-varying model
  of docs/theory/burn.md frozen on each step, with
  the burn's spin and its known thrust and misalignment torque);
  ``P^-`` is symmetric to rounding and is stored symmetrised.  A known
  control torque ``u`` held over the step (:meth:`KalmanEstimator.predict`)
  adds ``G u``, ``G`` the transition's torque columns.  With
  ``estimator.inertia_uncertainty > 0`` the relative inertia errors are
  consider parameters (:class:`~spinaxis.estimators.budget.InertiaConsider`):
  their share of the covariance is added to ``Q`` and their cross covariance
  with the state is carried.
* **Update** with the samples present at that time (an empty field is
  skipped, never read as zero), after the outlier gate of each sensor
  (:meth:`~spinaxis.estimators.measurement.MeasurementModel.gate_sensors`):
  ``y = z - H x^-``, ``S = H P^- H^T + R``,
  ``K = P^- H^T S^-1``, ``x = x^- + K y`` and the Joseph form
  ``P = (I - K H) P^- (I - K H)^T + K R K^T`` (filterpy's own update,
  which keeps ``P`` symmetric positive semi-definite for any gain), then
  ``P`` is symmetrised.  The normalised innovation squared
  ``nis = y^T S^-1 y`` is logged at every update.

References
----------
R. E. Kalman, "A new approach to linear filtering and prediction problems",
J. Basic Eng. 82(1), 1960.  R. S. Bucy and P. D. Joseph, *Filtering for
Stochastic Processes with Applications to Guidance*, 1968 (Joseph form).
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
from filterpy.kalman import KalmanFilter

from spinaxis.errors import ModelError

from .base import SpinFilter, _Run
from .budget import InertiaConsider
from .problem import EstimationProblem
from .process import LinearProcessModel

__all__ = ["KalmanEstimator", "small_inverse"]


def small_inverse(s: np.ndarray) -> np.ndarray:
    """Inverse of an innovation covariance, closed form for 1x1 and 2x2.

    filterpy's ``KalmanFilter.inv`` hook (default :func:`numpy.linalg.inv`):
    most steps fuse the two gyro axes only, and the 2x2 formula skips
    numpy's general-purpose overhead.

    Parameters
    ----------
    s : ndarray, shape (m, m)
        Symmetric positive definite.

    Returns
    -------
    ndarray, shape (m, m)
    """
    m = s.shape[0]
    if m == 2:
        a, b, c, d = s[0, 0], s[0, 1], s[1, 0], s[1, 1]
        det = a * d - b * c
        return np.array([[d / det, -b / det], [-c / det, a / det]])
    if m == 1:
        return 1.0 / s
    return np.linalg.inv(s)


class KalmanEstimator(SpinFilter):
    r"""Linear Kalman filter of a spinning body's attitude and disturbance torques.

    Parameters
    ----------
    scenario : spinaxis.scenario.Scenario
        Prior mean (``[initial]``, ``[loads].torque``), known forces,
        body, the burn (``[propulsion]``: its thrust, misalignment torque,
        mass, inertia and jet damping are known), ``[sensors]`` noise and
        ``[estimator]`` sigmas.
    **options
        Overrides of ``[estimator]`` keys, e.g. ``torque_sigma=5.0``,
        ``velocity=True``, ``bias_sigma=1e-4``.

    Attributes
    ----------
    problem : EstimationProblem
        Everything taken from the scenario.
    model : LinearProcessModel
        Exact discrete process model, cached per dt (in a burn, frozen on
        each step and cached per step time).
    filter : filterpy.kalman.KalmanFilter
        The filterpy filter.  Its ``x`` (shape (n, 1)) is the state
        estimate and ``P`` (shape (n, n)) its covariance; ``x_prior``,
        ``P_prior`` the last prediction; ``y`` (shape (m, 1)), ``S``, ``SI``
        (shape (m, m)) and ``K`` (shape (n, m)) the last innovation, its
        covariance and inverse, and the gain, with m the number of samples
        fused at that time.
    names : tuple of str
        State names in order: ``p, q`` (rad/s), ``psi, phi`` (rad),
        optionally ``u_re, u_im`` (m/s), ``M1, M2`` (N m) and optionally
        ``bias_p, bias_q`` (rad/s).
    t : float
        Time of ``filter.x``, s.
    budget : InertiaConsider or None
        The consider parameters of the inertia's uncertainty (None when
        ``inertia_uncertainty`` is 0).
    outliers : dict of str to int
        Sample times gated out per sensor (:meth:`update` and :meth:`run`).

    Raises
    ------
    spinaxis.errors.ScenarioError
        If ``nozzle_sigma > 0`` (field ``estimator.nozzle_sigma``): only the
        ukf estimates the nozzle distance; or a configured sensor cannot be
        fused (:meth:`EstimationProblem.from_scenario
        <spinaxis.estimators.problem.EstimationProblem.from_scenario>`).

    Warns
    -----
    UserWarning
        If ``lam_sigma > 0``: the kf keeps ``lam`` fixed (only the ukf
        estimates it).

    Examples
    --------
    >>> import spinaxis
    >>> from spinaxis.estimators import KalmanEstimator, synthesize
    >>> scenario = spinaxis.default_scenario()
    >>> run = synthesize(scenario, seed=1, duration=2.0)
    >>> est = KalmanEstimator(scenario).run(run.measurements)
    >>> est.names
    ('p', 'q', 'psi', 'phi', 'M1', 'M2')
    """

    kind = "kf"

    def __init__(self, scenario: Any, **options: Any) -> None:
        problem = EstimationProblem.from_scenario(scenario, kind="kf", **options)
        if problem.estimator.lam_sigma > 0.0:
            warnings.warn(
                "estimator.lam_sigma is ignored by the kf, which keeps lam fixed at its prior "
                "mean; use filter = 'ukf' to estimate lam",
                UserWarning,
                stacklevel=2,
            )
        self._setup(problem)

    def _setup(self, problem: EstimationProblem, model: LinearProcessModel | None = None) -> None:
        SpinFilter.__init__(self, problem)
        self.model = LinearProcessModel(problem) if model is None else model
        kf = KalmanFilter(dim_x=problem.n, dim_z=len(self.columns))
        kf.x = problem.x0.reshape(-1, 1).copy()
        kf.P = problem.P0.copy()
        kf.Q = np.zeros((problem.n, problem.n))
        kf.x_prior, kf.P_prior = kf.x.copy(), kf.P.copy()
        kf.x_post, kf.P_post = kf.x.copy(), kf.P.copy()
        kf.inv = small_inverse
        self.filter = kf
        self._eye = np.eye(problem.n)
        self._torque = [problem.names.index(m) for m in ("M1", "M2") if m in problem.names]
        self._dynamic = [i for i, name in enumerate(problem.names) if name in ("p", "q", "psi", "phi", "u_re", "u_im")]
        self.budget = InertiaConsider(problem) if problem.estimator.inertia_uncertainty > 0.0 else None
        self._cross_extra: np.ndarray | None = None

    @classmethod
    def from_problem(cls, problem: EstimationProblem) -> KalmanEstimator:
        """A filter for an already built :class:`EstimationProblem`.

        Parameters
        ----------
        problem : EstimationProblem
            Built for ``kind="kf"``.

        Returns
        -------
        KalmanEstimator
        """
        self = cls.__new__(cls)
        self._setup(problem)
        return self

    def reset(self) -> None:
        """Back to the prior at t = 0, keeping the process model and its cache.

        A second run over the same step times (a Monte Carlo of the same
        prior) then reuses every transition, also those of a burn.
        """
        self._setup(self.problem, self.model)

    # -- one step at a time (closed loops) -----------------------------------

    def predict(self, t: float, control=None) -> np.ndarray:
        """Predict the estimate to time ``t``.

        Parameters
        ----------
        t : float
            Time, s, >= the current :attr:`t`.
        control : sequence of 2 float, optional
            A known control torque ``(M1, M2)``, N m, held from :attr:`t`
            to ``t``: added to the prediction through the transition's
            torque columns (``x += F[:, M] u`` on the dynamic states), and
            part of the inertia sensitivity of the budget.

        Returns
        -------
        F : ndarray, shape (n, n)
            The transition used (identity if ``t`` equals :attr:`t`).

        Raises
        ------
        spinaxis.errors.ModelError
            If ``t`` is before :attr:`t`, or a control is given without the
            torque states.
        """
        if t < self.t:
            raise ModelError(f"t: cannot predict backwards from {self.t!r} s to {t!r} s")
        if t == self.t:
            return self._eye
        if control is not None and not self._torque:
            raise ModelError("control: a known control torque needs the torque states (estimator.torque_sigma > 0)")
        f = self._predict(self.t, t, control)
        self.t = float(t)
        return f

    def update(self, values: dict[str, float]) -> float:
        """Fuse the samples available at the current time.

        Parameters
        ----------
        values : dict of str to float
            Column name (``gyro_p, gyro_q, att_psi, att_phi``, ``vel_x,
            vel_y``) to sample; NaN or absent columns are skipped.

        Returns
        -------
        float
            NIS of the update, NaN if nothing was fused (no sample, or every
            sample gated out as an outlier: counted in :attr:`outliers`).
        """
        z = np.array([[values.get(c, np.nan) for c in self.columns]], dtype=float)
        code = int(self.measurement.pattern_codes(np.isfinite(z))[0])
        if code == 0:
            return float("nan")
        return self.fuse(z[0], code, self.t)[0]

    def _moments(self) -> tuple[np.ndarray, np.ndarray]:
        return self.filter.x[:, 0], self.filter.P

    def _predict(self, t0: float, t1: float, control=None) -> np.ndarray:
        """``x^- = F x + c (+ G u)``, ``P^- = F P F^T + Q`` (+ the budget's share) over ``[t0, t1]``; returns ``F``."""
        f, c, q = self.model.step(t0, t1)
        if self.budget is not None:
            cross = self.budget.cross
            q = q + self.budget.predict(f, self.filter.x[:, 0], t0, t1, control)
            # Cov(x_post(t0), x_prior(t1)) gains P_xc F_c^T (the smoother's cross covariance).
            self._cross_extra = cross @ self.budget.last_fc.T
        if control is not None and np.any(control):
            c = c + self._control_response(f, control)
        if c is self.model.zero_c:
            self.filter.predict(F=f, Q=q)
        else:
            self.filter.predict(u=c.reshape(-1, 1), B=self._eye, F=f, Q=q)
        return f

    def _control_response(self, f: np.ndarray, control) -> np.ndarray:
        """``G u``: the dynamic states' response to the control torque held over the step."""
        out = np.zeros(self.problem.n)
        out[self._dynamic] = f[np.ix_(self._dynamic, self._torque)] @ np.asarray(control, dtype=float)
        return out

    def _update(self, zrow: np.ndarray, code: int, t: float) -> tuple[float, int]:
        """filterpy's Joseph-form update with the samples of ``code``; returns (NIS, m)."""
        h, r, select = self.measurement.matrices(code, t)
        kf = self.filter
        kf.update(zrow[select].reshape(-1, 1), r, h)
        kf.P = 0.5 * (kf.P + kf.P.T)
        if self.budget is not None:
            self.budget.correct(kf.K, h)
        y = kf.y[:, 0]
        return float(y @ kf.SI @ y), select.size

    # -- a whole record (the steps of SpinFilter.run) -----------------------------

    def _filter_rows(self, run: _Run, first: int, last: int) -> None:
        kf = self.filter
        if first == 0:
            run.transitions = [self._eye] * run.t.size
        transitions = run.transitions
        t_prev = self.t
        for k, tk, code in zip(range(first, last), run.t[first:last].tolist(), run.codes[first:last].tolist()):
            if tk > t_prev:
                transitions[k] = self._predict(t_prev, tk)
                t_prev = tk
                if self._cross_extra is not None:
                    run.cross[k] = self._cross_extra
            run.x_prior[k] = kf.x[:, 0]
            run.P_prior[k] = kf.P
            if code:
                run.nis[k], run.nis_dof[k], run.rejected[k] = self.fuse(run.z[k], code, tk)
            run.x[k] = kf.x[:, 0]
            run.P[k] = kf.P
        self.t = t_prev

    def _finish(self, run: _Run) -> None:
        # F P F^T + Q is symmetric up to rounding; store it exactly symmetric
        # (the filter's own P is symmetrised after every update).
        run.P_prior += np.swapaxes(run.P_prior, 1, 2)
        run.P_prior *= 0.5
        run.P += np.swapaxes(run.P, 1, 2)
        run.P *= 0.5
        # Cross covariances of the steps, for the smoother: P[k-1] F_k^T (plus
        # the consider parameters' share, already in run.cross).
        if run.t.size > 1:
            run.cross[1:] += run.P[:-1] @ np.swapaxes(np.array(run.transitions[1:]), 1, 2)

    def _run_info(self) -> dict[str, Any]:
        return {"cached_steps": len(self.model.cache)}
