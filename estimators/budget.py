r"""The filters' model-error budget: the inertia's uncertainty as consider parameters.

The process models (:mod:`spinaxis.estimators.process`) take the inertias
``D1, D2, D3`` of ``[body]`` as exact.  When the plant's differ, by
``D_i (1 + delta_i)``, Euler's equations (seed eq. (1))
written with the model's inertias hold an extra torque on the transverse
axes:

.. math::

    D_1 \dot p + ((D_3 - D_2) r + \lambda) q &= M_1 + w_1, &
    w_1 &= -\delta_1 D_1 \dot p - (\delta_3 D_3 - \delta_2 D_2) r q, \\
    D_2 \dot q - ((D_3 - D_1) r + \lambda) p &= M_2 + w_2, &
    w_2 &= -\delta_2 D_2 \dot q + (\delta_3 D_3 - \delta_1 D_1) r p,

to first order in ``delta`` (the exact ``w`` has ``D_i (1 + delta_i)`` in
the products; the difference is second order).  So ``w = S(x, u) delta``
with the sensitivity

.. math::

    S = \begin{pmatrix} -D_1 \dot p & D_2 r q & -D_3 r q \\
                        -D_1 r p & -D_2 \dot q & D_3 r p \end{pmatrix}
    \quad (\text{N m per unit relative error}),

evaluated on the estimate at the start of each step, with ``p', q'`` from
the model's own rate equations (the estimated torques plus the known
control torque ``u``, :class:`~spinaxis.estimators.process.LinearProcessModel`'s
continuous matrices).  ``w`` acts like a torque held over the step, so a
step moves the state by ``G S delta``, with ``G`` the transition's response
to a unit torque held over the step (its torque columns).

``[estimator] inertia_uncertainty = sigma`` makes ``delta`` three
independent zero-mean consider parameters of variance ``sigma^2`` (a
Schmidt-Kalman filter: S. F. Schmidt, "Application of state-space methods
to navigation problems", Advances in Control Systems 3, 1966; D. Simon,
*Optimal State Estimation*, Wiley 2006, sec. 7.5).  They are not estimated
(their covariance ``P_cc = sigma^2 I`` stays), but the cross covariance
``P_xc`` of the state with them is carried, so the state covariance holds
the error a constant inertia error builds up over the run, not only over
one step:

* predict, with ``F_c = G S``: ``P_xx <- F P_xx F^T + Q + F P_xc F_c^T +
  F_c P_xc^T F^T + F_c P_cc F_c^T`` (the last three terms are passed to
  the filter as extra process noise) and ``P_xc <- F P_xc + F_c P_cc``;
* update, with the filter's gain ``K`` (``delta`` is not measured):
  ``P_xc <- (I - K H) P_xc``.

The torque states estimate the disturbance the model does not know; the
consider parameters keep the filter from attributing the inertia's share of
the motion to them with more confidence than the data allow.  A
``torque_walk`` (the other part of the budget) lets the torques themselves
vary: see :class:`~spinaxis.estimators.settings.EstimatorSection`.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from spinaxis import linear

from .problem import EstimationProblem
from .process import LinearProcessModel

__all__ = ["InertiaConsider", "DYNAMIC_STATES"]

#: The states whose motion the torques drive (the rows of ``G``).
DYNAMIC_STATES = ("p", "q", "psi", "phi", "u_re", "u_im")


class InertiaConsider:
    r"""Consider parameters of the relative inertia errors ``delta_1, delta_2, delta_3``.

    Parameters
    ----------
    problem : EstimationProblem
        State layout, body, spin, burn and ``estimator.inertia_uncertainty``
        (relative 1 sigma, > 0).

    Attributes
    ----------
    sigma : float
        Relative 1 sigma of each inertia.
    cross : ndarray, shape (n, 3)
        ``P_xc``, the covariance of the state with ``delta`` (state units per
        unit relative error); zero at t = 0.
    pcc : ndarray, shape (3, 3)
        ``P_cc = sigma^2 I``.
    last_fc : ndarray, shape (n, 3)
        ``F_c`` of the last step predicted.

    Notes
    -----
    The module docstring gives the equations.  ``G`` and ``p', q'`` come
    from a :class:`~spinaxis.estimators.process.LinearProcessModel` of the
    dynamic states and the torques (the filter's own state without ``lam``,
    the nozzle distance or biases, and always with ``M1, M2`` so that the
    torque columns exist when the torques are known).
    """

    def __init__(self, problem: EstimationProblem) -> None:
        self.problem = problem
        self.sigma = float(problem.estimator.inertia_uncertainty)
        names = problem.names
        self.cross = np.zeros((problem.n, 3))
        self.pcc = self.sigma**2 * np.eye(3)
        self.last_fc = np.zeros((problem.n, 3))
        self._rows = [i for i, name in enumerate(names) if name in DYNAMIC_STATES]
        self._torque = [names.index(m) for m in ("M1", "M2") if m in names]
        sub_names = tuple(names[i] for i in self._rows) + ("M1", "M2")
        estimator = problem.estimator.model_copy(update={"torque_walk": 0.0})
        size = len(sub_names)
        sub = dataclasses.replace(
            problem, names=sub_names, x0=np.zeros(size), P0=np.zeros((size, size)), estimator=estimator
        )
        self.model = LinearProcessModel(sub)
        self._m = len(self._rows)  # M1, M2 are the sub-state's last two
        self._i_rate = (sub_names.index("p"), sub_names.index("q"))
        self._rate_matrices: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def reset(self) -> None:
        """Back to t = 0: no cross covariance yet."""
        self.cross = np.zeros_like(self.cross)

    def _sub_state(self, x: np.ndarray, segment: int) -> np.ndarray:
        """The sub-model's state: the dynamic states and the torques (states, or the prior on ``segment``)."""
        torque = x[self._torque] if self._torque else self.problem.torque_prior(segment)
        return np.concatenate((x[self._rows], torque))

    def _continuous(self, segment: int, t: float) -> tuple[np.ndarray, np.ndarray]:
        """``A, b`` of the sub-state on ``segment`` at ``t`` (cached per segment without a burn)."""
        if self.problem.burn is not None:
            return self.model.continuous(segment, t)
        hit = self._rate_matrices.get(segment)
        if hit is None:
            hit = self._rate_matrices[segment] = self.model.continuous(segment)
        return hit

    def sensitivity(self, x: np.ndarray, t: float, control=None) -> np.ndarray:
        """``S``: the error torque per unit relative inertia error at ``t``.

        Parameters
        ----------
        x : ndarray, shape (n,)
            The filter's state at ``t``.
        t : float
            Time, s.
        control : sequence of 2 float, optional
            Known control torque ``(M1, M2)`` held from ``t``, N m (it moves
            ``p', q'``).

        Returns
        -------
        ndarray, shape (2, 3)
            Rows ``w1, w2`` (N m), columns ``delta_1, delta_2, delta_3``.
        """
        problem = self.problem
        segment = problem.segment_of(t)
        xs = self._sub_state(x, segment)
        a, b = self._continuous(segment, t)
        if control is not None:
            xs = xs.copy()
            xs[self._m :] += np.asarray(control, dtype=float)
        rate = a @ xs + b
        ip, iq = self._i_rate
        p, q, pdot, qdot = xs[ip], xs[iq], rate[ip], rate[iq]
        d1, d2, d3 = self._inertia(t)
        r = float(problem.spin.rate(t))
        return np.array([[-d1 * pdot, d2 * r * q, -d3 * r * q], [-d1 * r * p, -d2 * qdot, d3 * r * p]])

    def _inertia(self, t: float) -> tuple[float, float, float]:
        """The model's ``D1, D2, D3`` at ``t``, kg m^2 (the burn's at ``t``)."""
        problem = self.problem
        if problem.burn is None:
            return problem.body5[:3]
        body_t, _load, _drag = linear.frozen(problem.body5, problem.burn, (0.0,) * 6, t)
        return body_t[:3]

    def torque_response(self, t0: float, t1: float) -> np.ndarray:
        """``G``: the state at ``t1`` per unit torque held from ``t0``.

        Parameters
        ----------
        t0, t1 : float
            Step start and end, s (``t1 > t0``).

        Returns
        -------
        ndarray, shape (n, 2)
            Zero on the rows of the torques and parameters.
        """
        f, _c, _q = self.model.step(t0, t1)
        g = np.zeros((self.problem.n, 2))
        g[self._rows] = f[: self._m, self._m :]
        return g

    def linear_transition(self, t0: float, t1: float) -> np.ndarray:
        """The linear model's transition on the filter's whole state (identity on parameters).

        Parameters
        ----------
        t0, t1 : float
            Step start and end, s.

        Returns
        -------
        ndarray, shape (n, n)
            For a filter whose own transition is not linear (the ukf).
        """
        f_sub, _c, _q = self.model.step(t0, t1)
        n = self.problem.n
        f = np.eye(n)
        index = self._rows + (self._torque if self._torque else [])
        width = len(index)
        f[np.ix_(index, index)] = f_sub[:width, :width]
        return f

    def predict(self, f: np.ndarray, x: np.ndarray, t0: float, t1: float, control=None) -> np.ndarray:
        """Carry the cross covariance over a step; return the covariance it adds.

        Parameters
        ----------
        f : ndarray, shape (n, n)
            The filter's transition over the step (its linearisation for
            the ukf, :meth:`linear_transition`).
        x : ndarray, shape (n,)
            The estimate at ``t0``.
        t0, t1 : float
            Step start and end, s.
        control : sequence of 2 float, optional
            Known control torque held over the step, N m.

        Returns
        -------
        ndarray, shape (n, n)
            ``F P_xc F_c^T + F_c P_xc^T F^T + F_c P_cc F_c^T``, symmetric:
            to add to the step's process noise.
        """
        fc = self.torque_response(t0, t1) @ self.sensitivity(x, t0, control)
        self.last_fc = fc
        fx = f @ self.cross
        added = fx @ fc.T
        extra = added + added.T + (fc * self.sigma**2) @ fc.T
        self.cross = fx + fc * self.sigma**2
        return 0.5 * (extra + extra.T)

    def correct(self, gain: np.ndarray, h: np.ndarray) -> None:
        """``P_xc <- (I - K H) P_xc`` after an update.

        Parameters
        ----------
        gain : ndarray, shape (n, m)
            The update's Kalman gain.
        h : ndarray, shape (m, n)
            Its measurement matrix.
        """
        self.cross = self.cross - gain @ (h @ self.cross)
