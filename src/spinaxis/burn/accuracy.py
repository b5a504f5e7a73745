r"""The burn predictor's truncation as fractions of the motion, and the error a closed-form run reports (numpy).

The truncation estimate of :func:`spinaxis.burn.propagate_schedule` is a
fraction of the run's first-order motion (``docs/theory/burn.md``, eq.
(eq-burn-reach)).  A quantity that the closed form assembles from parts
carried by the tilt (the transverse velocity through ``f3 Gamma``, the
axial velocity through ``Im(conj(f) Gamma)``) can move far less than those
parts when they nearly cancel: its error, a fraction ``e`` of the parts'
scale, is then a larger fraction of its motion.  :func:`truncation_fractions`
bounds that scale along the run (eq. (eq-burn-reported)), and
:func:`reported_error` adds the result to the small-angle estimate of
:func:`spinaxis.validity.of_run`: the error a closed-form run reports.
"""

from __future__ import annotations

import numpy as np

__all__ = ["fractions", "truncation_fractions", "reported_error"]


def _motion(values):
    """Largest change of ``values`` from its start along the first axis."""
    return np.max(np.abs(values - values[:1]), axis=0)


def _share(error, motion):
    """``error / motion``: zero where both are zero, infinite where only the motion is (or either is NaN)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.where(motion > 0, error / np.where(motion > 0, motion, 1.0), np.where(error > 0, np.inf, 0.0))
    return np.where(np.isnan(error) | np.isnan(motion), np.inf, out)


def _integral(values, t):
    """``int values dt`` over the run by the trapezoid rule along the first axis."""
    return np.sum(0.5 * (values[1:] + values[:-1]) * np.diff(t).reshape((-1,) + (1,) * (values.ndim - 1)), axis=0)


def truncation_fractions(t, states, truncation, body, schedule, *, burn=None):
    r"""The truncation estimate of a closed-form run as a fraction of each quantity's motion.

    ``docs/theory/burn.md``, eq. (eq-burn-reported): with ``e`` the run's
    truncation estimate (eq. (eq-burn-reach)), ``G = max |Gamma|`` over the
    run and ``Delta`` each quantity's largest change from its start,

    * rates and attitude: ``e``;
    * transverse velocity: ``e (Delta_w + G int |f3| / m dt) / Delta_w``;
    * axial velocity: ``e (Delta_v3 + G int |f| / m dt) / Delta_v3``;

    the velocity's fraction is the larger of its two.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Sample times of the run, s (they must resolve the spin).
    states : sequence of 12
        The closed-form trajectory at ``t`` (rad/s, rad, m/s, m), each of
        shape ``(N,) + cases``.
    truncation : float or ndarray
        The run's truncation estimate (the ``error`` of
        :func:`spinaxis.burn.propagate_schedule`), per case.
    body : sequence of 5
        ``D1, D2, D3, lam, mass`` (kg m^2, N m s, kg; at ignition with a burn).
    schedule : sequence of (t_start, t_end, load6)
        The loads flown, kernel form (N m, N).
    burn : spinaxis.propulsion.Burn, optional
        The motor: its thrust force and mass at ``t`` are used.

    Returns
    -------
    dict
        ``"rates"``, ``"attitude"``, ``"velocity"``: fractions of the motion
        (infinite where the truncation or the trajectory is not finite, or
        where a quantity that does not move carries an error).
    """
    from ..model import run_loads

    force, _inertia, mass = run_loads(t, states, body, schedule, burn=burn)
    return fractions(np.asarray(t, dtype=float), states, truncation, force, mass)


def fractions(t, states, truncation, force, mass):
    """:func:`truncation_fractions` from the run's force and mass at its samples.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Sample times of the run, s.
    states : sequence of 12
        The closed-form trajectory at ``t``, each of shape ``(N,) + cases``.
    truncation : float or ndarray
        The run's truncation estimate, per case.
    force : sequence of 3
        Body force ``f1, f2, f3`` at the samples, N, broadcasting against
        ``(N,) + cases`` (:func:`spinaxis.model.run_loads`).
    mass : float or ndarray
        Mass at the samples, kg, the same.

    Returns
    -------
    dict
        As :func:`truncation_fractions`.
    """
    states = [np.asarray(x, dtype=float) for x in states[:9]]
    mass = np.asarray(mass, dtype=float)
    error = np.where(np.isnan(truncation), np.inf, np.asarray(truncation, dtype=float))
    tilt = np.max(np.abs(states[3] + 1j * states[4]), axis=0)  # G = max |Gamma|
    transverse = np.hypot(force[0], force[1]) / mass
    axial = np.abs(force[2]) / mass
    w_motion = _motion(states[6] + 1j * states[7])
    v3_motion = _motion(states[8])
    shape = states[6].shape
    # The parts carried by the tilt: f3 Gamma / m in w (eq-burn-velocity), Im(conj(f) Gamma) / m in v3.
    w_share = _share(error * (w_motion + tilt * _integral(np.broadcast_to(axial, shape), t)), w_motion)
    v3_share = _share(error * (v3_motion + tilt * _integral(np.broadcast_to(transverse, shape), t)), v3_motion)
    return {"rates": error, "attitude": error, "velocity": np.fmax(w_share, v3_share)}


def reported_error(small_angle, fractions):
    """The error a closed-form run reports: its small-angle estimate plus its truncation, per quantity.

    ``docs/theory/burn.md``, eq. (eq-burn-reported).  The two errors have
    different causes (the dropped second-order terms, the series cut after
    its last kept term) and may add, so their fractions add.

    Parameters
    ----------
    small_angle : spinaxis.validity.Validity
        The small-angle estimate of the run (:func:`spinaxis.validity.of_run`).
    fractions : dict
        :func:`truncation_fractions` of the run.

    Returns
    -------
    dict
        ``"rates"``, ``"attitude"``, ``"velocity"``: fractions of the motion.
    """
    return {name: np.asarray(getattr(small_angle, name)) + fractions[name] for name in fractions}
