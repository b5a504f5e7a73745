r"""Closed-form, small-angle motion of a charged, nearly axisymmetric gyrostat.

This is the seed paper's solution (Elneklawy, eqs. (2)-(29)) as corrected and
re-derived in ``docs/theory/seed-model.md``; every symbol below is that
page's.  One implementation serves numpy (vectorised over time and over
arrays of parameters) and CasADi (symbolic loads, initial states and times),
through :mod:`spinaxis.backend`.  ``docs/closed-form.md``
holds the same derivation with rendered equations.

From the paper's Pi, Pihat form to the even basis P0, P1, P2
------------------------------------------------------------
**Step 1: the rates** (docs/theory/seed-model.md, eq. (eq-a1-a2)).  With
``u1 = M1/D1`` and ``u2 = M2/D2`` (rad/s^2)::

    a1 = ((D3 - D2) r0 + lam) / D1,    a2 = ((D3 - D1) r0 + lam) / D2,    kappa = a1 a2
    p' = u1 - a1 q,                    q' = u2 + a2 p

**Step 2: the paper's eq. (3).**  With ``s1 = sqrt(a1)``, ``s2 = sqrt(a2)``
(principal roots) and ``Omega = s1 s2``, the phasor ``Pi = s2 p + i s1 q``
obeys ``Pi' = i Omega Pi + A`` with ``A = s2 u1 + i s1 u2``, and
``Pihat = s2 p - i s1 q`` obeys ``Pihat' = -i Omega Pihat + Ahat``.  So::

    Pi(t)    = Pi0    e^{+i Omega t} + A    phi_1(+Omega, t)
    Pihat(t) = Pihat0 e^{-i Omega t} + Ahat phi_1(-Omega, t)
    p + i q  = c+ Pi + c- Pihat,         c+- = (1/s2 +- 1/s1) / 2

**Step 3: even functions of Omega.**  Write ``S = sin(Omega t) / Omega`` and
``U = (1 - cos(Omega t)) / Omega^2``.  Both are entire functions of
``kappa = Omega^2``, and::

    e^{+-i Omega t}   = 1 - kappa U +- i Omega S
    phi_1(+-Omega, t) = S +- i Omega U

**Step 4: recombination with c+-.**  Put step 3 into ``c+ Pi + c- Pihat``
and collect the terms in 1, S and U.  The four combinations that appear
lose every ``1/s1``, ``1/s2`` (``i Omega s2/s1 = i a2``,
``i Omega i s1/s2 = -a1``)::

    c+ Pi0 + c- Pihat0             = p0 + i q0
    i Omega (c+ Pi0 - c- Pihat0)   = -a1 q0 + i a2 p0
    c+ A + c- Ahat                 = u1 + i u2
    i Omega (c+ A - c- Ahat)       = -a1 u2 + i a2 u1

so that, with ``P0, P1, P2`` the value and the first two derivatives of
``p + i q`` at ``t = 0``::

    p + i q = P0 + P1 S(t) + P2 U(t)
    P0 = p0 + i q0
    P1 = (u1 - a1 q0) + i (u2 + a2 p0)
    P2 = (-a1 u2 - kappa p0) + i (a2 u1 - kappa q0)

This is algebraically identical to the paper's ``c+ Pi + c- Pihat``, but it
holds no ``1/s1``, ``1/s2`` or ``1/Omega``, so it is regular at
``kappa = 0``, and it cannot fall into the ``sqrt(a1 a2)`` sign trap: any
square root of ``kappa`` gives the same value.

**Step 5: divided differences.**  ``e[z_1, ..., z_n]`` is the divided
difference of ``z -> e^{z t}`` over the nodes (:mod:`spinaxis.divdiff`);
the seed model's ``phi_k(w, t)`` (docs/theory/seed-model.md, eq. (eq-phi-k))
is ``e[i w, 0^k]`` (``0^k``: the node 0, k times).  Then ``1 = e[0]``,
``S = e[i Omega, -i Omega]`` and ``U = e[i Omega, -i Omega, 0]``, and two
rules build every later variable:

(a) ``integral_0^t`` appends a node 0 (a convolution with ``e^{0 t}``);
(b) multiplying by ``e^{c t}`` shifts every node by ``c``.

**Step 6: despun attitude** (the paper's eqs. (6)-(11)).  ``Gamma = psi + i phi``
obeys ``Gamma' = (p + i q) - i r0 Gamma``, so ``Lambda = e^{i r0 t} Gamma``
obeys ``Lambda' = e^{i r0 t} (p + i q)``; by (b) then (a)::

    Lambda = Gamma0 + P0 e[i r0, 0] + P1 e[i (r0 + Omega), i (r0 - Omega), 0]
                    + P2 e[i (r0 + Omega), i (r0 - Omega), i r0, 0]
    Gamma  = e^{-i r0 t} Lambda,    theta = theta0 + r0 t

This is the seed model's ``Lambda = Gamma0 + c+ I1 + c- I2`` rearranged: ``I1``'s
``phi_1(r0 + Omega, t)`` is node ``"P"``, ``I2``'s ``phi_1(r0 - Omega, t)``
is node ``"M"``, and their ``A/(i Omega) phi_1(r0, t)`` terms are node
``"R"``.

**Step 7: transverse velocity and displacement** (the paper's eqs. (12), (13),
(22), with the corrected second row of (12); ``f = f1 + i f2``,
``w = v1 + i v2``, ``xi = x1 + i x2``)::

    w'  = (e^{i theta0} / m) (f e^{i r0 t} - i f3 Lambda)
    w   = w0 + (e^{i theta0} / m) (f e[i r0, 0] - i f3 integral Lambda)
    xi  = xi0 + w0 t + (e^{i theta0} / m) (f e[i r0, 0, 0] - i f3 double integral Lambda)

where each integral of ``Lambda`` appends a 0 to every term of step 6.

**Step 8: axial velocity and displacement** (the paper's eqs. (17)-(29))::

    v3 = v30 + f3 t / m - Im(conj(f) integral Gamma) / m
    x3 = x30 + v30 t + f3 t^2 / (2 m) - Im(conj(f) double integral Gamma) / m

With ``Gamma = e^{-i r0 t} Lambda``, rule (b) shifts every node of step 6 by
``-i r0`` (``i (r0 +- Omega) -> +-i Omega``, ``i r0 -> 0``, ``0 -> -i r0``)
and rule (a) appends the zeros.  The seed model's
``(phi_1(w - r0, t) - phi_1(-r0, t)) / (i w)`` (docs/theory/seed-model.md,
eq. (eq-axial-divided-difference)) is one such term,
``e[i (w - r0), -i r0, 0]``.

The nodes
---------
Every divided difference draws its nodes from seven values, the keys of
:func:`_basis` (the seed model's frequencies ``w_j``; the node is ``z = i w``):

======  ==============  ===========  =============================================
key     node z = i w    w, rad/s     where it appears
======  ==============  ===========  =============================================
``0``   0               0            every variable: the integrals in time
                                     (``t^k / k!``), ``Gamma0 t^k``, ``P0``
``R``   i r0            r0           Lambda (the ``P0``, ``P2`` terms: I1/I2's
                                     ``A/(i Omega) phi_1(r0)``); ``f e^{i r0 t}``
                                     in ``w``, ``xi``
``P``   i (r0 + Omega)  r0 + Omega   Lambda (I1's ``phi_1(r0 + Omega)``), and
                                     its integrals in ``w``, ``xi``
``M``   i (r0 - Omega)  r0 - Omega   Lambda (I2's ``phi_1(r0 - Omega)``), and
                                     its integrals in ``w``, ``xi``
``+``   i Omega         Omega        the rates (``S``, ``U``; Pi's
                                     ``e^{i Omega t}``); ``v3``, ``x3`` (``P``
                                     shifted by ``-i r0``)
``-``   -i Omega        -Omega       the rates (Pihat's ``e^{-i Omega t}``);
                                     ``v3``, ``x3`` (``M`` shifted)
``-R``  -i r0           -r0          ``psi``, ``phi`` (``Gamma = e^{-i r0 t}
                                     Lambda``); ``v3``, ``x3`` (``0`` shifted:
                                     ``phi_1(-r0)``)
======  ==============  ===========  =============================================

Singular cases are coalescing nodes
-----------------------------------
The cases of docs/theory/seed-model.md, "The cases a real implementation must
survive", are exactly the cases where two of these nodes meet; the divided
differences stay entire functions of their nodes and :mod:`spinaxis.divdiff`
evaluates them stably there:

* **resonance** ``Omega = r0`` (a thin disc, ``D3 = 2 D1``, ``lam = 0``):
  ``M`` meets ``0`` and ``-`` meets ``-R`` (for ``Omega = -r0``: ``P``
  meets ``0`` and ``+`` meets ``-R``);
* **no spin** ``r0 = 0``: ``R`` and ``-R`` meet ``0``, ``P`` meets ``+``
  and ``M`` meets ``-``;
* **zero nutation frequency** ``kappa = 0`` (e.g. ``D3 = D1``, ``lam = 0``):
  ``+`` and ``-`` meet ``0``, ``P`` and ``M`` meet ``R``; the solution is
  polynomial in t there;
* **unstable spin** ``kappa < 0``: ``i Omega`` is real, the nodes leave the
  imaginary axis and the motion grows like ``e^{|Omega| t}`` (nothing
  meets); :func:`is_unstable` flags it;
* **near-symmetric** ``D1 != D2``: the exact ``a1``, ``a2`` enter ``P1``,
  ``P2`` and ``kappa``; nothing meets, and the closed form is an
  approximation of order ``(D1 - D2)/D1`` times the transverse rates.
"""

