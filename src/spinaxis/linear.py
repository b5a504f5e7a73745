"""Linearised model as a linear time-invariant (LTI) state-space system.

docs/theory/linear.md, eq. (eq-linear-model).  In a frame
that turns with ``theta(t) = theta0 + r0 t`` write the inertial transverse
velocity and position as ``w = v1 + i v2 = e^{i theta} u`` and
``xi = x1 + i x2 = e^{i theta} rho``.  With ``Gamma = psi + i phi``,
``f = f1 + i f2``, ``a1 = ((D3 - D2) r0 + lam) / D1`` and
``a2 = ((D3 - D1) r0 + lam) / D2`` the small-angle model is::

    p'   = M1/D1 - a1 q              q'   = M2/D2 + a2 p
    psi' = p + r0 phi                phi' = q - r0 psi
    u'   = -i r0 u + (f - i f3 Gamma)/m
    rho' = u - i r0 rho
    v3'  = (f3 - Im(conj(f) Gamma))/m = (f3 - f1 phi + f2 psi)/m
    x3'  = v3

with the 10 real states ``x = [p, q, psi, phi, Re u, Im u, Re rho, Im rho,
v3, x3]`` and the inputs ``[M1, M2, f1, f2, f3]``.  The force also enters
the state matrix through ``Gamma`` (``f3 Gamma`` and ``conj(f) Gamma``), so
the system is LTI per load segment: ``A`` depends on the segment's force.

This is the seed paper's linearisation (eqs. (1) with ``r = r0``, (6) and the
corrected (12)) written as ``x' = A x + B u``; its exact solution for constant
inputs is the matrix exponential of the augmented matrix ``[[A, B], [0, 0]]``
(Van Loan), which reproduces the closed forms of :mod:`spinaxis.analytic` to
round-off.  The axial rate ``r`` stays ``r0``: an axial torque ``M3`` is not
part of the LTI model (:func:`propagate` raises
:class:`~spinaxis.errors.ModelError`); :func:`propagate_schedule` takes one
by freezing the model per interval, as for a burn.
"""

from __future__ import annotations

import numbers

import control
import numpy as np
import scipy.linalg

from .errors import ModelError
from .quantities import States
from .truth import _as_body, _as_schedule, _as_times, _as_vector, _segment_slices

__all__ = [
    "LINEAR_STATES",
    "INPUT_NAMES",
    "nutation_coefficients",
    "input_vector",
    "matrices",
    "state_space",
    "discretise",
    "to_linear_state",
    "from_linear_state",
    "propagate",
    "propagate_schedule",
]

#: Names of the 10 linear states, in order (rad/s, rad, m/s, m).
LINEAR_STATES = ("p", "q", "psi", "phi", "u_re", "u_im", "rho_re", "rho_im", "v3", "x3")

#: Names of the 5 inputs, in order (N m, N).
INPUT_NAMES = ("M1", "M2", "f1", "f2", "f3")

#: Number of time points whose augmented exponentials are computed per batch.
_EXPM_BATCH = 2048

_N_STATES = len(LINEAR_STATES)
_N_INPUTS = len(INPUT_NAMES)


def _as_load(load):
    """Validate a load for the linear model (``M3`` must be 0)."""
    load = _as_vector("load", load, 6)
    if load[2] != 0.0:
        raise ModelError(
            f"load: the linear model needs M3 = 0 (got M3 = {load[2]} N m): an axial "
            "torque changes the spin rate, which the linearisation holds at r0; "
            "use model='numeric' (spinaxis.truth)"
        )
    return tuple(float(v) for v in load)


def _as_rate(r0):
    if not isinstance(r0, numbers.Real) or not np.isfinite(r0):
        raise ModelError(f"r0: must be a finite number (rad/s), got {r0!r}")
    return float(r0)


def nutation_coefficients(body, r0):
    """Coefficients ``a1, a2`` of the linearised transverse rate equations.

    Parameters
    ----------
    body : sequence of 5 floats
        ``D1, D2, D3`` (kg m^2), ``lam`` (N m s), ``mass`` (kg).
    r0 : float
        Spin rate (rad/s).

    Returns
    -------
    a1, a2 : float
        ``a1 = ((D3 - D2) r0 + lam) / D1`` and ``a2 = ((D3 - D1) r0 + lam) / D2``
        (rad/s), so that ``p' = M1/D1 - a1 q`` and ``q' = M2/D2 + a2 p``
        (seed eq. (1) with ``r = r0``; docs/theory/seed-model.md, eq. (eq-a1-a2)).  The body
        nutation frequency is ``Omega = sqrt(a1) sqrt(a2)``; the spin is
        unstable when ``a1 a2 < 0``.
    """
    d1, d2, d3, lam, _mass = _as_body(body)
    r0 = _as_rate(r0)
    return ((d3 - d2) * r0 + lam) / d1, ((d3 - d1) * r0 + lam) / d2


