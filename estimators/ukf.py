r"""Unscented Kalman filter with the closed form as its process function.

The filter is :class:`filterpy.kalman.UnscentedKalmanFilter` with
:class:`filterpy.kalman.MerweScaledSigmaPoints`.  Its process function
``fx`` propagates all ``2n + 1`` sigma points over a step at once with the
closed form (seed eqs. (3), (6)-(11); docs/theory/filters.md, "ukf: the
closed form as the process function"; see
:class:`~spinaxis.estimators.process.ClosedFormTransition`), so ``lam`` can
be estimated jointly with the state and the disturbance torques: ``lam``
enters the closed form nonlinearly, through ``a1, a2`` and ``Omega``.

In a burn (``[propulsion]``, docs/theory/burn.md) the process function is the closed
form of the burn, :func:`spinaxis.analytic.final_state` with ``burn=`` over
each step (split at the thrust table's rows), on all sigma points at once:
``lam``, the torques and the nozzle distance are arrays over the points, the
nozzle distance in the burn's fields (``le0`` and ``le_bo`` shifted
together).  So the filter can also estimate the nozzle distance, which sets
the jet damping ``mdot le^2`` and the lever arm of the thrust's tilt.

* **Predict**: sigma points ``X_i`` of ``(x, P)``; ``Y_i = fx(X_i)``;
  ``x^- = sum Wm_i Y_i``, ``P^- = sum Wc_i (Y_i - x^-)(Y_i - x^-)^T + Q``
  (the unscented transform, passed to filterpy through its ``UT`` hook in a
  form without ``diag(Wc)``), symmetrised.  The cross covariance
  ``sum Wc_i (X_i - x)(Y_i - x^-)^T`` is kept for the smoother.
* **Update**: filterpy's unscented update with the (linear) measurement
  function ``h(x) = H x``, then the covariance is recomputed in the Joseph
  form ``P = (I - K H) P^- (I - K H)^T + K R K^T``, equal to filterpy's
  ``P^- - K S K^T`` for a linear ``h`` but positive semi-definite for any
  rounding of ``K``, and symmetrised.  NIS ``y^T S^-1 y`` is logged.

filterpy's hooks carry the speed-ups, each computing filterpy's own
formula: the process function on all sigma points at once
(:class:`VectorisedUKF`), the sigma points and the cross covariance as array
operations, the Cholesky factor by LAPACK ``dpotrf`` (``sqrt_method``), the
2x2 inverse of ``S`` in closed form (``inv``).

The default sigma-point parameters ``alpha = 1, beta = 2, kappa = 0`` give
all-positive covariance weights (``Wc_0 = 2``, ``Wc_i = 1/(2n)``), so ``P^-``
is a positive combination of outer products plus ``Q``.

References
----------
S. J. Julier and J. K. Uhlmann, "Unscented filtering and nonlinear
estimation", Proc. IEEE 92(3), 2004.  R. van der Merwe, *Sigma-Point Kalman
Filters for Probabilistic Inference in Dynamic State-Space Models*, PhD
thesis, OGI, 2004 (scaled sigma points).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np
from filterpy.kalman import MerweScaledSigmaPoints
from filterpy.kalman import UnscentedKalmanFilter as _FilterpyUKF
from scipy.linalg.lapack import dpotrf as _dpotrf

from spinaxis.errors import ModelError

from .base import SpinFilter, _Run
from .budget import InertiaConsider
from .kf import small_inverse
from .problem import EstimationProblem
from .process import BurningTransition, ClosedFormTransition, LinearProcessModel

__all__ = [
    "UnscentedEstimator",
    "VectorisedUKF",
    "SigmaPoints",
    "upper_cholesky",
    "unscented_transform",
    "LAM_TABLE_SIGMAS",
]

#: Half width of the lam table, in prior sigmas of lam.
LAM_TABLE_SIGMAS = 10.0


class VectorisedUKF(_FilterpyUKF):
    """filterpy's UKF with a process function applied to all sigma points at once.

    ``fx(sigmas, dt, **fx_args)`` takes the (2n+1, n) array of sigma points
    and returns the propagated array; filterpy itself calls ``fx`` once per
    sigma point.  The cross covariance of the update is one matrix product
    instead of filterpy's loop.  Everything else is filterpy's.

    Attributes
    ----------
    sigmas_x : ndarray, shape (2n+1, n)
        Sigma points of the last prediction, before propagation.
    sigmas_y : ndarray, shape (2n+1, n)
        The same points after ``fx`` (filterpy's ``sigmas_f`` is redrawn
        from the prior at the end of ``predict``).
    """

    def compute_process_sigmas(self, dt, fx=None, **fx_args):
        """Sigma points of ``(x, P)`` propagated by one vectorised ``fx`` call.

        Parameters
        ----------
        dt : float
            Step, s.
        fx : callable, optional
            ``fx(sigmas, dt, **fx_args) -> sigmas``; default ``self.fx``.
        **fx_args
            Passed to ``fx``.
        """
        if fx is None:
            fx = self.fx
        self.sigmas_x = self.points_fn.sigma_points(self.x, self.P)
        self.sigmas_y = fx(self.sigmas_x, dt, **fx_args)
        self.sigmas_f = self.sigmas_y.copy()

    def cross_variance(self, x, z, sigmas_f, sigmas_h):
        """``Pxz = sum_i Wc_i (X_i - x)(Z_i - z)^T`` in one product.

        Same value as filterpy's loop over the sigma points (the residuals
        here are plain differences).

        Parameters
        ----------
        x : ndarray, shape (n,)
            Prior mean.
        z : ndarray, shape (m,)
            Predicted measurement.
        sigmas_f : ndarray, shape (2n+1, n)
            Prior sigma points.
        sigmas_h : ndarray, shape (2n+1, m)
            Their measurements.

        Returns
        -------
        ndarray, shape (n, m)
        """
        return ((sigmas_f - x) * self.Wc[:, None]).T @ (sigmas_h - z)


class SigmaPoints(MerweScaledSigmaPoints):
    """filterpy's :class:`~filterpy.kalman.MerweScaledSigmaPoints`, with the
    2n+1 points built in one array operation (same points, same order:
    ``x``, ``x + U[k]``, ``x - U[k]`` with ``U`` the upper Cholesky factor of
    ``(n + lambda) P``)."""

    def sigma_points(self, x, P):
        """Sigma points of ``(x, P)``.

        Parameters
        ----------
        x : ndarray, shape (n,)
            Mean.
        P : ndarray, shape (n, n)
            Covariance, symmetric positive definite.

        Returns
        -------
        ndarray, shape (2n+1, n)
        """
        n = self.n
        lambda_ = self.alpha**2 * (n + self.kappa) - n
        u = self.sqrt((lambda_ + n) * np.asarray(P))
        x = np.asarray(x, dtype=float)
        return np.concatenate((x[None, :], x + u, x - u))


def upper_cholesky(a: np.ndarray) -> np.ndarray:
    """Upper Cholesky factor ``U`` with ``U^T U = a`` (filterpy's convention,
    :func:`scipy.linalg.cholesky`), by LAPACK ``dpotrf`` directly.

    Parameters
    ----------
    a : ndarray, shape (n, n)
        Symmetric positive definite.

    Returns
    -------
    ndarray, shape (n, n)

    Raises
    ------
    numpy.linalg.LinAlgError
        If ``a`` is not positive definite (the covariance lost definiteness).
    """
    factor, info = _dpotrf(a, lower=0, clean=1)
    if info != 0:
        raise np.linalg.LinAlgError(f"covariance is not positive definite (LAPACK dpotrf info = {info})")
    return factor


def unscented_transform(sigmas, Wm, Wc, noise_cov=None, mean_fn=None, residual_fn=None):
    """filterpy's :func:`~filterpy.kalman.unscented_transform` for plain
    residuals, without forming ``diag(Wc)``: ``x = sum Wm_i X_i``,
    ``P = sum Wc_i (X_i - x)(X_i - x)^T + noise_cov``.

    Parameters
    ----------
    sigmas : ndarray, shape (2n+1, k)
        Sigma points.
    Wm, Wc : ndarray, shape (2n+1,)
        Mean and covariance weights.
    noise_cov : ndarray, shape (k, k), optional
        Added to the covariance.
    mean_fn, residual_fn : None
        Must be None (plain means and differences), as in this filter.

    Returns
    -------
    x : ndarray, shape (k,)
    P : ndarray, shape (k, k)

    Raises
    ------
    spinaxis.errors.ModelError
        If ``mean_fn`` or ``residual_fn`` is given.
    """
    if mean_fn is not None or residual_fn not in (None, np.subtract):
        raise ModelError("unscented_transform: custom mean or residual functions are not supported")
    x = Wm @ sigmas
    y = sigmas - x
    P = (y * Wc[:, None]).T @ y
    if noise_cov is not None:
        P = P + noise_cov
    return x, P


def _linear_hx(x: np.ndarray, H: np.ndarray, rows: np.ndarray | None = None) -> np.ndarray:
    """``h(x) = H x``; ``x[rows]`` when every row of ``H`` picks one state."""
    return H @ x if rows is None else x[rows]


def _selection(h: np.ndarray) -> np.ndarray | None:
    """State index of each row of ``H`` if each row is a unit vector, else None."""
    ones = h == 1.0
    if np.all(ones.sum(axis=1) == 1) and np.all((h == 0.0) | ones):
        return np.argmax(ones, axis=1)
    return None


class UnscentedEstimator(SpinFilter):
    r"""Unscented Kalman filter of attitude, disturbance torques, ``lam`` and the nozzle distance.

    Parameters
    ----------
    scenario : spinaxis.scenario.Scenario
        Prior mean (``[initial]``, ``[loads].torque``, ``lam`` from
        ``[body]``/``[charge]``, the burn of ``[propulsion]``), ``[sensors]``
        noise and ``[estimator]`` sigmas; ``lam`` is estimated when
        ``lam_sigma > 0``, the nozzle distance at ignition when
        ``nozzle_sigma > 0`` (a burn only).
    mode : {"table", "direct"}, default "table"
        How ``fx`` evaluates the constant-mass closed form (see
        :class:`~spinaxis.estimators.process.ClosedFormTransition`); in a
        burn every step calls :func:`spinaxis.analytic.final_state`.
    fx : callable, optional
        Replace the process function: ``fx(sigmas, dt, t0=..., t1=...)``
        on the (2n+1, n) sigma points.  For comparisons (the benchmark's
        ``solve_ivp`` process function).
    alpha, beta, kappa : float, default 1.0, 2.0, 0.0
        :class:`filterpy.kalman.MerweScaledSigmaPoints` parameters.
    **options
        Overrides of ``[estimator]`` keys (``lam_sigma=50.0``, ...).

    Attributes
    ----------
    problem : EstimationProblem
        Everything taken from the scenario.
    transition : ClosedFormTransition
        The closed-form attitude transition, tabulated in ``lam`` per dt.
    burning : BurningTransition or None
        The burn's closed form over each piece of a step (with
        ``[propulsion]``; None otherwise).
    filter : VectorisedUKF
        The filterpy filter.  ``x`` (shape (n,)) and ``P`` (shape (n, n))
        are the estimate and its covariance; ``x_prior``, ``P_prior`` the
        last prediction; ``sigmas_f`` (shape (2n+1, n)) the prior sigma
        points; ``y`` (shape (m,)), ``S``, ``SI`` (shape (m, m)) and ``K``
        (shape (n, m)) the last innovation, its covariance and inverse, and
        the gain; ``Wm``, ``Wc`` (shape (2n+1,)) the weights.
    names : tuple of str
        ``p, q`` (rad/s), ``psi, phi`` (rad), ``M1, M2`` (N m), optionally
        ``lam`` (N m s), ``nozzle`` (m) and ``bias_p, bias_q`` (rad/s).
    t : float
        Time of ``filter.x``, s.

    budget : InertiaConsider or None
        The consider parameters of the inertia's uncertainty (None when
        ``inertia_uncertainty`` is 0).
    outliers : dict of str to int
        Sample times gated out per sensor.

    Notes
    -----
    The process noise (``torque_walk > 0``) is the kf's exact ``Q`` at the
    prior ``lam`` and nozzle distance, with no noise on these parameters.
    The inertia's consider parameters (``inertia_uncertainty > 0``) are
    carried with the linear model's transition at the prior ``lam``
    (:meth:`InertiaConsider.linear_transition
    <spinaxis.estimators.budget.InertiaConsider.linear_transition>`); their
    share of the covariance is added to ``Q``.  Samples are gated as in the
    kf, with ``S = H P^- H^T + R`` (the unscented transform of the linear
    measurement function reproduces it exactly).
    """

    kind = "ukf"

    def __init__(
        self,
        scenario: Any,
        *,
        mode: str = "table",
        fx: Callable | None = None,
        alpha: float = 1.0,
        beta: float = 2.0,
        kappa: float = 0.0,
        **options: Any,
    ) -> None:
        problem = EstimationProblem.from_scenario(scenario, kind="ukf", **options)
        self._setup(problem, mode=mode, fx=fx, alpha=alpha, beta=beta, kappa=kappa)

    @classmethod
    def from_problem(
        cls,
        problem: EstimationProblem,
        *,
        mode: str = "table",
        fx: Callable | None = None,
        alpha: float = 1.0,
        beta: float = 2.0,
        kappa: float = 0.0,
    ) -> UnscentedEstimator:
        """A filter for an already built :class:`EstimationProblem`.

        Parameters
        ----------
        problem : EstimationProblem
            Built for ``kind="ukf"``.
        mode : {"table", "direct"}, default "table"
            How ``fx`` evaluates the closed form.
        fx : callable, optional
            Replace the process function (see the class).
        alpha, beta, kappa : float, default 1.0, 2.0, 0.0
            Sigma-point parameters.

        Returns
        -------
        UnscentedEstimator
        """
        self = cls.__new__(cls)
        self._setup(problem, mode=mode, fx=fx, alpha=alpha, beta=beta, kappa=kappa)
        return self

    def _setup(
        self, problem: EstimationProblem, *, mode: str, fx: Callable | None, alpha: float, beta: float, kappa: float
    ) -> None:
        SpinFilter.__init__(self, problem)
        self._options = {"mode": mode, "fx": fx, "alpha": alpha, "beta": beta, "kappa": kappa}
        names = problem.names
        self._i_torque = [names.index(m) for m in ("M1", "M2") if m in names]
        # M1, M2 are adjacent: a slice reads them as a view, not a copy.
        self._torque_cols = slice(self._i_torque[0], self._i_torque[0] + 2) if self._i_torque else None
        self._i_lam = names.index("lam") if "lam" in names else None
        self._i_nozzle = names.index("nozzle") if "nozzle" in names else None
        lam0 = problem.body5[3]
        half = LAM_TABLE_SIGMAS * problem.estimator.lam_sigma if self._i_lam is not None else 0.0
        self.transition = ClosedFormTransition(problem.body5, problem.r0, lam0, half, mode=mode)
        self.burning = BurningTransition(problem) if problem.burn is not None else None
        self._noise = None
        if problem.estimator.torque_walk > 0.0 and self._i_torque:
            reduced = tuple(n for n in names if n not in ("lam", "nozzle"))
            keep = [names.index(n) for n in reduced]
            sub = dataclasses.replace(problem, names=reduced, x0=problem.x0[keep], P0=problem.P0[np.ix_(keep, keep)])
            self._noise = (LinearProcessModel(sub), keep)
        n = problem.n
        points = SigmaPoints(n, alpha=alpha, beta=beta, kappa=kappa, sqrt_method=upper_cholesky)
        ukf = VectorisedUKF(
            dim_x=n,
            dim_z=len(self.columns),
            dt=1.0,
            hx=_linear_hx,
            fx=self.process if fx is None else fx,
            points=points,
        )
        ukf.x = problem.x0.copy()
        ukf.P = problem.P0.copy()
        ukf.Q = np.zeros((n, n))
        ukf.x_prior, ukf.P_prior = ukf.x.copy(), ukf.P.copy()
        ukf.inv = small_inverse
        self.filter = ukf
        self._rows: dict[int, np.ndarray | None] = {}
        self._eye = np.eye(n)
        self.budget = InertiaConsider(problem) if problem.estimator.inertia_uncertainty > 0.0 else None

    def reset(self) -> None:
        """Back to the prior at t = 0: the filter as built (its ``lam`` tables afresh)."""
        self._setup(self.problem, **self._options)

    def _fixed(self) -> dict[str, float]:
        return {} if self._i_lam is not None else {"lam": float(self.problem.body5[3])}

    def process(self, sigmas: np.ndarray, dt: float, t0: float, t1: float) -> np.ndarray:
        """The process function ``fx``: sigma points from ``t0`` to ``t1``.

        Parameters
        ----------
        sigmas : ndarray, shape (K, n)
            States at ``t0``.
        dt : float
            ``t1 - t0``, s (filterpy's argument; the pieces come from
            ``t0, t1``).
        t0, t1 : float
            Step start and end, s.

        Returns
        -------
        ndarray, shape (K, n)
            States at ``t1``: ``p, q, psi, phi`` by the closed form (of the
            burn, with ``[propulsion]``), the torques shifted by the prior
            mean's jumps at segment boundaries, ``lam``, the nozzle distance
            and biases unchanged.
        """
        problem = self.problem
        out = np.array(sigmas, dtype=float, copy=True)
        if problem.burn is not None:
            return self._burning(out, t0, t1)
        if len(problem.segments) == 1 and t1 <= problem.t_end:
            pieces = [(t1 - t0, 0)]
            prev = 0
        else:
            pieces = problem.pieces(t0, t1)
            prev = problem.segment_of(t0)
        for piece_dt, seg in pieces:
            torque = self._torque_on(out, seg, prev)
            lam = out[:, self._i_lam] if self._i_lam is not None else problem.body5[3]
            out[:, :4] = self.transition.propagate(out[:, :4], torque, lam, piece_dt)
            prev = seg
        return out

    def _burning(self, out: np.ndarray, t0: float, t1: float) -> np.ndarray:
        """:meth:`process` in a burn: :class:`~spinaxis.estimators.process.BurningTransition`
        on every piece of the step (split at the thrust rows and the load
        segments), on all sigma points at once."""
        problem = self.problem
        prev = problem.segment_of(t0)
        shift = None if self._i_nozzle is None else out[:, self._i_nozzle] - problem.x0[self._i_nozzle]
        lam = out[:, self._i_lam] if self._i_lam is not None else problem.body5[3]
        for a, b, seg in problem.spans(t0, t1):
            torque = self._torque_on(out, seg, prev)
            out[:, :4] = self.burning.propagate(out[:, :4], torque, lam, shift, a, b, problem.segments[seg][2])
            prev = seg
        return out

    def _torque_on(self, out: np.ndarray, seg: int, prev: int) -> np.ndarray:
        """The sigma points' torques ``(K, 2)`` on segment ``seg``: the torque
        states, shifted by the prior mean's jump from segment ``prev``, or the
        known torques when they are not states."""
        problem = self.problem
        if not self._i_torque:
            return np.broadcast_to(problem.torque_prior(seg), (out.shape[0], 2))
        if seg != prev:
            out[:, self._torque_cols] += problem.torque_prior(seg) - problem.torque_prior(prev)
        return out[:, self._torque_cols]

    def _q(self, t0: float, t1: float) -> np.ndarray:
        if self._noise is None:
            return self.filter.Q
        model, keep = self._noise
        _f, _c, q_sub = model.step(t0, t1)
        q = np.zeros((self.problem.n, self.problem.n))
        q[np.ix_(keep, keep)] = q_sub
        return q

    def _moments(self) -> tuple[np.ndarray, np.ndarray]:
        return self.filter.x, self.filter.P

    def _predict(self, t0: float, t1: float) -> np.ndarray:
        ukf = self.filter
        x_post = ukf.x.copy()
        ukf.Q = self._q(t0, t1)
        extra = None
        if self.budget is not None:
            cross = self.budget.cross
            f = self.budget.linear_transition(t0, t1)
            ukf.Q = ukf.Q + self.budget.predict(f, x_post, t0, t1)
            extra = cross @ self.budget.last_fc.T
        ukf.predict(dt=t1 - t0, UT=unscented_transform, t0=t0, t1=t1)
        p = ukf.P
        ukf.P = 0.5 * (p + p.T)
        ukf.P_prior = ukf.P.copy()
        # Cross covariance Cov(x_post, x_prior) of the sigma points (smoother),
        # plus the consider parameters' share P_xc F_c^T.
        dx = ukf.sigmas_x - x_post
        dy = ukf.sigmas_y - ukf.x
        out = (dx * ukf.Wc[:, None]).T @ dy
        return out if extra is None else out + extra

    def _update(self, zrow: np.ndarray, code: int, t: float) -> tuple[float, int]:
        ukf = self.filter
        h, r, select = self.measurement.matrices(code, t)
        if code not in self._rows:
            self._rows[code] = _selection(h)
        p_prior = ukf.P
        ukf.update(zrow[select], R=r, UT=unscented_transform, H=h, rows=self._rows[code])
        k = ukf.K
        i_kh = self._eye - k @ h
        p = i_kh @ p_prior @ i_kh.T + (k * np.diag(r)) @ k.T
        ukf.P = 0.5 * (p + p.T)
        ukf.P_post = ukf.P.copy()
        if self.budget is not None:
            self.budget.correct(k, h)
        y = ukf.y
        return float(y @ ukf.SI @ y), select.size

    # -- a whole record (the steps of SpinFilter.run) -----------------------------

    def _filter_rows(self, run: _Run, first: int, last: int) -> None:
        ukf = self.filter
        t_prev = self.t
        for k in range(first, last):
            tk = float(run.t[k])
            if tk > t_prev:
                run.cross[k] = self._predict(t_prev, tk)
                t_prev = tk
            else:
                # No prediction before this update (t = 0, or a repeated time):
                # draw its sigma points here; the step's cross covariance is P.
                ukf.sigmas_f = ukf.points_fn.sigma_points(ukf.x, ukf.P)
                if k > 0:
                    run.cross[k] = ukf.P
            run.x_prior[k] = ukf.x
            run.P_prior[k] = ukf.P
            code = int(run.codes[k])
            if code:
                run.nis[k], run.nis_dof[k], run.rejected[k] = self.fuse(run.z[k], code, tk)
            run.x[k] = ukf.x
            run.P[k] = ukf.P
        self.t = t_prev

    def _run_info(self) -> dict[str, Any]:
        return {
            "mode": "burn" if self.problem.burn is not None else self.transition.mode,
            "tables": len(self.transition.tables),
            "table_rebuilds": self.transition.rebuilds,
        }
