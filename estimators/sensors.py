r"""Sensors: measurement records, and their synthesis from the truth model.

Sensor models (per sample, independent white Gaussian noise; the symbols of
docs/theory/seed-model.md):

* **rate gyro**, at ``gyro_rate``: ``gyro = (p, q, r) + b + n``, with a
  constant bias ``b`` (``sensors.gyro_bias``) and ``n ~ N(0, gyro_noise^2 I)``;
* **attitude sensor** (sun sensor, star tracker), at ``attitude_rate``:
  ``att = (psi, phi) + n``, ``n ~ N(0, attitude_noise^2 I)``;
* **transverse velocity sensor** (ranging, GNSS), optional, at
  ``velocity_rate``: ``vel = (v1, v2) + n`` (inertial),
  ``n ~ N(0, velocity_noise^2 I)``.

Each sensor samples at ``k / rate`` for ``k = 0, 1, ...`` up to the
scenario's duration; a time where a sensor has no sample holds NaN in
memory and an empty field in the CSV file, never zero.  Synthetic data come
from the nonlinear truth model (:func:`spinaxis.truth.propagate_schedule`, seed eqs.
(1), (5), (12)) and a seeded :class:`numpy.random.Generator`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from spinaxis import truth
from spinaxis.errors import InputFileError
from spinaxis.estimators.settings import EstimatorSection, SensorsSection
from spinaxis.model import Body, Loads, Schedule, Segment, State
from spinaxis.quantities import STATE_NAMES
from spinaxis.resources import BYTES_PER_SAMPLE, check_memory
from spinaxis.scenario import Scenario

__all__ = [
    "REQUIRED_COLUMNS",
    "VELOCITY_COLUMNS",
    "MEASUREMENT_COLUMNS",
    "Measurements",
    "SensorModel",
    "SyntheticRun",
    "sample_times",
    "sample_count",
    "synthesize",
    "disperse",
]

#: Columns every measurement file has, in file order.
REQUIRED_COLUMNS = ("t", "gyro_p", "gyro_q", "gyro_r", "att_psi", "att_phi")
#: Optional columns of the transverse velocity sensor (inertial v1, v2).
VELOCITY_COLUMNS = ("vel_x", "vel_y")
#: Every known column, in file order.
MEASUREMENT_COLUMNS = REQUIRED_COLUMNS + VELOCITY_COLUMNS

#: Sample times of different sensors closer than this (s) are one row.
MERGE_TOLERANCE = 1e-9


@dataclass(frozen=True)
class Measurements:
    """Time-tagged sensor samples; NaN marks a missing sample.

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times, s, finite and non-decreasing.  Rows that repeat a
        time are kept in their order: the filters fuse each of them at that
        time, one after the other, without a prediction between them.
    data : dict of str to array_like, shape (N,)
        One array per measurement column (``gyro_p, gyro_q, gyro_r`` rad/s,
        ``att_psi, att_phi`` rad, optionally ``vel_x, vel_y`` m/s); NaN
        where the sensor has no sample at that time.  ``gyro_*`` and
        ``att_*`` are required, the velocity columns optional.
    source : str, default "<measurements>"
        Where the data came from (file name), used in error messages.

    Raises
    ------
    spinaxis.errors.InputFileError
        If a column is missing or unknown, lengths differ, a value is
        infinite, or a time is before the one of the previous row.
    """

    t: np.ndarray
    data: dict[str, np.ndarray]
    source: str = "<measurements>"

    def __post_init__(self) -> None:
        t = np.array(self.t, dtype=float).reshape(-1)
        data = {}
        unknown = [c for c in self.data if c not in MEASUREMENT_COLUMNS[1:]]
        if unknown:
            raise InputFileError(self.source, None, None, f"unknown measurement column {unknown[0]!r}")
        for name in REQUIRED_COLUMNS[1:]:
            if name not in self.data:
                raise InputFileError(self.source, None, None, f"missing column {name!r}")
        for name in MEASUREMENT_COLUMNS[1:]:
            if name not in self.data:
                continue
            values = np.array(self.data[name], dtype=float).reshape(-1)
            if values.shape != t.shape:
                raise InputFileError(
                    self.source, None, None, f"column {name!r} has {values.size} values for {t.size} times"
                )
            if np.isinf(values).any():
                raise InputFileError(self.source, None, None, f"column {name!r} holds an infinite value")
            values.setflags(write=False)
            data[name] = values
        if not np.all(np.isfinite(t)):
            raise InputFileError(self.source, None, None, "t: every time must be finite")
        if t.size > 1 and not np.all(np.diff(t) >= 0.0):
            k = int(np.flatnonzero(np.diff(t) < 0.0)[0]) + 1
            raise InputFileError(
                self.source,
                None,
                None,
                f"t: times must not decrease (sample {k} at t = {t[k]!r} s follows t = {t[k - 1]!r} s)",
            )
        t.setflags(write=False)
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "data", data)

    def __len__(self) -> int:
        return int(self.t.size)

    @property
    def columns(self) -> tuple[str, ...]:
        """Measurement columns present, in file order (without ``t``)."""
        return tuple(c for c in MEASUREMENT_COLUMNS[1:] if c in self.data)

    def column(self, name: str) -> np.ndarray:
        """Samples of one column.

        Parameters
        ----------
        name : str
            A measurement column (:data:`MEASUREMENT_COLUMNS`, without ``t``).

        Returns
        -------
        ndarray, shape (N,)
            NaN where missing; all NaN for an absent velocity column.

        Raises
        ------
        KeyError
            If ``name`` is not a measurement column.
        """
        if name in self.data:
            return self.data[name]
        if name in VELOCITY_COLUMNS:
            return np.full(self.t.shape, np.nan)
        raise KeyError(f"unknown measurement column {name!r}")

    def matrix(self, names) -> np.ndarray:
        """Columns side by side.

        Parameters
        ----------
        names : sequence of str
            Measurement columns (:meth:`column`).

        Returns
        -------
        ndarray, shape (N, len(names))
        """
        return np.stack([self.column(n) for n in names], axis=-1) if len(self) else np.zeros((0, len(names)))

    def count(self, name: str) -> int:
        """Number of samples (non-missing values) of a column.

        Parameters
        ----------
        name : str
            A measurement column (:meth:`column`).

        Returns
        -------
        int
        """
        return int(np.count_nonzero(np.isfinite(self.column(name))))


@dataclass(frozen=True)
class SyntheticRun:
    """Synthetic measurements with the truth they were drawn from.

    Attributes
    ----------
    measurements : Measurements
        The noisy samples.
    truth : ndarray, shape (N, 12)
        Truth-model state ``p, q, r, psi, phi, theta, v1, v2, v3, x1, x2,
        x3`` at ``measurements.t``.
    scenario : spinaxis.scenario.Scenario
        The truth scenario (loads, body, initial state).
    bias : ndarray, shape (3,)
        The true gyro bias on ``p, q, r``, rad/s.
    """

    measurements: Measurements
    truth: np.ndarray
    scenario: Scenario
    bias: np.ndarray


@dataclass(frozen=True)
class SensorModel:
    """The sensors of ``[sensors]``: what each measures, when, and its noise.

    One model serves ``spinaxis synth`` (:func:`synthesize`) and the closed
    loop, so both draw the same noise the same way.

    Parameters
    ----------
    settings : SensorsSection
        Rates (Hz), noise sigmas and the true gyro bias.

    Attributes
    ----------
    KINDS : tuple of str
        The sensor kinds, in the order their noise is drawn at one instant:
        ``"gyro"``, ``"att"``, ``"vel"``.
    """

    settings: SensorsSection

    KINDS = ("gyro", "att", "vel")
    _COLUMNS = {"gyro": REQUIRED_COLUMNS[1:4], "att": REQUIRED_COLUMNS[4:6], "vel": VELOCITY_COLUMNS}
    _STATES = {
        kind: slice(STATE_NAMES.index(first), STATE_NAMES.index(last) + 1)
        for kind, (first, last) in {"gyro": ("p", "r"), "att": ("psi", "phi"), "vel": ("v1", "v2")}.items()
    }

    @classmethod
    def from_scenario(cls, scenario: Scenario) -> SensorModel:
        """The sensor model of a scenario's ``[sensors]`` section.

        Parameters
        ----------
        scenario : spinaxis.scenario.Scenario

        Returns
        -------
        SensorModel
        """
        return cls(scenario.settings(SensorsSection))

    @property
    def kinds(self) -> tuple[str, ...]:
        """The sensors present: gyro and attitude, and velocity if its rate is > 0."""
        return self.KINDS if self.settings.velocity_rate > 0.0 else self.KINDS[:2]

    @property
    def bias(self) -> np.ndarray:
        """The true gyro bias on ``p, q, r``, rad/s, shape (3,)."""
        return np.asarray(self.settings.gyro_bias, dtype=float)

    def rate(self, kind: str) -> float:
        """Sample rate of one sensor.

        Parameters
        ----------
        kind : {"gyro", "att", "vel"}
            The sensor.

        Returns
        -------
        float
            Hz.
        """
        return {
            "gyro": self.settings.gyro_rate,
            "att": self.settings.attitude_rate,
            "vel": self.settings.velocity_rate,
        }[kind]

    def noise(self, kind: str) -> float:
        """1-sigma white noise of one sensor per sample.

        Parameters
        ----------
        kind : {"gyro", "att", "vel"}
            The sensor.

        Returns
        -------
        float
            rad/s, rad or m/s.
        """
        return {
            "gyro": self.settings.gyro_noise,
            "att": self.settings.attitude_noise,
            "vel": self.settings.velocity_noise,
        }[kind]

    def columns(self, kind: str) -> tuple[str, ...]:
        """Measurement columns of one sensor.

        Parameters
        ----------
        kind : {"gyro", "att", "vel"}
            The sensor.

        Returns
        -------
        tuple of str
            ``gyro_p, gyro_q, gyro_r``, ``att_psi, att_phi`` or ``vel_x, vel_y``.
        """
        return self._COLUMNS[kind]

    def times(self, duration: float) -> dict[str, np.ndarray]:
        """Sample times of every sensor present, up to ``duration`` (s).

        Parameters
        ----------
        duration : float
            Last admissible time, s.

        Returns
        -------
        dict of str to ndarray
            ``{kind: k / rate}`` (:func:`sample_times`).
        """
        return {kind: sample_times(duration, self.rate(kind)) for kind in self.kinds}

    def measure(self, kind: str, states: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Noisy samples of one sensor at some truth states.

        Parameters
        ----------
        kind : {"gyro", "att", "vel"}
            The sensor.
        states : ndarray, shape (K, 12)
            Truth states at the sample times (kernel order).
        rng : numpy.random.Generator
            Noise source: one ``standard_normal((K, n))`` block is drawn.

        Returns
        -------
        ndarray, shape (K, n)
            ``gyro = (p, q, r) + b + n``, ``att = (psi, phi) + n`` or
            ``vel = (v1, v2) + n`` (module notes), in the order of
            :meth:`columns`.
        """
        states = np.asarray(states, dtype=float).reshape(-1, 12)
        exact = states[:, self._STATES[kind]]
        if kind == "gyro":
            exact = exact + self.bias
        return exact + self.noise(kind) * rng.standard_normal(exact.shape)