def input_vector(load):
    """Input vector ``[M1, M2, f1, f2, f3]`` of a load.

    Parameters
    ----------
    load : sequence of 6 floats
        ``M1, M2, M3`` (N m, ``M3`` must be 0) and ``f1, f2, f3`` (N).

    Returns
    -------
    ndarray, shape (5,)
        The inputs in :data:`INPUT_NAMES` order.
    """
    m1, m2, _m3, f1, f2, f3 = _as_load(load)
    return np.array([m1, m2, f1, f2, f3])


def _as_drag(drag):
    if drag is None:
        return (0.0, 0.0, 0.0)
    values = _as_vector("drag", drag, 3)
    return tuple(float(v) for v in values)


def _build(body, r0, load, drag=None):
    """Validated (A, B) without re-validation by callers."""
    d1, d2, _d3, _lam, mass = body = _as_body(body)
    r0 = _as_rate(r0)
    _m1, _m2, _m3, f1, f2, f3 = _as_load(load)
    a1, a2 = nutation_coefficients(body, r0)
    ip, iq, ipsi, iphi, iur, iui, irr, iri, iv3, ix3 = range(_N_STATES)
    a = np.zeros((_N_STATES, _N_STATES))
    # p' = -a1 q - s1 p, q' = a2 p - s2 q, s_i = (D_i' + mdot le^2) / D_i (docs/theory/burn.md)
    drag = _as_drag(drag)
    a[ip, iq] = -a1
    a[iq, ip] = a2
    a[ip, ip] = -drag[0] / d1
    a[iq, iq] = -drag[1] / d2
    # Gamma' = (p + i q) - i r0 Gamma
    a[ipsi, ip] = 1.0
    a[ipsi, iphi] = r0
    a[iphi, iq] = 1.0
    a[iphi, ipsi] = -r0
    # u' = -i r0 u - i f3 Gamma / m  (+ f/m input);  -i f3 (psi + i phi) = f3 phi - i f3 psi
    a[iur, iui] = r0
    a[iui, iur] = -r0
    a[iur, iphi] = f3 / mass
    a[iui, ipsi] = -f3 / mass
    # rho' = u - i r0 rho
    a[irr, iur] = 1.0
    a[iri, iui] = 1.0
    a[irr, iri] = r0
    a[iri, irr] = -r0
    # v3' = (f3 - f1 phi + f2 psi) / m,  x3' = v3
    a[iv3, iphi] = -f1 / mass
    a[iv3, ipsi] = f2 / mass
    a[ix3, iv3] = 1.0
    b = np.zeros((_N_STATES, _N_INPUTS))
    b[ip, 0] = 1.0 / d1
    b[iq, 1] = 1.0 / d2
    b[iur, 2] = 1.0 / mass
    b[iui, 3] = 1.0 / mass
    b[iv3, 4] = 1.0 / mass
    return a, b


