"""How far the small-angle closed forms may be from the nonlinear motion.

The closed forms (docs/theory/seed-model.md; :mod:`spinaxis.burn` for a burn) linearise the
kinematics of seed eq. (5), the rotation of the body force of seed eq. (12)
and, for an asymmetric body, the ``(D2 - D1) p q`` term of Euler's equation
for the spin (seed eq. (1)).  What they drop is second order in the attitude
excursion ``|Gamma|`` and in the ratio of the transverse rate to the spin
(docs/theory/seed-model.md, "Accuracy to expect against the truth model").  This module evaluates those dropped terms
along a closed-form trajectory and integrates their effect, to first order,
through the linear dynamics that carry them:

* **attitude**: ``Gamma = psi + i phi`` obeys ``Gamma' = (p + i q) - i r
  Gamma`` in the linear model, so a dropped kinematic term ``n`` (the exact
  ``psi'``, ``phi'`` of seed eq. (5) minus their linear parts) leaves
  ``dGamma(t) = e^{-i theta} int e^{i theta} n dt``; a rate error adds its
  effect, which follows the nutation and so moves the attitude by about
  itself over ``|r -+ Omega|`` (never more than its integral);
* **rates**: the dropped ``-(D2 - D1) p q / D3`` changes the spin by ``dr``
  and so the nutation phase by ``int (D3 - D1)/D1 dr dt``, which moves
  ``p + i q`` by that phase times its amplitude;
* **velocity**: the exact rotation minus its first-order form, applied to
  the body force, plus the attitude and spin-angle errors carried through
  the linear rotation (``w' = e^{i theta} (f - i f3 Gamma) / m``,
  ``v3' = (f3 - Im(conj(f) Gamma)) / m``).

Each estimate is reported as a fraction of the motion of its quantity (the
largest change from the initial value over the run), the measure the
accuracy goals use.  It is infinite where the error cannot be formed (a NaN
in the trajectory), and flagged.

**Calibration.**  ``benchmarks/bench_calibration.py`` runs 1400 seeded
cases in seven strata of 200 (docs/guide/limits.md, "Calibration of the
estimate"): constant mass; burns (the default, a short high-thrust one, a
long one, other inertia ratios); low spin, 1e-3 to 0.3 rad/s; initial tilts
from 0.2 rad to :data:`TILT_LIMIT`; near resonance (``D3/D1`` within 5 % of
1, or ``|r - Omega|`` within 0.1 % to 10 % of the spin); transverse torques
of 30 to 1000 N m; an axial torque.  Each runs through
:func:`spinaxis.simulate` against the truth model at rtol 1e-10, and the
measured error of each quantity, the same fraction of the motion, is set
against this estimate (with a burn, :func:`of_run` adds the series'
truncation: the reported error).  The bare estimate equals the measured
error in most cases (median ratio 1.0).  :data:`SAFETY` (3.0) is the
smallest multiple of 0.05 for which the one-sided 99 % Clopper-Pearson
lower bound of the coverage (the fraction of the accepted cases whose every
measured error is at most its estimate, or at most 0.1 % of its motion)
reached 99 %; on the set as now reported, 1302 of the 1307 accepted cases
are covered (lower bound 99.0 %, 1294 without the floor), and the largest
measured error above the floor is 1.63 times the reported estimate, in a
flagged case far outside the domain (a spin of a few mrad/s, transverse
torques of 30 to 1000 N m), where the first order underestimates but
still flags.  Every case whose measured error passed 1 % of its motion was
flagged.  Below 0.1 % of the motion, near resonance or under an axial
torque, the error is no longer the dropped terms alone (13.7 times the
estimate at 1e-8 of the motion).

A state already outside the domain is refused (:func:`check_initial`): a
tilt ``|Gamma| > TILT_LIMIT`` at the start.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, replace

import numpy as np

from .errors import ScenarioError, ValidityWarning

__all__ = [
    "QUANTITIES",
    "SAFETY",
    "THRESHOLD",
    "TILT_LIMIT",
    "Validity",
    "check_initial",
    "estimate",
    "endpoint_bound",
    "endpoint_rates",
    "of_run",
    "warn",
]

#: The quantities the estimate covers, in the order reported.
QUANTITIES = ("rates", "attitude", "velocity")

#: Default flag threshold: the estimate as a fraction of the motion.
THRESHOLD = 0.01

#: Factor on the first-order estimate, from its calibration
#: (``benchmarks/bench_calibration.py``, 1400 stratified cases): the smallest
#: multiple of 0.05 for which the one-sided 99 % lower confidence bound of
#: the coverage is at least 99 %.
SAFETY = 3.0

#: Largest initial tilt ``|psi + i phi|`` the closed forms accept, rad.  At
#: 0.5 rad the dropped ``1 - cos`` of the kinematics is already 12 %.
TILT_LIMIT = 0.5


@dataclass(frozen=True)
class Validity:
    """The closed form's estimated error, as fractions of the motion.

    Attributes
    ----------
    rates : float or ndarray
        Transverse rates ``p + i q``: estimated error over their motion.
    attitude : float or ndarray
        ``Gamma = psi + i phi``: the same.
    velocity : float or ndarray
        The larger of the transverse ``v1 + i v2`` and the axial ``v3``.
    threshold : float
        Fraction above which a quantity is flagged.
    method : str
        ``"trajectory"`` (:func:`estimate`) or ``"endpoints"``
        (:func:`endpoint_bound`).
    """

    rates: object
    attitude: object
    velocity: object
    threshold: float = THRESHOLD
    method: str = "trajectory"

    @property
    def worst(self):
        """Largest of the three fractions (per case)."""
        return np.fmax(np.fmax(self.rates, self.attitude), self.velocity)

    @property
    def flagged(self):
        """Per case: True where a quantity exceeds the threshold."""
        return self.worst > self.threshold

    def quantities(self) -> tuple[str, ...]:
        """Names of the quantities over the threshold (in any case).

        Returns
        -------
        tuple of str
        """
        return tuple(name for name in QUANTITIES if np.any(np.asarray(getattr(self, name)) > self.threshold))

    def message(self) -> str:
        """One line naming each flagged quantity and its estimate.

        Returns
        -------
        str
        """
        parts = [
            f"{name} error estimate {float(np.max(getattr(self, name))) * 100:.3g} % of its motion"
            for name in self.quantities()
        ]
        return (
            "the small-angle closed form is leaving its domain: "
            + "; ".join(parts)
            + f" (threshold {self.threshold * 100:g} %); check with --model numeric"
        )

    def to_dict(self) -> dict:
        """JSON-ready form (fractions of the motion; lists for per-case values).

        Returns
        -------
        dict
            ``rates``, ``attitude``, ``velocity``, ``threshold``, ``method``
            and ``flagged`` (the names over the threshold).
        """
        out = {name: np.asarray(getattr(self, name)).tolist() for name in QUANTITIES}
        return {
            **out,
            "threshold": self.threshold,
            "method": self.method,
            "flagged": list(self.quantities()),
        }


def check_initial(state0, *, prefix: str = "initial") -> None:
    """Refuse an initial tilt beyond :data:`TILT_LIMIT`.

    Parameters
    ----------
    state0 : sequence of 12
        Initial state; ``psi``, ``phi`` (rad) are entries 3 and 4 (arrays:
        every case is checked).
    prefix : str, optional
        Section named in the error.

    Raises
    ------
    ScenarioError
        Naming ``<prefix>.psi`` / ``<prefix>.phi`` and the limit.
    """
    tilt = np.hypot(np.asarray(state0[3], dtype=float), np.asarray(state0[4], dtype=float))
    if np.any(tilt > TILT_LIMIT):
        raise ScenarioError(
            f"{prefix}.psi, {prefix}.phi",
            f"initial tilt {float(np.max(tilt)):.3g} rad is beyond the small-angle model's limit "
            f"{TILT_LIMIT:g} rad ({math.degrees(TILT_LIMIT):.0f} deg); use --model numeric "
            "(kinematics = quaternion beyond 89 deg)",
        )


def _half_steps(t):
    """``(t[k+1] - t[k]) / 2``, s: the weights of :func:`_cumulative`, formed once per estimate."""
    return 0.5 * np.diff(t)


def _cumulative(values, half):
    """``int_t0^t values`` by the trapezoid rule along the first axis (``half`` from :func:`_half_steps`)."""
    half = half.reshape((-1,) + (1,) * (values.ndim - 1))
    out = np.empty(values.shape, dtype=np.result_type(values, half))
    out[:1] = 0.0
    np.cumsum((values[1:] + values[:-1]) * half, axis=0, out=out[1:])
    return out


def _ratio(error, change):
    """``error / change``: zero where both are zero, infinite where only the change is.

    Infinite too where either is NaN: an estimate that cannot be formed is
    not a small one (a NaN fails ``change > 0`` and ``error > 0`` alike)."""
    if np.ndim(error) == 0 and np.ndim(change) == 0:  # one case: the same rule on floats
        e, c = float(error), float(change)
        if math.isnan(e) or math.isnan(c):
            return np.float64(math.inf)
        return np.float64(e / c if c > 0 else (math.inf if e > 0 else 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.where(change > 0, error / np.where(change > 0, change, 1.0), np.where(error > 0, np.inf, 0.0))
    return np.where(np.isnan(error) | np.isnan(change), np.inf, out)


def _fraction(error, values):
    """Largest ``error`` over the largest change of ``values`` from its start."""
    return _ratio(np.max(error, axis=0), np.max(np.abs(values - values[:1]), axis=0))


def _split_nutation(t, z, nutation):
    """The forced (slow) part of ``z = p + i q`` and the size of its free nutation.

    The running mean of ``z`` over one nutation period is its quasi-static
    part; what is left turns at the nutation frequency.  A spin error moves
    the phase of that free part (it accumulates) and the forced part only by
    the change of the frequency (it does not).  With several cases (the
    trailing axes) each takes the period of its own median nutation rate,
    as it would alone."""
    n = z.shape[0]
    if n < 3:
        return z, np.abs(z)
    step = float(t[-1] - t[0]) / (n - 1)
    rates = np.median(np.broadcast_to(np.asarray(nutation, dtype=float), z.shape), axis=0)
    widths = np.array([_window(float(rate), step, n) for rate in np.ravel(rates)]).reshape(np.shape(rates))
    sums = np.concatenate((np.zeros_like(z[:1]), np.cumsum(z, axis=0)))
    if widths.size == 1 or np.all(widths == widths.flat[0]):
        width = int(widths.flat[0])
        lo = np.clip(np.arange(n) - width // 2, 0, n - width)
        forced = (sums[lo + width] - sums[lo]) / width
    else:  # each case its own window: the same sums, gathered per case
        flat = sums.reshape(n + 1, -1)
        per_case = widths.reshape(-1)
        lo = np.clip(np.arange(n)[:, None] - per_case // 2, 0, n - per_case)
        high = np.take_along_axis(flat, lo + per_case, axis=0)
        forced = ((high - np.take_along_axis(flat, lo, axis=0)) / per_case).reshape(z.shape)
    return forced, np.abs(z - forced)


def _window(rate, step, n):
    """Samples in one nutation period of ``rate`` (rad/s) at ``step`` (s), between 1 and ``n``.

    Compared as a float before the cast: a slow nutation or a tiny step makes
    the period overflow to infinity, and the whole run is then one window."""
    period = 2.0 * math.pi / rate / step if rate > 0 and step > 0 else math.inf
    return max(1, round(period)) if period < n else n


def _angles(psi, phi):
    """``cos(phi), sin(phi), cos(psi), sin(psi)``, shared by the dropped kinematics and rotation."""
    return np.cos(phi), np.sin(phi), np.cos(psi), np.sin(psi)


def _dropped_kinematics(p, r, psi, phi, trig=None):
    """Exact minus linear ``psi'``, ``phi'``, ``theta'`` of seed eq. (5)."""
    cf, sf, cp, sp = _angles(psi, phi) if trig is None else trig
    axial = r * cf - p * sf
    n_psi = p * (cf - 1.0) + r * (sf - phi)
    n_phi = -axial * sp / cp + r * psi
    return n_psi + 1j * n_phi, axial / cp - r


