r"""The estimation problem: what a filter takes from a scenario, and its state vector.

:class:`EstimationProblem` reads a scenario once -- body, spin rate, load
schedule, prior mean and covariance, sensor noise -- and is all that the
process models (:mod:`spinaxis.estimators.process`), the measurement model
(:mod:`spinaxis.estimators.measurement`) and both filters need.

Estimated state
---------------
The state is a subset of, in this order (:data:`STATE_ORDER`)::

    p, q, psi, phi, u_re, u_im, M1, M2, lam, nozzle, bias_p, bias_q

* ``p, q`` (rad/s) and ``psi, phi`` (rad): transverse rates and 3-1-2 angles,
  always estimated;
* ``u_re, u_im`` (m/s): the transverse velocity ``u = e^{-i theta} (v1 + i
  v2)`` in the frame turning with ``theta = theta0 + r0 t``
  (docs/theory/linear.md, eq. (eq-linear-model)), kf only, optional;
* ``M1, M2`` (N m): the unknown transverse disturbance torques, random
  constants (or random walks) offset from the scenario's ``[loads].torque``,
  which is their prior mean;
* ``lam`` (N m s): the effective axial gyrostatic momentum, ukf only, when
  its prior sigma is > 0;
* ``nozzle`` (m): the nozzle distance at ignition of a burn (the ``le0`` of
  docs/theory/burn.md, "Symbols"; the burnout value shifted with it), which
  sets the jet damping; ukf only, when its prior sigma is > 0;
* ``bias_p, bias_q`` (rad/s): constant gyro biases, when their prior sigma
  is > 0.

The spin is known, not estimated: without a burn the linearisation holds
``r = r0`` (the scenario's initial ``r``, and ``theta = theta0 + r0 t``); in
a burn the spin follows the burn's spin solution
(:class:`~spinaxis.estimators.spin.SpinHistory`).  A burn
(``[propulsion]``) is part of the process model: its mass, inertia, jet
damping, thrust force and known misalignment torque; the torque states
estimate what the model does not know.

Examples
--------
>>> import spinaxis
>>> problem = EstimationProblem.from_scenario(spinaxis.default_scenario(), kind="ukf", lam_sigma=50.0)
>>> problem.names, problem.kind
(('p', 'q', 'psi', 'phi', 'M1', 'M2', 'lam'), 'ukf')
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from pydantic import ValidationError

from spinaxis import validity
from spinaxis.errors import ModelError, ScenarioError
from spinaxis.estimators.settings import FILTERS, EstimatorSection, SensorsSection
from spinaxis.model import time_tolerance
from spinaxis.propulsion import Burn
from spinaxis.quantities import STATE_UNITS

from .sensors import SensorModel
from .spin import SpinHistory

__all__ = [
    "STATE_ORDER",
    "UNITS",
    "state_names",
    "EstimationProblem",
]

#: Every state an estimator can carry, in state-vector order.
STATE_ORDER = ("p", "q", "psi", "phi", "u_re", "u_im", "M1", "M2", "lam", "nozzle", "bias_p", "bias_q")

#: SI unit of every estimated state: the kinematic states and the gyro
#: biases in the units of the core state (:data:`spinaxis.quantities.STATE_UNITS`;
#: ``u`` is a turned ``v1 + i v2``), the torques in N m, ``lam`` in N m s and
#: the nozzle distance in m.
UNITS = {
    "p": STATE_UNITS["p"],
    "q": STATE_UNITS["q"],
    "psi": STATE_UNITS["psi"],
    "phi": STATE_UNITS["phi"],
    "u_re": STATE_UNITS["v1"],
    "u_im": STATE_UNITS["v2"],
    "M1": "N m",
    "M2": "N m",
    "lam": "N m s",
    "nozzle": "m",
    "bias_p": STATE_UNITS["p"],
    "bias_q": STATE_UNITS["q"],
}


def state_names(
    *, velocity: bool = False, torque: bool = True, lam: bool = False, nozzle: bool = False, bias: bool = False
) -> tuple[str, ...]:
    """Names of an estimator's state vector, in :data:`STATE_ORDER`.

    Parameters
    ----------
    velocity : bool, default False
        Include ``u_re, u_im`` (transverse velocity in the turning frame).
    torque : bool, default True
        Include ``M1, M2``.
    lam : bool, default False
        Include ``lam``.
    nozzle : bool, default False
        Include ``nozzle``.
    bias : bool, default False
        Include ``bias_p, bias_q``.

    Returns
    -------
    tuple of str

    Examples
    --------
    >>> state_names()
    ('p', 'q', 'psi', 'phi', 'M1', 'M2')
    """
    keep = {"p", "q", "psi", "phi"}
    if velocity:
        keep |= {"u_re", "u_im"}
    if torque:
        keep |= {"M1", "M2"}
    if lam:
        keep.add("lam")
    if nozzle:
        keep.add("nozzle")
    if bias:
        keep |= {"bias_p", "bias_q"}
    return tuple(name for name in STATE_ORDER if name in keep)


def _settings(scenario: Any, kind: str | None, options: dict[str, Any]) -> EstimatorSection:
    """The scenario's ``[estimator]`` with ``kind`` and the overrides applied."""
    est = scenario.settings(EstimatorSection)
    if "filter" in options:
        raise ScenarioError("estimator.filter", f"choose the filter with kind= ({' or '.join(map(repr, FILTERS))})")
    if kind is not None:
        options = {**options, "filter": kind}
    if not options:
        return est
    try:
        return EstimatorSection.model_validate({**est.model_dump(), **options})
    except ValidationError as exc:
        error = exc.errors(include_url=False)[0]
        where = ".".join(str(part) for part in error["loc"]) or "<options>"
        raise ScenarioError(f"estimator.{where}", str(error["msg"]).lower()) from None