def sample_count(duration: float, rate: float) -> int:
    """Number of sample times ``k / rate`` up to ``duration`` (:func:`sample_times`), without allocating them.

    Parameters
    ----------
    duration : float
        Last admissible time, s.
    rate : float
        Sample rate, Hz (> 0).

    Returns
    -------
    int
    """
    return int(math.floor(duration * rate * (1.0 + 1e-12) + 1e-9)) + 1


def sample_times(duration: float, rate: float) -> np.ndarray:
    """Sample times ``k / rate``, ``k = 0, 1, ...``, up to ``duration``.

    Parameters
    ----------
    duration : float
        Last admissible time, s.
    rate : float
        Sample rate, Hz (> 0).

    Returns
    -------
    ndarray, shape (K,)
        ``k / rate`` (each correctly rounded, so equal rational times of
        different sensors are equal floats).
    """
    return np.arange(sample_count(duration, rate)) / rate


def _merge(times: list[np.ndarray]) -> np.ndarray:
    merged = np.unique(np.concatenate(times))
    if merged.size > 1:
        keep = np.concatenate(([True], np.diff(merged) > MERGE_TOLERANCE))
        merged = merged[keep]
    return merged


def _rows_of(sample: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """Index in ``grid`` of each sample time (nearest, within MERGE_TOLERANCE)."""
    idx = np.clip(np.searchsorted(grid, sample - MERGE_TOLERANCE), 0, grid.size - 1)
    return idx


def synthesize(
    scenario: Scenario,
    *,
    seed: int | None = None,
    rng: np.random.Generator | None = None,
    duration: float | None = None,
) -> SyntheticRun:
    """Synthetic sensor samples of a scenario, from the nonlinear truth model.

    Parameters
    ----------
    scenario : spinaxis.scenario.Scenario
        The truth: body, loads, burn (``[propulsion]``), initial state,
        duration and ``[sensors]`` (rates, noise sigmas, true gyro bias).
    seed : int, optional
        Seed of a fresh :func:`numpy.random.default_rng`; ignored if ``rng``
        is given.
    rng : numpy.random.Generator, optional
        Random generator to draw the noise from.
    duration : float, optional
        Last sample time, s (default ``scenario.duration``).

    Returns
    -------
    SyntheticRun

    Notes
    -----
    The truth is :func:`spinaxis.truth.propagate_schedule` (DOP853, rtol 1e-10,
    atol 1e-12; with ``burn=scenario.burn()``, the equations of
    docs/theory/burn.md) at the
    union of all sample times.  Noise is drawn in a fixed
    order (gyro (Kg, 3), attitude (Ka, 2), velocity (Kv, 2) standard
    normals), so one seed always gives the same file.
    """
    if rng is None:
        rng = np.random.default_rng(seed)
    sensors = SensorModel.from_scenario(scenario)
    end = scenario.duration if duration is None else float(duration)
    _check_synth_memory(sensors, end, duration is None)
    sample = sensors.times(end)
    grid = _merge(list(sample.values()))
    # Integrate only up to the last sample (the truth model runs whole segments).
    schedule = [(a, min(b, grid[-1]), load) for a, b, load in scenario.schedule().kernel() if a < grid[-1]]
    if not schedule:
        schedule = [scenario.schedule().kernel()[0]]
    states = truth.propagate_schedule(
        scenario.initial.as_tuple(), scenario.body.as_tuple(), schedule, grid, burn=scenario.burn()
    ).stack()
    data: dict[str, np.ndarray] = {}
    for kind, times in sample.items():  # one noise block per sensor, in KINDS order
        values = np.full((grid.size, len(sensors.columns(kind))), np.nan)
        rows = _rows_of(times, grid)
        values[rows] = sensors.measure(kind, states[rows], rng)
        data.update(zip(sensors.columns(kind), values.T))
    meas = Measurements(grid, data, source="<synthetic>")
    return SyntheticRun(meas, states, scenario, sensors.bias)


def _check_synth_memory(sensors: SensorModel, end: float, scenario_duration: bool) -> None:
    """Refuse, before allocating, a synthesis that cannot fit in memory.

    The rows are the union of the sample times, at most the sum of the
    sensors' counts; each costs a trajectory sample through the truth model
    (:data:`spinaxis.resources.BYTES_PER_SAMPLE`) plus its sample times and
    the measurement columns (8 bytes each).  The field named is the rate of
    the sensor with the most samples, with the duration as the other way out.
    """
    counts = {kind: sample_count(end, sensors.rate(kind)) for kind in sensors.kinds}
    rows = sum(counts.values())
    columns = sum(len(sensors.columns(kind)) for kind in sensors.kinds)
    needed = rows * (BYTES_PER_SAMPLE + 8.0 * (columns + len(counts) + 1))
    largest = max(counts, key=counts.get)
    key = {"gyro": "gyro_rate", "att": "attitude_rate", "vel": "velocity_rate"}[largest]
    other = "time.duration" if scenario_duration else "--duration"
    check_memory(
        f"sensors.{key}",
        needed,
        hint=f"{rows} sample times over {end:g} s; lower the rate or {other}",
    )


def disperse(scenario: Scenario, *, seed: int | None = None, rng: np.random.Generator | None = None) -> Scenario:
    """A truth scenario drawn from the estimator's prior around ``scenario``.

    Parameters
    ----------
    scenario : spinaxis.scenario.Scenario
        The prior: its state, loads and body are the prior mean, its
        ``[estimator]`` sigmas the spread.
    seed : int, optional
        Seed of a fresh :func:`numpy.random.default_rng`; ignored if ``rng``
        is given.
    rng : numpy.random.Generator, optional
        Random generator.

    Returns
    -------
    spinaxis.scenario.Scenario
        The same scenario with ``p, q += rate_sigma N(0, 1)``,
        ``psi, phi += angle_sigma N(0, 1)``, the same offset
        ``torque_sigma N(0, 1)`` added to ``M1, M2`` of every segment,
        ``rotor_momentum += lam_sigma N(0, 1)`` (so ``lam`` moves by the
        same amount), a gyro bias on ``p, q`` of ``bias_sigma N(0, 1)``
        (in ``[sensors].gyro_bias``), with the velocity state the inertial
        ``v1, v2 += velocity_sigma N(0, 1)``, with a burn both nozzle
        distances ``+= nozzle_sigma N(0, 1)`` (the motor is kept otherwise)
        and, when ``inertia_uncertainty > 0``, each principal inertia
        ``D_i *= 1 + inertia_uncertainty N(0, 1)`` (with a burn, the
        inertias at burnout by the same factors).

    Notes
    -----
    Eleven standard normals are always drawn in that order, whatever the
    sigmas, and a twelfth (the nozzle distance) when the scenario burns, so
    a seed gives the same truth for any filter setting; three more (the
    inertias) follow, in a second draw, only when ``inertia_uncertainty >
    0``, so the other draws keep their values.  Drawing
    the truth from the prior is what makes the NEES of a consistent filter
    chi-square distributed (Bar-Shalom, Li & Kirubarajan, *Estimation with
    Applications to Tracking and Navigation*, 2001, sec. 5.4).
    """
    if rng is None:
        rng = np.random.default_rng(seed)
    est = scenario.settings(EstimatorSection)
    draw = rng.standard_normal(11 if scenario.propulsion is None else 12)
    rates = list(scenario.initial.rates)
    angles = list(scenario.initial.angles)
    rates[0] += est.rate_sigma * draw[0]
    rates[1] += est.rate_sigma * draw[1]
    angles[0] += est.angle_sigma * draw[2]
    angles[1] += est.angle_sigma * draw[3]
    offset = est.torque_sigma * draw[4:6]
    body = scenario.body
    scale = (1.0, 1.0, 1.0)
    if est.inertia_uncertainty > 0.0:
        scale = tuple(float(v) for v in 1.0 + est.inertia_uncertainty * rng.standard_normal(3))
    inertia = tuple(d * k for d, k in zip(body.inertia, scale))
    new_body = Body(inertia, body.rotor_momentum + est.lam_sigma * draw[6], body.mass, body.charge)
    sens = scenario.settings(SensorsSection)
    gyro_bias = list(sens.gyro_bias)
    gyro_bias[0] += est.bias_sigma * draw[7]
    gyro_bias[1] += est.bias_sigma * draw[8]
    velocity = list(scenario.initial.velocity)
    if est.velocity:
        velocity[0] += est.velocity_sigma * draw[9]
        velocity[1] += est.velocity_sigma * draw[10]

    def shifted(loads: Loads) -> Loads:
        m1, m2, m3 = loads.torque
        return Loads((m1 + offset[0], m2 + offset[1], m3), loads.force)

    if isinstance(scenario.loads, Schedule):
        loads: Any = Schedule(Segment(s.t_start, s.t_end, shifted(s.loads)) for s in scenario.loads)
    else:
        loads = shifted(scenario.loads)
    initial = State(tuple(rates), tuple(angles), tuple(velocity), scenario.initial.position)
    raw = dict(scenario.raw)
    raw["sensors"] = {**sens.model_dump(), "gyro_bias": gyro_bias}
    propulsion = scenario.propulsion
    if propulsion is not None:
        shift = est.nozzle_sigma * draw[11]
        nozzle = tuple(le + shift for le in propulsion.nozzle_distance)
        propulsion = dataclasses.replace(propulsion, nozzle_distance=nozzle)
        raw["propulsion"] = {**(raw.get("propulsion") or {}), "nozzle_distance": list(propulsion.nozzle_distance)}
        if est.inertia_uncertainty > 0.0:
            burnout = tuple(d * k for d, k in zip(propulsion.inertia_burnout, scale))
            propulsion = dataclasses.replace(propulsion, inertia_burnout=burnout)
            raw["propulsion"]["inertia_burnout"] = list(burnout)
    return Scenario(new_body, loads, initial, scenario.duration, scenario.steps, propulsion=propulsion, raw=raw)