def _dropped_rotation(psi, phi, theta, force, trig=None, turn=None):
    """Exact minus first-order rotation (seed eq. (12)) of the body force, N.

    Returns the transverse part as ``a1 + i a2`` and the axial part.  The
    difference is formed term by term, ``a1 + i a2 = e^{i theta} (A + i B)``
    with ``A = (cos phi - 1) f1 + (sin phi - phi) f3`` and ``B = sin psi sin
    phi f1 + (cos psi - 1) f2 - (sin psi cos phi - psi) f3``, the exact
    rotation less its first-order part in the same order as seed eq. (12)
    (no large terms cancel).  ``turn`` is ``e^{i theta}`` when the caller
    has it."""
    f1, f2, f3 = force
    cf, sf, cp, sp = _angles(psi, phi) if trig is None else trig
    if turn is None:
        turn = np.exp(1j * np.asarray(theta, dtype=float))
    along = (cf - 1.0) * f1 + (sf - phi) * f3
    across = sp * sf * f1 + (cp - 1.0) * f2 - (sp * cf - psi) * f3
    axial = (phi - cp * sf) * f1 + (sp - psi) * f2 + (cp * cf - 1.0) * f3
    return turn * (along + 1j * across), axial


def estimate(t, states, inertia, force, mass, *, lam=0.0, threshold: float = THRESHOLD) -> Validity:
    """The closed form's error estimate along its own trajectory.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Sample times, s, increasing; fine enough to resolve the spin (the
        integrals are trapezoidal).
    states : sequence of 12 arrays, shape (N,) + cases
        The closed-form trajectory (rad/s, rad, m/s, m).
    inertia : sequence of 3
        ``D1, D2, D3`` at the samples (kg m^2), broadcasting against
        ``(N,) + cases``.
    force : sequence of 3
        Body-frame force ``f1, f2, f3`` at the samples, N, the same.
    mass : float or ndarray
        Mass at the samples, kg, the same.
    lam : float or ndarray, optional
        Effective axial gyrostatic momentum ``lam`` (N m s), for the nutation
        frequency.
    threshold : float, optional
        Flag threshold (fraction of the motion).

    Returns
    -------
    Validity
        ``method = "trajectory"``.
    """
    t = np.asarray(t, dtype=float)
    p, q, r, psi, phi, theta, v1, v2, v3 = (np.asarray(x, dtype=float) for x in states[:9])
    d1, d2, d3 = (np.asarray(d, dtype=float) for d in inertia)
    f1, f2, f3 = (np.asarray(f, dtype=float) for f in force)
    mass = np.asarray(mass, dtype=float)
    lam = np.asarray(lam, dtype=float)
    half = _half_steps(t)
    rates = p + 1j * q

    # Rates: the dropped asymmetric term moves the spin, and the spin the
    # nutation phase (amplitude times phase).  An axisymmetric body drops
    # nothing here: no error, and no error carried into the attitude.
    asymmetry = (d2 - d1) / d3
    if np.any(asymmetry != 0):
        nutation = np.abs(((d3 - d1) * r + lam) / d1)
        spin_error = _cumulative(-asymmetry * p * q, half)  # signed: the oscillating part averages out
        sensitivity = (d3 - d1) / d1  # d Omega / d r
        phase_error = np.abs(_cumulative(sensitivity * spin_error, half))
        forced, free = _split_nutation(t, rates, nutation)
        with np.errstate(divide="ignore", invalid="ignore"):
            shift = np.where(
                nutation > 0, np.abs(sensitivity * spin_error) / np.where(nutation > 0, nutation, 1.0), 0.0
            )
        rate_error = np.maximum.accumulate(free, axis=0) * phase_error + np.abs(forced) * shift
        # A rate error oscillates with the nutation (frequency Omega in the
        # body), so it moves the attitude by about itself over |r -+ Omega|;
        # never more than its integral.
        detuning = np.fmin(np.abs(np.abs(r) - nutation), np.abs(r) + nutation)
        with np.errstate(divide="ignore", invalid="ignore"):
            held = np.where(detuning > 0, rate_error / np.where(detuning > 0, detuning, 1.0), np.inf)
        from_rates = np.fmin(_cumulative(rate_error, half), held)
    else:
        rate_error, from_rates = np.zeros(rates.shape), None

    # Attitude: the dropped kinematics through the linear attitude equation.
    trig = _angles(psi, phi)
    dropped, theta_dropped = _dropped_kinematics(p, r, psi, phi, trig)
    turn = np.empty(theta.shape, dtype=complex)
    turn.real, turn.imag = np.cos(theta), np.sin(theta)
    carried = _cumulative(turn * dropped, half)  # e^{i theta} dGamma, signed
    attitude_error = np.abs(carried) if from_rates is None else np.abs(carried) + from_rates
    theta_error = _cumulative(theta_dropped, half)

    # Velocity: the dropped rotation plus the attitude and spin-angle errors
    # carried through the linear rotation.
    f_c = f1 + 1j * f2
    tilt = psi + 1j * phi
    rotation_w, rotation_3 = _dropped_rotation(psi, phi, theta, (f1, f2, f3), trig, turn)
    accel_w = rotation_w - 1j * f3 * carried + 1j * theta_error * turn * (f_c - 1j * f3 * tilt)
    accel_3 = rotation_3 - np.imag(np.conj(f_c) * (np.conj(turn) * carried))
    w_error = np.abs(_cumulative(accel_w / mass, half))
    v3_error = np.abs(_cumulative(accel_3 / mass, half))
    if from_rates is not None:
        w_error = w_error + _cumulative(np.abs(f3) * from_rates / mass, half)
        v3_error = v3_error + _cumulative(np.abs(f_c) * from_rates / mass, half)

    return Validity(
        rates=SAFETY * _fraction(rate_error, rates),
        attitude=SAFETY * _fraction(attitude_error, tilt),
        velocity=SAFETY * np.fmax(_fraction(w_error, v1 + 1j * v2), _fraction(v3_error, v3)),
        threshold=float(threshold),
        method="trajectory",
    )