def _segments(scenario: Any) -> tuple[tuple[float, float, tuple[float, ...]], ...]:
    """The scenario's kernel load schedule as floats, checked for ``M3 = 0``."""
    segments = tuple((float(a), float(b), tuple(float(v) for v in load)) for a, b, load in scenario.schedule().kernel())
    for k, (_a, _b, load) in enumerate(segments):
        if load[2] != 0.0:
            raise ModelError(
                f"loads: segment {k} has M3 = {load[2]} N m; the estimators "
                "hold the spin as known (r0, or the burn's spin) and need M3 = 0"
            )
    return segments


def _check_nozzle(scenario: Any, est: EstimatorSection) -> None:
    """Refuse a nozzle-distance state the filter or the scenario cannot carry."""
    if est.nozzle_sigma == 0.0:
        return
    if est.filter == "kf":
        raise ScenarioError(
            "estimator.nozzle_sigma",
            "the kf cannot estimate the nozzle distance (the jet damping is a parameter of its "
            "linear model); use filter = 'ukf' or set nozzle_sigma = 0",
        )
    if scenario.propulsion is None:
        raise ScenarioError("estimator.nozzle_sigma", "needs a [propulsion] section (a burning body); set it to 0")


def _check_sensors(sensors: SensorsSection, est: EstimatorSection) -> None:
    """Refuse a configured sensor the filter would not fuse.

    Every sensor with a rate > 0 is fused: the gyro's ``p, q`` and the
    attitude sensor always (``gyro_r`` is not read, see
    :data:`~spinaxis.estimators.measurement.FUSED_COLUMNS`), the velocity
    sensor only by a kf with the velocity state.
    """
    if sensors.velocity_rate == 0.0 or (est.filter == "kf" and est.velocity):
        return
    rate = f"{sensors.velocity_rate:g} Hz"
    if est.filter == "ukf":
        raise ScenarioError(
            "sensors.velocity_rate, estimator.filter",
            f"the velocity sensor samples at {rate} but the ukf has no velocity state to fuse it; "
            "use filter = 'kf' with velocity = true, or set velocity_rate = 0",
        )
    raise ScenarioError(
        "sensors.velocity_rate, estimator.velocity",
        f"the velocity sensor samples at {rate} but the filter has no velocity state to fuse it; "
        "set estimator.velocity = true, or velocity_rate = 0",
    )


def _prior(scenario: Any, est: EstimatorSection, first_load: tuple[float, ...]) -> tuple[dict, dict]:
    """Prior mean and 1 sigma of every state of :data:`STATE_ORDER`.

    The mean is the scenario's initial state (``u`` turned by ``-theta0``),
    the torques of the first segment, the body's ``lam``, the nozzle
    distance at ignition and zero bias; the sigmas are ``[estimator]``'s.
    """
    rates, angles, velocity = scenario.initial.rates, scenario.initial.angles, scenario.initial.velocity
    u0 = np.exp(-1j * float(angles[2])) * complex(velocity[0], velocity[1])
    means = {
        "p": rates[0],
        "q": rates[1],
        "psi": angles[0],
        "phi": angles[1],
        "u_re": u0.real,
        "u_im": u0.imag,
        "M1": first_load[0],
        "M2": first_load[1],
        "lam": scenario.body.lam,
        "nozzle": scenario.propulsion.nozzle_distance[0] if scenario.propulsion is not None else 0.0,
        "bias_p": 0.0,
        "bias_q": 0.0,
    }
    sigmas = {
        "p": est.rate_sigma,
        "q": est.rate_sigma,
        "psi": est.angle_sigma,
        "phi": est.angle_sigma,
        "u_re": est.velocity_sigma,
        "u_im": est.velocity_sigma,
        "M1": est.torque_sigma,
        "M2": est.torque_sigma,
        "lam": est.lam_sigma,
        "nozzle": est.nozzle_sigma,
        "bias_p": est.bias_sigma,
        "bias_q": est.bias_sigma,
    }
    return means, sigmas


