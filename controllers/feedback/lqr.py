r"""Nutation and drift LQR designed with python-control on the linear model.

Design model
    The (p, q, psi, phi, Re u, Im u) block of :func:`spinaxis.linear.matrices`
    (docs/theory/linear.md, eq. (eq-linear-model)), inputs
    ``M1, M2``, with ``u`` replaced by the drift error ``delta u`` of
    :mod:`spinaxis.controllers.feedback.regulation` (same ``A``; the force input
    drops out).  The block is closed: ``rho``, ``v3`` and ``x3`` do not feed
    back, so nothing is lost by leaving them out.

Gains
    * ``K`` (continuous): :func:`control.lqr` with the Bryson weights
      ``Q = diag(1/scale^2)``, ``R = I/torque_scale^2``; it must make every
      eigenvalue of ``A - B K`` have a negative real part.
    * ``Kd`` (sampled, used in the loop): :func:`control.dlqr` on the exact
      zero-order-hold model over one control period
      (:func:`spinaxis.linear.discretise`) with ``Q dt, R dt``.  With the
      one-period computation delay the command computed at ``t_k`` is
      ``M = -M_d - Kd x(t_{k+1}|t_k)``, the state predicted over the
      committed command: the optimal delayed-input LQR.

Checks (:class:`LQRSummary`, written into ``summary.json``)
    closed-loop poles (continuous, and discrete with the delay), loop-at-a-time
    gain and phase margins (:func:`control.stability_margins`) of each
    torque channel with the other loop closed, and the peak sensitivity from
    :func:`control.frequency_response` (:class:`LoopMargins`).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import control
import numpy as np

from spinaxis.errors import ModelError

from .regulation import Regulation

__all__ = ["LoopMargins", "LQRSummary", "LQRDesign", "design_lqr", "LQRController"]

#: The torque channels, in the order of the gain rows.
CHANNELS = ("M1", "M2")


def _finite(value: float) -> float | None:
    value = float(value)
    return value if math.isfinite(value) else None


@dataclasses.dataclass(frozen=True)
class LoopMargins:
    """Stability margins of one torque channel's loop (the other loop closed).

    Attributes
    ----------
    gain_margin : float or None
        Gain margin (ratio); below 1 it is a gain-reduction margin.  None
        where the loop never crosses -180 deg.
    gain_margin_db : float or None
        The same in dB, ``20 log10(gain_margin)``.
    phase_margin_deg : float or None
        Phase margin, deg.
    stability_margin : float or None
        Smallest distance of the loop transfer from -1 (vector margin).
    phase_crossover_rad_s : float or None
        Frequency of the gain margin, rad/s.
    gain_crossover_rad_s : float or None
        Frequency of the phase margin, rad/s.
    peak_sensitivity : float
        ``max |1 / (1 + L(j w))|`` over the frequency grid.
    """

    gain_margin: float | None
    gain_margin_db: float | None
    phase_margin_deg: float | None
    stability_margin: float | None
    phase_crossover_rad_s: float | None
    gain_crossover_rad_s: float | None
    peak_sensitivity: float

    @classmethod
    def of(cls, system, omega: np.ndarray) -> LoopMargins:
        """Margins of a SISO loop transfer (:func:`control.stability_margins`).

        Parameters
        ----------
        system : control.StateSpace
            Loop transfer ``L`` (continuous, or sampled with its ``dt``).
        omega : ndarray
            Frequencies of the sensitivity peak, rad/s.

        Returns
        -------
        LoopMargins
        """
        gm, pm, sm, wpc, wgc, _wms = control.stability_margins(system)
        resp = control.frequency_response(system, omega)
        loop = np.asarray(resp.complex).reshape(-1)
        sensitivity = np.abs(1.0 / (1.0 + loop))
        gain_db = 20.0 * math.log10(gm) if gm and math.isfinite(gm) and gm > 0 else None
        return cls(
            _finite(gm), gain_db, _finite(pm), _finite(sm), _finite(wpc), _finite(wgc), float(np.max(sensitivity))
        )

    def to_dict(self) -> dict[str, float | None]:
        """The margins as in ``summary.json``.

        Returns
        -------
        dict of str to float or None
            Field name to value, in field order.
        """
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True)
class LQRSummary:
    """Poles, margins and gains of an LQR design.

    Attributes
    ----------
    poles : ndarray of complex, shape (6,)
        Eigenvalues of ``A - B K``, 1/s.
    discrete_poles : ndarray of complex
        Eigenvalues of the sampled closed loop (8 with the delay), z plane.
    margins : dict of str to LoopMargins
        Continuous loop-at-a-time margins per torque channel ``M1``, ``M2``.
    discrete_margins : dict of str to LoopMargins
        The same for the sampled loop with the delay.
    K : ndarray, shape (2, 6)
        Continuous gain, N m per regulated unit.
    Kd : ndarray, shape (2, 6)
        Sampled gain used in the loop.
    stable : bool
        :attr:`LQRDesign.stable`.
    """

    poles: np.ndarray
    discrete_poles: np.ndarray
    margins: dict[str, LoopMargins]
    discrete_margins: dict[str, LoopMargins]
    K: np.ndarray
    Kd: np.ndarray
    stable: bool

    @property
    def discrete_pole_radius(self) -> float:
        """Largest ``|z|`` of the sampled closed loop (< 1: stable)."""
        return float(np.max(np.abs(self.discrete_poles)))

    def to_dict(self) -> dict[str, Any]:
        """The summary as in ``summary.json``.

        Returns
        -------
        dict
            ``poles`` and ``discrete_poles`` as ``[re, im]`` pairs,
            ``discrete_pole_radius``, ``margins`` and ``discrete_margins``
            per channel, ``K``, ``Kd`` (nested lists) and ``stable``.
        """
        return {
            "poles": [[float(p.real), float(p.imag)] for p in self.poles],
            "discrete_poles": [[float(p.real), float(p.imag)] for p in self.discrete_poles],
            "discrete_pole_radius": self.discrete_pole_radius,
            "margins": {name: m.to_dict() for name, m in self.margins.items()},
            "discrete_margins": {name: m.to_dict() for name, m in self.discrete_margins.items()},
            "K": self.K.tolist(),
            "Kd": self.Kd.tolist(),
            "stable": self.stable,
        }


def _loop_at_a_time(a, b, k, dt=None) -> list:
    """Loop transfer of each channel with the other closed (state feedback broken at the input)."""
    systems = []
    for j in range(2):
        other = 1 - j
        acl = a - b[:, [other]] @ k[[other], :]
        sys = control.ss(acl, b[:, [j]], k[[j], :], np.zeros((1, 1)), *(() if dt is None else (dt,)))
        systems.append(sys)
    return systems


class LQRDesign:
    """The LQR gains of a scenario and their checks.

    Parameters
    ----------
    regulation : Regulation
        Model, weights and drift reference.
    period : float
        Control period, s.
    delay : bool
        Whether the loop has one period of computation delay.

    Attributes
    ----------
    A, B : ndarray, shapes (6, 6), (6, 2)
        Continuous design model.
    K : ndarray, shape (2, 6)
        Continuous gain from :func:`control.lqr`, N m per regulated unit.
    F, G : ndarray, shapes (6, 6), (6, 2)
        Exact discretisation over ``period``.
    Kd : ndarray, shape (2, 6)
        Sampled gain from :func:`control.dlqr`, used by :class:`LQRController`.
    poles : ndarray, shape (6,)
        Eigenvalues of ``A - B K``, 1/s.
    discrete_poles : ndarray
        Eigenvalues of the sampled closed loop (8 with the delay: the state
        and the committed command), on the z plane.
    """

    def __init__(self, regulation: Regulation, period: float, delay: bool = True) -> None:
        self.regulation = regulation
        self.period = float(period)
        self.delay = bool(delay)
        self.A, self.B = regulation.linear_model()
        Q, R = regulation.Q, regulation.R
        K, _S, poles = control.lqr(self.A, self.B, Q, R)
        self.K = np.asarray(K, dtype=float)
        self.poles = np.asarray(poles)
        self.F, self.G = regulation.discrete_model(self.period)
        Kd, _Sd, _ = control.dlqr(self.F, self.G, Q * self.period, R * self.period)
        self.Kd = np.asarray(Kd, dtype=float)
        if self.delay:
            top = np.hstack([self.F, self.G])
            bottom = np.hstack([-self.Kd @ self.F, -self.Kd @ self.G])
            self.discrete_poles = np.linalg.eigvals(np.vstack([top, bottom]))
        else:
            self.discrete_poles = np.linalg.eigvals(self.F - self.G @ self.Kd)

    @property
    def stable(self) -> bool:
        """All continuous poles in the open left half plane and all sampled poles inside ``|z| < 1``."""
        return bool(np.all(self.poles.real < 0.0) and np.all(np.abs(self.discrete_poles) < 1.0))

    def summary(self) -> LQRSummary:
        """Poles, loop-at-a-time margins and gains of the design.

        Returns
        -------
        LQRSummary
            Continuous margins on ``1e-3`` rad/s to ten times the Nyquist
            frequency ``pi / period``; sampled margins below the Nyquist
            frequency, on the loop with the delay.
        """
        nyquist = math.pi / self.period
        omega = np.logspace(-3, math.log10(nyquist) + 1.0, 600)
        cont = {
            name: LoopMargins.of(sys, omega) for name, sys in zip(CHANNELS, _loop_at_a_time(self.A, self.B, self.K))
        }
        # Sampled loop with the delay: x+ = F x + G u_prev, u_prev+ = u; u = -Kd (F x + G u_prev).
        if self.delay:
            a = np.block([[self.F, self.G], [np.zeros((2, 6)), np.zeros((2, 2))]])
            b = np.vstack([np.zeros((6, 2)), np.eye(2)])
            k = np.hstack([self.Kd @ self.F, self.Kd @ self.G])
        else:
            a, b, k = self.F, self.G, self.Kd
        disc = {
            name: LoopMargins.of(sys, omega[omega < nyquist])
            for name, sys in zip(CHANNELS, _loop_at_a_time(a, b, k, self.period))
        }
        return LQRSummary(
            poles=np.asarray(self.poles, dtype=complex),
            discrete_poles=np.asarray(self.discrete_poles, dtype=complex),
            margins=cont,
            discrete_margins=disc,
            K=self.K,
            Kd=self.Kd,
            stable=self.stable,
        )


def design_lqr(regulation: Regulation, period: float, delay: bool = True) -> LQRDesign:
    """Design the LQR (see the module notes).

    Parameters
    ----------
    regulation : Regulation
    period : float
        Control period, s.
    delay : bool, default True

    Returns
    -------
    LQRDesign

    Raises
    ------
    ModelError
        If a gain does not stabilise its design model.
    """
    design = LQRDesign(regulation, period, delay)
    if not design.stable:
        raise ModelError(
            "the LQR design does not stabilise the linear model: continuous poles "
            f"{np.round(design.poles, 6).tolist()}, sampled pole radius "
            f"{float(np.max(np.abs(design.discrete_poles))):.6f}"
        )
    return design


class LQRController:
    """Sampled LQR ``M = -M_d - M_k - Kd x`` on the estimate (see the module notes).

    ``M_k`` is the model's known torque over the period (a burn's thrust
    misalignment, :meth:`Regulation.known_torque`; zero without a burn).
    With a burn the gains are those of the plant frozen at ignition: one
    design for the whole run.

    Parameters
    ----------
    design : LQRDesign
    """

    name = "lqr"

    def __init__(self, design: LQRDesign) -> None:
        self.design = design
        self.regulation = design.regulation

    def command(self, t: float, nav12, disturbance, applied) -> np.ndarray:
        """Torque command computed at ``t`` from the navigation state.

        Parameters
        ----------
        t : float
            Time of the estimate, s.
        nav12 : sequence of 12 float
            The controller's state estimate (never the truth).
        disturbance : sequence of 2 float
            Estimated disturbance torque ``M1, M2``, N m.
        applied : sequence of 2 float
            Mean control torque already committed over ``[t, t + period)``
            (used only with the delay), N m.

        Returns
        -------
        ndarray, shape (2,)
            Control torque, N m (before saturation).
        """
        d = self.design
        x = self.regulation.error(nav12, t)
        md = np.asarray(disturbance, dtype=float)
        # The known torque (a burn's thrust misalignment) joins the disturbance: both are cancelled,
        # over the period the command is applied in.
        known = self.regulation.known_torque
        if d.delay:
            x = d.F @ x + d.G @ (np.asarray(applied, dtype=float) + md + known(t))
            t = t + d.period
        return -md - known(t) - d.Kd @ x

    def summary(self) -> LQRSummary:
        """Poles, margins and gains of the design.

        Returns
        -------
        LQRSummary
            :meth:`LQRDesign.summary`.
        """
        return self.design.summary()
