r"""The forced response of one interval: its slow coefficients (stage one of the burn predictor, numpy).

On an interval the state is a quasi-static part plus free modes: the
nutation mode ``e^{Phi}`` (and its conjugate for a body that is not
symmetric) and the precession mode ``e^{-i theta}`` (``docs/theory/burn.md``,
"The adiabatic closed form").  Each state quantity ``Q`` (the attitude
``Gamma``, the transverse velocity ``W``, the axial velocity ``V`` and their
integrals ``X`` and ``Z``) has four slow parts, :class:`Parts`: its
quasi-static part ``Q_q`` and its shares ``Q_nu``, ``Q_nubar``, ``Q_pi`` of
the three modes, every one an adiabatic series (:mod:`spinaxis.burn.series`)
or an exact integral on the nodes (eqs. (eq-burn-attitude) to
(eq-burn-axial-displacement)).  :func:`coefficients` computes them, with
the truncation estimate; they do not depend on the transverse state, which
enters only through the modal constants (:mod:`spinaxis.burn.sampler`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from ..chebyshev import basis as chebyshev_basis
from .modes import RateModes, plant_at_nodes, rate_modes, spin
from .series import (
    ORDER,
    Calculus,
    PhaseRate,
    Reference,
    SeriesItem,
    _complex,
    _negative,
    _reciprocal,
    _shifted_reciprocal,
    interval_nodes,
    interval_reach,
)

__all__ = ["Parts", "Coefficients", "PhaseRates", "coefficients", "phase_rates", "forced_parts"]


class Parts(NamedTuple):
    """The slow parts of one state quantity ``Q`` at the nodes.

    ``docs/theory/burn.md``, eqs. (eq-burn-attitude) to
    (eq-burn-axial-displacement).

    Attributes
    ----------
    quasi_static : ndarray
        ``Q_q``: the part the free modes do not carry.
    nutation : ndarray
        ``Q_nu``: the share of the nutation mode (times ``c e^{Phi}``).
    conjugate : ndarray
        ``Q_nubar``: the share of the conjugate nutation mode (times
        ``conj(c) e^{conj(Phi)}``; zero for a symmetric body).
    precession : ndarray or None
        ``Q_pi``: the share of the precession mode (times ``d``); None for
        the attitude, whose share is 1.
    """

    quasi_static: Any
    nutation: Any
    conjugate: Any
    precession: Any


@dataclass(frozen=True)
class Coefficients:
    """Everything on one interval that does not depend on the transverse state.

    Nodal arrays have shape ``cases + (n,)``; the state at the interval's
    start enters only through the modal constants of
    :func:`spinaxis.burn.kernels.propagate_interval`, linearly.  The symbols
    are those of ``docs/theory/burn.md``, "Symbols of the adiabatic closed
    form".

    Attributes
    ----------
    a, b, half_length : ndarray
        Interval ends and ``T = (b - a) / 2``, s.
    r : ndarray
        Spin rate, rad/s.
    precession_phase : ndarray
        ``vartheta = int_a^t r = theta - theta(a)``, rad.
    nutation_phase : ndarray
        ``Phi = int_a^t Lambda``: the nutation phase (imaginary part, rad)
        and decay (real part).
    l1, l2 : ndarray
        Left eigenvector: ``z = l1 p + l2 q``.
    r_plus1, r_plus2 : ndarray
        Right eigenvector: ``p = 2 Re(r_plus1 z)``, ``q = 2 Re(r_plus2 z)``.
    z_q : ndarray
        The quasi-static nutation amplitude, rad/s.
    attitude : Parts
        ``Gamma_q`` (rad), ``Gamma_nu``, ``Gamma_nubar`` (s) and None.
    velocity : Parts
        ``W_q``, ``W_nu``, ``W_nubar``, ``W_pi`` of the transverse velocity.
    axial_velocity : Parts
        ``V_q``, ``V_nu``, ``V_nubar``, ``V_pi`` of the axial velocity.
    displacement : Parts or None
        ``X_q``, ... of the transverse displacement (None without positions).
    axial_displacement : Parts or None
        ``Z_q``, ... of the axial displacement (None without positions).
    error : ndarray, shape ``cases``
        Largest relative size of the last kept term of any series (of the
        first term left out where round-off keeps only the leading one), and
        of the Chebyshev tail of the phase rates, times :attr:`reach`: the
        truncation error in units of the series' leading terms
        (``docs/theory/burn.md``, eq. (eq-burn-reach)).
    reach : ndarray, shape ``cases``
        ``min(1, 2 T min(|Lambda| + |r|))``, in ``(0, 1]``: the share of its
        quasi-static scale the interval's motion reaches
        (:func:`spinaxis.burn.series.interval_reach`).  The run's estimate,
        a fraction of its motion, is the worst ``error`` over the largest
        ``reach`` (:func:`spinaxis.burn.series.run_truncation`).
    """

    a: Any
    b: Any
    half_length: Any
    r: Any
    precession_phase: Any
    nutation_phase: Any
    l1: Any
    l2: Any
    r_plus1: Any
    r_plus2: Any
    z_q: Any
    attitude: Parts
    velocity: Parts
    axial_velocity: Parts
    displacement: Parts | None
    axial_displacement: Parts | None
    error: Any
    reach: Any = 1.0


class PhaseRates(NamedTuple):
    """The phase rates ``mu`` of an interval's series (``docs/theory/burn.md``, eq. (eq-burn-series)).

    Attributes
    ----------
    minus_nutation : PhaseRate
        ``-Lambda``.
    nutation : PhaseRate
        ``Lambda``.
    spin : PhaseRate
        ``i r``.
    minus_spin : PhaseRate
        ``-i r``.
    nutation_spin : PhaseRate
        ``Lambda + i r``.
    conjugate : PhaseRate
        ``conj(Lambda)`` (only its round-off for a symmetric body).
    conjugate_spin : PhaseRate
        ``conj(Lambda) + i r`` (only its round-off for a symmetric body).
    """

    minus_nutation: PhaseRate
    nutation: PhaseRate
    spin: PhaseRate
    minus_spin: PhaseRate
    nutation_spin: PhaseRate
    conjugate: PhaseRate
    conjugate_spin: PhaseRate


class _ModeItem(NamedTuple):
    """A series of :func:`_mode_series`: a :class:`SeriesItem` that may belong to the conjugate mode."""

    forcing: Any
    rate: PhaseRate
    reference: Reference | None = None  # its index names a non-conjugate item of the same call
    conjugate: bool = False


def coefficients(
    r_a, body, load, burn, a, b, *, nodes=None, order=ORDER, positions=True, estimate=True
) -> Coefficients:
    """The slow functions of one interval (stage one of the predictor).

    Parameters
    ----------
    r_a : float or ndarray
        Spin rate at ``a``, rad/s.
    body : sequence of 5
        ``D1, D2, D3, lam, mass`` at ignition (kg m^2, N m s, kg); with no
        burn, the constant body.
    load : sequence of 6
        ``M1, M2, M3, f1, f2, f3`` of the loads on the interval (N m, N).
    burn : spinaxis.propulsion.Burn or None
        The motor; its thrust and misalignment add to ``load``.
    a, b : float or ndarray
        Interval, s; the coefficients must be smooth on it.
    nodes : int, optional
        Chebyshev nodes (default :func:`spinaxis.burn.series.interval_nodes`).
    order : int, optional
        Terms of each adiabatic series after the leading one.
    positions : bool, optional
        If False, skip the series of the displacements.
    estimate : bool, optional
        If False, skip the truncation estimate and the Chebyshev tails
        (``error`` is then zero, infinite where the spin is unstable).

    Returns
    -------
    Coefficients

    Notes
    -----
    One ``np.errstate`` holds for the whole interval: a vanishing phase
    rate or an unstable spin (``Omega^2 < 0``) in some case gives infinite
    or NaN terms there, which the truncation estimate reports as infinite.
    """
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        return _coefficients(r_a, body, load, burn, a, b, nodes, order, positions, estimate)


def phase_rates(calculus: Calculus, modes: RateModes, r):
    """The phase rates of the series, prepared by ``calculus``.

    Each is given by its reciprocal and its smallest size: the rates
    themselves (``-Lambda``, ``+-i r``, ``conj(Lambda)``, ...) are never
    formed, and a sign is flipped on the interleaved reals.

    Parameters
    ----------
    calculus : Calculus
        The interval's calculus.
    modes : RateModes
        The interval's rate modes.
    r : ndarray
        The spin rate at the nodes, rad/s.

    Returns
    -------
    rates : PhaseRates
    size : ndarray
        ``|Lambda|`` at the nodes, 1/s.
    """
    nutation = modes.nutation_rate
    inverse_nutation, inverse_spin = _reciprocal(nutation), 1.0 / r
    zero = 0.0 * r
    conjugate = not modes.all_symmetric
    size = np.abs(nutation)
    slowest_nutation, slowest_spin = np.min(size), np.min(np.abs(r))  # |-Lambda| = |conj(Lambda)|, |-i r| = |r|
    minus_nutation = calculus.rate(_negative(inverse_nutation), slowest_nutation)
    nutation_only = calculus.rate(inverse_nutation, slowest_nutation)
    spin_only = calculus.rate(_complex(zero, -inverse_spin), slowest_spin)
    minus_spin = calculus.rate(_complex(zero, inverse_spin), slowest_spin)
    nutation_spin = calculus.rate(*_shifted_reciprocal(nutation.real, nutation.imag + r))
    conjugate_only = calculus.rate(np.conj(inverse_nutation), slowest_nutation, series=conjugate)
    if conjugate:
        conjugate_spin = calculus.rate(*_shifted_reciprocal(nutation.real, r - nutation.imag))
    else:
        slowest = np.sqrt(np.min(nutation.real**2 + (r - nutation.imag) ** 2))
        conjugate_spin = calculus.rate(None, slowest, series=False)
    rates = PhaseRates(
        minus_nutation=minus_nutation,
        nutation=nutation_only,
        spin=spin_only,
        minus_spin=minus_spin,
        nutation_spin=nutation_spin,
        conjugate=conjugate_only,
        conjugate_spin=conjugate_spin,
    )
    return rates, size


def _mode_series(calculus: Calculus, modes: RateModes, items):
    """:meth:`Calculus.series` of :class:`_ModeItem` items.

    A conjugate-mode series is zero for a symmetric body (its forcing is
    zero): left out when every case is symmetric (only its round-off
    counts in the estimate), masked per case otherwise."""
    symmetric, every, mixed = modes.symmetric, modes.all_symmetric, modes.mixed
    run, slots = [], []
    for item in items:
        if item.conjugate and every:
            slots.append(None)
            calculus.skip(item.rate)
            continue
        slots.append(len(run))
        forcing = np.where(symmetric, 0.0, item.forcing) if item.conjugate and mixed else item.forcing
        run.append(item._replace(forcing=forcing))
    sums = calculus.series(
        [
            SeriesItem(
                item.forcing,
                item.rate,
                None if item.reference is None else item.reference._replace(index=slots[item.reference.index]),
            )
            for item in run
        ]
    )
    out = []
    for item, slot in zip(items, slots):
        if slot is None:
            out.append(np.zeros(sums[0].shape, dtype=complex))
        else:
            out.append(np.where(symmetric, 0.0, sums[slot]) if item.conjugate and mixed else sums[slot])
    return out


def forced_parts(calculus: Calculus, modes: RateModes, rates: PhaseRates, body_now, load_now, positions):
    """The adiabatic series of one interval, in dependency order, each level one batch.

    ``docs/theory/burn.md``, eqs. (eq-burn-rates) to (eq-burn-axial-displacement).

    Parameters
    ----------
    calculus : Calculus
        The interval's calculus.
    modes : RateModes
        The interval's rate modes.
    rates : PhaseRates
        Their phase rates (:func:`phase_rates`).
    body_now : tuple of 5 ndarray
        ``D1, D2, D3, lam, mass`` at the nodes.
    load_now : tuple of 6 ndarray
        ``M1, M2, M3, f1, f2, f3`` at the nodes.
    positions : bool
        Whether to compute the displacements' parts.

    Returns
    -------
    z_q : ndarray
        The quasi-static nutation amplitude at the nodes.
    attitude, velocity, axial_velocity : Parts
    displacement, axial_displacement : Parts or None
        None without ``positions``.
    """
    d1, d2, _d3, _lam, mass = body_now
    m1, m2, _m3, f1, f2, f3 = load_now
    inverse_mass = 1.0 / mass
    f_over_m = _complex(f1 * inverse_mass, f2 * inverse_mass)  # f / m = (f1 + i f2) / m
    f_bar_over_m = np.conj(f_over_m)
    f3_over_m = f3 * inverse_mass
    # z_q (eq-burn-rates), Gamma_nu, Gamma_nubar (eq-burn-attitude), V_pi (eq-burn-axial-velocity).
    z_q, gamma_nu, gamma_nubar, v_pi = _mode_series(
        calculus,
        modes,
        [
            _ModeItem(modes.l1 * (m1 / d1) + modes.l2 * (m2 / d2), rates.minus_nutation),  # g = l . u
            _ModeItem(modes.rho_plus, rates.nutation_spin),
            _ModeItem(modes.rho_minus, rates.conjugate_spin, Reference(1, total=True), conjugate=True),
            _ModeItem(f_bar_over_m, rates.minus_spin),
        ],
    )
    # Gamma_q; W_nu, W_nubar (eq-burn-velocity); V_nu, V_nubar; Z_pi (eq-burn-axial-displacement).
    level = [
        _ModeItem(modes.rho_plus * z_q + modes.rho_minus * np.conj(z_q), rates.spin),
        _ModeItem(f3_over_m * gamma_nu, rates.nutation_spin),
        _ModeItem(f3_over_m * gamma_nubar, rates.conjugate_spin, Reference(1, total=True), conjugate=True),
        _ModeItem(f_bar_over_m * gamma_nu, rates.nutation),
        _ModeItem(f_bar_over_m * gamma_nubar, rates.conjugate, Reference(3, total=True), conjugate=True),
    ]
    if positions:
        level.append(_ModeItem(v_pi, rates.minus_spin))
    gamma_q, w_nu, w_nubar, v_nu, v_nubar, *z_pi = _mode_series(calculus, modes, level)
    # W_q; X_nu, X_nubar (eq-burn-displacement); Z_nu, Z_nubar.
    level = [_ModeItem(f_over_m - 1j * (f3_over_m * gamma_q), rates.spin)]
    if positions:
        level += [
            _ModeItem(w_nu, rates.nutation_spin),
            _ModeItem(w_nubar, rates.conjugate_spin, Reference(1, total=False), conjugate=True),
            _ModeItem(v_nu, rates.nutation),
            _ModeItem(v_nubar, rates.conjugate, Reference(3, total=False), conjugate=True),
        ]
    w_q, *integrals = _mode_series(calculus, modes, level)
    w_pi = calculus.antiderivative(f3_over_m)
    v_q = calculus.antiderivative(f_bar_over_m * gamma_q)
    attitude = Parts(gamma_q, gamma_nu, gamma_nubar, None)
    velocity = Parts(w_q, w_nu, w_nubar, w_pi)
    axial_velocity = Parts(v_q, v_nu, v_nubar, v_pi)
    if not positions:
        return z_q, attitude, velocity, axial_velocity, None, None
    (x_q,) = _mode_series(calculus, modes, [_ModeItem(w_q, rates.spin)])
    x_nu, x_nubar, z_nu, z_nubar = integrals
    displacement = Parts(x_q, x_nu, x_nubar, calculus.antiderivative(w_pi))
    axial_displacement = Parts(calculus.antiderivative(v_q), z_nu, z_nubar, z_pi[0])
    return z_q, attitude, velocity, axial_velocity, displacement, axial_displacement


def _coefficients(r_a, body, load, burn, a, b, nodes, order, positions, estimate) -> Coefficients:
    """:func:`coefficients`, inside its ``np.errstate``."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    half_length = 0.5 * (b - a)
    nodes = interval_nodes(r_a, body, half_length) if nodes is None else nodes
    basis = chebyshev_basis(nodes)
    calculus = Calculus(np.where(half_length > 0, half_length, 1.0), nodes, order, estimate)
    body_now, load_now, drag, axial_jet_damping = plant_at_nodes(body, load, burn, basis.times(a, b), 0.5 * (a + b))
    r = spin(r_a, load_now[2], body_now[2], axial_jet_damping, calculus)
    modes = rate_modes(body_now, drag, r, calculus)
    rates, size = phase_rates(calculus, modes, r)
    z_q, attitude, velocity, axial_velocity, displacement, axial_displacement = forced_parts(
        calculus, modes, rates, body_now, load_now, positions
    )

    if estimate:
        # eq. (eq-burn-reach): the interval's error in units of its quasi-static scale; the run
        # divides it by its own reach (spinaxis.burn.series.run_truncation).
        reach = interval_reach(half_length, size, r)
        tails = np.fmax(basis.tail(modes.nutation_rate.imag), basis.tail(r))
        error = np.fmax(calculus.error, tails) * reach
    else:
        reach = np.ones(np.shape(half_length))
        error = np.zeros(np.shape(half_length))  # no estimate: zero, or infinite where the spin is unstable (below)
    return Coefficients(
        a=a,
        b=b,
        half_length=half_length,
        r=r,
        precession_phase=calculus.antiderivative(r),
        nutation_phase=calculus.antiderivative(modes.nutation_rate),
        l1=modes.l1,
        l2=modes.l2,
        r_plus1=modes.r_plus1,
        r_plus2=modes.r_plus2,
        z_q=z_q,
        attitude=attitude,
        velocity=velocity,
        axial_velocity=axial_velocity,
        displacement=displacement,
        axial_displacement=axial_displacement,
        error=np.where(np.all(np.isfinite(modes.omega), axis=-1), error, np.inf),
        reach=reach,
    )