from __future__ import annotations

import os
import warnings
from typing import Any, NamedTuple

import numpy as np

from . import backend as bk
from . import guard
from .divdiff import ExpBasis
from .errors import ModelError
from .guard import SERIES_LIMIT
from .model import time_tolerance
from .quantities import States

__all__ = [
    "nutation_frequency",
    "is_unstable",
    "growth_rate",
    "propagate",
    "propagate_schedule",
    "final_state",
    "cosine_loss",
    "SERIES_LIMIT",
]


def _coefficients(body, r0):
    """a1, a2 (1/s) and kappa = a1 a2 (1/s^2), docs/theory/seed-model.md, eq. (eq-a1-a2)."""
    D1, D2, D3, lam, _ = body
    a1 = ((D3 - D2) * r0 + lam) / D1
    a2 = ((D3 - D1) * r0 + lam) / D2
    return a1, a2, a1 * a2


def nutation_frequency(body, r0):
    r"""Body-frame nutation frequency ``Omega``, rad/s (docs/theory/seed-model.md, "The sign trap").

    Parameters
    ----------
    body : tuple
        ``(D1, D2, D3, lam, mass)``: principal inertias (kg m^2), effective
        gyrostatic momentum ``lam = lambda3 - e H l^2 cos(sigma)`` (N m s),
        mass (kg).  Floats or broadcastable arrays.
    r0 : float or ndarray
        Spin rate, rad/s.

    Returns
    -------
    complex ndarray
        ``Omega = s1 s2`` with ``s_k = sqrt(a_k)`` principal roots (not
        ``sqrt(a1 a2)``: the sign trap, docs/theory/seed-model.md,
        eq. (eq-nutation-frequency)).  Imaginary when the spin is unstable
        (``a1 a2 < 0``).

    Examples
    --------
    The reference case of docs/theory/seed-model.md, "Accuracy to expect
    against the truth model" (``D1 = D2``: ``Omega = a1``):

    >>> complex(nutation_frequency((10.0, 10.0, 16.0, 1.5, 100.0), 2.0))
    (1.35+0j)
    """
    a1, a2, _ = _coefficients(body, r0)
    return np.sqrt(np.asarray(a1, dtype=complex)) * np.sqrt(np.asarray(a2, dtype=complex))