def matrices(body, r0, load, drag=None):
    """State and input matrices of the linearised model on one load segment.

    Parameters
    ----------
    body : sequence of 5 floats
        ``D1, D2, D3`` principal inertias (kg m^2), ``lam`` effective axial
        gyrostatic momentum (N m s), ``mass`` (kg).
    r0 : float
        Spin rate about body z (rad/s), held constant.
    load : sequence of 6 floats
        ``M1, M2, M3`` (N m) and ``f1, f2, f3`` (N), body-fixed.  The force
        enters ``A``; ``M3`` must be 0.
    drag : sequence of 3 floats, optional
        ``D1' + mdot le^2, D2' + mdot le^2, D3' + mdot re2`` (kg m^2/s) of a
        burning body at the instant the model is frozen (docs/theory/burn.md);
        ``body`` and ``load`` are then the values at that instant
        (:meth:`spinaxis.propulsion.Burn.state`).  Default: no burn.

    Returns
    -------
    A : ndarray, shape (10, 10)
        State matrix for the states :data:`LINEAR_STATES`.
    B : ndarray, shape (10, 5)
        Input matrix for the inputs :data:`INPUT_NAMES`.

    Raises
    ------
    spinaxis.errors.ModelError
        If an argument is invalid or ``M3 != 0``.

    Notes
    -----
    docs/theory/linear.md, eq. (eq-linear-model).  The
    eigenvalues of ``A`` are ``+-i Omega`` (``Omega^2 = a1 a2``, see
    :func:`nutation_coefficients`), ``+-i r0`` three times (attitude,
    velocity and position in the turning frame) and ``0`` twice (axial
    velocity and position); the ``+-i r0`` and ``0`` eigenvalues are
    defective (Jordan blocks), because ``rho`` integrates ``u`` and ``x3``
    integrates ``v3``.

    Examples
    --------
    >>> A, B = matrices((10.0, 10.0, 16.0, 1.5, 100.0), 2.0, (0, 0, 0, 0, 0, 50.0))
    >>> A.shape, B.shape
    ((10, 10), (10, 5))
    """
    return _build(body, r0, load, drag)


def state_space(body, r0, load, drag=None):
    """The linearised model as a python-control ``StateSpace``.

    Parameters
    ----------
    body : sequence of 5 floats
        ``D1, D2, D3`` (kg m^2), ``lam`` (N m s), ``mass`` (kg).
    r0 : float
        Spin rate (rad/s).
    load : sequence of 6 floats
        ``M1, M2, M3`` (N m, ``M3 = 0``) and ``f1, f2, f3`` (N); the force
        fixes ``A`` (see :func:`matrices`).
    drag : sequence of 3 floats, optional
        ``D1' + mdot le^2, D2' + mdot le^2, D3' + mdot re2`` (kg m^2/s) of a
        burning body at the instant the model is frozen (docs/theory/burn.md);
        ``body`` and ``load`` are then the values at that instant
        (:meth:`spinaxis.propulsion.Burn.state`).  Default: no burn.

    Returns
    -------
    control.StateSpace
        ``x' = A x + B u``, ``y = x`` (``C = I``, ``D = 0``), with the states
        and outputs named :data:`LINEAR_STATES` and the inputs
        :data:`INPUT_NAMES`.  Drive it with :func:`input_vector` of the same
        load for a constant-load response.

    Raises
    ------
    spinaxis.errors.ModelError
        If an argument is invalid or ``M3 != 0``.
    """
    a, b = _build(body, r0, load, drag)
    return control.ss(
        a,
        b,
        np.eye(_N_STATES),
        np.zeros((_N_STATES, _N_INPUTS)),
        states=list(LINEAR_STATES),
        inputs=list(INPUT_NAMES),
        outputs=list(LINEAR_STATES),
        name="spinaxis_linear",
    )


def _augmented(a, b):
    """Van Loan matrix ``[[A, B], [0, 0]]`` of shape (15, 15)."""
    n, k = b.shape
    m = np.zeros((n + k, n + k))
    m[:n, :n] = a
    m[:n, n:] = b
    return m


def discretise(body, r0, load, dt, drag=None):
    """Exact zero-order-hold discretisation over one step.

    Parameters
    ----------
    body : sequence of 5 floats
        ``D1, D2, D3`` (kg m^2), ``lam`` (N m s), ``mass`` (kg).
    r0 : float
        Spin rate (rad/s).
    load : sequence of 6 floats
        ``M1, M2, M3`` (N m, ``M3 = 0``) and ``f1, f2, f3`` (N).
    dt : float
        Step (s), > 0.
    drag : sequence of 3 floats, optional
        ``D1' + mdot le^2, D2' + mdot le^2, D3' + mdot re2`` (kg m^2/s) of a
        burning body at the instant the model is frozen (docs/theory/burn.md);
        ``body`` and ``load`` are then the values at that instant
        (:meth:`spinaxis.propulsion.Burn.state`).  Default: no burn.

    Returns
    -------
    F : ndarray, shape (10, 10)
        ``expm(A dt)``.
    G : ndarray, shape (10, 5)
        ``integral_0^dt expm(A s) ds B``, so that
        ``x[k+1] = F x[k] + G u`` for inputs constant over the step.

    Raises
    ------
    spinaxis.errors.ModelError
        If an argument is invalid or ``M3 != 0``.

    Notes
    -----
    Both blocks come from one exponential (Van Loan, 1978):
    ``expm([[A, B], [0, 0]] dt) = [[F, G], [0, I]]`` (docs/theory/linear.md,
    eq. (eq-van-loan)).

    References
    ----------
    C. F. Van Loan, "Computing integrals involving the matrix exponential",
    IEEE Trans. Automatic Control 23(3), 1978.
    """
    if not isinstance(dt, numbers.Real) or not np.isfinite(dt) or dt <= 0:
        raise ModelError(f"dt: must be a finite number > 0 (s), got {dt!r}")
    a, b = _build(body, r0, load, drag)
    e = scipy.linalg.expm(_augmented(a, b) * float(dt))
    return e[:_N_STATES, :_N_STATES], e[:_N_STATES, _N_STATES:]