def endpoint_bound(state0, state1, body, duration, *, threshold: float = THRESHOLD) -> Validity:
    """A cheap bound of :func:`estimate` from the two ends of a run only.

    For studies that keep the final state alone (the Monte Carlo): the
    dropped terms are bounded by their size at the larger of the two ends,
    ``|n| <= W A^2 + |r| A^3`` with ``A`` the tilt and ``W`` the transverse
    rate, over the whole ``duration``, and set against the change between
    the two ends.  It ignores the averaging of the oscillating part that
    :func:`estimate` resolves, so it is larger (more cases flagged).

    Parameters
    ----------
    state0, state1 : sequence of 12
        States at the start and the end (arrays over the cases).
    body : sequence of 5
        ``D1, D2, D3, lam, mass``.
    duration : float
        Length of the run, s.
    threshold : float, optional
        Flag threshold.

    Returns
    -------
    Validity
        ``method = "endpoints"``.
    """
    a = [np.asarray(x, dtype=float) for x in state0[:9]]
    b = [np.asarray(x, dtype=float) for x in state1[:9]]
    tilt = np.fmax(np.hypot(a[3], a[4]), np.hypot(b[3], b[4]))
    rate, rate_error = _endpoint_rate_error(a, b, body, duration)
    spin = np.fmax(np.abs(a[2]), np.abs(b[2]))
    dropped = (rate * tilt**2 + spin * tilt**3) * duration
    attitude_error = dropped + rate_error * duration
    change_v = np.hypot(b[6] - a[6], b[7] - a[7])
    change_3 = np.abs(b[8] - a[8])
    accel = np.abs(change_3) / np.where(duration > 0, duration, 1.0)  # mean axial acceleration, m/s^2
    velocity_error = accel * (attitude_error + tilt**2) * duration
    return Validity(
        rates=_ratio(rate_error, np.hypot(b[0] - a[0], b[1] - a[1])),
        attitude=_ratio(attitude_error, np.hypot(b[3] - a[3], b[4] - a[4])),
        velocity=np.fmax(_ratio(velocity_error, change_v), _ratio(velocity_error * tilt, change_3)),
        threshold=float(threshold),
        method="endpoints",
    )