def is_unstable(body, r0):
    """True where ``a1 a2 < 0``: the transverse motion grows like
    ``exp(|Omega| t)`` (intermediate-axis spin, or a destabilising rotor).

    Parameters
    ----------
    body : tuple
        ``(D1, D2, D3, lam, mass)``, see :func:`nutation_frequency`.
    r0 : float or ndarray
        Spin rate, rad/s.

    Returns
    -------
    bool or ndarray of bool
        A Python bool for scalar inputs, else an array of the broadcast shape.
    """
    _, _, kappa = _coefficients(body, r0)
    out = np.asarray(kappa) < 0
    return bool(out) if out.ndim == 0 else out


def growth_rate(body, r0):
    """Exponential growth rate of an unstable spin.

    Parameters
    ----------
    body : tuple
        ``(D1, D2, D3, lam, mass)``, see :func:`nutation_frequency`.
    r0 : float or ndarray
        Spin rate, rad/s.

    Returns
    -------
    float or ndarray
        ``sqrt(max(-a1 a2, 0))``, 1/s: zero for a stable spin.
    """
    _, _, kappa = _coefficients(body, r0)
    return np.sqrt(np.maximum(-np.asarray(kappa, dtype=float), 0.0))


class _Modes(NamedTuple):
    """Coefficients and nodes of one evaluation (module notes, steps 1-6).

    Every entry is a float, a complex ndarray or a :class:`~spinaxis.backend.Cplx`.
    """

    a1: Any  #: the seed model's a1 = ((D3 - D2) r0 + lam) / D1, 1/s
    a2: Any  #: the seed model's a2 = ((D3 - D1) r0 + lam) / D2, 1/s
    kappa: Any  #: a1 a2 = Omega^2, 1/s^2
    u1: Any  #: M1 / D1, rad/s^2
    u2: Any  #: M2 / D2, rad/s^2
    P0: Any  #: p0 + i q0, rad/s (step 4)
    P1: Any  #: (u1 - a1 q0) + i (u2 + a2 p0), rad/s^2 (step 4)
    P2: Any  #: (-a1 u2 - kappa p0) + i (a2 u1 - kappa q0), rad/s^3 (step 4)
    Gamma0: Any  #: psi0 + i phi0, rad
    zR: Any  #: node "R" = i r0, rad/s
    zP: Any  #: node "P" = i (r0 + Omega), rad/s
    zM: Any  #: node "M" = i (r0 - Omega), rad/s
    Om_i: Any  #: node "+" = i Omega, rad/s (any root of kappa)


def _modal(state, body, load):
    """The :class:`_Modes` of an initial state, body and load (steps 1-4)."""
    p0, q0, r0, psi0, phi0 = state[0], state[1], state[2], state[3], state[4]
    D1, D2 = body[0], body[1]
    M1, M2 = load[0], load[1]
    a1, a2, kappa = _coefficients(body, r0)
    u1 = M1 / D1
    u2 = M2 / D2
    Om_i = 1j * bk.csqrt_of_real(kappa)  # i Omega; the even basis accepts either root
    zR = bk.cplx(0.0 * r0, r0)
    return _Modes(
        a1=a1,
        a2=a2,
        kappa=kappa,
        u1=u1,
        u2=u2,
        P0=bk.cplx(p0, q0),
        P1=bk.cplx(u1 - a1 * q0, u2 + a2 * p0),
        P2=bk.cplx(-a1 * u2 - kappa * p0, a2 * u1 - kappa * q0),
        Gamma0=bk.cplx(psi0, phi0),
        zR=zR,
        zP=zR + Om_i,
        zM=zR - Om_i,
        Om_i=Om_i,
    )


def _basis(c, t, t_max):
    """The shared exponentials of one evaluation: the seven nodes of the
    module notes' table, with ``P = R + (+)``, ``M = R + (-)``,
    ``- = -(+)`` and ``-R = -R`` derived from cheaper phasors."""
    nodes = {"0": 0.0, "R": c.zR, "P": c.zP, "M": c.zM, "+": c.Om_i, "-": -c.Om_i, "-R": -c.zR}
    derive = {"P": ("mul", "R", "+"), "M": ("mul", "R", "-"), "-": ("inv", "+"), "-R": ("inv", "R")}
    return ExpBasis(nodes, t, derive=derive, t_max=t_max)


def _despun_terms(c, scale, k):
    """Terms of ``scale`` times Lambda integrated ``k`` times (k = 0, 1, 2).

    Step 6 of the module notes: Lambda = Gamma0 + P0 e[R, 0] + P1 e[P, M, 0]
    + P2 e[P, M, R, 0]; each integral appends a zero node (rule (a)), and
    ``Gamma0 t^k / k! = Gamma0 e[0^(k+1)]``.
    """
    return [
        (scale * c.Gamma0, [("0", 1 + k)]),
        (scale * c.P0, [("R", 1), ("0", 1 + k)]),
        (scale * c.P1, [("P", 1), ("M", 1), ("0", 1 + k)]),
        (scale * c.P2, [("P", 1), ("M", 1), ("R", 1), ("0", 1 + k)]),
    ]


def _inertial_terms(c, scale, k):
    """Terms of ``scale`` times the k-fold integral of Gamma = e^{-i r0 t}
    Lambda (k = 1, 2), step 8 of the module notes: multiplying by
    e^{-i r0 t} shifts every node of :func:`_despun_terms` by ``-i r0``
    (P -> +, M -> -, R -> 0, 0 -> -R), then k zeros are appended."""
    return [
        (scale * c.Gamma0, [("-R", 1), ("0", k)]),
        (scale * c.P0, [("-R", 1), ("0", 1 + k)]),
        (scale * c.P1, [("+", 1), ("-", 1), ("-R", 1), ("0", k)]),
        (scale * c.P2, [("+", 1), ("-", 1), ("-R", 1), ("0", 1 + k)]),
    ]


