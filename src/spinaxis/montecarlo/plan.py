"""The plan of a Monte Carlo study: what is dispersed, how, and around what.

:func:`make_plan` reads a scenario's ``[dispersions]`` and ``[montecarlo]``
sections (:mod:`spinaxis.montecarlo.settings`) and its nominal body, initial
state and loads, adds an optional torque profile
(:func:`spinaxis.torque_profile.read_profile`, :func:`spinaxis.model.overlay`) and
returns a :class:`Plan`: plain floats and tuples (and the nominal motor, a
frozen :class:`~spinaxis.propulsion.Propulsion`), small and picklable, so
that it travels cheaply to ``dask.distributed`` workers.  Everything a chunk
of cases needs is in it.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import ModelError, ScenarioError
from ..model import overlay
from ..propulsion import Propulsion
from ..quantities import STATE_UNITS
from ..scenario import Scenario
from ..torque_profile import read_profile
from ..validity import THRESHOLD, check_initial
from .settings import DISPERSION_KEYS, DispersionsSection, MonteCarloSection, spread_components

__all__ = [
    "validity_times",
    "PARAMETERS",
    "PARAMETER_UNITS",
    "PARAMETER_SLOTS",
    "MOTOR_PARAMETERS",
    "CHUNK_CASES",
    "Dispersion",
    "Plan",
    "make_plan",
    "check_integer",
    "check_threshold",
]

#: Dispersed inputs, in drawing order: inertias, rotor momentum, the torque
#: and force bias on every segment, initial rates and angles, then the motor's
#: isp, burn time, nozzle distance, thrust offset and tilt.
PARAMETERS: tuple[str, ...] = tuple(name for names in DISPERSION_KEYS.values() for name in names)

#: Unit of each parameter (the initial rates and angles as in
#: :data:`spinaxis.quantities.STATE_UNITS`), in :data:`PARAMETERS` order.
PARAMETER_UNITS: dict[str, str] = {
    **dict.fromkeys(DISPERSION_KEYS["inertia"], "kg m^2"),
    **dict.fromkeys(DISPERSION_KEYS["rotor_momentum"], "N m s"),
    **dict.fromkeys(DISPERSION_KEYS["torque"], "N m"),
    **dict.fromkeys(DISPERSION_KEYS["force"], "N"),
    **{name: STATE_UNITS[name] for name in DISPERSION_KEYS["rates"] + DISPERSION_KEYS["angles"]},
    "isp": "1",
    "burn_time": "1",
    "le": "m",
    "dx": "m",
    "dy": "m",
    "ax": "rad",
    "ay": "rad",
}

#: The motor's parameters (:mod:`spinaxis.montecarlo.motor`): relative
#: deviations of isp and burn time, shifts of the nozzle exit plane, the
#: thrust line's offset and its tilt.
MOTOR_PARAMETERS: tuple[str, ...] = ("isp", "burn_time", "le", "dx", "dy", "ax", "ay")

#: Where each parameter sits in the kernel tuples: ``("state", k)`` in the
#: initial state, ``("body", k)`` in ``(D1, D2, D3, lam, mass)`` (``lambda3``
#: shifts ``lam``), ``("load", k)`` in ``(M1, M2, M3, f1, f2, f3)``,
#: ``("motor", k)`` in :data:`MOTOR_PARAMETERS`.
PARAMETER_SLOTS: dict[str, tuple[str, int]] = {
    "D1": ("body", 0),
    "D2": ("body", 1),
    "D3": ("body", 2),
    "lambda3": ("body", 3),
    "M1": ("load", 0),
    "M2": ("load", 1),
    "M3": ("load", 2),
    "f1": ("load", 3),
    "f2": ("load", 4),
    "f3": ("load", 5),
    "p": ("state", 0),
    "q": ("state", 1),
    "r": ("state", 2),
    "psi": ("state", 3),
    "phi": ("state", 4),
    "theta": ("state", 5),
    **{name: ("motor", k) for k, name in enumerate(MOTOR_PARAMETERS)},
}

#: Cases per chunk: one vectorised closed-form call, one random stream and
#: one distributed task.  32768 cases keep the kernel's temporaries in cache
#: (:data:`spinaxis.analytic._CHUNK`).  Part of the reproducibility key.
CHUNK_CASES = 1 << 15


def check_integer(value: Any, field: str, low: int) -> int:
    """An integer argument ``>= low``, or an error naming it.

    Parameters
    ----------
    value : any
        The value given (bools are refused).
    field : str
        Name reported in the error, e.g. ``"montecarlo.cases"``.
    low : int
        Smallest allowed value.

    Returns
    -------
    int

    Raises
    ------
    ScenarioError
        Naming ``field`` when ``value`` is not an integer or is below ``low``.

    Examples
    --------
    >>> check_integer(3, "verify", 0)
    3
    """
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ScenarioError(field, f"must be an integer, got {value!r}")
    if value < low:
        raise ScenarioError(field, f"must be >= {low}, got {value!r}")
    return int(value)


@dataclass(frozen=True)
class Dispersion:
    """Distribution of one input's deviation from its nominal value.

    Parameters
    ----------
    parameter : str
        One of :data:`PARAMETERS`.
    field : str
        Scenario key it comes from, e.g. ``"dispersions.inertia"``.
    kind : {"normal", "uniform"}
        Distribution of the deviation.
    sigma : float
        1-sigma of a normal deviation (unit of the parameter); 0 for none.
    low, high : float
        Bounds of a uniform deviation (unit of the parameter).

    Examples
    --------
    >>> round(Dispersion("D1", "dispersions.inertia", "uniform", low=-6.0, high=6.0).std, 6)  # kg m^2
    3.464102
    """

    parameter: str
    field: str
    kind: str
    sigma: float = 0.0
    low: float = 0.0
    high: float = 0.0

    @property
    def dispersed(self) -> bool:
        """True if the deviation is not identically zero."""
        return self.sigma > 0.0 if self.kind == "normal" else self.high > self.low

    @property
    def mean(self) -> float:
        """Mean of the deviation (before any redraw), unit of the parameter."""
        return 0.0 if self.kind == "normal" else 0.5 * (self.low + self.high)

    @property
    def std(self) -> float:
        """Standard deviation of the deviation (before any redraw), unit of the parameter."""
        return self.sigma if self.kind == "normal" else (self.high - self.low) / math.sqrt(12.0)


@dataclass(frozen=True)
class Plan:
    """A Monte Carlo study, ready to be evaluated chunk by chunk.

    Built by :func:`make_plan`.  It holds plain floats and tuples only, so it
    travels cheaply to ``dask.distributed`` workers.

    Parameters
    ----------
    dispersions : tuple of Dispersion
        One per :data:`PARAMETERS` entry, in that order.
    state0 : tuple of 12 float
        Nominal initial state (kernel order, rad/s, rad, m/s, m).
    body5 : tuple of 5 float
        Nominal ``(D1, D2, D3, lam, mass)`` (kg m^2, N m s, kg).
    schedule : tuple of (t_start, t_end, load6)
        Nominal loads on ``[0, duration]``, profile included (s; N m, N).
    duration : float
        Time at which the terminal metrics are taken, s.
    cases : int
        Number of cases.
    seed : int
        Seed of the chunk streams.
    chunk_cases : int
        Cases per chunk (part of the reproducibility key).
    profile : str or None
        Path of the applied profile, for the report.
    motor : Propulsion or None
        The nominal motor (``[propulsion]``); None for a constant-mass body.
    validity_threshold : float
        Fraction of the motion above which a case's own error estimate flags
        it (:mod:`spinaxis.montecarlo.screen`).
    validity_samples : int
        Samples of the grid ``linspace(0, duration, n)`` of those estimates
        (:func:`spinaxis.simulate.validity_grid` of the scenario).
    """

    dispersions: tuple[Dispersion, ...]
    state0: tuple[float, ...]
    body5: tuple[float, ...]
    schedule: tuple[tuple[float, float, tuple[float, ...]], ...]
    duration: float
    cases: int
    seed: int
    chunk_cases: int = CHUNK_CASES
    profile: str | None = None
    motor: Propulsion | None = None
    validity_threshold: float = THRESHOLD
    validity_samples: int = 2001

    @property
    def n_chunks(self) -> int:
        """Number of chunks, ``ceil(cases / chunk_cases)``."""
        return -(-self.cases // self.chunk_cases)

    def chunk_bounds(self, index: int) -> tuple[int, int]:
        """First and one-past-last case of a chunk.

        Parameters
        ----------
        index : int
            Chunk number.

        Returns
        -------
        tuple of int
            ``(start, stop)`` case numbers.
        """
        start = index * self.chunk_cases
        return start, min(start + self.chunk_cases, self.cases)

    @property
    def changing(self) -> bool:
        """Whether the cases need the burn predictor (:mod:`spinaxis.burn`):
        a motor, or an axial torque (nominal or dispersed) that changes the spin."""
        if self.motor is not None or self.dispersion("M3").dispersed:
            return True
        return any(load[2] != 0.0 for _, _, load in self.schedule)

    @property
    def dispersed(self) -> tuple[str, ...]:
        """Names of the parameters that are actually dispersed."""
        return tuple(d.parameter for d in self.dispersions if d.dispersed)

    def dispersion(self, parameter: str) -> Dispersion:
        """The distribution of one parameter.

        Parameters
        ----------
        parameter : str
            One of :data:`PARAMETERS`.

        Returns
        -------
        Dispersion
        """
        return self.dispersions[PARAMETERS.index(parameter)]

    def nominal(self, parameter: str) -> float | None:
        """Nominal value of a body or initial-state parameter.

        Parameters
        ----------
        parameter : str
            One of :data:`PARAMETERS`.

        Returns
        -------
        float or None
            In the parameter's unit; None for a load bias (its nominal value
            differs per segment), for the relative ``isp`` and ``burn_time``
            and for ``le`` (two nominal values).  ``lambda3`` gives the
            effective ``lam``.
        """
        kind, k = PARAMETER_SLOTS[parameter]
        if kind == "body":
            return float(self.body5[k])
        if kind == "state":
            return float(self.state0[k])
        if kind == "motor" and self.motor is not None and parameter in ("dx", "dy", "ax", "ay"):
            return float((*self.motor.thrust_offset, *self.motor.thrust_tilt)[k - 3])
        return None


def _dispersions(section: DispersionsSection, burning: bool) -> tuple[Dispersion, ...]:
    """One :class:`Dispersion` per :data:`PARAMETERS` entry, from ``[dispersions]``
    (:meth:`~spinaxis.montecarlo.settings.DispersionsSection.spread`)."""
    out = []
    for key, names in DISPERSION_KEYS.items():
        for name, component in zip(names, spread_components(section.spread(key, burning), len(names))):
            if component[0] == "normal":
                out.append(Dispersion(name, f"dispersions.{key}", "normal", sigma=component[1]))
            else:
                out.append(Dispersion(name, f"dispersions.{key}", "uniform", low=component[1], high=component[2]))
    return tuple(out)


def _profile_path(profile, section: MonteCarloSection, base_dir) -> str:
    """The profile file to apply ("" for none): the argument as given, else
    ``montecarlo.profile`` taken from ``base_dir`` when it is relative."""
    if profile is not None:
        return os.fspath(profile)
    path = section.profile
    if path and base_dir is not None and not os.path.isabs(path):
        path = os.path.join(os.fspath(base_dir), path)
    return path


def _loads_with_profile(scenario: Scenario, profile_path: str):
    """The scenario's kernel schedule on ``[0, duration]`` plus the profile's
    control torques (:func:`spinaxis.model.overlay`)."""
    duration = scenario.duration
    schedule = scenario.schedule().kernel()
    rows = ()
    if profile_path:
        profile = read_profile(profile_path)
        profile.check_within(duration)
        rows = profile.rows
    merged = overlay(schedule, rows, start=0.0, end=duration)
    return tuple((a, b, tuple(load)) for a, b, load in merged)


def _validity_samples(scenario: Scenario) -> int:
    """Samples of the grid of the validity estimates: that of
    :func:`spinaxis.simulate.validity_grid`, so that the nominal case is
    flagged exactly when ``spinaxis simulate`` flags the scenario."""
    from ..simulate import validity_grid

    return int(validity_grid(scenario).size)


def check_threshold(value: Any) -> float:
    """A validity threshold: a finite number > 0 (a fraction of the motion).

    Parameters
    ----------
    value : any
        The value given (bools are refused).

    Returns
    -------
    float

    Raises
    ------
    ScenarioError
        Naming ``validity_threshold``.

    Examples
    --------
    >>> check_threshold(0.02)
    0.02
    """
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ScenarioError("validity_threshold", f"must be a number > 0 (a fraction of the motion), got {value!r}")
    if not (math.isfinite(value) and value > 0):
        raise ScenarioError("validity_threshold", f"must be a number > 0 (a fraction of the motion), got {value!r}")
    return float(value)


def make_plan(
    scenario: Scenario,
    *,
    cases: int | None = None,
    seed: int | None = None,
    profile: str | os.PathLike[str] | None = None,
    chunk_cases: int = CHUNK_CASES,
    base_dir: str | os.PathLike[str] | None = None,
    validity_threshold: float | None = None,
) -> Plan:
    """Prepare a Monte Carlo study of ``scenario``.

    Parameters
    ----------
    scenario : Scenario
        Nominal scenario; its ``[dispersions]`` and ``[montecarlo]`` sections
        (or their defaults) configure the study.
    cases : int, optional
        Number of cases (default ``montecarlo.cases``).
    seed : int, optional
        Seed (default ``montecarlo.seed``).
    profile : str or path-like, optional
        Torque profile CSV added to every case; default ``montecarlo.profile``.
        ``""`` applies none.
    chunk_cases : int, default :data:`CHUNK_CASES`
        Cases per chunk.  The draws depend on it: keep it fixed to reproduce
        a study.
    base_dir : str or path-like, optional
        Folder against which a relative ``montecarlo.profile`` is resolved
        (the CLI passes the scenario file's folder); default the current
        directory.  An explicit ``profile`` argument is used as given.
    validity_threshold : float, optional
        Fraction of the motion above which a case is flagged (default
        :data:`spinaxis.validity.THRESHOLD`, 1 %).

    Returns
    -------
    Plan

    Raises
    ------
    ScenarioError
        For a bad ``cases``, ``seed``, ``chunk_cases`` or
        ``validity_threshold``; naming ``initial.psi, initial.phi`` for a
        nominal tilt beyond the small-angle limit
        (:func:`spinaxis.validity.check_initial`); naming
        ``dispersions.torque`` or ``dispersions.force`` when a burning
        scenario disperses a load bias, and a motor key of ``[dispersions]``
        when a constant-mass scenario disperses it.
    ModelError
        If ``scenario`` is not a :class:`~spinaxis.scenario.Scenario`.
    InputFileError, OSError
        If the profile cannot be read or runs past ``time.duration``.

    Examples
    --------
    >>> import spinaxis
    >>> plan = make_plan(spinaxis.default_scenario(), cases=1000, seed=2)
    >>> plan.n_chunks, plan.dispersed
    (1, ('D1', 'D2', 'D3', 'p', 'q', 'isp', 'burn_time', 'le', 'dx', 'dy', 'ax', 'ay'))
    """
    if not isinstance(scenario, Scenario):
        raise ModelError(f"scenario must be a Scenario, got {type(scenario).__name__}")
    dispersions = scenario.settings(DispersionsSection)
    section = scenario.settings(MonteCarloSection)
    cases = check_integer(section.cases if cases is None else cases, "montecarlo.cases", 1)
    seed = check_integer(section.seed if seed is None else seed, "montecarlo.seed", 0)
    chunk_cases = check_integer(chunk_cases, "chunk_cases", 1)
    threshold = THRESHOLD if validity_threshold is None else check_threshold(validity_threshold)
    check_initial(scenario.initial.as_tuple())
    profile_path = _profile_path(profile, section, base_dir)
    return Plan(
        dispersions=_dispersions(dispersions, scenario.propulsion is not None),
        state0=tuple(float(x) for x in scenario.initial.as_tuple()),
        body5=tuple(float(x) for x in scenario.body.as_tuple()),
        schedule=_loads_with_profile(scenario, profile_path),
        duration=float(scenario.duration),
        cases=cases,
        seed=seed,
        chunk_cases=chunk_cases,
        profile=profile_path or None,
        motor=scenario.propulsion,
        validity_threshold=threshold,
        validity_samples=_validity_samples(scenario),
    )


def validity_times(plan: Plan) -> np.ndarray:
    """The validity grid of a study.

    Parameters
    ----------
    plan : Plan
        The study.

    Returns
    -------
    ndarray
        ``linspace(0, duration, validity_samples)``, s.
    """
    return np.linspace(0.0, plan.duration, plan.validity_samples)