def to_linear_state(state12, theta=None):
    """Convert 12-component states to the 10 linear states.

    Parameters
    ----------
    state12 : array_like, shape (..., 12)
        ``p, q, r, psi, phi, theta, v1, v2, v3, x1, x2, x3`` (rad/s, rad,
        m/s, m; v and x inertial).
    theta : float or array_like, optional
        Angle (rad) of the turning frame; defaults to the state's own theta.

    Returns
    -------
    ndarray, shape (..., 10)
        ``p, q, psi, phi, Re u, Im u, Re rho, Im rho, v3, x3`` with
        ``u = e^{-i theta} (v1 + i v2)`` and ``rho = e^{-i theta} (x1 + i x2)``.
        ``r`` is dropped (it is the model parameter ``r0``).
    """
    s = np.asarray(state12, dtype=float)
    if s.shape[-1:] != (12,):
        raise ModelError(f"state12: last axis must have 12 components, got shape {s.shape}")
    th = s[..., 5] if theta is None else np.asarray(theta, dtype=float)
    turn = np.exp(-1j * th)
    u = turn * (s[..., 6] + 1j * s[..., 7])
    rho = turn * (s[..., 9] + 1j * s[..., 10])
    parts = (s[..., 0], s[..., 1], s[..., 3], s[..., 4], u.real, u.imag, rho.real, rho.imag, s[..., 8], s[..., 11])
    return np.stack(np.broadcast_arrays(*parts), axis=-1)


def from_linear_state(x10, r0, theta):
    """Convert 10 linear states back to the 12 components.

    Parameters
    ----------
    x10 : array_like, shape (..., 10)
        ``p, q, psi, phi, Re u, Im u, Re rho, Im rho, v3, x3``.
    r0 : float or array_like
        Spin rate (rad/s), returned as ``r``.
    theta : float or array_like
        Spin angle (rad) of the turning frame, broadcast against ``x10[..., 0]``.

    Returns
    -------
    States
        ``p, q, r, psi, phi, theta, v1, v2, v3, x1, x2, x3`` with
        ``v1 + i v2 = e^{i theta} u`` and ``x1 + i x2 = e^{i theta} rho``.
    """
    x = np.asarray(x10, dtype=float)
    if x.shape[-1:] != (10,):
        raise ModelError(f"x10: last axis must have 10 components, got shape {x.shape}")
    th = np.asarray(theta, dtype=float)
    turn = np.exp(1j * th)
    w = turn * (x[..., 4] + 1j * x[..., 5])
    xi = turn * (x[..., 6] + 1j * x[..., 7])
    r = np.asarray(r0, dtype=float)
    parts = (x[..., 0], x[..., 1], r, x[..., 2], x[..., 3], th, w.real, w.imag, x[..., 8], xi.real, xi.imag, x[..., 9])
    return States(*(np.array(v) for v in np.broadcast_arrays(*parts)))


def _propagate_validated(y0, body, load, times, drag=None):
    """Exact solution at ``times`` (relative, any shape) from the 12-state ``y0``."""
    r0, theta0 = float(y0[2]), float(y0[5])
    a, b = _build(body, r0, load, drag)
    m = _augmented(a, b)
    z0 = np.concatenate((to_linear_state(y0), input_vector(load)))
    flat = times.reshape(-1)
    x = np.empty((flat.size, _N_STATES))
    for start in range(0, flat.size, _EXPM_BATCH):
        chunk = flat[start : start + _EXPM_BATCH]
        e = scipy.linalg.expm(chunk[:, None, None] * m)
        x[start : start + chunk.size] = e[:, :_N_STATES, :] @ z0
    x = x.reshape(times.shape + (_N_STATES,))
    return from_linear_state(x, r0, theta0 + r0 * times)


