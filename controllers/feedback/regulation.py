r"""What the MPC and the LQR regulate: coning, attitude and the drift error.

Both controllers drive the same six quantities to zero,

.. math::

    x_6 = (p,\ q,\ \psi,\ \phi,\ \operatorname{Re}\delta u,\ \operatorname{Im}\delta u),

with the torque at its equilibrium ``M = -M_d`` (the estimated disturbance
cancelled).  ``delta u`` is the **drift error** in the frame turning with
theta (docs/theory/linear.md; docs/theory/mpc.md, eq. (eq-drift-error)):

.. math::

    e_w(t) = w(t) - w_0 - \left(w_f(t) - w_f(T)\right),\qquad
    w_f(t) = \frac{e^{i\theta_0}}{m}\int_0^t f(\tau)\, e^{i r_0 \tau}\, d\tau,
    \qquad \delta u = e^{-i\theta} e_w,

where ``w = v1 + i v2`` is the inertial transverse velocity, ``f = f1 + i f2``
the body-fixed transverse force of the model's loads and ``T`` the duration.
``w_f`` is the velocity the force gives with the spin axis held on the
inertial z axis (seed eq. (13) with ``Gamma = 0``).  With the seed model's
``w' = (e^{i theta}/m)(f - i f3 Gamma)`` (docs/theory/seed-model.md,
eq. (eq-transverse-acceleration)), ``e_w' = -i f3 e^{i theta} Gamma / m``,
so ``delta u' = -i r0 delta u - i f3 Gamma / m``: the LTI ``u`` block without
its force input, and ``e_w(T) = w(T) - w_0`` is exactly the terminal drift
of :func:`spinaxis.trajectory.metrics_from_state`.

With a burn (``[propulsion]``, docs/theory/burn.md) the force adds the thrust along its
tilt, ``f = f1 + i f2 + F (ax + i ay)``, the mass and the spin change, and
``w_f(t) = int_0^t e^{i theta} f / m`` is taken on the model's spin history
(:meth:`spinaxis.controllers.feedback.horizon.ModelGrid.force_velocity`).
The torque's equilibrium then cancels the thrust's misalignment torque too
(:meth:`Regulation.known_torque`), and the linear design model is the
burning plant frozen at ignition (:func:`spinaxis.linear.frozen`: inertias,
mass, thrust and jet damping at ``t = 0``).  Past the end of the run the
model's loads stop (:mod:`spinaxis.controllers.feedback.horizon`), and so
does ``w_f``.
"""

from __future__ import annotations

import math

import numpy as np

from spinaxis import linear
from spinaxis.errors import ModelError

from .horizon import ModelGrid

__all__ = ["REGULATED", "Regulation"]

#: Names of the regulated quantities, in order.
REGULATED = ("p", "q", "psi", "phi", "du_re", "du_im")