def propagate(state0, body, load, t, *, second_order=False, t_max=None, positions=True, check=True):
    r"""Closed-form state at time ``t`` after a constant-load segment.

    Parameters
    ----------
    state0 : sequence of 12
        Initial state ``p, q, r, psi, phi, theta, v1, v2, v3, x1, x2, x3``
        (rad/s, rad, m/s inertial, m inertial).  Floats, arrays, or CasADi
        symbols.  Angles and transverse rates must be small.
    body : sequence of 5
        ``D1, D2, D3, lam, mass`` (kg m^2, N m s, kg).  Numbers or arrays
        (CasADi symbols are not supported for the body).
    load : sequence of 6
        ``M1, M2, M3, f1, f2, f3`` body-fixed torque (N m) and force (N),
        constant over the segment.  With ``M3 != 0`` the spin changes and
        the motion is solved by :mod:`spinaxis.burn` (numbers only).
    t : float, ndarray or CasADi symbol
        Time since the start of the segment, s (>= 0).
    second_order : bool, optional
        Add the cosine loss of the axial velocity and displacement,
        ``-(f3/2m) * integral |Gamma|^2``, which goes beyond the paper
        (docs/theory/seed-model.md, "Beyond the paper: the cosine loss").
        numpy only.
    t_max : float, optional
        Upper bound of ``t`` when ``t`` is a CasADi symbol.
    positions : bool, optional
        If False, skip the displacements (eq. (22) and (29)) and return
        None for ``x1, x2, x3``; the initial positions may then be None too.
        About a third cheaper, for callers that need only rates, angles and
        velocities (the terminal metrics).
    check : bool, optional
        Apply the closed forms' rule to a numpy result (:func:`spinaxis.guard.closed_form`):
        refuse a non-finite result and, with an axial torque, a burn
        predictor whose adiabatic series diverges (:data:`SERIES_LIMIT`),
        and flag its truncation estimate above the validity threshold.
        False skips the rule for speed; the caller then owns the check.

    Returns
    -------
    States
        The state at ``t`` in the same order, broadcast over the inputs.
        ``r`` stays ``r0`` (eq. (2)).

    Raises
    ------
    ModelError
        A numpy result that is not finite (a non-finite input, or an
        unstable spin that overflowed), a diverging series (naming
        ``initial.rates[2]``), or ``second_order`` with CasADi inputs.

    Notes
    -----
    Angular velocity: eq. (3) in the even basis (docs/theory/seed-model.md,
    eq. (eq-even-basis); steps 1-5 of the module notes).  Euler angles:
    eqs. (6)-(11) (step 6).  Transverse velocity and displacement: eqs. (12),
    (13), (22) with the corrected second row of (12) (step 7); axial velocity
    and displacement: eqs. (17)-(29) with the typo fixes of
    docs/theory/seed-model.md (step 8).  Exact for the linearised model
    (docs/theory/linear.md, eq. (eq-linear-model)), so it matches
    :func:`spinaxis.linear.propagate` to round-off.

    Examples
    --------
    Torque-free and force-free, a symmetric body keeps its transverse rate
    ``|p + i q|`` while ``p + i q`` turns at ``Omega``:

    >>> import numpy as np
    >>> body = (10.0, 10.0, 16.0, 1.5, 100.0)
    >>> state0 = (0.01, 0.0, 2.0) + (0.0,) * 9
    >>> out = propagate(state0, body, (0.0,) * 6, np.array([0.0, 1.0]))
    >>> np.round(np.hypot(out.p, out.q), 12).tolist()
    [0.01, 0.01]
    >>> bool(np.isclose(np.arctan2(out.q[1], out.p[1]), 1.35))
    True
    """
    state = tuple(state0) if positions else (*state0[:9], 0.0, 0.0, 0.0)
    if _changing([(0.0, 1.0, load)], None):
        from . import burn as adiabatic

        _no_second_order(second_order)
        times = np.asarray(t, dtype=float)
        if bk.any_casadi(*state, *load) or times.ndim > 1:
            raise ModelError("with an axial torque, propagate takes numbers and one time axis; use final_state")
        flat = np.atleast_1d(times)
        horizon = float(np.max(flat)) if flat.size and np.max(flat) > 0 else 1.0
        out, truncation = adiabatic.propagate_schedule(state, body, [(0.0, horizon, load)], flat)
        if check:
            out = guard.closed_form(out, truncation=truncation, spin=state[2], stacklevel=2)
        return States(*(v[0] if times.ndim == 0 and v is not None else v for v in out))
    if not bk.any_casadi(*state, *body, *load, t):
        chunked = _chunked(
            lambda st, bo, lo, tt: _propagate(st, bo, lo[0], tt, second_order, None, positions, {}),
            state,
            body,
            [load],
            t,
            time_axis=second_order,
        )
        out = chunked if chunked is not None else _propagate(state, body, load, t, second_order, t_max, positions, {})
        return _checked(out) if check else States(*out)
    return States(*_propagate(state, body, load, t, second_order, t_max, positions, {}))