@dataclass(frozen=True, kw_only=True)
class EstimationProblem:
    """Everything a filter needs from a scenario, validated once.

    Build it with :meth:`from_scenario`.

    Attributes
    ----------
    body5 : tuple of 5 float
        ``D1, D2, D3`` (kg m^2), prior ``lam`` (N m s), ``mass`` (kg).
    r0 : float
        Spin rate at t = 0, rad/s (scenario ``initial.rates[2]``): the spin
        of the linearisation without a burn.
    theta0 : float
        Spin angle at t = 0, rad (``initial.angles[2]``); the turning frame
        of ``u`` is at ``spin.angle(t)`` (``theta0 + r0 t`` without a burn).
    segments : tuple of (t_start, t_end, load6)
        The scenario's load schedule (s, N m, N); ``M3`` must be 0.  The
        forces are known inputs, the torques the prior mean of ``M1, M2``.
    kind : {"kf", "ukf"}
        Filter kind the problem was built for (``estimator.filter``).
    names : tuple of str
        State names (:func:`state_names`).
    x0 : ndarray, shape (n,)
        Prior mean at t = 0 in ``names`` order (scenario initial state,
        torques of the first segment, ``lam``, zero bias).
    P0 : ndarray, shape (n, n)
        Prior covariance at t = 0 (diagonal, from ``[estimator]``).
    sensors : SensorsSection
        The ``[sensors]`` section (noise sigmas give ``R``).
    estimator : EstimatorSection
        The ``[estimator]`` section, with the caller's overrides applied.
    burn : spinaxis.propulsion.Burn or None
        The scenario's burn (``scenario.burn()``), None for a constant-mass
        body.  Its thrust force and misalignment torque are known inputs.
    spin : SpinHistory
        The known spin rate and angle (:mod:`spinaxis.estimators.spin`).
    """

    body5: tuple[float, float, float, float, float]
    r0: float
    theta0: float
    segments: tuple[tuple[float, float, tuple[float, ...]], ...]
    kind: str
    names: tuple[str, ...]
    x0: np.ndarray = field(repr=False)
    P0: np.ndarray = field(repr=False)
    sensors: SensorsSection = field(repr=False)
    estimator: EstimatorSection = field(repr=False)
    burn: Burn | None = field(default=None, repr=False)
    spin: SpinHistory | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if self.spin is None:
            spin = SpinHistory.build(self.r0, self.theta0, self.body5, self.segments, self.burn)
            object.__setattr__(self, "spin", spin)
        cuts = {seg[1] for seg in self.segments[:-1]} | {part.b for part in self.spin.intervals[:-1]}
        object.__setattr__(self, "_cuts", tuple(sorted(cuts)))

    @classmethod
    def from_scenario(cls, scenario: Any, kind: str | None = None, **options: Any) -> EstimationProblem:
        """Build the problem from a scenario's sections.

        Parameters
        ----------
        scenario : spinaxis.scenario.Scenario
            Body, loads (prior torque mean, known forces), initial state
            (prior mean), ``[sensors]`` and ``[estimator]``.
        kind : {"kf", "ukf"}, optional
            The filter; overrides ``estimator.filter``.
        **options
            Overrides of other ``[estimator]`` keys (``torque_sigma=5.0``,
            ``velocity=True``, ...), validated like the file.

        Returns
        -------
        EstimationProblem

        Raises
        ------
        spinaxis.errors.ScenarioError
            If an override is invalid (field ``estimator.<key>``), the
            velocity state is requested for the ukf, the nozzle distance for
            the kf or without ``[propulsion]``, ``filter`` is passed as an
            option (the filter is chosen by ``kind``), or a configured
            sensor would not be fused (``sensors.velocity_rate > 0`` without
            the velocity state: fields ``sensors.velocity_rate,
            estimator.velocity`` or ``estimator.filter``), or the prior's
            initial tilt is beyond the small-angle limit
            (:func:`spinaxis.validity.check_initial`: fields ``initial.psi,
            initial.phi``).
        spinaxis.errors.ModelError
            If a load segment has ``M3 != 0`` (the linearisation holds
            ``r = r0``).
        """
        est = _settings(scenario, kind, options)
        if est.filter == "ukf" and est.velocity:
            raise ScenarioError(
                "estimator.velocity", "the transverse velocity state is available with filter = 'kf' only"
            )
        _check_nozzle(scenario, est)
        validity.check_initial(scenario.initial.as_tuple())
        sensors = scenario.settings(SensorsSection)
        _check_sensors(sensors, est)
        segments = _segments(scenario)
        names = state_names(
            velocity=est.velocity and est.filter == "kf",
            torque=est.torque_sigma > 0.0,
            lam=est.filter == "ukf" and est.lam_sigma > 0.0,
            nozzle=est.nozzle_sigma > 0.0,
            bias=est.bias_sigma > 0.0,
        )
        means, sigmas = _prior(scenario, est, segments[0][2])
        return cls(
            body5=tuple(float(v) for v in scenario.body.as_tuple()),
            r0=float(scenario.initial.rates[2]),
            theta0=float(scenario.initial.angles[2]),
            segments=segments,
            kind=est.filter,
            names=names,
            x0=np.array([float(means[n]) for n in names]),
            P0=np.diag([float(sigmas[n]) ** 2 for n in names]),
            sensors=sensors,
            estimator=est,
            burn=scenario.burn(),
        )

    @property
    def n(self) -> int:
        """Number of states."""
        return len(self.names)

    def index(self, name: str) -> int:
        """Position of a state in the state vector.

        Parameters
        ----------
        name : str
            A state of :attr:`names`.

        Returns
        -------
        int

        Raises
        ------
        KeyError
            If the state is not estimated.
        """
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"state {name!r} is not estimated (states: {', '.join(self.names)})") from None

    @property
    def t_end(self) -> float:
        """End of the load schedule, s."""
        return self.segments[-1][1]

    @property
    def t_limit(self) -> float:
        """Latest time a filter can reach, s: :attr:`t_end` plus the core's
        time tolerance (:func:`spinaxis.model.time_tolerance` of ``t_end``)."""
        return self.t_end + time_tolerance(self.t_end)

    def segment_of(self, t: float) -> int:
        """Index of the segment holding time ``t`` (a boundary belongs to the
        earlier segment: a step ending there lies in it).

        Parameters
        ----------
        t : float
            Time, s, in ``[0, t_end]``.

        Returns
        -------
        int
        """
        ends = [seg[1] for seg in self.segments]
        k = bisect.bisect_left(ends, t)
        return min(k, len(self.segments) - 1)

    def pieces(self, t0: float, t1: float) -> list[tuple[float, int]]:
        """Split the step ``(t0, t1]`` at segment boundaries (:meth:`spans`, as lengths).

        Parameters
        ----------
        t0, t1 : float
            Step start and end, s, ``0 <= t0 < t1 <= t_end``.

        Returns
        -------
        list of (dt, segment)
            Consecutive pieces with their length (s) and segment index.

        Raises
        ------
        spinaxis.errors.ModelError
            If ``t1`` is after the end of the load schedule.
        """
        return [(b - a, seg) for a, b, seg in self.spans(t0, t1)]

    def spans(self, t0: float, t1: float) -> list[tuple[float, float, int]]:
        """Split the step ``(t0, t1]`` where the model's coefficients jump.

        Those are the load segments' boundaries and, in a burn, the rows of
        the thrust table (the smooth intervals of the spin,
        :func:`spinaxis.burn.intervals`).

        Parameters
        ----------
        t0, t1 : float
            Step start and end, s, ``0 <= t0 < t1 <= t_end``.

        Returns
        -------
        list of (t_start, t_end, segment)
            Consecutive pieces (s) with their load segment index.

        Raises
        ------
        spinaxis.errors.ModelError
            If ``t1`` is after the end of the load schedule.
        """
        if t1 > self.t_limit:
            raise ModelError(
                f"t = {t1!r} s is after the end of the scenario's load schedule "
                f"({self.t_end!r} s); extend time.duration or the segments"
            )
        cuts = self._cuts
        inside = cuts[bisect.bisect_right(cuts, t0) : bisect.bisect_left(cuts, t1)]
        if not inside:
            return [(t0, t1, self.segment_of(t1))]
        points = (t0, *inside, t1)
        return [(a, b, self.segment_of(0.5 * (a + b))) for a, b in zip(points[:-1], points[1:])]

    def torque_prior(self, segment: int) -> np.ndarray:
        """Prior mean of the torques on one segment.

        Parameters
        ----------
        segment : int
            Load segment index.

        Returns
        -------
        ndarray, shape (2,)
            ``(M1, M2)``, N m.
        """
        load = self.segments[segment][2]
        return np.array([load[0], load[1]])

    def noise_sigma(self, column: str) -> float:
        """1-sigma noise of a fused measurement column.

        Parameters
        ----------
        column : str
            ``gyro_*``, ``att_*`` or ``vel_*``: the sensor kind of
            :class:`~spinaxis.estimators.sensors.SensorModel`, then the axis.

        Returns
        -------
        float
            rad/s, rad or m/s.
        """
        return SensorModel(self.sensors).noise(column.split("_", 1)[0])
