r"""The torque-profile design problem: its data and its terminal tolerances.

Find transverse control torques ``(M1, M2)``, added to a scenario's
disturbance loads, that meet terminal tolerances on coning, drift, pointing
and nutation at ``t = duration`` at the least effort or fuel, within
``|Mi| <= max_torque``.  :func:`design_problem` collects that problem from a
scenario's ``[control]`` and ``[propulsion]`` sections as plain numbers
(:class:`DesignProblem`).  The tolerances must hold at every
:class:`Case`: the nominal body at ``t = duration`` and, in a robust design,
every corner of the dispersion box (:func:`robust_corners`).  A dispersed
burn time is sampled across its whole interval, finer than the nutation
phase at burnout turns (:func:`burn_time_samples`), and each sample is also
checked at its own burnout (:func:`robust_cases`).  The closed-form predictors are in
:mod:`~spinaxis.controllers.design.predictors` (the burn's in
:mod:`spinaxis.burn`) and the NLP in
:mod:`~spinaxis.controllers.design.transcription`.

Pulse mode takes symbolic switching times, which only the constant-mass,
constant-spin closed form of :mod:`spinaxis.analytic` accepts; with a burn
or an axial torque :func:`design_problem` refuses it (``control.mode``),
and segments mode on a fine grid takes its place.

Terminal tolerances are written as ``|e|^2 <= 1`` with these residual pairs
(:func:`terminal_residuals`), each equivalent to the metric definition of
:func:`spinaxis.trajectory.metrics_from_state` at the tolerance:

==========  =============================================================  ==========================================
metric      residual ``e`` (``T`` = design tolerance)                      equivalence
==========  =============================================================  ==========================================
coning      ``(p, q) / T``                                                 ``sqrt(p^2 + q^2) <= T``, exact
drift       ``(v1 - v1(0), v2 - v2(0)) / T``                               exact
pointing    ``(sin psi cos phi, sin phi) / sin T``                         ``sin^2 = 1 - cos^2 psi cos^2 phi``; exact
                                                                           for pointing < pi/2
nutation    ``(D1 p, D2 q) / (tan T (D3 r + lam))``                        exact for ``D3 r + lam > 0``
==========  =============================================================  ==========================================

With a burn the body and the spin rate ``r`` of the nutation residual are
those at the case's time (:attr:`Case.final_body`, :attr:`Case.final_spin`).

Costs: ``effort = sum_k dt_k (M1_k^2 + M2_k^2)`` (N^2 m^2 s, the integral
of ``|M|^2``) and ``fuel = sum_k dt_k (|M1_k| + |M2_k|)`` (N m s)
(:data:`COST_UNITS`).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from spinaxis import analytic
from spinaxis import backend as bk
from spinaxis.controllers.design.settings import AXES, TERMINAL_METRICS, ControlSection
from spinaxis.errors import ModelError, ScenarioError
from spinaxis.model import overlay, time_tolerance, triangle_violation
from spinaxis.propulsion import Burn, Propulsion
from spinaxis.scenario import Scenario, scenario_to_dict, validate_scenario_dict

__all__ = [
    "COST_UNITS",
    "Case",
    "Corner",
    "DesignProblem",
    "design_problem",
    "BURN_TIME_SPACING",
    "MAX_BURN_TIME_SAMPLES",
    "burn_time_samples",
    "burnout_nutation_period",
    "robust_corners",
    "robust_cases",
    "terminal_residuals",
]

#: Unit of the cost of each cost kind.
COST_UNITS = {"effort": "N^2 m^2 s", "fuel": "N m s"}

#: Largest move of the burnout between neighbouring burn-time samples of a
#: robust design, in body nutation periods at burnout (docs/guide/burn.md,
#: "Robust over the burn-time interval").
BURN_TIME_SPACING = 1.0 / 8.0
#: Most burn-time samples of a robust design, the two ends included; past it
#: the samples are spread evenly and further apart than :data:`BURN_TIME_SPACING`.
MAX_BURN_TIME_SAMPLES = 41


@dataclass(frozen=True)
class Case:
    """One body, at one time, at which the tolerances must hold.

    A plain design has one case (the nominal body at ``t = duration``); a
    robust one adds a case per corner of the dispersion box, and a
    burn-time sample adds one at its own burnout (:func:`robust_cases`).

    Parameters
    ----------
    label : str
        ``"nominal"``, a corner (``"D1+ D2- D3+"``, ``"burn-3%"``), followed
        by ``", t = 58.2 s"`` when the time is not ``time.duration``.
    corner : str
        The corner's label alone (the same for every time of a corner).
    body : tuple of 5 float
        ``(D1, D2, D3, lam, mass)`` at ignition (kg m^2, N m s, kg); the
        constant body without a burn.
    time : float
        When the tolerances must hold, s: ``time.duration``, or a burn-time
        corner's burnout.  After ``time.duration`` the control is zero.
    motor : spinaxis.propulsion.Propulsion or None
        The corner's motor (its burn time and burnout inertias dispersed);
        None for a body that does not burn.
    burn_time : float or None
        Relative burn-time change of the corner (0 at the nominal burn);
        None when the burn time is not dispersed.
    final_body : tuple of 5 float
        The body at :attr:`time` (inertias and mass after the propellant
        burnt so far): the body of the terminal metrics.
    final_spin : float
        Spin rate at :attr:`time`, rad/s (the control torques are
        transverse, so it does not depend on them).
    """

    label: str
    corner: str
    body: tuple[float, ...]
    time: float
    motor: Propulsion | None = None
    burn_time: float | None = None
    final_body: tuple[float, ...] = ()
    final_spin: float = 0.0

    def burn(self) -> Burn | None:
        """The corner's burn in the kernels' array form (None without a motor).

        Returns
        -------
        spinaxis.propulsion.Burn or None
        """
        return None if self.motor is None else self.motor.kernel(self.body)


@dataclass(frozen=True)
class Corner:
    """A corner of the dispersion box, before its times are chosen.

    Parameters
    ----------
    label : str
        ``"nominal"``, or the dispersed factors (``"D1+ D2- D3+ burn-"``).
    body : tuple of 5 float
        ``(D1, D2, D3, lam, mass)`` at ignition (kg m^2, N m s, kg).
    motor : spinaxis.propulsion.Propulsion or None
        The corner's motor, or None without a burn.
    burn_time : float or None
        Relative burn-time change, or None when the burn time is not dispersed.
    """

    label: str
    body: tuple[float, ...]
    motor: Propulsion | None = None
    burn_time: float | None = None


@dataclass(frozen=True)
class DesignProblem:
    """Everything the transcriptions need, as plain numbers.

    Parameters
    ----------
    state0 : tuple of 12 float
        Initial state ``p, q, r, psi, phi, theta, v1, v2, v3, x1, x2, x3``
        (rad/s, rad, m/s, m).
    cases : tuple of Case
        Every body and time at which the tolerances must hold; the first is
        the nominal body at ``t = duration``.
    disturbance : tuple of (t_start, t_end, load6)
        The scenario's loads (N m, N), covering ``[0, duration]``; a burn's
        thrust and misalignment torque are not in them (the kernels add
        them).
    duration : float
        Horizon of the control, s; the tolerances hold at ``t = duration``
        (and at the times of the cases).
    axes : tuple of str
        Body axes with a torquer, a subset of ``("x", "y")``.
    max_torque : tuple of float
        Bound of each axis in ``axes``, N m.
    segments : int
        Number of equal control segments (segments mode; pulse mode uses
        it for its initial guess).
    mode : {"segments", "pulses"}
        Piecewise-constant torques on the segments, or on-off pulses.
    pulses : int
        Pulses per axis in pulse mode.
    cost : {"effort", "fuel"}
        Integral of ``|M|^2`` or of ``|M1| + |M2|`` (:data:`COST_UNITS`).
    impulse_budget : float or None
        Bound of ``integral |M1| + |M2| dt``, N m s.
    tolerances : dict
        Requested tolerances ``{metric: value}`` (units of
        :data:`spinaxis.quantities.METRIC_UNITS`).
    margin : float
        The constraints use ``(1 - margin)`` times each tolerance.
    solver : {"ipopt", "qp"}
        IPOPT, or the convex QP path.
    settings : ControlSection, optional
        The validated ``[control]`` section the problem came from (not
        compared).
    """

    state0: tuple[float, ...]
    cases: tuple[Case, ...]
    disturbance: tuple[tuple[float, float, tuple[float, ...]], ...]
    duration: float
    axes: tuple[str, ...]
    max_torque: tuple[float, ...]
    segments: int
    mode: str
    pulses: int
    cost: str
    impulse_budget: float | None
    tolerances: Mapping[str, float]
    margin: float
    solver: str
    settings: ControlSection | None = field(default=None, compare=False, repr=False)

    @property
    def bodies(self) -> tuple[tuple[float, ...], ...]:
        """``(D1, D2, D3, lam, mass)`` of every case, at ignition (kg m^2, N m s, kg)."""
        return tuple(case.body for case in self.cases)

    @property
    def labels(self) -> tuple[str, ...]:
        """The label of every case (``"nominal"`` first)."""
        return tuple(case.label for case in self.cases)

    @property
    def r0(self) -> float:
        """Initial spin rate, rad/s (held by the constant-mass closed form)."""
        return float(self.state0[2])

    @property
    def design_tolerances(self) -> dict[str, float]:
        """Tolerances used in the constraints: ``(1 - margin)`` times the requested ones."""
        return {k: v * (1.0 - self.margin) for k, v in self.tolerances.items()}

    @property
    def axis_index(self) -> tuple[int, ...]:
        """Kernel torque index (0 for M1, 1 for M2) of each entry of :attr:`axes`."""
        return tuple(AXES.index(a) for a in self.axes)

    @property
    def edges(self) -> np.ndarray:
        """Control segment edges ``linspace(0, duration, segments + 1)``, s."""
        return np.linspace(0.0, self.duration, self.segments + 1)

    @property
    def robust(self) -> bool:
        """True when more than the nominal case must meet the tolerances."""
        return len(self.cases) > 1

    @property
    def motor(self) -> Propulsion | None:
        """The nominal motor (None when the body does not burn)."""
        return self.cases[0].motor

    @property
    def axial_torque(self) -> bool:
        """True when a disturbance segment has an axial torque ``M3 != 0`` (the spin changes)."""
        return any(load[2] != 0.0 for _, _, load in self.disturbance)

    def changing(self, index: int) -> bool:
        """Whether the coefficients of case ``index`` change in time (a burn or an axial torque).

        Parameters
        ----------
        index : int
            Index into :attr:`cases`.

        Returns
        -------
        bool
            True: the burn predictor :mod:`spinaxis.burn` is needed; False:
            the constant-coefficient closed form of :mod:`spinaxis.analytic`.
        """
        return self.cases[index].motor is not None or self.axial_torque

    def schedule(self, index: int, profile=()) -> list:
        """Kernel schedule of case ``index``: disturbance plus control, to the case's time.

        Parameters
        ----------
        index : int
            Index into :attr:`cases`.
        profile : array_like, shape (n, 4), optional
            Control rows ``t_start, t_end, M1, M2`` (s, s, N m, N m); none
            by default.

        Returns
        -------
        list of (t_start, t_end, load6)
            :func:`spinaxis.model.overlay`, ending at the case's time: cut
            there when it is earlier than ``duration``, extended with the
            last disturbance load and no control when it is later.
        """
        time = self.cases[index].time
        return overlay(self.disturbance, np.reshape(profile, (-1, 4)), end=None if time == self.duration else time)

    def residuals(self, final, index: int, tolerances=None) -> dict[str, tuple[Any, Any]]:
        """:func:`terminal_residuals` of case ``index`` (its body and spin at its time).

        Parameters
        ----------
        final : sequence of 12
            Terminal state of the case (numbers or CasADi expressions).
        index : int
            Index into :attr:`cases`.
        tolerances : mapping, optional
            Default: :attr:`design_tolerances`.

        Returns
        -------
        dict
            ``{metric: (e1, e2)}``.
        """
        case = self.cases[index]
        tolerances = self.design_tolerances if tolerances is None else tolerances
        return terminal_residuals(final, self.state0, case.final_body, tolerances, spin=case.final_spin)


def robust_corners(body5, rotor_momentum, robust, motor: Propulsion | None = None, burn_times=None) -> list[Corner]:
    """The nominal body and the corners of the robust dispersion box.

    Parameters
    ----------
    body5 : sequence of 5 float
        Nominal ``(D1, D2, D3, lam, mass)`` (at ignition with a burn).
    rotor_momentum : float
        Nominal ``lambda3`` (N m s); ``lam - lambda3`` is the charge
        coupling, which is not dispersed.
    robust : RobustSection or None
        Relative 1-sigma dispersions and the sigma level.
    motor : spinaxis.propulsion.Propulsion, optional
        The nominal motor; its burnout inertias follow the inertia
        dispersion and its burn time the burn-time dispersion.

    burn_times : sequence of float, optional
        The relative burn-time errors sampled across ``+-level sigma_burn``
        (:func:`burn_time_samples`); default its two ends.

    Returns
    -------
    list of Corner
        Nominal first, then every combination of ``D_i (1 +- level
        sigma_inertia)`` (each axis independently), ``lambda3 (1 +- level
        sigma_rotor)`` and each burn-time error of ``burn_times`` (the
        combination that is the nominal body is not repeated).

    Raises
    ------
    ScenarioError
        ``control.robust.rotor_momentum`` when lambda3 is 0 (a relative
        dispersion of zero is zero), ``control.robust.burn_time`` without a
        motor, ``control.robust.inertia`` when a corner breaks the triangle
        inequality.
    """
    nominal = tuple(float(v) for v in body5)
    dispersed = robust is not None and robust.burn_time > 0.0
    corners = [Corner("nominal", nominal, motor, 0.0 if dispersed else None)]
    factors = [] if robust is None else _factors(robust, rotor_momentum, motor, burn_times)
    if not factors:
        return corners
    coupling = nominal[3] - rotor_momentum
    for combo in itertools.product(*factors):
        if all(value == 0.0 and name.startswith("burn") for name, value in combo):
            continue  # the nominal body, already first
        d = list(nominal[:3])
        lam3, stretch = rotor_momentum, 0.0
        for name, value in combo:
            if name.startswith("lam3"):
                lam3 = rotor_momentum * value
            elif name.startswith("burn"):
                stretch = value
            else:
                d[int(name[1]) - 1] *= value
        label = " ".join(n for n, _ in combo)
        reason = triangle_violation(d)
        if reason is not None:
            raise ScenarioError("control.robust.inertia", f"the corner {label}: {reason}")
        corner_motor = None if motor is None else _corner_motor(motor, [v / n for v, n in zip(d, nominal)], stretch)
        body = (d[0], d[1], d[2], lam3 + coupling, nominal[4])
        corners.append(Corner(label, body, corner_motor, stretch if dispersed else None))
    return corners


def _factors(robust, rotor_momentum, motor, burn_times=None) -> list[list[tuple[str, float]]]:
    """The dispersed factors of the box: ``(name, value)`` at -level and +level sigma (the burn
    time at each of ``burn_times``)."""
    level = robust.level
    factors: list[list[tuple[str, float]]] = []
    if robust.inertia > 0.0:
        for name in ("D1", "D2", "D3"):
            factors.append([(f"{name}-", 1.0 - level * robust.inertia), (f"{name}+", 1.0 + level * robust.inertia)])
    if robust.rotor_momentum > 0.0:
        if rotor_momentum == 0.0:
            raise ScenarioError(
                "control.robust.rotor_momentum",
                "is relative to body.rotor_momentum, which is 0; give a non-zero nominal lambda3 "
                "or set the dispersion to 0",
            )
        factors.append([("lam3-", 1.0 - level * robust.rotor_momentum), ("lam3+", 1.0 + level * robust.rotor_momentum)])
    if robust.burn_time > 0.0:
        if motor is None:
            raise ScenarioError(
                "control.robust.burn_time",
                "disperses the motor's burn time, but the scenario has no [propulsion] section (no burn)",
            )
        ends = (-level * robust.burn_time, level * robust.burn_time)
        factors.append([(_burn_label(float(e)), float(e)) for e in (ends if burn_times is None else burn_times)])
    return factors


def _burn_label(e: float) -> str:
    """The label of a relative burn-time error, in percent (``"burn-1.5%"``)."""
    return f"burn{100.0 * e:+.4g}%"


def burnout_nutation_period(body5, motor: Propulsion, state0, disturbance, duration: float) -> float:
    """Body nutation period of the nominal body at its burnout, s.

    Parameters
    ----------
    body5 : sequence of 5 float
        ``(D1, D2, D3, lam, mass)`` at ignition (kg m^2, N m s, kg).
    motor : spinaxis.propulsion.Propulsion
        The nominal motor.
    state0 : sequence of 12 float
        Initial state (rad/s, rad, m/s, m).
    disturbance : sequence of (t_start, t_end, load6)
        The scenario's loads (N m, N).
    duration : float
        Horizon of the control, s.

    Returns
    -------
    float
        ``2 pi / |Omega|`` with ``Omega`` of
        :func:`spinaxis.analytic.nutation_frequency` (docs/theory/seed-model.md,
        eq. (eq-nutation-frequency)) for the body at burnout (burnout
        inertias and mass) and the spin rate there (the burn's closed form,
        no control: the transverse torques do not change the spin).

    Raises
    ------
    ModelError
        The spin at burnout is unstable or not nutating (``Omega`` not real
        and non-zero): the burn-time samples cannot be spaced by it.
    """
    corner = Corner("nominal", tuple(float(v) for v in body5), motor, 0.0)
    body, spin = _state_at(state0, corner, disturbance, duration, float(motor.burnout))
    omega = complex(analytic.nutation_frequency(body, spin))
    if not (abs(omega.imag) <= 1e-12 * abs(omega) and abs(omega.real) > 0.0):
        raise ModelError(
            f"control.robust.burn_time: the body at burnout does not nutate (Omega = {omega!r} rad/s), "
            "so the burn-time samples have no period to follow"
        )
    return 2.0 * math.pi / abs(omega.real)


def burn_time_samples(
    robust, period: float, burnout: float, spacing: float = BURN_TIME_SPACING, cap: int = MAX_BURN_TIME_SAMPLES
) -> np.ndarray:
    r"""Relative burn-time errors at which a robust design holds the tolerances.

    The errors are spread evenly across ``[-level sigma, +level sigma]``, the
    two ends included, with a step that moves the burnout by at most
    ``spacing`` body nutation periods at burnout: ``n`` intervals with
    ``n = ceil(2 level sigma burnout / (spacing period))``, and ``n + 1 <=
    cap`` samples (beyond the cap the step is wider than ``spacing``).

    Why this bounds the interval (docs/guide/burn.md, "Robust over the
    burn-time interval"): after burnout the transverse rates and the
    velocity increment of a burn-time error ``e`` are, to first order, a
    slowly varying part plus a part turning with the nutation phase
    ``Omega burnout e``, so a metric is the modulus of ``a(e) + b(e) exp(i
    Omega burnout e)`` with ``a``, ``b`` slow.  With ``a`` and ``b``
    constant and the phase advancing by at most ``pi / 4`` (``spacing =
    1/8``) between samples whose moduli are at most ``T``, the modulus
    between them is at most ``1.02 T`` (the arc between two points of the
    disc of radius ``T`` bulges out of it by the sagitta of a ``pi / 4``
    arc at most).  The change of ``a`` and ``b`` over one step is what is
    left; the suite holds the worst case of a dense truth-model check within
    20 % of the samples' worst.

    Parameters
    ----------
    robust : RobustSection
        Its ``burn_time`` (relative 1-sigma, > 0) and ``level``.
    period : float
        Body nutation period at burnout, s (:func:`burnout_nutation_period`).
    burnout : float
        Nominal burnout, s.
    spacing : float, default :data:`BURN_TIME_SPACING`
        Largest burnout move between samples, in nutation periods.
    cap : int, default :data:`MAX_BURN_TIME_SAMPLES`
        Most samples (>= 2).

    Returns
    -------
    ndarray, shape (n + 1,)
        Relative burn-time errors, increasing, symmetric about 0.

    Examples
    --------
    >>> from spinaxis.controllers.design.settings import RobustSection
    >>> burn_time_samples(RobustSection(burn_time=0.01), period=1.3, burnout=60.0).size
    24
    """
    half = float(robust.level) * float(robust.burn_time)
    step = spacing * float(period) / float(burnout)
    intervals = max(1, math.ceil(2.0 * half / step - 1e-9))
    return np.linspace(-half, half, min(intervals + 1, int(cap)))


def _corner_motor(motor: Propulsion, inertia_factors, stretch: float) -> Propulsion:
    """The motor of a corner: burnout inertias scaled like the ignition ones, burn time stretched."""
    burnout = tuple(d * f for d, f in zip(motor.inertia_burnout, inertia_factors))
    try:
        scaled = dataclasses.replace(motor, inertia_burnout=burnout)
    except ScenarioError as exc:
        raise ScenarioError("control.robust.inertia", f"at burnout: {exc.reason}") from None
    return scaled.with_burn_time(stretch) if stretch else scaled


def robust_cases(corners, state0, disturbance, duration: float) -> list[Case]:
    """The cases of the corners: at ``duration`` and, with a dispersed burn time, at each burnout.

    A corner whose burn time is dispersed must meet the tolerances at its
    own burnout and afterwards: it is checked at its burnout and at the end
    of its horizon, ``max(duration, burnout)`` (a burn that ends after
    ``duration`` is followed there with zero control).  Once the burn is out
    and the control is off, the transverse rates only nutate and the
    velocity is constant, so the tolerances then hold for good.

    Parameters
    ----------
    corners : sequence of Corner
        From :func:`robust_corners`, nominal first.
    state0 : sequence of 12 float
        Initial state (rad/s, rad, m/s, m).
    disturbance : sequence of (t_start, t_end, load6)
        The scenario's loads (N m, N).
    duration : float
        Horizon of the control, s.

    Returns
    -------
    list of Case
        Per corner: the end of its horizon first, then its burnout when
        that is earlier.  Labels carry ``", t = <time> s"`` when the time is
        not ``duration``, so the first case stays ``"nominal"``.
    """
    tol = time_tolerance(duration)
    cases = []
    for corner in corners:
        times = [duration]
        if corner.burn_time is not None:
            burnout = corner.motor.burnout
            times = [max(duration, burnout)] + ([burnout] if burnout < duration - tol else [])
        for t in times:
            label = corner.label if t == duration else f"{corner.label}, t = {t:.6g} s"
            final_body, spin = _state_at(state0, corner, disturbance, duration, t)
            cases.append(Case(label, corner.label, corner.body, t, corner.motor, corner.burn_time, final_body, spin))
    return cases


def _state_at(state0, corner: Corner, disturbance, duration: float, t: float) -> tuple[tuple[float, ...], float]:
    """The body and the spin rate of a corner at time ``t`` (no control: the spin does not depend on it)."""
    if corner.motor is None and not any(load[2] != 0.0 for _, _, load in disturbance):
        return corner.body, float(state0[2])
    burn = None if corner.motor is None else corner.motor.kernel(corner.body)
    schedule = overlay(disturbance, [], end=None if t == duration else t)
    final = analytic.final_state(state0, corner.body, schedule, burn=burn, positions=False)
    if burn is None:
        return corner.body, float(final[2])
    now = burn.at(t)
    body = (*(float(d) for d in now.inertia), corner.body[3], float(now.mass))
    return body, float(final[2])


def design_problem(scenario: Scenario, **overrides: Any) -> DesignProblem:
    """Collect the design problem of a scenario.

    Parameters
    ----------
    scenario : spinaxis.scenario.Scenario
        Validated scenario; its ``[control]`` section (or the defaults)
        defines the problem, its ``[propulsion]`` the burn the design
        predicts (:mod:`spinaxis.burn`).
    **overrides
        Keys of ``[control]`` that replace the scenario's values
        (``segments=10``, ``axes=["x"]``, ``terminal={"coning": 1e-5}``,
        ``robust={"inertia": 0.03}``...); validated like the file, so a bad
        value raises a :class:`~spinaxis.errors.ScenarioError` naming
        ``control.<key>``.

    Returns
    -------
    DesignProblem

    Raises
    ------
    ScenarioError
        A bad ``[control]`` value (the field is named); ``control.mode =
        "pulses"`` with a burn or an axial torque (module notes).
    ModelError
        A nutation tolerance with ``D3 r + lam <= 0``.
    """
    if not isinstance(scenario, Scenario):
        raise ModelError(f"scenario must be a spinaxis Scenario, got {type(scenario).__name__}")
    settings = _control_settings(scenario, overrides)
    disturbance = _disturbance(scenario)
    _check_mode(settings, scenario.propulsion, disturbance)
    state0 = tuple(float(v) for v in scenario.initial.as_tuple())
    burn_times = None
    if settings.robust is not None and settings.robust.burn_time > 0.0 and scenario.propulsion is not None:
        period = burnout_nutation_period(
            scenario.body.as_tuple(), scenario.propulsion, state0, disturbance, float(scenario.duration)
        )
        burn_times = burn_time_samples(settings.robust, period, scenario.propulsion.burnout)
    corners = robust_corners(
        scenario.body.as_tuple(), scenario.body.rotor_momentum, settings.robust, scenario.propulsion, burn_times
    )
    cases = robust_cases(corners, state0, disturbance, float(scenario.duration))
    tolerances = settings.terminal.tolerances()
    if "nutation" in tolerances:
        _check_nutation_momentum(cases)
    return DesignProblem(
        state0=state0,
        cases=tuple(cases),
        disturbance=disturbance,
        duration=float(scenario.duration),
        axes=tuple(settings.axes),
        max_torque=tuple(float(v) for v in settings.max_torque),
        segments=int(settings.segments),
        mode=settings.mode,
        pulses=int(settings.pulses),
        cost=settings.cost,
        impulse_budget=settings.impulse_budget,
        tolerances=dict(tolerances),
        margin=float(settings.margin),
        solver=settings.solver,
        settings=settings,
    )


def _control_settings(scenario: Scenario, overrides: dict[str, Any]) -> ControlSection:
    """The ``[control]`` section with ``overrides`` applied, validated through the whole
    scenario so that errors name ``control.<key>``."""
    settings = scenario.settings(ControlSection)
    if not overrides:
        return settings
    data = settings.model_dump()
    data.update(overrides)
    if "axes" in overrides and "max_torque" not in overrides:
        axes = overrides["axes"]
        if isinstance(axes, (list, tuple)):
            data["max_torque"] = [settings.torque_bound(a) if a in settings.axes else 50.0 for a in axes]
    full = scenario_to_dict(scenario)
    full["control"] = data
    return validate_scenario_dict(full).settings(ControlSection)


def _disturbance(scenario: Scenario) -> tuple[tuple[float, float, tuple[float, ...]], ...]:
    """The scenario's kernel schedule as plain floats (a burn's thrust is added by the kernels)."""
    return tuple((float(a), float(b), tuple(float(v) for v in load)) for a, b, load in scenario.schedule().kernel())


def _check_mode(settings: ControlSection, motor, disturbance) -> None:
    """Pulse mode needs constant coefficients: refuse it with a burn or an axial torque."""
    if settings.mode != "pulses":
        return
    if motor is None and not any(load[2] != 0.0 for _, _, load in disturbance):
        return
    cause = "a burn ([propulsion])" if motor is not None else "an axial torque M3 != 0 in [loads]"
    raise ScenarioError(
        "control.mode",
        f"'pulses' is not available with {cause}: the pulse predictor needs the closed form with symbolic "
        "switching times, which holds for constant mass and spin only, while the burn predictor takes "
        "numeric segment times; use mode = 'segments' (a fine grid, e.g. segments = 240, resolves short pulses)",
    )


def _check_nutation_momentum(cases) -> None:
    """A nutation tolerance needs ``D3 r + lam > 0`` at every case (its residual divides by it)."""
    for case in cases:
        momentum = case.final_body[2] * case.final_spin + case.final_body[3]
        if not momentum > 0.0:
            raise ModelError(
                f"control.terminal.nutation: needs D3 r + lam > 0 (the spin axis angular momentum), "
                f"got {momentum!r} N m s for the {case.label} body"
            )


def terminal_residuals(final, state0, body5, tolerances, *, spin=None) -> dict[str, tuple[Any, Any]]:
    """Scaled residual pairs ``e`` with ``|e|^2 <= 1`` iff each metric meets its tolerance.

    Parameters
    ----------
    final : sequence of 12
        Terminal state (numbers, arrays or CasADi expressions).
    state0 : sequence of 12 float
        Initial state (its velocity is the drift reference).
    body5 : sequence of 5 float
        ``(D1, D2, D3, lam, mass)`` at the terminal time.
    tolerances : mapping
        ``{metric: tolerance}`` for any of coning (rad/s), drift (m/s),
        pointing (rad), nutation (rad).
    spin : float, optional
        Terminal spin rate, rad/s (a number: it does not depend on the
        transverse torques); default the initial one, ``state0[2]``.

    Returns
    -------
    dict
        ``{metric: (e1, e2)}``; see the module notes for the definitions and
        why ``e1^2 + e2^2 <= 1`` is equivalent to the metric of
        :func:`spinaxis.trajectory.metrics_from_state` at the tolerance.
    """
    p, q, psi, phi = final[0], final[1], final[3], final[4]
    out: dict[str, tuple[Any, Any]] = {}
    for name in TERMINAL_METRICS:
        if name not in tolerances:
            continue
        tol = float(tolerances[name])
        if name == "coning":
            out[name] = (p / tol, q / tol)
        elif name == "drift":
            out[name] = ((final[6] - state0[6]) / tol, (final[7] - state0[7]) / tol)
        elif name == "pointing":
            s = math.sin(tol)
            out[name] = (bk.sin(psi) * bk.cos(phi) / s, bk.sin(phi) / s)
        elif name == "nutation":
            r_end = float(state0[2]) if spin is None else float(spin)
            scale = math.tan(tol) * (body5[2] * r_end + body5[3])
            out[name] = (body5[0] * p / scale, body5[1] * q / scale)
    return out
