r"""The slow parts of the state on one interval, its modal constants multiplied in (numpy).

The state at the interval's start fixes the constants of the free modes
(:func:`modal_constants`: the nutation constant ``c`` and the precession
constant ``d``; ``docs/theory/burn.md``, eq. (eq-burn-constants)).
Multiplied into the interval's :class:`~spinaxis.burn.forced.Parts` they
give every state quantity as slow nodal arrays times the fast factors
``e^{Phi}``, ``e^{conj(Phi)}``, ``e^{i vartheta}`` and ``e^{-i vartheta}``
(:func:`slow_parts`, a :class:`SlowParts`; eqs. (eq-burn-rates) to
(eq-burn-axial-displacement)).  :mod:`spinaxis.burn.sampler` evaluates them
at sample times and multiplies the fast factors in.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from ..chebyshev import basis as chebyshev_basis
from .forced import Coefficients
from .series import _case, _complex, _nodal

__all__ = ["Family", "SlowParts", "ModalConstants", "modal_constants", "slow_parts"]


class Family(NamedTuple):
    """One state quantity as slow arrays: ``steady + nutation e^{Phi} + conjugate e^{conj(Phi)} + ...``.

    Attributes
    ----------
    steady : ndarray
        The quasi-static part, with the constants of the start state.
    nutation : ndarray
        The factor of ``e^{Phi}`` (the nutation constant ``c`` multiplied in).
    conjugate : ndarray or None
        The factor of ``e^{conj(Phi)}``; None for a symmetric body.
    precession : ndarray or None
        The precession part: the factor of ``e^{-i vartheta}`` for the axial
        velocity and displacement; for the transverse velocity and
        displacement the part outside their spin factor ``e^{i vartheta}``
        (the precession share, the start state's constants and, for the
        displacement, the start velocity's drift).  None for the rates and
        the attitude (whose precession part is ``d e^{-i vartheta}``).
    """

    steady: Any
    nutation: Any
    conjugate: Any
    precession: Any


class SlowParts(NamedTuple):
    """Every slow array the state of an interval reads (:func:`slow_parts`).

    Attributes
    ----------
    nutation_phase : ndarray
        ``Phi``.
    spin : ndarray
        ``r + i vartheta`` (the spin rate and the precession phase, one
        complex array).
    rates : Family
        ``p + i q``.
    attitude : Family
        ``Gamma = psi + i phi`` (without its precession part).
    velocity : Family
        ``v1 + i v2``.
    axial_velocity : Family
        ``v3 = -Im(...)``.
    displacement : Family or None
        ``x1 + i x2`` (None without positions).
    axial_displacement : Family or None
        ``x3 = -Im(...)`` (None without positions).
    """

    nutation_phase: Any
    spin: Any
    rates: Family
    attitude: Family
    velocity: Family
    axial_velocity: Family
    displacement: Family | None
    axial_displacement: Family | None

    def columns(self) -> list[tuple[str, str | None]]:
        """``(quantity, part)`` of every array, in the sampler's column order.

        Returns
        -------
        list of tuple

        Notes
        -----
        The columns of a product are independent, but BLAS's result for one
        can depend in its last bit on its position in the product: this
        order is the one :class:`spinaxis.burn.sampler.Sampler` has always
        had, kept for bit-identical results.
        """
        conjugate = self.attitude.conjugate is not None
        order = [("nutation_phase", None), ("spin", None)]
        order += [("rates", "steady"), ("rates", "nutation"), ("attitude", "steady"), ("attitude", "nutation")]
        order += [("velocity", "steady"), ("velocity", "nutation")]
        order += [("axial_velocity", "steady"), ("axial_velocity", "nutation"), ("axial_velocity", "precession")]
        if conjugate:
            order += [(name, "conjugate") for name in ("rates", "attitude", "velocity", "axial_velocity")]
        order.append(("velocity", "precession"))
        if self.displacement is not None:
            order += [("displacement", "steady"), ("displacement", "nutation")]
            order += [("axial_displacement", "nutation"), ("axial_displacement", "precession")]
            if conjugate:
                order += [("displacement", "conjugate"), ("axial_displacement", "conjugate")]
            order += [("displacement", "precession"), ("axial_displacement", "steady")]
        return order

    def get(self, column):
        """The array of one column.

        Parameters
        ----------
        column : tuple of (str, str or None)
            ``(quantity, part)`` as :meth:`columns` lists it.

        Returns
        -------
        ndarray
        """
        quantity, part = column
        value = getattr(self, quantity)
        return value if part is None else getattr(value, part)

    def replaced(self, columns, values) -> SlowParts:
        """These parts with the given columns replaced.

        Parameters
        ----------
        columns : list of tuple
            Columns as :meth:`columns` lists them.
        values : list of ndarray
            Their new arrays.

        Returns
        -------
        SlowParts
        """
        whole, parts = {}, {}
        for (quantity, part), value in zip(columns, values):
            if part is None:
                whole[quantity] = value
            else:
                parts.setdefault(quantity, {})[part] = value
        whole.update({quantity: getattr(self, quantity)._replace(**new) for quantity, new in parts.items()})
        return self._replace(**whole)

    def map(self, function) -> SlowParts:
        """These parts with ``function`` applied to every array.

        Parameters
        ----------
        function : callable
            ``ndarray -> ndarray``.

        Returns
        -------
        SlowParts
        """
        columns = self.columns()
        return self.replaced(columns, [function(self.get(column)) for column in columns])


class ModalConstants(NamedTuple):
    """The constants of the free modes on an interval (:func:`modal_constants`).

    Attributes
    ----------
    c : ndarray
        The nutation constant ``c = z(a) - z_q(a)``, rad/s.
    c_bar : ndarray
        ``conj(c)``.
    d : ndarray
        The precession constant: the despun attitude the quasi-static part
        and the nutation do not hold, rad.
    turn_a : ndarray
        ``e^{i theta(a)}``.
    """

    c: Any
    c_bar: Any
    d: Any
    turn_a: Any


def modal_constants(coef: Coefficients, start) -> ModalConstants:
    """The constants of the free modes, fixed by the state at the interval's start.

    ``docs/theory/burn.md``, eq. (eq-burn-constants).

    Parameters
    ----------
    coef : Coefficients
        The interval's coefficients.
    start : sequence of 5
        ``p, q, psi, phi, theta`` at the interval's start (rad/s, rad).

    Returns
    -------
    ModalConstants
    """
    p0, q0, psi0, phi0, th0 = start
    attitude = coef.attitude
    z_a = coef.l1[..., 0] * p0 + coef.l2[..., 0] * q0
    c = z_a - coef.z_q[..., 0]
    c_bar = np.conj(c)
    d = (
        (psi0 + 1j * phi0)
        - attitude.quasi_static[..., 0]
        - c * attitude.nutation[..., 0]
        - c_bar * attitude.conjugate[..., 0]
    )
    return ModalConstants(c, c_bar, d, np.exp(1j * th0))


def slow_parts(coef: Coefficients, modal: ModalConstants, start, positions: bool, end: bool = False) -> SlowParts:
    """Every slow nodal array the state reads, the modal constants and the state's constants multiplied in.

    ``docs/theory/burn.md``, eqs. (eq-burn-rates) to (eq-burn-axial-displacement).

    Parameters
    ----------
    coef : Coefficients
        The interval's coefficients.
    modal : ModalConstants
        Its modal constants (:func:`modal_constants`).
    start : sequence of 12
        The state at the interval's start.
    positions : bool
        Whether to include the displacements.
    end : bool, optional
        If True, the arrays at the interval's end node only (a trailing axis
        of length 1).

    Returns
    -------
    SlowParts

    Notes
    -----
    The constants of the start state and the terms linear in the time
    since the start are added at the nodes (polynomials of degree < 2,
    interpolated exactly).
    """
    c, c_bar, d, turn_a = modal
    _p0, _q0, _r0, _psi0, _phi0, _th0, v10, v20, v30, x10, x20, x30 = start
    # The slow parts Q_q, Q_nu, Q_nubar, Q_pi of Gamma, W, V (and X, Z below).
    attitude, W, V = coef.attitude, coef.velocity, coef.axial_velocity
    node = (lambda v: v[..., -1:]) if end else (lambda v: v)  # noqa: E731
    minus_ic, minus_ic_bar = -1j * c, -1j * c_bar  # the velocity's shares enter as -i c and -i conj(c)
    by_c = lambda v: _case(c, node(v))  # noqa: E731 - c per case against a trailing node axis
    by_c_bar = lambda v: _case(c_bar, node(v))  # noqa: E731
    by_d = lambda v: _case(d, node(v))  # noqa: E731
    turned = lambda v: _case(turn_a, node(v))  # noqa: E731
    conjugate = bool(np.any(attitude.conjugate != 0))
    z_q = node(coef.z_q)
    r_plus1, r_plus2 = node(coef.r_plus1), node(coef.r_plus2)
    rho_plus = r_plus1 + 1j * r_plus2
    rho_minus = np.conj(r_plus1) + 1j * np.conj(r_plus2)
    # W(a) and V(a) (calligraphic) of eqs. (eq-burn-velocity), (eq-burn-axial-velocity): W_pi(a) = V_q(a) = 0.
    W_a = turn_a * (W.quasi_static[..., 0] + minus_ic * W.nutation[..., 0] + minus_ic_bar * W.conjugate[..., 0])
    V_a = c * V.nutation[..., 0] + c_bar * V.conjugate[..., 0] + d * V.precession[..., 0]
    omega_a = v10 + 1j * v20
    # eq. (eq-burn-rates): p + i q = rho+ z + rho- conj(z), z = z_q + c e^Phi.
    rates = Family(
        rho_plus * z_q + rho_minus * np.conj(z_q),
        _case(c, rho_plus),
        _case(c_bar, rho_minus) if conjugate else None,
        None,
    )
    # eq. (eq-burn-attitude); its precession part d e^{-i vartheta} is added in assembly.
    gamma = Family(
        node(attitude.quasi_static), by_c(attitude.nutation), by_c_bar(attitude.conjugate) if conjugate else None, None
    )
    # eq. (eq-burn-velocity): omega = omega(a) + W - W(a); the last part is outside e^{i vartheta}.
    velocity = Family(
        turned(W.quasi_static),
        turned(_case(minus_ic, node(W.nutation))),
        turned(_case(minus_ic_bar, node(W.conjugate))) if conjugate else None,
        -1j * turned(by_d(W.precession)) + _case(omega_a - W_a, 1.0),
    )
    # eq. (eq-burn-axial-velocity): v3 = -Im(...); the steady part holds V_q - V(a) and -i (v3(a) + W_pi).
    axial_velocity = Family(
        node(V.quasi_static) - _case(V_a, 1.0) - 1j * (node(W.precession) + _nodal(v30)),
        by_c(V.nutation),
        by_c_bar(V.conjugate) if conjugate else None,
        by_d(V.precession),
    )
    displacement = axial_displacement = None
    if positions:
        X, Z = coef.displacement, coef.axial_displacement  # eqs. (eq-burn-displacement), (eq-burn-axial-displacement)
        tau = coef.half_length[..., None] * (chebyshev_basis(coef.r.shape[-1]).x + 1.0)  # t - a at the nodes
        tau = tau[..., -1:] if end else tau
        X_a = turn_a * (X.quasi_static[..., 0] + minus_ic * X.nutation[..., 0] + minus_ic_bar * X.conjugate[..., 0])
        Z_a = c * Z.nutation[..., 0] + c_bar * Z.conjugate[..., 0] + d * Z.precession[..., 0]
        displacement = Family(
            turned(X.quasi_static),
            turned(_case(minus_ic, node(X.nutation))),
            turned(_case(minus_ic_bar, node(X.conjugate))) if conjugate else None,
            -1j * turned(by_d(X.precession)) + _case((x10 + 1j * x20) - X_a, 1.0) + _case(omega_a - W_a, tau),
        )
        axial_displacement = Family(
            node(Z.quasi_static)
            - _case(Z_a, 1.0)
            - _case(V_a, tau)
            - 1j * (node(X.precession) + _nodal(x30) + _case(v30, tau)),
            by_c(Z.nutation),
            by_c_bar(Z.conjugate) if conjugate else None,
            by_d(Z.precession),
        )
    return SlowParts(
        node(coef.nutation_phase),
        _complex(node(coef.r), node(coef.precession_phase)),
        rates,
        gamma,
        velocity,
        axial_velocity,
        displacement,
        axial_displacement,
    )