def propagate(state0, body, load, t):
    """Exact solution of the linear model for one constant load.

    Parameters
    ----------
    state0 : sequence of 12 floats
        State at the segment start ``p, q, r, psi, phi, theta, v1, v2, v3,
        x1, x2, x3`` (rad/s, rad, m/s, m; inertial v and x).  Its ``r`` is
        the spin rate ``r0`` of the linearisation.
    body : sequence of 5 floats
        ``D1, D2, D3`` (kg m^2), ``lam`` (N m s), ``mass`` (kg).
    load : sequence of 6 floats
        ``M1, M2, M3`` (N m) and ``f1, f2, f3`` (N), body-fixed; ``M3`` must
        be 0.
    t : float or array_like
        Times (s) relative to the segment start.

    Returns
    -------
    States
        ``p, q, r, psi, phi, theta, v1, v2, v3, x1, x2, x3``, each of shape
        ``np.shape(t)``, with ``r = r0`` and ``theta = theta0 + r0 t``.

    Raises
    ------
    spinaxis.errors.ModelError
        If an argument is invalid, or if ``M3 != 0`` (the linear model needs
        ``M3 = 0``; use ``model='numeric'``).

    Notes
    -----
    ``x(t) = [I 0] expm([[A, B], [0, 0]] t) [x0; u]`` for each ``t``
    (the augmented exponential, docs/theory/linear.md, eq. (eq-van-loan)), with ``A, B`` of
    :func:`matrices`; exact for the linearised model, whatever ``t``.

    Examples
    --------
    >>> body = (10.0, 10.0, 16.0, 1.5, 100.0)
    >>> state0 = (0, 0, 2.0, 0, 0, 0, 0, 0, 0, 0, 0, 0)
    >>> out = propagate(state0, body, (0, 0, 0, 0, 0, 50.0), 2.0)
    >>> round(float(out[8]), 12), round(float(out[11]), 12)  # v3 = f3 t/m, x3 = f3 t^2/2m
    (1.0, 1.0)
    """
    y0 = _as_vector("state0", state0, 12)
    body = _as_body(body)
    load = _as_load(load)
    try:
        times = np.asarray(t, dtype=float)
    except (TypeError, ValueError):
        raise ModelError("t: must be a number or an array of numbers (s)") from None
    if not np.all(np.isfinite(times)):
        raise ModelError("t: must be finite")
    return _propagate_validated(y0, body, load, times)


#: Frozen intervals per thrust-table segment of the linear model of a burn.
FROZEN_INTERVALS = 64


def frozen(body, burn, load, t):
    """The burning plant frozen at one instant: what :func:`matrices` takes.

    Parameters
    ----------
    body : sequence of 5 floats
        ``D1, D2, D3, lam, mass`` at ignition (kg m^2, N m s, kg).
    burn : spinaxis.propulsion.Burn or None
        The motor; None returns ``body`` and ``load`` unchanged.
    load : sequence of 6 floats
        The loads (N m, N) without the thrust.
    t : float
        The instant, s.

    Returns
    -------
    body : tuple of 5 float
        Inertias and mass at ``t``.
    load : tuple of 6 float
        Loads plus the thrust's force and misalignment torque at ``t``.
    drag : tuple of 3 float
        ``D_i' + jet damping`` at ``t`` (kg m^2/s), for ``drag=``.
    """
    if burn is None:
        return tuple(float(v) for v in body), tuple(float(v) for v in load), (0.0, 0.0, 0.0)
    now = burn.state(float(t), tuple(float(v) for v in burn.piece(float(t))))
    body_t = (*(float(d) for d in now.inertia), float(body[3]), float(now.mass))
    load_t = tuple(float(a + b) for a, b in zip(load, (*now.torque, *now.force)))
    return body_t, load_t, tuple(float(d) for d in now.drag)