class Regulation:
    """Drift reference and weights shared by the MPC and the LQR.

    Parameters
    ----------
    body5 : sequence of 5 float
        Model body ``D1, D2, D3, lam, mass`` (kg m^2, N m s, kg).
    state0 : sequence of 12 float
        Model initial state (``r0 = state0[2]``, ``theta0 = state0[5]``,
        ``w0 = v1 + i v2``).
    schedule : sequence of (t_start, t_end, load6)
        The model's loads (forces used for ``w_f``), covering ``[0, T]``.
    scales : sequence of 4 float
        Bryson scales of rates (rad/s), angles (rad), drift (m/s) and
        torque (N m).
    burn : spinaxis.propulsion.Burn, optional
        The model's motor (``[propulsion]``); ``body5`` is then the body at
        ignition.
    period : float, optional
        Control period, s: the grid of :attr:`model` (needed with a burn).
    outside_domain : {"refuse", "truth"}, optional
        Where the model's closed form leaves its domain
        (:class:`~spinaxis.controllers.feedback.horizon.ModelGrid`).

    Attributes
    ----------
    model : ModelGrid or None
        The model on the control grid (None without ``period``).
    Q : ndarray, shape (6, 6)
        State weight ``diag(1/scale^2)`` on :data:`REGULATED`.
    R : ndarray, shape (2, 2)
        Torque weight ``I / torque_scale^2``.
    """

    def __init__(
        self, body5, state0, schedule, scales, *, burn=None, period: float | None = None, outside_domain: str = "refuse"
    ) -> None:
        self.body5 = tuple(float(v) for v in body5)
        self.state0 = tuple(float(v) for v in state0)
        self.schedule = [(float(a), float(b), tuple(float(v) for v in ld)) for a, b, ld in schedule]
        self.burn = burn
        if burn is not None and period is None:
            raise ModelError("period: a burning model needs the control period (the grid of its spin history)")
        self.outside_domain = outside_domain
        self.model = (
            None
            if period is None
            else ModelGrid(self.body5, self.state0, self.schedule, burn, period, outside_domain=outside_domain)
        )
        self.r0 = self.state0[2]
        self.theta0 = self.state0[5]
        self.duration = self.schedule[-1][1]
        self.w0 = complex(self.state0[6], self.state0[7])
        rate, angle, drift, torque = (float(s) for s in scales)
        if not all(math.isfinite(s) and s > 0 for s in (rate, angle, drift, torque)):
            raise ModelError(f"loop scales: must be finite and > 0, got {scales!r}")
        self.Q = np.diag(1.0 / np.array([rate, rate, angle, angle, drift, drift]) ** 2)
        self.R = np.eye(2) / torque**2
        self._wf_end = self.force_velocity(self.duration)

    def force_velocity(self, t: float) -> complex:
        """``w_f(t)``: velocity from the transverse force with ``Gamma = 0`` (module notes).

        Parameters
        ----------
        t : float
            Time, s.

        Returns
        -------
        complex
            ``v1 + i v2``, m/s.
        """
        if self.burn is not None:
            return self.model.force_velocity(t)
        total = 0j
        r0 = self.r0
        for a, b, load in self.schedule:
            if t <= a:
                break
            hi = min(t, b)
            f = complex(load[3], load[4])
            if r0 != 0.0:
                integral = (np.exp(1j * r0 * hi) - np.exp(1j * r0 * a)) / (1j * r0)
            else:
                integral = hi - a
            total += f * integral
        return complex(np.exp(1j * self.theta0) * total / self.body5[4])

    def drift_offset(self, t: float) -> complex:
        """``w_0 + w_f(t) - w_f(T)``: the inertial velocity the drift error is taken from.

        Parameters
        ----------
        t : float
            Time, s.

        Returns
        -------
        complex
            ``v1 + i v2``, m/s.
        """
        return self.w0 + self.force_velocity(t) - self._wf_end

    def known_torque(self, t: float) -> np.ndarray:
        """Mean thrust misalignment torque over the control period from ``t`` (zero without a burn).

        Parameters
        ----------
        t : float
            A control time, s.

        Returns
        -------
        ndarray, shape (2,)
            ``M1, M2``, N m.
        """
        if self.burn is None:
            return np.zeros(2)
        return self.model.known_torque(self.model.index(t))

    def frozen(self) -> tuple[tuple, tuple, tuple]:
        """The design model's body, loads and drag at ignition (:func:`spinaxis.linear.frozen`).

        Returns
        -------
        body : tuple of 5 float
            Body at ``t = 0`` (kg m^2, N m s, kg).
        load : tuple of 6 float
            Forces of the first load segment plus the thrust, no torque (N m, N).
        drag : tuple of 3 float
            Inertia rates plus jet damping, kg m^2/s (zeros without a burn).
        """
        load = self.schedule[0][2]
        body, load_t, drag = linear.frozen(self.body5, self.burn, (0.0, 0.0, 0.0, *load[3:]), 0.0)
        return body, (0.0, 0.0, 0.0, *load_t[3:]), drag

    def error(self, state12, t: float) -> np.ndarray:
        """Regulated quantities :data:`REGULATED` of a 12-state at time ``t``.

        Parameters
        ----------
        state12 : sequence of 12 float
            ``p, q, r, psi, phi, theta, v1, v2, ...`` (rad/s, rad, m/s).
        t : float
            Time, s.

        Returns
        -------
        ndarray, shape (6,)
        """
        s = state12
        e_w = complex(s[6], s[7]) - self.drift_offset(t)
        du = np.exp(-1j * s[5]) * e_w
        return np.array([s[0], s[1], s[3], s[4], du.real, du.imag], dtype=float)

    def linear_model(self) -> tuple[np.ndarray, np.ndarray]:
        """Continuous ``(A6, B6)`` of :data:`REGULATED` with inputs ``M1, M2``.

        The (p, q, psi, phi, Re u, Im u) block of
        :func:`spinaxis.linear.matrices` on the first load segment (its
        ``f3`` couples ``Gamma`` into ``u``), frozen at ignition with a burn
        (:meth:`frozen`); the force input is dropped
        (it is absorbed by the drift reference, see the module notes).
        The block is closed: ``rho``, ``v3``, ``x3`` do not feed back.

        Returns
        -------
        A6 : ndarray, shape (6, 6)
            State matrix, 1/s.
        B6 : ndarray, shape (6, 2)
            Input matrix of ``M1, M2``, per N m.
        """
        body, load, drag = self.frozen()
        a, b = linear.matrices(body, self.r0, load, drag=drag)
        return a[:6, :6].copy(), b[:6, :2].copy()

    def discrete_model(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Exact zero-order-hold model of :data:`REGULATED` (:func:`spinaxis.linear.discretise`).

        Frozen at ignition with a burn, as :meth:`linear_model`.

        Parameters
        ----------
        dt : float
            Step, s.

        Returns
        -------
        F6 : ndarray, shape (6, 6)
            Transition over ``dt``.
        G6 : ndarray, shape (6, 2)
            Response to ``M1, M2`` held over ``dt``, per N m.
        """
        body, load, drag = self.frozen()
        f, g = linear.discretise(body, self.r0, load, dt, drag=drag)
        return f[:6, :6].copy(), g[:6, :2].copy()
