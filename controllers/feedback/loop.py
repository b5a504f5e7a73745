r"""The closed-loop simulation: truth plant, sensors, estimator, controller, actuators.

:class:`ClosedLoop` flies a scenario against a plant that is not the model,
one control period per :meth:`ClosedLoop.step` (sense, estimate, command,
actuate, propagate the truth plant):

* **truth plant**: the nonlinear equations (1), (5), (12) of the seed paper
  (:func:`spinaxis.truth.propagate_schedule`, DOP853, rtol 1e-10) with the
  ``[truth]`` inertia, disturbance torque and motor
  (:func:`~spinaxis.controllers.feedback.plant.truth_plant`; with
  ``[propulsion]`` the burning equations of docs/theory/burn.md, ``burn=`` the plant's
  motor), stepped over each control period with the piecewise-constant
  applied torque added to the disturbance (:func:`spinaxis.model.overlay`);
  each period starts from the exact final state of the previous one
  (chained segments);
* **sensors** (:class:`spinaxis.estimators.sensors.SensorModel`,
  ``[sensors]``): gyro, attitude and optional velocity samples of the truth
  at their own rates, with seeded noise drawn per instant in that order;
* **estimator**: :class:`~spinaxis.estimators.KalmanEstimator` on the model
  (``[body]``, ``[loads]`` as the prior, ``[propulsion]``) stepped sample by sample with
  ``predict(t, control)`` / ``update(values)``: the known applied control
  torque enters the prediction through the transition's torque columns
  (``x += F[:, M] u``, exactly the response to a torque held over the
  step) and the model-error budget's sensitivity to it;
* **controller** at ``[loop].control_rate``: MPC, LQR, open loop or none.
  It sees only the navigation state: the estimate of ``p, q, psi, phi`` and
  the disturbance torque, the model's spin as the estimator holds it
  (``r = r0``, ``theta = theta0 + r0 t``, or the burn's spin), and a
  velocity dead-reckoned with the model's closed form
  (:func:`spinaxis.analytic.final_state`, with its burn) from the estimates
  and the applied torques (or the estimated velocity when the estimator
  has a velocity state). It never sees the truth state;
* **actuators** (:mod:`spinaxis.controllers.feedback.actuators`): saturation,
  optional PWM on-off torquers, and one period of computation delay.

A :class:`Recorder` keeps every signal on a row grid that holds every
sample time, every control time and every switch of the applied torque, so
the applied torque is constant from one row to the next.  Times closer than
:data:`spinaxis.model.TIME_RTOL` ``* max(1, |t|)`` are the same instant.
:func:`closed_loop` builds a :class:`ClosedLoop`, flies every period and
returns its :class:`~spinaxis.controllers.feedback.result.ClosedLoopResult`.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from spinaxis import analytic, truth
from spinaxis.controllers.design.settings import ControlSection
from spinaxis.controllers.feedback.settings import CONTROLLERS, LoopSection
from spinaxis.errors import ModelError, ScenarioError
from spinaxis.estimators.sensors import SensorModel, sample_count
from spinaxis.model import TIME_RTOL, overlay, time_tolerance
from spinaxis.progress import Progress, report
from spinaxis.resources import check_memory
from spinaxis.scenario import Scenario, scenario_to_dict, validate_scenario_dict

from .actuators import Actuators
from .plant import truth_plant
from .regulation import Regulation
from .result import ClosedLoopResult, Metrics

__all__ = ["ClosedLoop", "Recorder", "closed_loop", "loop_scenario"]


def loop_scenario(scenario: Scenario, **overrides: Any) -> Scenario:
    """The scenario with ``[loop]`` keys replaced, validated like the file.

    Parameters
    ----------
    scenario : Scenario
        The scenario to fly.
    **overrides
        ``[loop]`` keys (``controller="lqr"``, ``horizon=10``...); a bad
        value raises :class:`~spinaxis.errors.ScenarioError` naming
        ``loop.<key>``.

    Returns
    -------
    Scenario
    """
    if not overrides:
        return scenario
    data = scenario_to_dict(scenario)
    loop = dict(data.get("loop") or {})
    loop.update(overrides)
    data["loop"] = loop
    return validate_scenario_dict(data)


def _in(grid: np.ndarray, t: float, tol: float) -> bool:
    """Whether ``t`` is one of the sorted ``grid`` times, within ``tol`` s."""
    k = int(np.searchsorted(grid, t - tol))
    return k < grid.size and abs(grid[k] - t) <= tol


def _torque_at(t: float, pieces, tol: float):
    """Applied torque of the piece holding ``t`` (a switch time belongs to the later piece)."""
    for a, b, m in pieces:
        if a - tol <= t < b - tol:
            return m
    return pieces[-1][2]


def _control_rows(pieces) -> list:
    """Actuator pieces ``(t0, t1, M)`` as control rows ``(t0, t1, M1, M2)`` of :func:`spinaxis.model.overlay`."""
    return [(a, b, m[0], m[1]) for a, b, m in pieces]


class _KnownInputFilter:
    """The kf with the known control torque added to each prediction."""

    def __init__(self, scenario: Scenario) -> None:
        from spinaxis.estimators import KalmanEstimator
        from spinaxis.estimators.settings import EstimatorSection

        if scenario.settings(EstimatorSection).filter != "kf":
            raise ScenarioError(
                "estimator.filter",
                "the closed loop runs the kf (step-by-step with a known control input); set filter = 'kf'",
            )
        self.kf = KalmanEstimator(scenario)
        names = self.kf.names
        if "M1" not in names:
            raise ScenarioError(
                "estimator.torque_sigma",
                "must be > 0 in the closed loop: the controller needs the disturbance torque estimate",
            )
        self.names = names
        self.torque = [names.index("M1"), names.index("M2")]
        self.velocity = "u_re" in names

    def predict(self, t: float, control) -> None:
        if t <= self.kf.t:
            return
        u = np.asarray(control, dtype=float)
        self.kf.predict(t, u if u.any() else None)

    def update(self, values: dict) -> None:
        if values:
            self.kf.update(values)

    @property
    def x(self) -> np.ndarray:
        return self.kf.filter.x[:, 0]

    @property
    def P(self) -> np.ndarray:
        return self.kf.filter.P


class _Navigator:
    """The controller's 12-state from the estimate: the model's spin and a dead-reckoned velocity.

    The spin is the one the estimator holds as known
    (:class:`spinaxis.estimators.spin.SpinHistory`: ``r = r0``, ``theta =
    theta0 + r0 t`` without a burn; the burn's spin solution with one), so
    the estimated ``u`` turns back into the inertial velocity in its own
    frame.  The velocity is dead-reckoned over each period with the model
    (:func:`spinaxis.analytic.final_state`, ``burn=`` the model's motor);
    where that refuses (its series diverges), ``loop.outside_domain =
    "truth"`` dead-reckons the period with the truth model
    (:func:`spinaxis.truth.propagate_schedule`) instead.
    """

    def __init__(self, scenario: Scenario, estimator: _KnownInputFilter, outside_domain: str = "refuse") -> None:
        self.outside_domain = outside_domain
        self.estimator = estimator
        self.spin = estimator.kf.problem.spin
        self.body = scenario.body.as_tuple()
        self.schedule = scenario.schedule().kernel()
        self.burn = scenario.burn()
        self.index = {n: i for i, n in enumerate(estimator.names)}

    def __call__(self, previous: np.ndarray, t_prev: float, t: float, pieces) -> np.ndarray:
        """Navigation state at ``t``, dead-reckoned from ``previous`` at ``t_prev`` over the applied ``pieces``."""
        x, i = self.estimator.x, self.index
        out = previous.copy()
        if t > t_prev:
            md = x[self.estimator.torque]
            # The model's loads with the estimated disturbance torque, plus the applied control.
            loads = [(a, b, (md[0], md[1], *ld[2:])) for a, b, ld in self.schedule]
            sched = overlay(loads, _control_rows(pieces), start=t_prev, end=t)
            try:
                reckoned = analytic.final_state(tuple(previous), self.body, sched, burn=self.burn)
            except ModelError as exc:
                if self.outside_domain != "truth":
                    raise ModelError(
                        f'{exc} (the loop\'s dead reckoning on [{t_prev:g}, {t:g}] s; loop.outside_domain = "truth" '
                        "takes the truth model there)"
                    ) from None
                reckoned = truth.propagate_schedule(tuple(previous), self.body, sched, [t], burn=self.burn).stack()[-1]
            out[6:12] = np.array(reckoned[6:12], dtype=float)
        theta = float(self.spin.angle(t))
        out[0], out[1] = x[i["p"]], x[i["q"]]
        out[2] = float(self.spin.rate(t))
        out[3], out[4] = x[i["psi"]], x[i["phi"]]
        out[5] = theta
        if self.estimator.velocity:
            w = np.exp(1j * theta) * complex(x[i["u_re"]], x[i["u_im"]])
            out[6], out[7] = w.real, w.imag
        return out

    def estimated_quantities(self, state: np.ndarray, t: float, torque, bias: np.ndarray) -> np.ndarray:
        """The true value of each estimated quantity: the plant ``state`` at ``t``, its disturbance and gyro bias."""
        u = np.exp(-1j * float(self.spin.angle(t))) * complex(state[6], state[7])
        values = {
            "p": state[0],
            "q": state[1],
            "psi": state[3],
            "phi": state[4],
            "u_re": u.real,
            "u_im": u.imag,
            "M1": torque[0],
            "M2": torque[1],
            "bias_p": bias[0],
            "bias_q": bias[1],
        }
        return np.array([values[n] for n in self.estimator.names], dtype=float)


def _make_controller(scenario: Scenario, loop: LoopSection, period: float, actuators: Actuators, profile, options):
    """The controller ``loop.controller`` designed for the model (None for ``"none"``), with ``options``."""
    kind = loop.controller
    if kind == "none":
        return None
    regulation = Regulation(
        scenario.body.as_tuple(),
        scenario.initial.as_tuple(),
        scenario.schedule().kernel(),
        (loop.rate_scale, loop.angle_scale, loop.drift_scale, loop.torque_scale),
        burn=scenario.burn(),
        period=period,
        outside_domain=loop.outside_domain,
    )
    if kind == "lqr":
        from .lqr import LQRController, design_lqr

        return LQRController(design_lqr(regulation, period, loop.delay))
    if kind == "mpc":
        from .mpc import MPCController

        return MPCController(regulation, actuators.max_torque, period, loop.horizon, loop.delay, **options)
    if kind == "open":
        from .openloop import OpenLoopController, profile_for

        if profile is None:
            profile = profile_for(scenario, period).profile
        else:
            profile = getattr(profile, "profile", profile)
        return OpenLoopController(profile, period)
    raise ScenarioError("loop.controller", f"must be one of {', '.join(map(repr, CONTROLLERS))}, got {kind!r}")


class Recorder:
    """The rows of a closed-loop run, one :meth:`record` call per row.

    Attributes
    ----------
    FIELDS : tuple of str
        The recorded series, named as the attributes of
        :class:`~spinaxis.controllers.feedback.result.ClosedLoopResult`.
    """

    FIELDS = ("t", "truth", "estimate", "estimate_sd", "nav", "command", "applied")

    def __init__(self) -> None:
        self._rows: dict[str, list] = {name: [] for name in self.FIELDS}

    def __len__(self) -> int:
        return len(self._rows["t"])

    def record(self, t: float, state, estimate, covariance, nav, command, applied) -> None:
        """Append one row (copies of the arrays).

        Parameters
        ----------
        t : float
            Row time, s.
        state : ndarray, shape (12,)
            Truth state.
        estimate : ndarray, shape (n,)
            Estimate after the samples at ``t``.
        covariance : ndarray, shape (n, n)
            Its covariance (the 1-sigma of each quantity is recorded).
        nav : ndarray, shape (12,)
            The controller's navigation state.
        command : ndarray, shape (2,)
            Latest command, N m.
        applied : sequence of 2 float
            Control torque applied from this row to the next, N m.
        """
        rows = self._rows
        rows["t"].append(t)
        rows["truth"].append(state.copy())
        rows["estimate"].append(estimate.copy())
        rows["estimate_sd"].append(np.sqrt(np.clip(np.diag(covariance), 0.0, None)))
        rows["nav"].append(nav.copy())
        rows["command"].append(command.copy())
        rows["applied"].append(np.array(applied, dtype=float))

    def arrays(self) -> dict[str, np.ndarray]:
        """Each recorded series as one array, rows first.

        Returns
        -------
        dict of str to ndarray
            Keys :attr:`FIELDS`: ``t`` shape (N,), the others (N, width).
        """
        return {name: np.array(values) for name, values in self._rows.items()}


#: Memory one recorded row of a run costs, bytes: 1.73 kB measured (peak
#: over rows, tracemalloc, the 50 Hz gyro constant-mass loop), doubled.
BYTES_PER_ROW = 3500


class ClosedLoop:
    """A closed-loop run, flown one control period per :meth:`step`.

    Parameters
    ----------
    scenario : spinaxis.scenario.Scenario
        The model (``[body]``, ``[loads]``, ``[initial]``, the estimator's
        prior), ``[truth]`` (the plant), ``[sensors]``, ``[estimator]``,
        ``[control]`` (torque bounds, the open-loop design) and ``[loop]``.
    controller : {"mpc", "lqr", "open", "none"}, optional
        Overrides ``loop.controller``.
    seed : int, default 0
        Seed of the sensor noise (:func:`numpy.random.default_rng`).
    rng : numpy.random.Generator, optional
        Noise generator (overrides ``seed``).
    profile : OptimisationResult or array_like, optional
        Open loop: the profile to replay (its ``profile`` rows ``t_start,
        t_end, M1, M2``; default: designed on the control grid by
        :func:`~spinaxis.controllers.feedback.openloop.profile_for`).
    truth_options : dict, optional
        Options of :func:`spinaxis.truth.propagate_schedule` (``rtol``, ``atol``...).
    mpc_options : dict, optional
        Keywords of :class:`~spinaxis.controllers.feedback.mpc.MPCController`
        (``solver``, ``past_end``).
    **loop
        ``[loop]`` keys overriding the scenario's (``control_rate``,
        ``horizon``, ``min_impulse``, ``delay``, scales).

    Attributes
    ----------
    scenario : spinaxis.scenario.Scenario
        The scenario with the overrides applied.
    settings : LoopSection
        Its ``[loop]`` section.
    period : float
        Control period, s.
    k : int
        Periods flown so far (of :attr:`periods`).
    plant : TruthPlant
        The truth plant (``[truth]`` over the model's body, loads and motor).
    state : ndarray, shape (12,)
        Truth state at the end of the last period flown.
    nav : ndarray, shape (12,)
        The controller's navigation state there.
    command : ndarray, shape (2,)
        Latest command, N m.
    recorder : Recorder
        The rows so far.
    wall_time_s : float
        Wall time spent building and stepping, s.

    Raises
    ------
    ScenarioError
        A bad ``[loop]``/``[truth]``/``[estimator]`` value (the field is named).
    ModelError
        If ``scenario`` is not a Scenario.
    """

    def __init__(
        self,
        scenario: Scenario,
        controller: str | None = None,
        *,
        seed: int = 0,
        rng: np.random.Generator | None = None,
        profile=None,
        truth_options: dict | None = None,
        mpc_options: dict | None = None,
        **loop: Any,
    ) -> None:
        start = time.perf_counter()
        if not isinstance(scenario, Scenario):
            raise ModelError(f"scenario must be a spinaxis Scenario, got {type(scenario).__name__}")
        overrides = dict(loop) if controller is None else {**loop, "controller": controller}
        self.scenario = scenario = loop_scenario(scenario, **overrides)
        self.settings = settings = scenario.settings(LoopSection)
        self.duration = float(scenario.duration)
        self.period = 1.0 / settings.control_rate
        if not self.period <= self.duration:
            raise ScenarioError(
                "loop.control_rate",
                f"{settings.control_rate!r} Hz gives a control period of {self.period:.6g} s, longer than "
                f"time.duration = {self.duration!r} s: the loop needs at least one whole period",
            )
        count = int(math.ceil(self.duration / self.period - TIME_RTOL))
        self._times = [min(k * self.period, self.duration) for k in range(count)] + [self.duration]
        bounds = scenario.settings(ControlSection)
        max_torque = [bounds.torque_bound("x"), bounds.torque_bound("y")]
        self.actuators = Actuators(max_torque, self.period, settings.min_impulse)
        self.plant = truth_plant(scenario)
        self._burn = self.plant.burn
        self.truth_options = dict(truth_options or {})
        self.sensors = SensorModel.from_scenario(scenario)
        rows = sum(sample_count(self.duration, self.sensors.rate(kind)) for kind in self.sensors.kinds) + count
        check_memory(
            "time.duration",
            rows * BYTES_PER_ROW,
            hint=f"{rows} recorded rows (the sensors' samples and the control times); "
            "lower time.duration or the sensors' rates",
        )
        self._samples = self.sensors.times(self.duration)
        self.rng = np.random.default_rng(seed) if rng is None else rng
        self._filter = _KnownInputFilter(scenario)
        self.controller = _make_controller(
            scenario, settings, self.period, self.actuators, profile, dict(mpc_options or {})
        )
        self._delayed = settings.delay and getattr(self.controller, "delayed", True)
        self._navigator = _Navigator(scenario, self._filter, settings.outside_domain)
        self.k = 0
        self.state = np.array(scenario.initial.as_tuple(), dtype=float)
        self.command = np.zeros(2)
        self._pending = np.zeros(2)  # command computed last period, applied this one (delay)
        self.recorder = Recorder()
        # t = 0: fuse the first samples; the navigation state starts from the prior mean.
        self._filter.update(self._sense(0.0, self.state, time_tolerance(0.0)))
        self.nav = self._navigator(self.state.copy(), 0.0, 0.0, [])
        self.wall_time_s = time.perf_counter() - start

    @property
    def periods(self) -> int:
        """Number of control periods of the run."""
        return len(self._times) - 1

    @property
    def control_times(self) -> np.ndarray:
        """Control instants ``t_k`` and the final time, s."""
        return np.array(self._times)

    @property
    def done(self) -> bool:
        """True once every period has been flown."""
        return self.k >= self.periods

    def step(self) -> None:
        """Fly the next control period; after the last, record the final row.

        Raises
        ------
        RuntimeError
            If every period has been flown already.
        ModelError
            A non-finite command or state, or a failed integration.
        """
        if self.done:
            raise RuntimeError("the closed loop has flown all its periods")
        start = time.perf_counter()
        self._step_impl(self._times[self.k], self._times[self.k + 1])
        self.k += 1
        if self.done:
            self._record(self.duration, self.state, np.zeros(2))
        self.wall_time_s += time.perf_counter() - start

    def _step_impl(self, t_k: float, t_k1: float) -> None:
        """Command at ``t_k``, then sense and estimate at every row up to ``t_k1`` on the propagated truth."""
        tol = time_tolerance(t_k1)
        if t_k1 - t_k <= tol:
            return  # a last period shorter than the time tolerance: nothing to fly
        pieces = self._actuate(self._command(t_k), t_k, t_k1, tol)
        t_eval = np.array(self._row_times(t_k, t_k1, pieces, tol)[1:] + [t_k1])
        states = self._propagate(pieces, t_k, t_k1, t_eval)
        self._record(t_k, self.state, _torque_at(t_k, pieces, tol))
        previous = t_k
        for i, t in enumerate(t_eval.tolist()):
            self._filter.predict(t, _torque_at(previous, pieces, tol))
            self._filter.update(self._sense(t, states[i], tol))
            if i < t_eval.size - 1:
                self._record(t, states[i], _torque_at(t, pieces, tol))
            previous = t
        self.state = states[-1].copy()
        self.nav = self._navigator(self.nav, t_k, t_k1, pieces)

    def _command(self, t_k: float) -> np.ndarray:
        """Compute the command at ``t_k``; return the torque the actuators apply over this period."""
        committed = self._pending if self._delayed else np.zeros(2)
        if self.controller is None:
            self.command = np.zeros(2)
        else:
            disturbance = self._filter.x[self._filter.torque]
            self.command = self.actuators.saturate(self.controller.command(t_k, self.nav, disturbance, committed))
        self._pending = self.command
        return committed if self._delayed else self.command

    def _actuate(self, command: np.ndarray, t_k: float, t_k1: float, tol: float) -> list:
        """The actuators' constant torque pieces ``(t0, t1, M)`` tiling ``[t_k, t_k1]``."""
        pieces = [(a, min(b, t_k1), m) for a, b, m in self.actuators.pieces(command, t_k) if a < t_k1 - tol]
        pieces[-1] = (pieces[-1][0], t_k1, pieces[-1][2])
        return pieces

    def _row_times(self, t_k: float, t_k1: float, pieces, tol: float) -> list[float]:
        """Rows in ``[t_k, t_k1)``: the control time, the torque switches and the sample times."""
        inner = {t_k} | {a for a, _b, _m in pieces}
        for grid in self._samples.values():
            lo, hi = np.searchsorted(grid, [t_k - tol, t_k1 - tol])
            inner |= {float(v) for v in grid[lo:hi]}
        times = sorted(inner)
        return [t for i, t in enumerate(times) if i == 0 or t - times[i - 1] > tol]

    def _propagate(self, pieces, t_k: float, t_k1: float, t_eval: np.ndarray) -> np.ndarray:
        """Truth states at ``t_eval``: the plant under its disturbance plus the applied pieces."""
        loads = overlay(self.plant.schedule, _control_rows(pieces), start=t_k, end=t_k1)
        states = truth.propagate_schedule(
            tuple(self.state), self.plant.body, loads, t_eval, burn=self._burn, **self.truth_options
        )
        states = np.asarray(states.stack())
        if not np.all(np.isfinite(states)):
            raise ModelError(f"the truth plant state is not finite in [{t_k}, {t_k1}] s")
        return states

    def _sense(self, t: float, state: np.ndarray, tol: float) -> dict:
        """Samples of every sensor due at ``t``, drawn in the order gyro, attitude, velocity."""
        values = {}
        for kind in self.sensors.kinds:
            if _in(self._samples[kind], t, tol):
                values.update(zip(self.sensors.columns(kind), self.sensors.measure(kind, state, self.rng)[0]))
        return values

    def _record(self, t: float, state: np.ndarray, applied) -> None:
        f = self._filter
        self.recorder.record(t, state, f.x, f.P, self.nav, self.command, applied)

    def run(self, progress: Progress | None = None, *, uncontrolled: bool = True) -> ClosedLoopResult:
        """Fly the remaining periods and return the result.

        Parameters
        ----------
        progress : callable, optional
            ``progress("periods", done, total)`` after each period
            (:mod:`spinaxis.progress`).
        uncontrolled : bool, default True
            Also integrate the plant without control, for the reduction factors.

        Returns
        -------
        ClosedLoopResult
        """
        while not self.done:
            self.step()
            report(progress, "periods", self.k, self.periods)
        return self.result(uncontrolled=uncontrolled)

    def result(self, *, uncontrolled: bool = True) -> ClosedLoopResult:
        """The recorded rows and the figures of merit of the finished run.

        Parameters
        ----------
        uncontrolled : bool, default True
            Also integrate the plant without control, for the reduction factors.

        Returns
        -------
        ClosedLoopResult

        Raises
        ------
        RuntimeError
            If periods remain to be flown.
        ModelError
            If a terminal metric is not finite.
        """
        if not self.done:
            raise RuntimeError(f"the closed loop has flown {self.k} of its {self.periods} periods")
        rows = self.recorder.arrays()
        first, last = rows["truth"][0], rows["truth"][-1]
        body = self.plant.body_at(self.duration)  # the nutation angle with the plant's inertias at the end
        free = Metrics.from_states(first, self._free_flight(first), body) if uncontrolled else None
        result = ClosedLoopResult(
            controller=self.settings.controller,
            **rows,
            estimate_names=tuple(self._filter.names),
            control_times=self.control_times,
            truth_body=self.plant.body,
            truth_schedule=self.plant.schedule,
            truth_burn=self._burn,
            settings=self.settings,
            metrics=Metrics.from_states(first, last, body),
            uncontrolled=free,
            nees_final=self._nees(rows["estimate"][-1], last),
            wall_time_s=self.wall_time_s,
            controller_summary=None if self.controller is None else self.controller.summary(),
        )
        result.check_finite()
        return result

    def _free_flight(self, first: np.ndarray) -> np.ndarray:
        """Final truth state of the plant flown from ``first`` without control."""
        t = np.array([0.0, self.duration])
        states = truth.propagate_schedule(
            tuple(first), self.plant.body, self.plant.schedule, t, burn=self._burn, **self.truth_options
        )
        return np.asarray(states.stack())[-1]

    def _nees(self, estimate: np.ndarray, state: np.ndarray) -> float:
        """NEES of the final estimate against the plant's final state, disturbance and gyro bias."""
        torque = self.plant.schedule[-1][2]  # the disturbance at t = duration
        e = estimate - self._navigator.estimated_quantities(state, self.duration, torque, self.sensors.bias)
        return float(e @ np.linalg.solve(self._filter.P, e))


def closed_loop(
    scenario: Scenario,
    controller: str | None = None,
    *,
    uncontrolled: bool = True,
    progress: Progress | None = None,
    **options: Any,
) -> ClosedLoopResult:
    """Fly a scenario in closed loop against its ``[truth]`` plant.

    Builds a :class:`ClosedLoop`, flies every period and returns its result.

    Parameters
    ----------
    scenario, controller
        As for :class:`ClosedLoop`: the scenario (model, plant, sensors,
        estimator, control bounds and ``[loop]``) and the controller
        overriding ``loop.controller``.
    uncontrolled : bool, default True
        Also integrate the plant without control, for the reduction factors.
    progress : callable, optional
        ``progress("periods", done, total)`` after each control period
        (:mod:`spinaxis.progress`).
    **options
        The keywords of :class:`ClosedLoop`: ``seed``, ``rng``,
        ``profile``, ``truth_options``, ``mpc_options`` and ``[loop]`` keys
        overriding the scenario's (``control_rate``, ``horizon``,
        ``min_impulse``, ``delay``, scales).

    Returns
    -------
    ClosedLoopResult
        Attributes ``metrics`` (true terminal metrics), ``uncontrolled``,
        ``reduction``, ``control_effort_Nms``, ``peak_torque_Nm``,
        ``nees_final``, ``lqr`` (poles, margins), ``mpc`` (QP statistics)...;
        its ``to_dict()`` is ``summary.json``.

    Raises
    ------
    ScenarioError
        A bad ``[loop]``/``[truth]`` value (the field is named).
    ModelError
        A non-finite command or state, or a failed integration.
    """
    return ClosedLoop(scenario, controller, **options).run(progress, uncontrolled=uncontrolled)