def _frozen_schedule(y, body, segments, times, burn, subdivide):
    """The time-varying linear model, frozen (and solved exactly) per interval.

    Each interval holds the plant at its midpoint and the spin at its mean,
    ``(theta(b) - theta(a)) / (b - a)`` from the spin equation of a burn
    (:func:`spinaxis.burn.spin`); the exact spin carries over to the next
    interval.  This is the frozen-coefficient scheme of docs/theory/burn.md,
    "Why freezing the coefficients fails": accurate to a few per cent with
    about one interval per spin period."""
    from . import burn as adiabatic

    out = np.empty((times.size, 12))
    parts = adiabatic.intervals(segments, burn, subdivide=subdivide)
    for k, (a, b, load) in enumerate(parts):
        last = k == len(parts) - 1
        sel = (times >= a) & ((times < b) | last) if k else (times < b) | last
        coef = adiabatic.coefficients(y[2], body, load, burn, a, b)
        spin_end = float(coef.r[..., -1])
        mean_spin = float(coef.precession_phase[..., -1]) / (b - a)
        body_t, load_t, drag = frozen(body, burn, load, 0.5 * (a + b))
        y_frozen = np.array(y, dtype=float)
        y_frozen[2] = mean_spin
        local = np.append(times[sel] - a, b - a)
        states = np.stack(_propagate_validated(y_frozen, body_t, (*load_t[:2], 0.0, *load_t[3:]), local, drag), axis=-1)
        out[sel] = states[:-1]
        out[sel, 2] = np.interp(times[sel], coef.a + coef.half_length * (_chebyshev_nodes(coef) + 1.0), coef.r)
        y = states[-1]
        y[2] = spin_end
    return States(*(out[:, k].copy() for k in range(12)))


def _chebyshev_nodes(coef):
    """Reference nodes of an interval's coefficients (for interpolating the spin)."""
    from .chebyshev import basis

    return basis(coef.r.shape[-1]).x


def propagate_schedule(state0, body, schedule, t, *, burn=None, subdivide=FROZEN_INTERVALS):
    """Exact solution of the linear model over a piecewise-constant schedule.

    Parameters
    ----------
    state0 : sequence of 12 floats
        State at the schedule's start (rad/s, rad, m/s, m); its ``r`` is
        ``r0`` throughout unless a burn or an ``M3`` changes it.
    body : sequence of 5 floats
        ``D1, D2, D3`` (kg m^2), ``lam`` (N m s), ``mass`` (kg).
    schedule : sequence of (t_start, t_end, load)
        Contiguous segments (s) with constant loads ``(M1, M2, M3, f1, f2,
        f3)`` (N m, N); an ``M3 != 0`` changes the spin, and the model is
        then frozen per interval as with a burn.
    t : array_like, shape (N,)
        Output times (s, absolute), sorted, inside the schedule.
    burn : spinaxis.propulsion.Burn, optional
        A solid motor burning on the body (docs/theory/burn.md): the model is then
        time-varying, and is frozen on ``subdivide`` intervals per
        thrust-table segment (and frozen per load segment when ``M3 != 0``).
    subdivide : int, optional
        Frozen intervals per thrust-table segment, with a burn or an axial
        torque.

    Returns
    -------
    States
        ``p, q, r, psi, phi, theta, v1, v2, v3, x1, x2, x3`` at ``t``, each
        of shape (N,).

    Raises
    ------
    spinaxis.errors.ModelError
        If an argument is invalid.

    Notes
    -----
    Each segment is solved exactly by :func:`propagate` from the previous
    segment's exact end state (``theta`` carries over), so the chain equals a
    single segment when the loads are equal.  A time on a boundary is reported
    from the earlier segment.
    """
    y = _as_vector("state0", state0, 12)
    body = _as_body(body)
    segments = _as_schedule(schedule)
    if burn is not None or any(load[2] != 0.0 for _a, _b, load in segments):
        times = _as_times("t", t, segments[0][0], segments[-1][1])
        return _frozen_schedule(y, body, segments, times, burn, max(1, int(subdivide)))
    for k, (_t0, _t1, load) in enumerate(segments):
        try:
            _as_load(load)
        except ModelError as exc:
            raise ModelError(f"schedule[{k}] {exc}") from None
    times = _as_times("t", t, segments[0][0], segments[-1][1])
    out = np.empty((times.size, 12))
    for (t_start, t_end, load), part in zip(segments, _segment_slices(times, segments)):
        local = np.append(times[part] - t_start, t_end - t_start)
        states = np.stack(_propagate_validated(y, body, load, local), axis=-1)
        out[part] = states[:-1]
        y = states[-1]
    return States(*(out[:, k].copy() for k in range(12)))