def endpoint_rates(state0, state1, body, duration):
    """The ``rates`` of :func:`endpoint_bound` alone (its other quantities are not formed).

    Parameters
    ----------
    state0, state1 : sequence of 12
        States at the start and the end (arrays over the cases).
    body : sequence of 5
        ``D1, D2, D3, lam, mass``.
    duration : float
        Length of the run, s.

    Returns
    -------
    ndarray
        Fraction of the motion of the rates, per case.
    """
    a = [np.asarray(x, dtype=float) for x in state0[:2]]
    b = [np.asarray(x, dtype=float) for x in state1[:2]]
    _, rate_error = _endpoint_rate_error(a, b, body, duration)
    return _ratio(rate_error, np.hypot(b[0] - a[0], b[1] - a[1]))


def _endpoint_rate_error(a, b, body, duration):
    """The largest transverse rate of the two ends and the bound of its error (:func:`endpoint_bound`)."""
    d1, d2, d3 = (np.asarray(x, dtype=float) for x in body[:3])
    rate = np.fmax(np.hypot(a[0], a[1]), np.hypot(b[0], b[1]))
    spin_error = np.abs(d2 - d1) / d3 * rate**2 * duration
    return rate, rate * np.abs((d3 - d1) / d1) * spin_error * duration


def warn(validity: Validity, *, stacklevel: int = 2) -> bool:
    """Emit a :class:`~spinaxis.errors.ValidityWarning` if a quantity is flagged.

    Parameters
    ----------
    validity : Validity
        The estimate.
    stacklevel : int, optional
        Passed to :func:`warnings.warn`.

    Returns
    -------
    bool
        True when the warning was emitted.
    """
    if not validity.quantities():
        return False
    warnings.warn(ValidityWarning(validity.message(), validity.quantities()), stacklevel=stacklevel + 1)
    return True


