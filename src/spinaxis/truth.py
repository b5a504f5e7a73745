"""Nonlinear truth model: the full governing equations integrated numerically.

This module integrates the seed paper's governing equations without any
small-angle approximation (docs/theory/seed-model.md, "The governing equations:
the truth model"):

* Euler's equations of a gyrostat, seed eq. (1)::

      D1 p' + (D3 - D2) q r + lam q = M1
      D2 q' + (D1 - D3) r p - lam p = M2
      D3 r' + (D2 - D1) p q         = M3

* the 3-1-2 kinematics, seed eq. (5), or a unit quaternion instead;
* translation with the exact body-to-inertial rotation that seed eq. (12)
  linearises: ``v' = R3(theta) R1(psi) R2(phi) f / m``, ``x' = v``.

It is the reference against which the closed forms (:mod:`spinaxis.analytic`)
and the linear model (:mod:`spinaxis.linear`) are checked, and the only model
that supports large angles (the small-angle models take an axial torque
``M3 != 0`` too: the closed form of :mod:`spinaxis.burn`, and the linear
model frozen per interval).

Conventions (docs/architecture.md): a state is the 12 components
``p, q, r, psi, phi, theta, v1, v2, v3, x1, x2, x3`` (rad/s, rad, m/s, m;
velocity and position inertial), a body is ``D1, D2, D3, lam, mass``
(kg m^2, N m s, kg) and a load is ``M1, M2, M3, f1, f2, f3`` (N m, N,
body-fixed).  A schedule is a sequence of segments ``(t_start, t_end, load)``
that tile an interval contiguously.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence

import numpy as np
from scipy.integrate import solve_ivp

from .errors import ModelError
from .quantities import States

__all__ = [
    "KINEMATICS",
    "EULER_PSI_LIMIT",
    "rotation_matrix",
    "angles_to_quaternion",
    "quaternion_to_matrix",
    "quaternion_to_angles",
    "rhs_euler",
    "rhs_quaternion",
    "propagate",
    "propagate_schedule",
    "angular_momentum",
    "kinetic_energy",
]

#: Accepted values of the ``kinematics`` argument of :func:`propagate_schedule`.
KINEMATICS = ("euler", "quaternion")

#: ``|psi|`` (rad) at which the 3-1-2 Euler kinematics are declared singular.
#: sec(psi) is then about 57; beyond it the Euler rates blow up at psi = 90 deg.
EULER_PSI_LIMIT = math.radians(89.0)

#: Integration methods of :func:`scipy.integrate.solve_ivp` accepted by name.
SOLVER_METHODS = ("RK45", "RK23", "DOP853", "Radau", "BDF", "LSODA")

#: Largest body rotation (rad) between two samples used to unwrap theta when
#: it is recovered from a quaternion; well below pi, so unwrapping is unique.
UNWRAP_MAX_ROTATION = 0.5

#: Relative tolerance on times when checking that a schedule is contiguous and
#: that output times lie inside it.  Tighter than :data:`spinaxis.model.TIME_RTOL`
#: (which decides when two given instants are the same): the integrator's segment
#: edges are compared with the schedule's own numbers, not with user input.
EDGE_RTOL = 1e-12


# ---------------------------------------------------------------------------
# Rotations
# ---------------------------------------------------------------------------


def rotation_matrix(psi, phi, theta):
    """Body-to-inertial rotation matrix of the 3-1-2 Euler angles.

    Parameters
    ----------
    psi, phi, theta : float or array_like
        3-1-2 Euler angles (rad), broadcast together.

    Returns
    -------
    ndarray, shape (..., 3, 3)
        ``R = R3(theta) R1(psi) R2(phi)`` with ``R1(a) = [[1,0,0],[0,c,-s],
        [0,s,c]]``, ``R2(a) = [[c,0,s],[0,1,0],[-s,0,c]]`` and
        ``R3(a) = [[c,-s,0],[s,c,0],[0,0,1]]``; it maps body-frame components
        to inertial ones.

    Notes
    -----
    This is the exact rotation whose first-order expansion is seed eq. (12)
    (with the second-row typo corrected: docs/theory/seed-model.md, "Transverse
    velocity and displacement: equations (12), (13), (22)"). Written out::

        R = [[ct cf - st sp sf, -st cp, ct sf + st sp cf],
             [st cf + ct sp sf,  ct cp, st sf - ct sp cf],
             [-cp sf,            sp,    cp cf           ]]

    with ``c/s`` of ``t = theta``, ``p = psi``, ``f = phi``.

    Examples
    --------
    >>> import numpy as np
    >>> np.allclose(rotation_matrix(0.0, 0.0, 0.0), np.eye(3))
    True
    """
    psi, phi, theta = np.broadcast_arrays(
        np.asarray(psi, dtype=float), np.asarray(phi, dtype=float), np.asarray(theta, dtype=float)
    )
    cp, sp = np.cos(psi), np.sin(psi)
    cf, sf = np.cos(phi), np.sin(phi)
    ct, st = np.cos(theta), np.sin(theta)
    rows = (
        (ct * cf - st * sp * sf, -st * cp, ct * sf + st * sp * cf),
        (st * cf + ct * sp * sf, ct * cp, st * sf - ct * sp * cf),
        (-cp * sf, sp, cp * cf),
    )
    return np.stack([np.stack(row, axis=-1) for row in rows], axis=-2)


def _quaternion_product(a, b):
    """Hamilton product ``a (x) b`` of scalar-first quaternions, shape (..., 4)."""
    a0, a1, a2, a3 = np.moveaxis(np.asarray(a, dtype=float), -1, 0)
    b0, b1, b2, b3 = np.moveaxis(np.asarray(b, dtype=float), -1, 0)
    return np.stack(
        (
            a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3,
            a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
            a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1,
            a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0,
        ),
        axis=-1,
    )


def angles_to_quaternion(psi, phi, theta):
    """Unit quaternion of the 3-1-2 Euler angles.

    Parameters
    ----------
    psi, phi, theta : float or array_like
        3-1-2 Euler angles (rad), broadcast together.

    Returns
    -------
    ndarray, shape (..., 4)
        Scalar-first Hamilton quaternion ``q = q3(theta) (x) q1(psi) (x)
        q2(phi)``, with ``qk(a) = (cos(a/2), sin(a/2) e_k)``, whose rotation
        matrix (:func:`quaternion_to_matrix`) equals :func:`rotation_matrix`.
    """
    psi, phi, theta = np.broadcast_arrays(
        np.asarray(psi, dtype=float), np.asarray(phi, dtype=float), np.asarray(theta, dtype=float)
    )
    zero = np.zeros_like(psi)
    q_theta = np.stack((np.cos(theta / 2), zero, zero, np.sin(theta / 2)), axis=-1)
    q_psi = np.stack((np.cos(psi / 2), np.sin(psi / 2), zero, zero), axis=-1)
    q_phi = np.stack((np.cos(phi / 2), zero, np.sin(phi / 2), zero), axis=-1)
    return _quaternion_product(_quaternion_product(q_theta, q_psi), q_phi)


def quaternion_to_matrix(quat):
    """Body-to-inertial rotation matrix of a quaternion.

    Parameters
    ----------
    quat : array_like, shape (..., 4)
        Scalar-first Hamilton quaternion ``(q0, q1, q2, q3)``; it is
        normalised first, so any nonzero quaternion is accepted.

    Returns
    -------
    ndarray, shape (..., 3, 3)
        ``R`` with ``R v = q (x) v (x) conj(q)``.
    """
    quat = np.asarray(quat, dtype=float)
    quat = quat / np.linalg.norm(quat, axis=-1, keepdims=True)
    q0, q1, q2, q3 = np.moveaxis(quat, -1, 0)
    rows = (
        (1 - 2 * (q2 * q2 + q3 * q3), 2 * (q1 * q2 - q0 * q3), 2 * (q1 * q3 + q0 * q2)),
        (2 * (q1 * q2 + q0 * q3), 1 - 2 * (q1 * q1 + q3 * q3), 2 * (q2 * q3 - q0 * q1)),
        (2 * (q1 * q3 - q0 * q2), 2 * (q2 * q3 + q0 * q1), 1 - 2 * (q1 * q1 + q2 * q2)),
    )
    return np.stack([np.stack(row, axis=-1) for row in rows], axis=-2)


def quaternion_to_angles(quat):
    """3-1-2 Euler angles of a quaternion (principal branch).

    Parameters
    ----------
    quat : array_like, shape (..., 4)
        Scalar-first Hamilton quaternion (normalised internally).

    Returns
    -------
    psi, phi, theta : ndarray, shape (...)
        ``psi`` in [-pi/2, pi/2], ``phi`` and ``theta`` in (-pi, pi] (rad),
        such that ``rotation_matrix(psi, phi, theta)`` equals the quaternion's
        matrix.

    Notes
    -----
    From :func:`rotation_matrix`: ``R[2,1] = sin(psi)``,
    ``(-R[2,0], R[2,2]) = cos(psi) (sin(phi), cos(phi))`` and
    ``(-R[0,1], R[1,1]) = cos(psi) (sin(theta), cos(theta))``.  So
    ``psi = asin(R[2,1])``, evaluated as
    ``atan2(R[2,1], hypot(R[2,0], R[2,2]))``, which is the same angle but stays
    accurate near psi = +-90 deg; ``phi = atan2(-R[2,0], R[2,2])`` and
    ``theta = atan2(-R[0,1], R[1,1])``.  At psi = +-90 deg (gimbal lock) only
    ``theta +- phi`` is defined.
    """
    rot = quaternion_to_matrix(quat)
    psi = np.arctan2(rot[..., 2, 1], np.hypot(rot[..., 2, 0], rot[..., 2, 2]))
    phi = np.arctan2(-rot[..., 2, 0], rot[..., 2, 2])
    theta = np.arctan2(-rot[..., 0, 1], rot[..., 1, 1])
    return psi, phi, theta


# ---------------------------------------------------------------------------
# Right-hand sides
# ---------------------------------------------------------------------------


def _rate_derivatives(p, q, r, body, load, drag):
    """Euler's equations of a gyrostat, seed eq. (1), solved for p', q', r'.

    With a burn (docs/theory/burn.md, "The equations of motion of a burning
    body") ``d(D1 p)/dt + ... = M1 -
    mdot le^2 p``, so ``D1 p' = M1 - ... - (D1' + mdot le^2) p``: ``drag``
    holds ``(D1' + mdot le^2, D2' + mdot le^2, D3' + mdot re2)``, zero for a
    body that does not burn."""
    d1, d2, d3, lam, _mass = body
    m1, m2, m3 = load[0], load[1], load[2]
    dp = (m1 - (d3 - d2) * q * r - lam * q - drag[0] * p) / d1
    dq = (m2 - (d1 - d3) * r * p + lam * p - drag[1] * q) / d2
    dr = (m3 - (d2 - d1) * p * q - drag[2] * r) / d3
    return dp, dq, dr


#: No jet damping and no changing inertia: the seed's constant-mass body.
NO_DRAG = (0.0, 0.0, 0.0)


def rhs_euler(t, y, body, load, drag=NO_DRAG):
    """Right-hand side of the truth model with 3-1-2 Euler-angle kinematics.

    Parameters
    ----------
    t : float
        Time (s); unused (the loads are constant on a segment) but kept for
        the :func:`scipy.integrate.solve_ivp` signature.
    y : array_like, shape (12,) or (12, k)
        State ``p, q, r, psi, phi, theta, v1, v2, v3, x1, x2, x3``
        (rad/s, rad, m/s, m; v and x inertial).  A second axis evaluates k
        states at once (``solve_ivp(..., vectorized=True)``).
    body : sequence of 5 floats
        ``D1, D2, D3`` principal inertias (kg m^2), ``lam`` effective axial
        gyrostatic momentum ``lambda3 - e H l^2 cos(sigma)`` (N m s) and
        ``mass`` (kg).
    load : sequence of 6 floats
        Body-fixed torque ``M1, M2, M3`` (N m) and force ``f1, f2, f3`` (N).
    drag : sequence of 3 floats, optional
        ``D1' + mdot le^2, D2' + mdot le^2, D3' + mdot re2`` (kg m^2/s) of a
        burning body at ``t`` (docs/theory/burn.md); ``body`` and ``load`` are then the
        values at ``t``.  Zero (default) for a body that does not burn.

    Returns
    -------
    ndarray, shape like ``y``
        Time derivative of the state.

    Notes
    -----
    Seed eq. (1) for the rates (with the jet damping and changing
    inertia of docs/theory/burn.md when ``drag`` is given), seed eq. (5) for
    the angles::

        psi'   = p cos(phi) + r sin(phi)
        phi'   = q - (r cos(phi) - p sin(phi)) tan(psi)
        theta' = (r cos(phi) - p sin(phi)) sec(psi)

    and the exact rotation of seed eq. (12): ``v' = R f / m``, ``x' = v``,
    ``R = R3(theta) R1(psi) R2(phi)`` (:func:`rotation_matrix`).  The
    kinematics are singular at psi = +-90 deg; see :func:`rhs_quaternion`.
    """
    y = np.asarray(y, dtype=float)
    if y.ndim == 1:
        # One state, as solve_ivp asks for it: Python floats and math, several times
        # cheaper than numpy's 0-d arithmetic on the same formulas.
        return np.array(_euler_derivatives(y.tolist(), body, load, drag, math.cos, math.sin))
    return np.stack(_euler_derivatives(y, body, load, drag, np.cos, np.sin))


def _euler_derivatives(y, body, load, drag, cos, sin) -> tuple:
    """The 12 derivatives of :func:`rhs_euler`, with ``cos`` and ``sin`` of the caller's kind."""
    p, q, r, psi, phi, theta = y[0], y[1], y[2], y[3], y[4], y[5]
    f1, f2, f3 = load[3], load[4], load[5]
    mass = body[4]
    dp, dq, dr = _rate_derivatives(p, q, r, body, load, drag)
    cp, sp = cos(psi), sin(psi)
    cf, sf = cos(phi), sin(phi)
    ct, st = cos(theta), sin(theta)
    axial = r * cf - p * sf
    dpsi = p * cf + r * sf
    dphi = q - axial * sp / cp
    dtheta = axial / cp
    # Body force rotated to inertial: rows of R (see rotation_matrix).
    a1 = ((ct * cf - st * sp * sf) * f1 - st * cp * f2 + (ct * sf + st * sp * cf) * f3) / mass
    a2 = ((st * cf + ct * sp * sf) * f1 + ct * cp * f2 + (st * sf - ct * sp * cf) * f3) / mass
    a3 = (-cp * sf * f1 + sp * f2 + cp * cf * f3) / mass
    return (dp, dq, dr, dpsi, dphi, dtheta, a1, a2, a3, y[6], y[7], y[8])


def rhs_quaternion(t, y, body, load, drag=NO_DRAG):
    """Right-hand side of the truth model with quaternion kinematics.

    Parameters
    ----------
    t : float
        Time (s); unused, kept for the :func:`scipy.integrate.solve_ivp`
        signature.
    y : array_like, shape (13,) or (13, k)
        State ``p, q, r, q0, q1, q2, q3, v1, v2, v3, x1, x2, x3``: body rates
        (rad/s), scalar-first body-to-inertial unit quaternion, inertial
        velocity (m/s) and position (m).
    body : sequence of 5 floats
        ``D1, D2, D3`` (kg m^2), ``lam`` (N m s), ``mass`` (kg).
    load : sequence of 6 floats
        Body-fixed torque ``M1, M2, M3`` (N m) and force ``f1, f2, f3`` (N).
    drag : sequence of 3 floats, optional
        As for :func:`rhs_euler`.

    Returns
    -------
    ndarray, shape like ``y``
        Time derivative of the state.

    Notes
    -----
    Seed eq. (1) for the rates; ``quat' = 0.5 quat (x) (0, omega)`` with
    ``omega = (p, q, r)`` in body axes, which is ``R' = R [omega]x`` for the
    same body-to-inertial ``R`` as the 3-1-2 angles (docs/theory/seed-model.md,
    "Symbols"); translation
    ``v' = R f / m``, ``x' = v``.  There is no singularity.  The quaternion is
    normalised before it rotates the force, so a slow drift of its norm does
    not scale the acceleration.
    """
    y = np.asarray(y, dtype=float)
    p, q, r = y[0], y[1], y[2]
    norm = np.sqrt(y[3] * y[3] + y[4] * y[4] + y[5] * y[5] + y[6] * y[6])
    q0, q1, q2, q3 = y[3] / norm, y[4] / norm, y[5] / norm, y[6] / norm
    f1, f2, f3 = load[3], load[4], load[5]
    mass = body[4]
    dp, dq, dr = _rate_derivatives(p, q, r, body, load, drag)
    # 0.5 q (x) (0, omega) on the unnormalised quaternion (exact norm-preserving flow).
    dq0 = -0.5 * (y[4] * p + y[5] * q + y[6] * r)
    dq1 = 0.5 * (y[3] * p + y[5] * r - y[6] * q)
    dq2 = 0.5 * (y[3] * q + y[6] * p - y[4] * r)
    dq3 = 0.5 * (y[3] * r + y[4] * q - y[5] * p)
    a1 = ((1 - 2 * (q2 * q2 + q3 * q3)) * f1 + 2 * (q1 * q2 - q0 * q3) * f2 + 2 * (q1 * q3 + q0 * q2) * f3) / mass
    a2 = (2 * (q1 * q2 + q0 * q3) * f1 + (1 - 2 * (q1 * q1 + q3 * q3)) * f2 + 2 * (q2 * q3 - q0 * q1) * f3) / mass
    a3 = (2 * (q1 * q3 - q0 * q2) * f1 + 2 * (q2 * q3 + q0 * q1) * f2 + (1 - 2 * (q1 * q1 + q2 * q2)) * f3) / mass
    return np.stack((dp, dq, dr, dq0, dq1, dq2, dq3, a1, a2, a3, y[7], y[8], y[9]))


# ---------------------------------------------------------------------------
# Argument validation (shared with spinaxis.linear)
# ---------------------------------------------------------------------------


def _as_vector(name, value, size):
    """Return ``value`` as a finite float vector of length ``size``."""
    try:
        vec = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ModelError(f"{name}: must be a sequence of {size} numbers ({exc})") from None
    if vec.shape != (size,):
        raise ModelError(f"{name}: must have {size} components, got shape {vec.shape}")
    if not np.all(np.isfinite(vec)):
        raise ModelError(f"{name}: must be finite, got {vec.tolist()}")
    return vec


def _as_body(body):
    """Validate ``body = (D1, D2, D3, lam, mass)``; return a tuple of floats."""
    body = _as_vector("body", body, 5)
    if np.any(body[:3] <= 0):
        raise ModelError(f"body: inertias D1, D2, D3 must be > 0, got {body[:3].tolist()}")
    if body[4] <= 0:
        raise ModelError(f"body: mass must be > 0, got {body[4]}")
    return tuple(float(v) for v in body)


def _as_schedule(schedule):
    """Validate a schedule; return a list of ``(t_start, t_end, load tuple)``.

    Segments must be contiguous (to a relative ``EDGE_RTOL``); each segment's
    start is snapped to the previous segment's end so the chain is exact.
    """
    if isinstance(schedule, (str, bytes)) or not isinstance(schedule, Sequence):
        raise ModelError("schedule: must be a sequence of (t_start, t_end, load) segments")
    if len(schedule) == 0:
        raise ModelError("schedule: must hold at least one segment")
    segments = []
    for k, segment in enumerate(schedule):
        try:
            t_start, t_end, load = segment
        except (TypeError, ValueError):
            raise ModelError(f"schedule[{k}]: must be a (t_start, t_end, load) triple") from None
        try:
            t_start, t_end = float(t_start), float(t_end)
        except (TypeError, ValueError):
            raise ModelError(f"schedule[{k}]: t_start and t_end must be numbers") from None
        if not (math.isfinite(t_start) and math.isfinite(t_end)):
            raise ModelError(f"schedule[{k}]: t_start and t_end must be finite")
        if not t_end > t_start:
            raise ModelError(f"schedule[{k}]: t_end ({t_end}) must be greater than t_start ({t_start})")
        load = tuple(float(v) for v in _as_vector(f"schedule[{k}] load", load, 6))
        if segments:
            previous_end = segments[-1][1]
            scale = max(abs(previous_end), abs(t_start), 1.0)
            if abs(t_start - previous_end) > EDGE_RTOL * scale:
                raise ModelError(
                    f"schedule[{k}]: t_start ({t_start}) must equal the previous "
                    f"segment's t_end ({previous_end}); segments must be contiguous"
                )
            t_start = previous_end
            if not t_end > t_start:
                raise ModelError(f"schedule[{k}]: t_end must be greater than t_start")
        segments.append((t_start, t_end, load))
    return segments


def _as_times(name, t_eval, t_start, t_end):
    """Validate sorted output times inside ``[t_start, t_end]``; clip round-off."""
    try:
        times = np.asarray(t_eval, dtype=float)
    except (TypeError, ValueError):
        raise ModelError(f"{name}: must be an array of numbers") from None
    if times.ndim != 1 or times.size == 0:
        raise ModelError(f"{name}: must be a non-empty 1-D array, got shape {times.shape}")
    if not np.all(np.isfinite(times)):
        raise ModelError(f"{name}: must be finite")
    if np.any(np.diff(times) < 0):
        raise ModelError(f"{name}: must be sorted in increasing order")
    tol = EDGE_RTOL * max(abs(t_start), abs(t_end), 1.0)
    if times[0] < t_start - tol or times[-1] > t_end + tol:
        raise ModelError(f"{name}: must lie within the schedule [{t_start}, {t_end}] s, got [{times[0]}, {times[-1]}]")
    return np.clip(times, t_start, t_end)


def _segment_slices(times, segments):
    """Index ranges of ``times`` per segment; a boundary time goes to the earlier one."""
    slices = []
    lo = 0
    for k, (_t_start, t_end, _load) in enumerate(segments):
        hi = times.size if k == len(segments) - 1 else int(np.searchsorted(times, t_end, "right"))
        slices.append(slice(lo, hi))
        lo = hi
    return slices


# ---------------------------------------------------------------------------
# Integration
# ---------------------------------------------------------------------------


class _Piece:
    """The plant on one integration piece: body, loads and drag at time t.

    Loads are constant on a piece and the thrust is linear (the pieces are
    cut at the load segments and at the rows of the thrust table), so the
    burn quantities are short polynomials in time
    (:meth:`spinaxis.propulsion.Burn.state`)."""

    def __init__(self, t_start, t_end, body, load, burn=None):
        self.body = tuple(body)
        self.load = tuple(load)
        self.burn = burn
        if burn is not None:
            self.coefficients = tuple(float(v) for v in burn.piece(0.5 * (t_start + t_end)))

    def at(self, t):
        """``(body5, load6, drag3)`` at time ``t`` (s)."""
        if self.burn is None:
            return self.body, self.load, NO_DRAG
        now = self.burn.state(t, self.coefficients)
        d, (m1, m2, m3), (f1, f2, f3), base = now.inertia, now.torque, now.force, self.load
        body = (d[0], d[1], d[2], self.body[3], now.mass)
        load = (base[0] + m1, base[1] + m2, base[2] + m3, base[3] + f1, base[4] + f2, base[5] + f3)
        return body, load, now.drag


def _euler_piece(t, y, piece):
    return rhs_euler(t, y, *piece.at(t))


def _quaternion_piece(t, y, piece):
    return rhs_quaternion(t, y, *piece.at(t))


def _euler_singularity_event(t, y, piece):
    """Zero when |psi| reaches EULER_PSI_LIMIT (cos(psi) = cos(limit))."""
    return math.cos(y[3]) - math.cos(EULER_PSI_LIMIT)


_euler_singularity_event.terminal = True
_euler_singularity_event.direction = -1


def _pieces(segments, burn):
    """Integration pieces: the load segments, cut at the rows of the thrust table."""
    if burn is None:
        return segments
    cuts = [float(t) for t in np.asarray(burn.times, dtype=float)]
    out = []
    for t_start, t_end, load in segments:
        inner = [t for t in cuts if t_start < t < t_end and min(t - t_start, t_end - t) > EDGE_RTOL * max(1.0, t_end)]
        edges = [t_start, *inner, t_end]
        out.extend((a, b, load) for a, b in zip(edges[:-1], edges[1:]))
    return out


def _solve_segment(fun, y0, t_start, t_end, piece, options, events=None):
    """One :func:`solve_ivp` call over a piece, with dense output."""
    sol = solve_ivp(
        fun,
        (t_start, t_end),
        y0,
        args=(piece,),
        dense_output=True,
        events=events,
        **options,
    )
    if sol.status < 0:
        raise ModelError(f"solve_ivp failed on the segment [{t_start}, {t_end}] s: {sol.message}")
    return sol


def _integrate_euler(y0, body, segments, times, options, burn=None):
    if abs(y0[3]) >= EULER_PSI_LIMIT:
        raise ModelError(
            f"state0: psi = {math.degrees(y0[3]):.3f} deg is at or beyond the 3-1-2 "
            f"singularity limit of {math.degrees(EULER_PSI_LIMIT):.0f} deg; "
            "use kinematics='quaternion'"
        )
    out = np.empty((times.size, 12))
    y = y0
    pieces = _pieces(segments, burn)
    for (t_start, t_end, load), part in zip(pieces, _segment_slices(times, pieces)):
        piece = _Piece(t_start, t_end, body, load, burn)
        sol = _solve_segment(_euler_piece, y, t_start, t_end, piece, options, events=_euler_singularity_event)
        if sol.status == 1:
            t_hit = float(sol.t_events[0][0])
            raise ModelError(
                f"Euler (3-1-2) kinematics reached |psi| = "
                f"{math.degrees(EULER_PSI_LIMIT):.0f} deg at t = {t_hit:.6g} s, near the "
                "singularity at 90 deg; use kinematics='quaternion' for large angles"
            )
        if part.stop > part.start:
            out[part] = sol.sol(times[part]).T
        y = sol.y[:, -1]
    return out


def _unwrap_grid(sol):
    """Sample times fine enough that the body turns < UNWRAP_MAX_ROTATION between them."""
    steps = sol.t
    rate = np.linalg.norm(sol.y[0:3], axis=0)
    rate = np.maximum(rate[:-1], rate[1:])
    width = np.diff(steps)
    pieces = np.maximum(1, np.ceil(rate * width / UNWRAP_MAX_ROTATION)).astype(int)
    # Step k contributes the points t_k + (j / n_k) h_k, j = 1 .. n_k.
    step = np.repeat(np.arange(pieces.size), pieces)
    j = np.arange(step.size) - np.repeat(np.cumsum(pieces) - pieces, pieces) + 1
    inner = steps[step] + (j / pieces[step]) * width[step]
    inner[np.cumsum(pieces) - 1] = steps[1:]  # step ends exactly, no round-off
    return np.concatenate((steps[:1], inner))


def _integrate_quaternion(y0, body, segments, times, options, burn=None):
    quat = angles_to_quaternion(y0[3], y0[4], y0[5])
    z = np.concatenate((y0[0:3], quat, y0[6:12]))
    theta_ref = float(y0[5])
    out = np.empty((times.size, 12))
    pieces = _pieces(segments, burn)
    for (t_start, t_end, load), part in zip(pieces, _segment_slices(times, pieces)):
        sol = _solve_segment(_quaternion_piece, z, t_start, t_end, _Piece(t_start, t_end, body, load, burn), options)
        # Recover theta continuously: unwrap on a grid of the solver's steps,
        # refined so consecutive samples differ by < UNWRAP_MAX_ROTATION, plus
        # the requested output times.
        wanted = times[part]
        grid = np.union1d(_unwrap_grid(sol), wanted)
        states = sol.sol(grid)
        psi, phi, theta = quaternion_to_angles(states[3:7].T)
        theta = np.unwrap(theta)
        theta += 2 * np.pi * np.round((theta_ref - theta[0]) / (2 * np.pi))
        theta_ref = float(theta[-1])
        if wanted.size:
            at = np.searchsorted(grid, wanted)
            out[part, 0:3] = states[0:3, at].T
            out[part, 3] = psi[at]
            out[part, 4] = phi[at]
            out[part, 5] = theta[at]
            out[part, 6:12] = states[7:13, at].T
        z = sol.y[:, -1].copy()
        z[3:7] /= np.linalg.norm(z[3:7])
    return out


def propagate_schedule(
    state0,
    body,
    schedule,
    t,
    *,
    rtol=1e-10,
    atol=1e-12,
    method="DOP853",
    kinematics="euler",
    burn=None,
):
    """Integrate the nonlinear truth model over a piecewise-constant load schedule.

    Parameters
    ----------
    state0 : sequence of 12 floats
        Initial state ``p, q, r, psi, phi, theta, v1, v2, v3, x1, x2, x3``
        at the schedule's start (rad/s, rad, m/s, m; v and x inertial).
    body : sequence of 5 floats
        ``D1, D2, D3`` principal inertias (kg m^2, > 0), ``lam`` effective
        axial gyrostatic momentum ``lambda3 - e H l^2 cos(sigma)`` (N m s),
        ``mass`` (kg, > 0).
    schedule : sequence of (t_start, t_end, load)
        Contiguous segments (s) with constant body-fixed loads
        ``load = (M1, M2, M3, f1, f2, f3)`` (N m, N).  Any ``M3`` and
        ``D1 != D2`` are supported.
    t : array_like, shape (N,)
        Output times (s), sorted, inside ``[schedule[0][0], schedule[-1][1]]``.
    rtol, atol : float, optional
        Relative and absolute tolerances of :func:`scipy.integrate.solve_ivp`
        (default 1e-10 and 1e-12).
    method : str, optional
        :func:`scipy.integrate.solve_ivp` method, default ``"DOP853"``.
    kinematics : {"euler", "quaternion"}, optional
        ``"euler"`` integrates the 3-1-2 angles (seed eq. (5)) directly and
        raises near their singularity; ``"quaternion"`` integrates a unit
        quaternion and converts to 3-1-2 angles for output.
    burn : spinaxis.propulsion.Burn, optional
        A solid motor burning on the body (docs/theory/burn.md): ``body`` is then the
        body at ignition, the thrust's force and misalignment torque add to
        the schedule's loads, and mass, inertia and jet damping follow the
        burn.  The rows of the thrust table are integration boundaries.

    Returns
    -------
    States
        The state at each ``t``, each component of shape (N,)
        (``.stack()`` gives the (N, 12) array).
        With ``kinematics="quaternion"`` the output angles are the principal
        branch (``psi`` in [-pi/2, pi/2], ``phi`` in (-pi, pi]) and ``theta``
        is unwrapped continuously, starting from the branch nearest to
        ``state0``'s theta.

    Raises
    ------
    spinaxis.errors.ModelError
        If an argument is invalid (the message names it), if the Euler
        kinematics reach ``|psi| = EULER_PSI_LIMIT`` (89 deg; the message
        suggests ``kinematics="quaternion"``), or if ``solve_ivp`` fails (its
        message is included).

    Notes
    -----
    Equations: seed eqs. (1), (5) and the exact rotation of (12); see
    :func:`rhs_euler` and :func:`rhs_quaternion`, and
    docs/theory/seed-model.md, "The governing equations: the truth model".
    Each segment is a separate ``solve_ivp`` call from ``t_start`` to
    ``t_end``; its final state (the solver's last step, not an
    interpolant) starts the next one, so a load discontinuity never falls
    inside a step.  Output values come from the solver's dense output.  A
    time on a segment boundary is reported from the earlier segment (the
    state is continuous there).

    Examples
    --------
    >>> import numpy as np
    >>> body = (10.0, 10.0, 16.0, 1.5, 100.0)
    >>> state0 = (0.0, 0.0, 2.0, 0, 0, 0, 0, 0, 0, 0, 0, 0)  # pure spin
    >>> out = propagate_schedule(state0, body, [(0.0, 1.0, (0, 0, 0, 0, 0, 50.0))], [0.0, 1.0])
    >>> out.stack().shape
    (2, 12)
    >>> round(float(out.v3[-1]), 9)  # v3 = f3 t / m
    0.5
    """
    y0 = _as_vector("state0", state0, 12)
    body = _as_body(body)
    segments = _as_schedule(schedule)
    times = _as_times("t", t, segments[0][0], segments[-1][1])
    for name, value in (("rtol", rtol), ("atol", atol)):
        if not (isinstance(value, numbers.Real) and math.isfinite(value) and value > 0):
            raise ModelError(f"{name}: must be a finite number > 0, got {value!r}")
    if method not in SOLVER_METHODS:
        raise ModelError(f"method: must be one of {', '.join(SOLVER_METHODS)}, got {method!r}")
    if kinematics not in KINEMATICS:
        raise ModelError(f"kinematics: must be 'euler' or 'quaternion', got {kinematics!r}")
    options = {"rtol": float(rtol), "atol": float(atol), "method": method}
    integrate = _integrate_euler if kinematics == "euler" else _integrate_quaternion
    return States(*integrate(y0, body, segments, times, options, burn).T)


def propagate(state0, body, load, t, **options):
    """Integrate the nonlinear truth model over one constant-load segment.

    The one-segment form of :func:`propagate_schedule`, with the argument
    convention of :func:`spinaxis.analytic.propagate`.

    Parameters
    ----------
    state0 : sequence of 12 floats
        State at the segment start (rad/s, rad, m/s, m).
    body : sequence of 5 floats
        ``D1, D2, D3`` (kg m^2), ``lam`` (N m s), ``mass`` (kg).
    load : sequence of 6 floats
        ``M1, M2, M3`` (N m) and ``f1, f2, f3`` (N), body-fixed.
    t : float or array_like, shape (N,)
        Times since the segment start (s, >= 0, sorted).
    **options
        ``rtol``, ``atol``, ``method``, ``kinematics`` of
        :func:`propagate_schedule`.

    Returns
    -------
    States
        The state at each ``t``; scalars for a scalar ``t``.
    """
    times = np.atleast_1d(np.asarray(t, dtype=float))
    end = float(np.max(times)) if times.size and np.all(np.isfinite(times)) else 1.0
    if end == 0.0:  # nothing to integrate: every sample is the initial state
        start = _as_vector("state0", state0, 12)
        out = States(*(np.full(times.shape, value) for value in start))
    else:
        out = propagate_schedule(state0, body, [(0.0, end, load)], times, **options)
    if np.ndim(t) == 0:
        return States(*(float(v[0]) for v in out))
    return out


# ---------------------------------------------------------------------------
# Invariants
# ---------------------------------------------------------------------------


def angular_momentum(state, body):
    """Inertial-frame angular momentum of the gyrostat.

    Parameters
    ----------
    state : array_like, shape (..., 12)
        State(s) ``p, q, r, psi, phi, theta, ...`` (rad/s, rad); for example
        the output of :func:`propagate_schedule` stacked.
    body : sequence of 5 floats
        ``D1, D2, D3`` (kg m^2), ``lam`` (N m s), ``mass`` (kg).

    Returns
    -------
    ndarray, shape (..., 3)
        ``H = R (D1 p, D2 q, D3 r + lam)`` (N m s), the body angular momentum
        including the rotor's ``lam`` along body z, rotated to inertial axes
        by :func:`rotation_matrix`.

    Notes
    -----
    Seed eq. (1) is ``dH_b/dt + omega x H_b = M`` with
    ``H_b = (D1 p, D2 q, D3 r + lam)``, so with zero torque ``H`` is constant
    in inertial axes (vector and magnitude).
    """
    state = np.asarray(state, dtype=float)
    d1, d2, d3, lam, _mass = (float(v) for v in body)
    h_body = np.stack((d1 * state[..., 0], d2 * state[..., 1], d3 * state[..., 2] + lam), axis=-1)
    rot = rotation_matrix(state[..., 3], state[..., 4], state[..., 5])
    return np.einsum("...ij,...j->...i", rot, h_body)


def kinetic_energy(state, body):
    """Rotational kinetic energy of the rigid carrier, ``0.5 omega^T D omega``.

    Parameters
    ----------
    state : array_like, shape (..., 12)
        State(s); only ``p, q, r`` (rad/s) are used.
    body : sequence of 5 floats
        ``D1, D2, D3`` (kg m^2), ``lam`` (N m s), ``mass`` (kg).

    Returns
    -------
    ndarray, shape (...)
        ``0.5 (D1 p^2 + D2 q^2 + D3 r^2)`` (J).

    Notes
    -----
    From seed eq. (1), ``d/dt (0.5 omega . D omega) = omega . (M - omega x
    H_b) = omega . M`` because ``omega . (omega x H_b) = 0`` for any ``lam``.
    So with zero torque this quantity is conserved even for a gyrostat; the
    rotor's own (constant) energy is not included.
    """
    state = np.asarray(state, dtype=float)
    d1, d2, d3 = (float(v) for v in tuple(body)[:3])
    p, q, r = state[..., 0], state[..., 1], state[..., 2]
    return 0.5 * (d1 * p * p + d2 * q * q + d3 * r * r)