def _propagate(state, body, load, t, second_order, t_max, positions, cache):
    """:func:`propagate` on one block; ``cache`` maps a duration to the
    :class:`~spinaxis.divdiff.ExpBasis` already built for it (the
    exponentials and residues depend on the body, the spin and t only, so
    equal-length segments of one body share them).  Each block below is one
    step of the module notes."""
    p0, q0, r0, psi0, phi0, th0, v10, v20, v30, x10, x20, x30 = state
    m = body[4]
    f1, f2, f3 = load[3], load[4], load[5]
    c = _modal(state, body, load)  # a1, a2, kappa, P0, P1, P2, Gamma0 and the nodes (steps 1-4)

    key = float(t) if not bk.is_casadi(t) and np.ndim(t) == 0 else None
    B = cache.get(key) if key is not None else None
    if B is None:
        B = _basis(c, t, t_max)  # e^{z t} of the seven nodes (step 5)
        if key is not None:
            cache[key] = B

    # Seed eq. (3), recombined (step 4): p + i q = c+ Pi + c- Pihat = P0 + P1 S + P2 U,
    # S = sin(Omega t)/Omega = e[+, -], U = (1 - cos(Omega t))/Omega^2 = e[+, -, 0].
    rates = B.combo([(c.P0, [("0", 1)]), (c.P1, [("+", 1), ("-", 1)]), (c.P2, [("+", 1), ("-", 1), ("0", 1)])])
    p = bk.real(rates)
    q = bk.imag(rates)
    r = bk.constant_like(r0, t)  # eq. (2): r = r0 when M3 = 0 and D1 = D2

    # Seed eqs. (6)-(11) (step 6): Gamma = psi + i phi = e^{-i r0 t} Lambda,
    # Lambda = Gamma0 + c+ I1 + c- I2 = Gamma0 + P0 e[R, 0] + P1 e[P, M, 0] + P2 e[P, M, R, 0].
    Gamma = B.phasor("-R") * B.combo(_despun_terms(c, 1.0, 0))
    psi = bk.real(Gamma)
    phi = bk.imag(Gamma)
    theta = th0 + r0 * t  # theta = theta0 + r0 t

    # Seed eqs. (12), (13), (22) (step 7): w = v1 + i v2, xi = x1 + i x2,
    # w' = (e^{i theta0}/m) (f e^{i r0 t} - i f3 Lambda), f = f1 + i f2.
    f = bk.cplx(f1, f2)
    rot0 = bk.cexp(bk.cplx(0.0 * th0, th0)) * (1.0 / m)  # e^{i theta0} / m
    # With a symbolic t and a numeric state, numpy complex * SX would fail:
    # lift the initial transverse velocity and position to pairs.
    lift = bk.Cplx.lift if bk.is_casadi(t) else (lambda z: z)
    w0 = lift(bk.cplx(v10, v20))
    xi0 = lift(bk.cplx(x10, x20))
    force_w = bk.cplx(0.0 * f3, -f3) * rot0  # -i f3 e^{i theta0} / m
    # w = w0 + (e^{i theta0}/m) (f e[R, 0] - i f3 integral Lambda)
    w = w0 + B.combo([(rot0 * f, [("R", 1), ("0", 1)])] + _despun_terms(c, force_w, 1))
    if positions:
        # xi = xi0 + w0 t + (e^{i theta0}/m) (f e[R, 0, 0] - i f3 double integral Lambda)
        xi = xi0 + w0 * t + B.combo([(rot0 * f, [("R", 1), ("0", 2)])] + _despun_terms(c, force_w, 2))

    # Seed eqs. (17)-(29) (step 8): v3' = (f3 - Im(conj(f) Gamma)) / m, x3' = v3.
    fbar_m = bk.conj(f) * (1.0 / m)  # conj(f) / m
    # v3 = v30 + f3 t/m - Im(conj(f) integral Gamma)/m
    v3 = v30 + f3 * t / m - bk.imag(B.combo(_inertial_terms(c, fbar_m, 1)))
    if positions:
        # x3 = x30 + v30 t + f3 t^2/(2m) - Im(conj(f) double integral Gamma)/m
        x3 = x30 + v30 * t + f3 * t * t / (2.0 * m) - bk.imag(B.combo(_inertial_terms(c, fbar_m, 2)))

    if second_order:
        # The cosine loss (docs/theory/seed-model.md, "Beyond the paper: the cosine loss"):
        # v3 -= (f3/2m) J1, x3 -= (f3/2m) J2 (see cosine_loss).
        if bk.any_casadi(*state, *load, t):
            raise ModelError("second_order=True is available with numpy inputs only")
        loss_v, loss_x = cosine_loss(state, body, load, t)
        v3 = v3 - f3 * loss_v / (2.0 * m)
        if positions:
            x3 = x3 - f3 * loss_x / (2.0 * m)

    if not positions:
        return (p, q, r, psi, phi, theta, bk.real(w), bk.imag(w), v3, None, None, None)
    return (p, q, r, psi, phi, theta, bk.real(w), bk.imag(w), v3, bk.real(xi), bk.imag(xi), x3)


#: Elements per block when a large numpy evaluation is split: the blocks'
#: temporaries stay in the processor's cache, where one block of a large call
#: would not (the gain is in docs/benchmarks.md, "The core: closed form
#: against the truth model").
_CHUNK = 1 << 15
#: Threads over which the blocks are spread (numpy releases the GIL).
_THREADS = max(1, min(4, os.cpu_count() or 1))