def of_run(t, states, body, schedule, *, burn=None, truncation=None, threshold: float = THRESHOLD) -> Validity:
    """The error a closed-form run of a scenario's kernel inputs reports.

    The small-angle estimate (:func:`estimate`) and, for the burn
    predictor, its truncation as a fraction of each quantity's motion
    (:func:`spinaxis.burn.accuracy.fractions`), added per quantity
    (docs/theory/burn.md, eq. (eq-burn-reported)): the two errors have
    different causes and may add.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Sample times, s.
    states : sequence of 12
        The closed-form trajectory at ``t``.
    body : sequence of 5
        ``D1, D2, D3, lam, mass`` (at ignition with a burn).
    schedule : sequence of (t_start, t_end, load6)
        The loads flown (disturbances and control), kernel form.
    burn : spinaxis.propulsion.Burn, optional
        The motor: its thrust force, mass and inertias at ``t`` are used.
    truncation : float or ndarray, optional
        The burn predictor's truncation estimate of the run, per case
        (``report["truncation"]`` of
        :func:`spinaxis.analytic.propagate_schedule`); None or 0 for the
        constant-coefficient closed form and the linear model.
    threshold : float, optional
        Flag threshold (fraction of the motion).

    Returns
    -------
    Validity
    """
    from .model import run_loads

    force, inertia, mass = run_loads(t, states, body, schedule, burn=burn)
    small_angle = estimate(t, states, inertia, force, mass, lam=body[3], threshold=threshold)
    if truncation is None or not np.any(np.asarray(truncation) != 0.0):
        return small_angle
    from .burn.accuracy import fractions, reported_error

    total = reported_error(small_angle, fractions(np.asarray(t, dtype=float), states, truncation, force, mass))
    return replace(small_angle, **{name: value if np.ndim(value) else float(value) for name, value in total.items()})