def _chunked(fn, state, body, loads, t, *, time_axis=False):
    """Evaluate a large numpy call block by block along the leading axis of
    the broadcast shape, on :data:`_THREADS` threads; None when the call is
    small or not splittable.

    ``fn(state, body, loads, t)`` returns 12 entries (None allowed) for one
    block; ``loads`` is a list of load 6-tuples (one per segment)."""
    groups = [tuple(state), tuple(body), *(tuple(load) for load in loads), (t,)]
    args = [[np.asarray(x, dtype=float) for x in group] for group in groups]
    shape = np.broadcast_shapes(*(a.shape for group in args for a in group))
    size = int(np.prod(shape)) if shape else 1
    if size <= 2 * _CHUNK or shape[0] < 2:
        return None
    times = args[-1][0]
    if time_axis and times.ndim >= 1 and times.shape[0] == shape[0]:
        return None  # the cosine loss accumulates along the time axis
    nd = len(shape)
    args = [[a.reshape((1,) * (nd - a.ndim) + a.shape) for a in group] for group in args]
    step = max(1, _CHUNK * shape[0] // size)
    out = [None] * 12

    def block(lo):
        state_b, body_b, *loads_b, (t_b,) = [
            tuple(a[lo : lo + step] if a.shape[0] > 1 else a for a in group) for group in args
        ]
        vals = fn(state_b, body_b, loads_b, t_b)
        for i, v in enumerate(vals):
            if v is not None:
                if out[i] is None:
                    out[i] = np.empty(shape)
                out[i][lo : lo + step] = v

    starts = list(range(0, shape[0], step))
    block(starts[0])  # allocates the outputs before the threads share them
    workers = min(_THREADS, len(starts) - 1)
    if workers > 1:
        # numpy releases the GIL inside its loops: blocks overlap on the cores.
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(workers) as pool:
            list(pool.map(block, starts[1:]))
    else:
        for lo in starts[1:]:
            block(lo)
    return tuple(out)


#: Gauss-Legendre order per panel of the cosine-loss quadrature.
_GL_ORDER = 10
#: Largest phase change (rad) of the fastest term of |Lambda|^2 over one panel.
_GL_PHASE = 1.0


def cosine_loss(state, body, load, t):
    r"""The two integrals of ``|Gamma|^2`` behind the cosine loss the paper leaves out.

    The axial thrust is ``f3 cos(psi) cos(phi) = f3 (1 - |Gamma|^2 / 2)`` to
    second order in the angles, and the paper's first-order solution keeps
    only ``f3``.  docs/theory/seed-model.md ("Beyond the paper: the cosine
    loss") names the missing term: ``v3`` carries ``-(f3 / 2m) J1(t)`` and
    ``x3`` carries ``-(f3 / 2m) J2(t)``, with

    .. math::

        J_1(t) = \int_0^t |\Lambda(\tau)|^2 d\tau, \qquad
        J_2(t) = \int_0^t J_1(\tau) d\tau = \int_0^t (t - \tau) |\Lambda(\tau)|^2 d\tau,

    since ``|Gamma| = |Lambda|``.  (These are not the seed model's attitude
    integrals ``I1``, ``I2`` of ``Lambda = Gamma0 + c+ I1 + c- I2``.)
    ``|Lambda|^2`` is a sum of exponentials in the closed form; it is
    integrated here by composite Gauss-Legendre quadrature of the
    closed-form ``Lambda``, with panels short enough (``_GL_PHASE`` rad of
    the fastest frequency ``|r0| + 2 |Omega|``, order ``_GL_ORDER``) that the
    quadrature error is at round-off level.  When ``t`` is a sorted time axis
    (shape ``(N,)`` or ``(N, 1, ...)``) the integrals are accumulated interval
    by interval, so the cost grows with N, not with N times the horizon.

    Parameters
    ----------
    state : sequence of 12
        Initial state, as for :func:`propagate` (numpy values only).
    body : sequence of 5
        ``D1, D2, D3, lam, mass``, as for :func:`propagate`.
    load : sequence of 6
        ``M1, M2, M3, f1, f2, f3``, as for :func:`propagate`.
    t : float or ndarray
        Time since the start of the segment, s (>= 0).

    Returns
    -------
    J1 : ndarray
        ``integral_0^t |Lambda|^2``, rad^2 s.
    J2 : ndarray
        ``integral_0^t J1``, rad^2 s^2.

    Examples
    --------
    A spin axis held at a constant cone angle ``|Gamma| = 0.01`` rad
    (torque-free, no transverse rate, symmetric body) gives ``J1 = 1e-4 t``
    and ``J2 = 1e-4 t^2 / 2``:

    >>> import numpy as np
    >>> state = (0.0, 0.0, 2.0, 0.01) + (0.0,) * 8
    >>> j1, j2 = cosine_loss(state, (10.0, 10.0, 16.0, 1.5, 100.0), (0.0,) * 6, np.array([0.0, 2.0]))
    >>> np.round(j1, 15).tolist(), np.round(j2, 15).tolist()
    ([0.0, 0.0002], [0.0, 0.0002])
    """
    t = np.asarray(t, dtype=float)
    c = _modal(state, body, load)
    fastest = float(np.max(np.abs(np.asarray(state[2], dtype=float)) + 2.0 * np.abs(c.Om_i))) + 1e-12
    nodes, weights = np.polynomial.legendre.leggauss(_GL_ORDER)

    def lam2(tau):  # |Lambda(tau)|^2, Lambda of step 6 of the module notes
        Lam = _basis(c, tau, None).combo(_despun_terms(c, 1.0, 0))
        return Lam.real**2 + Lam.imag**2

    def rule(length):  # Gauss-Legendre nodes and weights on [0, 1], panels of `length` s
        panels = max(1, int(np.ceil(fastest * length / _GL_PHASE)))
        edges = np.linspace(0.0, 1.0, panels + 1)
        half = (edges[1:, None] - edges[:-1, None]) / 2
        s = ((edges[:-1, None] + edges[1:, None]) / 2 + half * nodes).ravel()
        return s, (half * weights).ravel()

    axis = t.reshape(t.shape[0], -1) if t.ndim else t.reshape(1, 1)
    if t.ndim >= 1 and axis.shape[1] == 1 and np.all(np.diff(axis[:, 0]) >= 0) and axis[0, 0] >= 0:
        # A time axis: accumulate over the intervals [t_{k-1}, t_k].
        tk = axis[:, 0]
        lo = np.concatenate(([0.0], tk[:-1]))
        h = tk - lo
        s, w = rule(float(np.max(h)) if h.size else 0.0)
        tail = (1,) * (t.ndim - 1)
        tau = (lo[:, None] + h[:, None] * s).reshape(h.shape + s.shape + tail)
        ww = (h[:, None] * w).reshape(h.shape + s.shape + tail)
        g = lam2(tau)
        step_j1 = np.sum(ww * g, axis=1)  # integral of |Lambda|^2 over [t_{k-1}, t_k]
        step_tau_j1 = np.sum(ww * tau * g, axis=1)  # integral of tau |Lambda|^2 over it
        J1 = np.cumsum(step_j1, axis=0)
        J2 = t * J1 - np.cumsum(step_tau_j1, axis=0)  # integral (t - tau) |Lambda|^2
        return J1, J2
    # General shapes (e.g. one final time per dispersed case): panels on [0, t].
    s, w = rule(float(np.max(np.abs(t))) if t.size else 0.0)
    shape = (s.size,) + (1,) * t.ndim
    g = lam2(t * s.reshape(shape))
    J1 = t * np.sum(w.reshape(shape) * g, axis=0)
    J2 = t * t * np.sum((w * (1.0 - s)).reshape(shape) * g, axis=0)
    return J1, J2


def _check_numeric_schedule(schedule):
    if len(schedule) == 0:
        raise ModelError("the load schedule is empty")
    for k, (t0, t1, _load) in enumerate(schedule):
        if not (np.isfinite(t0) and np.isfinite(t1)) or t1 < t0:
            raise ModelError(f"schedule segment {k}: needs finite t_start <= t_end (got {t0}, {t1})")
        if k > 0 and not np.isclose(t0, schedule[k - 1][1], rtol=0, atol=1e-12 * max(1.0, abs(t0))):
            raise ModelError(
                f"schedule segment {k}: starts at {t0} s but the previous one ends at {schedule[k - 1][1]} s"
            )


def _changing(schedule, burn):
    """Whether the coefficients change in time: a burn, or an axial torque
    that changes the spin; then :mod:`spinaxis.burn` solves the motion."""
    if burn is not None:
        return True
    for _t0, _t1, load in schedule:
        if bk.is_casadi(load[2]):
            raise ModelError("the axial torque M3 must be a number (it sets the spin history)")
        if np.any(np.asarray(load[2]) != 0):
            return True
    return False


def _no_second_order(second_order):
    if second_order:
        raise ModelError("second_order (the cosine loss) is available for constant mass and spin only")


def propagate_schedule(
    state0,
    body,
    schedule,
    t,
    *,
    second_order=False,
    warn=True,
    burn=None,
    subdivide=1,
    report=None,
    positions=True,
    check=True,
):
    """Closed-form trajectory under piecewise-constant loads.

    Segments are chained exactly: the state at the end of each segment is the
    initial state of the next (docs/theory/optimiser.md, "The predictor").

    Parameters
    ----------
    state0 : sequence of 12
        Initial state at ``schedule[0].t_start`` (see :func:`propagate`).
    body : sequence of 5
        ``D1, D2, D3, lam, mass``; numbers or broadcastable arrays.
    schedule : sequence of (t_start, t_end, load6)
        Contiguous constant-load segments, s and (N m, N).
    t : array_like, shape (N,)
        Sample times, s, within ``[t_start of the first, t_end of the last]``.
    second_order : bool, optional
        Include the cosine loss (see :func:`propagate`).
    warn : bool, optional
        Emit :class:`spinaxis.errors.UnstableSpinWarning` for an unstable spin.
    burn : spinaxis.propulsion.Burn, optional
        A solid motor burning on the body (docs/theory/burn.md); ``body`` is
        then the body at ignition.  With a burn, or an axial torque ``M3 != 0`` that
        changes the spin, the motion is solved by the adiabatic closed form
        of :mod:`spinaxis.burn`; otherwise by the seed's (this module).
    subdivide : int, optional
        Intervals per thrust-table segment of the burn predictor (one is
        enough: the error is then the small-angle one; see
        :mod:`spinaxis.burn`).
    report : dict, optional
        If given, receives ``"intervals"`` (the subdivision used) and
        ``"truncation"`` (the burn predictor's truncation estimate, 0 for
        the constant-coefficient closed form).
    positions : bool, optional
        If False, skip the displacements and return None for them (see
        :func:`propagate`); the constant-coefficient closed form only (the
        burn predictor always gives them).
    check : bool, optional
        Apply the closed forms' rule (:func:`spinaxis.guard.closed_form`):
        refuse a non-finite result or a diverging series
        (:data:`SERIES_LIMIT`), and flag a truncation estimate above the
        validity threshold.  The small-angle terms along the trajectory are
        flagged by :func:`spinaxis.simulate.simulate`
        (:func:`spinaxis.validity.estimate`), not here.  False skips the
        rule for speed; the caller then owns the check.

    Returns
    -------
    States
        The state at each time; arrays of shape ``(N,) + broadcast(params)``
        if parameters are arrays.

    Raises
    ------
    ModelError
        A gap in the schedule, times outside it, a diverging series (naming
        ``initial.rates[2]``) or a result that overflowed (an unstable spin
        integrated for too long).
    """
    _check_numeric_schedule(schedule)
    t = np.asarray(t, dtype=float)
    if t.ndim != 1:
        raise ModelError(f"t must be one-dimensional, got shape {t.shape}")
    if not np.all(np.isfinite(t)):
        raise ModelError("t must be finite")
    start, end = schedule[0][0], schedule[-1][1]
    tol = time_tolerance(end)
    if t.size and (t.min() < start - tol or t.max() > end + tol):
        raise ModelError(f"sample times must lie in the schedule [{start}, {end}] s")
    if warn and np.any(is_unstable(body, state0[2])):
        from .errors import UnstableSpinWarning

        rate = float(np.max(growth_rate(body, state0[2])))
        warnings.warn(
            f"unstable spin (a1 a2 < 0): transverse motion grows like exp({rate:.3g} t); "
            "the closed form holds only while the angles stay small",
            UnstableSpinWarning,
            stacklevel=2,
        )
    if _changing(schedule, burn):
        from . import burn as adiabatic

        _no_second_order(second_order)
        states, truncation = adiabatic.propagate_schedule(state0, body, schedule, t, burn=burn, subdivide=subdivide)
        if report is not None:
            report.update(intervals=int(subdivide), truncation=float(np.max(truncation)))
        if not check:
            return States(*states)
        return guard.closed_form(states, truncation=truncation, spin=state0[2], stacklevel=2)
    if report is not None:
        report.update(intervals=len(schedule), truncation=0.0)
    param_shape = np.broadcast_shapes(
        *(np.shape(x) for x in (*state0, *body)), *(np.shape(x) for seg in schedule for x in seg[2])
    )
    state = tuple(np.asarray(x, dtype=float) for x in state0)
    if len(schedule) == 1:
        # One segment: no selection or copy into the output arrays.
        tau = (t - schedule[0][0]).reshape((-1,) + (1,) * len(param_shape))
        vals = propagate(state, body, schedule[0][2], tau, second_order=second_order, positions=positions, check=check)
        out = [None if v is None else np.broadcast_to(v, t.shape + param_shape) for v in vals]
        return _checked(out) if check else States(*out)
    out = [np.empty(t.shape + param_shape) if positions or i < 9 else None for i in range(12)]
    for k, (t0, t1, load) in enumerate(schedule):
        last = k == len(schedule) - 1
        sel = (t >= t0) & ((t < t1) | last) if k > 0 else (t < t1) | last
        if np.any(sel):
            tau = (t[sel] - t0).reshape((-1,) + (1,) * len(param_shape))
            vals = propagate(state, body, load, tau, second_order=second_order, positions=positions, check=check)
            for i in range(12 if positions else 9):
                out[i][sel] = np.broadcast_to(vals[i], (int(sel.sum()),) + param_shape)
        if not last:
            end = propagate(state, body, load, t1 - t0, second_order=second_order, positions=positions, check=check)
            state = tuple(None if x is None else np.asarray(x) for x in end)
    return _checked(out) if check else States(*out)


def _checked(arrays):
    """The 12 outputs (None allowed), refused if any holds an inf or NaN
    (:func:`spinaxis.guard.finite`): never return that silently."""
    return guard.finite(arrays)


def final_state(
    state0,
    body,
    schedule,
    *,
    second_order=False,
    t_max=None,
    positions=True,
    check=True,
    burn=None,
    subdivide=1,
    report=None,
    threshold=None,
):
    """State at the end of a schedule, for numpy arrays or CasADi symbols.

    This is the predictor of the optimiser (loads and the initial state may
    be CasADi symbols, segment times numbers, or symbols with ``t_max``) and
    of the Monte Carlo (any entry an array over cases).  Equal-length
    segments reuse one set of exponentials, and large numpy calls run in
    blocks on threads.

    Parameters
    ----------
    state0 : sequence of 12
        Initial state (see :func:`propagate`).
    body : sequence of 5
        ``D1, D2, D3, lam, mass``.
    schedule : sequence of (t_start, t_end, load6)
        Contiguous segments; durations ``t_end - t_start`` in s.
    second_order : bool, optional
        Include the cosine loss (numpy only).
    t_max : float, optional
        Bound on each segment duration when durations are symbolic.
    positions : bool, optional
        If False, skip the displacements and return None for them (see
        :func:`propagate`).
    check : bool, optional
        Apply the closed forms' rule (:func:`spinaxis.guard.closed_form`) to
        a numpy result: refuse a non-finite result, or a burn predictor whose
        adiabatic series diverges (:data:`SERIES_LIMIT`, naming
        ``initial.rates[2]``), with a :class:`~spinaxis.errors.ModelError`;
        flag with a :class:`~spinaxis.errors.ValidityWarning` a truncation
        estimate above ``threshold`` (the small-angle terms are flagged where
        a trajectory exists: :func:`spinaxis.simulate.simulate`, the
        optimiser's verification, the Monte Carlo's screen).  False returns the result as is, for a
        caller that must skip the rule for speed and checks its cases itself
        (the Monte Carlo names non-finite cases and screens the others,
        :mod:`spinaxis.montecarlo.screen`).  With CasADi symbols and a burn,
        the affine map behind the expression is checked (refusal only);
        without a burn nothing symbolic is checked.
    burn : spinaxis.propulsion.Burn, optional
        A solid motor burning on the body, as for :func:`propagate_schedule`;
        its fields may be arrays over cases.  With a burn (or ``M3 != 0``)
        CasADi symbols are allowed in the transverse state and loads, where
        the motion is linear (:func:`spinaxis.burn.affine_final_state`); the
        times must be numbers.
    subdivide : int, optional
        Intervals per thrust-table segment of the burn predictor.
    report : dict, optional
        If given, receives ``"truncation"``: the burn predictor's truncation
        estimate per case (0 for the constant-coefficient closed form), also
        with ``check=False``.
    threshold : float, optional
        Flag threshold of the check, a fraction (default
        :data:`spinaxis.validity.THRESHOLD`).

    Returns
    -------
    States
        The state at the end of the last segment.

    Raises
    ------
    ModelError
        With ``check``: a non-finite result, or a diverging series.
    """
    state0 = tuple(state0)
    if _changing(schedule, burn):
        from . import burn as adiabatic

        _no_second_order(second_order)
        if bk.any_casadi(*state0, *(x for _, _, load in schedule for x in load)):
            return adiabatic.affine_final_state(
                state0, body, schedule, burn=burn, positions=positions, subdivide=subdivide, check=check
            )
        out, truncation = adiabatic.final_state(
            state0, body, schedule, burn=burn, positions=positions, subdivide=subdivide, check=False
        )
        if report is not None:
            report["truncation"] = truncation
        return guard.schedule_end(out, truncation=truncation, threshold=threshold) if check else out
    if report is not None:
        report["truncation"] = 0.0
    if not positions:
        state0 = (*state0[:9], 0.0, 0.0, 0.0)
    durations = [t1 - t0 for t0, t1, _ in schedule]

    def chain(state, body_, loads, _t):
        cache = {}
        for duration, load in zip(durations, loads):
            state = _propagate(state, body_, load, duration, second_order, t_max, positions, cache)
            if not positions:
                state = (*state[:9], 0.0, 0.0, 0.0)
        return state if positions else (*state[:9], None, None, None)

    numeric = not bk.any_casadi(*state0, *body, *(x for _, _, load in schedule for x in load), *durations)
    if numeric:
        chunked = _chunked(chain, state0, body, [load for _, _, load in schedule], 0.0)
        out = chunked if chunked is not None else chain(state0, body, [load for _, _, load in schedule], None)
        return guard.schedule_end(out, threshold=threshold) if check else States(*out)
    return States(*chain(state0, body, [load for _, _, load in schedule], None))
