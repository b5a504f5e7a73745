"""``optimise(scenario)``: design the torque profile, then check it on the truth model.

:func:`optimise` runs named stages (:class:`_Design`):

1. **solve** the closed-form transcription
   (:mod:`~spinaxis.controllers.design.transcription`; no numerical
   integration inside the problem), from a warm start when one is given; in
   pulse mode from the starts of :mod:`~spinaxis.controllers.design.pulses`;
2. **verify**: the profile, added to the scenario's disturbance loads, is
   re-run on the nonlinear truth model
   (:mod:`~spinaxis.controllers.design.verification`), with truth-model
   corrections when it misses a tolerance;
3. **compare** with the uncontrolled truth run and, in a robust design,
   with the design for the nominal body alone (what robustness costs);
4. the typed :class:`OptimisationResult`, whose :meth:`~OptimisationResult.to_dict`
   is the ``summary.json`` of ``spinaxis optimise``.

``verify=False`` skips stages 2 and the truth run of 3, so the solve alone
can be timed.

A scenario with ``[propulsion]`` is designed on the burn: the predictor is
the burn's closed form (:mod:`spinaxis.burn`, exactly affine in the control
torques) and the truth model integrates the burning body (docs/theory/burn.md).

Truth-model correction
    The closed form is a small-angle solution; its terminal drift differs
    from the truth model's by about 1 % of the 1e-3 m/s tolerance on the
    constant-mass example and by about 40 % of it on the burning default
    (the uncontrolled pointing is larger), more when the angles are larger.
    The constraints therefore use ``(1 - margin)`` times each tolerance, and when the truth model still misses one, the
    problem is solved again with the terminal state shifted by the
    truth-minus-closed-form difference of the last profile (a constant
    parameter of the NLP: still no integration inside the problem), at most
    ``corrections`` times.  A profile whose truth-model metrics miss a
    tolerance at a case of the problem is never returned:
    :class:`OptimisationError` is raised.

Burn-time interval
    With ``[control.robust] burn_time``, the cases are burn-time samples
    finer than the nutation phase at burnout turns
    (:func:`~spinaxis.controllers.design.problem.burn_time_samples`), and
    the verification also flies the profile at burn-time errors between
    them (:func:`~spinaxis.controllers.design.verification.interval_check`).
    :attr:`OptimisationResult.worst_verified` is the worst case over both,
    and :attr:`OptimisationResult.met` says whether it meets the
    tolerances; ``spinaxis optimise`` exits with status 3 when it does not.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any

import numpy as np

from spinaxis.errors import ModelError
from spinaxis.progress import Progress
from spinaxis.scenario import Scenario

from . import verification
from .decisions import decode, profile_integrals, segment_torques
from .diagnostics import check, verification_error
from .errors import OptimisationError
from .problem import COST_UNITS, DesignProblem, design_problem
from .pulses import fuel_seed, pulses_from_profile, surrogate_starts
from .solvers import solve_transcription
from .transcription import Transcription, transcribe
from .verification import TerminalMetrics, misses, terminal_metrics

__all__ = ["BodyResult", "OptimisationResult", "optimise"]


@dataclasses.dataclass(frozen=True)
class BodyResult:
    """The terminal metrics of one body of the problem (a corner of a robust design).

    Attributes
    ----------
    body : str
        ``"nominal"`` or the case's label (``"D1+ D2- D3+"``, ``"burn-3%, t = 58.2 s"``).
    inertia : tuple of 3 float
        ``D1, D2, D3``, kg m^2 (at ignition with a burn).
    lam : float
        Effective axial momentum, N m s.
    predicted : TerminalMetrics
        Closed form, disturbance plus profile.
    verified : TerminalMetrics or None
        Truth model, disturbance plus profile (None without verification).
    uncontrolled : TerminalMetrics or None
        Truth model, disturbance only (None without verification).
    time : float or None
        When the metrics are taken, s (``time.duration``, or a burn-time
        corner's burnout).
    burn_time : float or None
        Relative burn-time change of the corner; None when the burn time is
        not dispersed.
    """

    body: str
    inertia: tuple[float, float, float]
    lam: float
    predicted: TerminalMetrics
    verified: TerminalMetrics | None = None
    uncontrolled: TerminalMetrics | None = None
    time: float | None = None
    burn_time: float | None = None

    def to_dict(self) -> dict[str, Any]:
        """The entry of ``summary["robust"]["cases"]``.

        Returns
        -------
        dict
            ``body``, ``inertia``, ``lam`` and the ``predicted``,
            ``verified`` and ``uncontrolled`` metric dicts (or None); with a
            dispersed burn time also ``time`` (s) and ``burn_time``.
        """
        out = {
            "body": self.body,
            "inertia": list(self.inertia),
            "lam": self.lam,
            "predicted": self.predicted.to_dict(),
            "verified": _as_dict(self.verified),
            "uncontrolled": _as_dict(self.uncontrolled),
        }
        if self.burn_time is not None:
            out.update(time=self.time, burn_time=self.burn_time)
        return out


def _as_dict(metrics: TerminalMetrics | None) -> dict[str, float] | None:
    return None if metrics is None else metrics.to_dict()


@dataclasses.dataclass(frozen=True, eq=False)
class OptimisationResult:
    """The designed torque profile and its key figures.

    Attributes
    ----------
    profile : ndarray, shape (n, 4)
        Rows ``t_start, t_end, M1, M2`` (s, s, N m, N m): the control torque
        only, without the disturbance; the rows tile ``[0, duration]``.
        Pulse mode writes its pulses (and the gaps between them) as rows.
    problem : DesignProblem
        The problem that was solved.
    decision : ndarray
        Torques per segment and axis (N m), or the pulse switching times (s).
    solver : str
        ``"ipopt"`` or ``"qp (<plugin>)"``.
    status : str
        Return status of the last solve.
    iterations : int
        Solver iterations (QP solves on the QP path), corrections included.
    wall_time_s : float
        Wall time of the design (problem, transcription and solves; the
        truth-model checks excluded), s.
    solve_time_s : float
        Time inside the solvers, s.
    corrections : int
        Truth-model corrections made.
    bodies : tuple of BodyResult
        Every case of the problem, nominal first.
    pulses : list of dict or None
        Pulse mode: ``{"axis", "t_on", "t_off", "torque"}`` per pulse.
    nominal_cost : float or None
        Robust design: the cost of the design for the nominal body alone
        (same predictor and settings, no truth-model correction), in
        :attr:`cost_unit`; None otherwise.
    solver_state : dict
        Scaled solution and multipliers, used by ``warm_start``.
    validity : spinaxis.validity.Validity or None
        The small-angle models' estimate of their own error on the designed
        run of the nominal body (None without verification); a
        :class:`~spinaxis.errors.ValidityWarning` names a flagged quantity.
    interval : IntervalCheck or None
        With a dispersed burn time and verification: the truth-model
        metrics across the whole burn-time interval
        (:func:`~spinaxis.controllers.design.verification.interval_check`).
    """

    profile: np.ndarray
    problem: DesignProblem
    decision: np.ndarray
    solver: str
    status: str
    iterations: int
    wall_time_s: float
    solve_time_s: float
    corrections: int
    bodies: tuple[BodyResult, ...]
    pulses: list | None = None
    nominal_cost: float | None = None
    solver_state: dict = dataclasses.field(default_factory=dict, repr=False)
    validity: Any = None
    interval: Any = None

    @property
    def predicted(self) -> TerminalMetrics:
        """Closed-form terminal metrics of the nominal body."""
        return self.bodies[0].predicted

    @property
    def verified(self) -> TerminalMetrics | None:
        """Truth-model terminal metrics of the nominal body (None without verification)."""
        return self.bodies[0].verified

    @property
    def uncontrolled(self) -> TerminalMetrics | None:
        """Truth-model terminal metrics of the nominal body without control (None without verification)."""
        return self.bodies[0].uncontrolled

    @property
    def corners(self) -> list[BodyResult]:
        """Robust design: every case (nominal first); otherwise empty."""
        return list(self.bodies) if self.problem.robust else []

    @property
    def worst_predicted(self) -> TerminalMetrics:
        """Largest closed-form value of each metric over the bodies."""
        return TerminalMetrics.worst([b.predicted for b in self.bodies])

    @property
    def worst_verified(self) -> TerminalMetrics | None:
        """Largest truth-model value of each metric over the bodies and, with a dispersed burn
        time, over the burn-time interval (:attr:`interval`); None without verification."""
        if self.verified is None:
            return None
        flown = [b.verified for b in self.bodies]
        if self.interval is not None:
            flown += list(self.interval.metrics)
        return TerminalMetrics.worst(flown)

    @property
    def met(self) -> bool | None:
        """True when :attr:`worst_verified` meets every tolerance (None without verification)."""
        worst = self.worst_verified
        if worst is None:
            return None
        return all(worst[name] <= tol for name, tol in self.problem.tolerances.items())

    @property
    def effort(self) -> float:
        """``integral M1^2 + M2^2 dt`` of the profile, N^2 m^2 s."""
        return profile_integrals(self.profile)[0]

    @property
    def impulse(self) -> float:
        """``integral |M1| + |M2| dt`` of the profile, N m s."""
        return profile_integrals(self.profile)[1]

    @property
    def cost(self) -> float:
        """The cost of :attr:`DesignProblem.cost` (effort or impulse), in :attr:`cost_unit`."""
        return self.effort if self.problem.cost == "effort" else self.impulse

    @property
    def cost_unit(self) -> str:
        """Unit of :attr:`cost`."""
        return COST_UNITS[self.problem.cost]

    @property
    def robustness_cost(self) -> float | None:
        """Robust design: :attr:`cost` over :attr:`nominal_cost` (what robustness costs); else None."""
        if self.nominal_cost is None or self.nominal_cost <= 0.0:
            return None
        return self.cost / self.nominal_cost

    def schedule(self) -> list:
        """Kernel schedule of disturbance plus control (:func:`spinaxis.model.overlay`).

        Returns
        -------
        list of (t_start, t_end, load6)
            s, s and N m, N, over ``[0, duration]``; the same for every body
            of a robust problem (a burn's thrust is added by the kernels).
        """
        return self.problem.schedule(0, self.profile)

    @property
    def summary(self) -> dict[str, Any]:
        """:meth:`to_dict`: the content of ``summary.json``."""
        return self.to_dict()

    def to_dict(self) -> dict[str, Any]:
        """The summary of ``spinaxis optimise`` (``summary.json``).

        Returns
        -------
        dict
            ``solver``, ``status``, ``iterations``, ``wall_time_s``,
            ``cost`` and the terminal metrics ``predicted``, ``verified``
            and ``uncontrolled`` of the nominal body, ``solve_time_s``,
            ``cost_kind``, ``cost_unit``, ``mode``, ``segments``,
            ``pulses``, ``axes``, ``max_torque``, ``impulse_budget``,
            ``impulse``, ``tolerances``, ``margin``, ``corrections``; with
            a burn ``burn`` (``burnout_s``, ``propellant_kg``,
            ``predictor``); in robust mode ``robust`` (``cases``,
            ``worst_predicted``, ``worst_verified`` (over the cases and the
            burn-time interval), ``met`` (:attr:`met`), ``interval``
            (:meth:`~spinaxis.controllers.design.verification.IntervalCheck.to_dict`,
            None when the burn time is not dispersed or without
            verification), ``nominal_cost`` and ``robustness_cost``, the
            ratio of the costs); after a verification ``validity``
            (:meth:`spinaxis.validity.Validity.to_dict`).
        """
        problem = self.problem
        summary: dict[str, Any] = {
            "solver": self.solver,
            "status": self.status,
            "iterations": int(self.iterations),
            "wall_time_s": float(self.wall_time_s),
            "cost": self.cost,
            "predicted": self.predicted.to_dict(),
            "verified": _as_dict(self.verified),
            "uncontrolled": _as_dict(self.uncontrolled),
            "solve_time_s": float(self.solve_time_s),
            "cost_kind": problem.cost,
            "cost_unit": self.cost_unit,
            "mode": problem.mode,
            "segments": problem.segments if problem.mode == "segments" else None,
            "pulses": problem.pulses if problem.mode == "pulses" else None,
            "axes": list(problem.axes),
            "max_torque": list(problem.max_torque),
            "impulse_budget": problem.impulse_budget,
            "impulse": self.impulse,
            "tolerances": dict(problem.tolerances),
            "margin": problem.margin,
            "corrections": int(self.corrections),
        }
        if problem.motor is not None:
            summary["burn"] = {
                "burnout_s": problem.motor.burnout,
                "propellant_kg": problem.motor.propellant_mass(),
                "predictor": "spinaxis.burn (adiabatic closed form, exact affine map in the torques)",
            }
        if self.validity is not None:
            summary["validity"] = self.validity.to_dict()
        if problem.robust:
            summary["robust"] = {
                "cases": [b.to_dict() for b in self.bodies],
                "worst_predicted": self.worst_predicted.to_dict(),
                "worst_verified": _as_dict(self.worst_verified),
                "met": self.met,
                "interval": None if self.interval is None else self.interval.to_dict(),
                "nominal_cost": self.nominal_cost,
                "robustness_cost": self.robustness_cost,
            }
        return summary


# ---------------------------------------------------------------------------
# Warm starts
# ---------------------------------------------------------------------------


def _warm_profile(warm_start) -> np.ndarray:
    if isinstance(warm_start, OptimisationResult):
        return warm_start.profile
    profile = np.asarray(warm_start, dtype=float)
    if profile.ndim != 2 or profile.shape[1] != 4 or profile.shape[0] < 1:
        raise ModelError(
            f"warm_start: needs an OptimisationResult or rows t_start, t_end, M1, M2 (got shape {profile.shape})"
        )
    if not np.all(np.isfinite(profile)):
        raise ModelError("warm_start: the profile must be finite")
    return profile


def _segment_start(problem: DesignProblem, tr: Transcription, warm_start):
    """Scaled initial guess (and multipliers when the problem is the same) from a warm start."""
    if warm_start is None:
        return None, None, None
    if isinstance(warm_start, OptimisationResult) and warm_start.problem == problem and warm_start.solver_state:
        st = warm_start.solver_state
        if st["x"].shape == tr.x0.shape:
            return st["x"], st["lam_x"], st["lam_g"]
    return tr.scaled(segment_torques(problem, _warm_profile(warm_start))), None, None


def _pulse_candidates(problem: DesignProblem, warm_start, ipopt_options, progress) -> list[tuple[list, np.ndarray]]:
    """Starts of the pulse NLP, best first (see :mod:`spinaxis.controllers.design.pulses`)."""
    if isinstance(warm_start, OptimisationResult) and warm_start.pulses is not None:
        if warm_start.problem.axes == problem.axes and warm_start.problem.pulses == problem.pulses:
            K = problem.pulses
            signs = [
                [1.0 if p["torque"] > 0 else -1.0 for p in warm_start.pulses[j * K : (j + 1) * K]]
                for j in range(len(problem.axes))
            ]
            return [(signs, np.array([[p["t_on"], p["t_off"]] for p in warm_start.pulses]).ravel())]
    seeds = []
    if warm_start is not None:
        seeds.append(pulses_from_profile(problem, _warm_profile(warm_start)))
    seeds.append(fuel_seed(problem, ipopt_options))
    return [(signs, times) for signs, times, _, _ in surrogate_starts(problem, seeds, progress=progress)]


# ---------------------------------------------------------------------------
# The stages
# ---------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class _Options:
    """The solver options of one :func:`optimise` call."""

    corrections: int
    condensed: bool
    qp_solver: str
    ipopt_options: dict | None
    truth_options: dict


class _Design:
    """One :func:`optimise` call as named stages: :meth:`solve`, :meth:`verify`,
    :meth:`compare_uncontrolled`, :meth:`result`.

    Parameters
    ----------
    problem : DesignProblem
    options : _Options
    progress : callable or None
        ``progress(stage, done, total)``.
    started : float
        :func:`time.perf_counter` when the call began (the wall time counts
        the problem set-up).
    """

    def __init__(self, problem: DesignProblem, options: _Options, progress: Progress | None, started: float):
        self.problem = problem
        self.options = options
        self.progress = progress
        self.started = started
        self.wall = 0.0
        self.iterations = 0
        self.solve_time = 0.0
        self.corrections = 0
        self.tr: Transcription | None = None
        self.out: dict = {}
        self.decision: np.ndarray | None = None
        self.profile: np.ndarray | None = None
        self.pulses: list | None = None
        self.predicted_finals: list = []
        self.predicted: list[TerminalMetrics] = []
        self.verified: list[TerminalMetrics] | None = None
        self.uncontrolled: list[TerminalMetrics] | None = None
        self.nominal_cost: float | None = None
        self.interval = None

    @property
    def _solver_options(self) -> dict | None:
        return self.options.ipopt_options if self.problem.solver == "ipopt" else None

    # -- stage 1 ------------------------------------------------------------

    def solve(self, warm_start) -> None:
        """Solve the transcription (pulses: the best start that converges)."""
        if self.problem.mode == "pulses":
            tr, out = self._solve_pulses(warm_start)
        else:
            tr, out = self._solve_segments(warm_start)
        self.wall += time.perf_counter() - self.started
        self._accept(tr, out)

    def _solve_segments(self, warm_start) -> tuple[Transcription, dict]:
        tr = transcribe(self.problem, condensed=self.options.condensed)
        x0, lam_x0, lam_g0 = _segment_start(self.problem, tr, warm_start)
        out = solve_transcription(
            tr,
            self.problem.solver,
            x0=x0,
            lam_x0=lam_x0,
            lam_g0=lam_g0,
            qp_solver=self.options.qp_solver,
            options=self._solver_options,
        )
        check(tr, out)
        return tr, out

    def _solve_pulses(self, warm_start) -> tuple[Transcription, dict]:
        failure = None
        for signs, times0 in _pulse_candidates(self.problem, warm_start, self.options.ipopt_options, self.progress):
            tr = transcribe(self.problem, signs=signs, condensed=self.options.condensed)
            out = solve_transcription(tr, "ipopt", x0=tr.scaled(times0), options=self._solver_options)
            try:
                check(tr, out)
                return tr, out
            except OptimisationError as exc:
                failure = failure or exc
        raise failure

    def _accept(self, tr: Transcription, out: dict) -> None:
        """Take a checked solve: decode it and predict its metrics.

        The closed form's final state is its exact affine map (segments) or
        the CasADi predictor (pulses); the tests check both against the
        numpy closed form on the schedule.
        """
        self.tr, self.out = tr, out
        self.iterations += out["iterations"]
        self.solve_time += out["solve_time_s"]
        self.decision, self.profile, self.pulses = decode(tr, out)
        self.predicted_finals = tr.final_states(self.decision)
        self.predicted = terminal_metrics(self.problem, self.predicted_finals)

    # -- stage 2 ------------------------------------------------------------

    def verify(self) -> None:
        """Check on the truth model; correct and solve again while a tolerance is missed."""
        while True:
            truth_finals = self._truth(self.profile, "corners")
            self.verified = terminal_metrics(self.problem, truth_finals)
            missed = misses(self.problem, self.verified)
            if not missed:
                return
            if self.corrections >= self.options.corrections:
                raise verification_error(
                    self.problem, missed[0], self.predicted, self.out["status"], self.corrections, self.result()
                )
            self._correct(truth_finals)

    def _truth(self, profile, stage: str) -> list:
        # Looked up on the module at call time, so that the truth model can be replaced.
        return verification.truth_final_states(
            self.problem, profile, progress=self.progress, stage=stage, **self.options.truth_options
        )

    def _correct(self, truth_finals) -> None:
        """Solve again with the terminal state shifted by truth minus closed form."""
        self.corrections += 1
        offsets = [t - p for t, p in zip(truth_finals, self.predicted_finals)]
        again = time.perf_counter()
        out = solve_transcription(
            self.tr,
            self.problem.solver,
            x0=self.out["x"],
            lam_x0=self.out["lam_x"],
            lam_g0=self.out["lam_g"],
            offsets=offsets,
            qp_solver=self.options.qp_solver,
            options=self._solver_options,
        )
        check(self.tr, out, f"in truth-model correction {self.corrections}")
        self.wall += time.perf_counter() - again
        self._accept(self.tr, out)

    # -- stage 3 ------------------------------------------------------------

    def compare_uncontrolled(self) -> None:
        """The truth model without control, for comparison.

        With a dispersed burn time the many burn-time samples differ little
        without control, so only the nominal body is flown; the other
        cases' ``uncontrolled`` stay None.
        """
        problem = self.problem
        sampled = any(case.burn_time not in (None, 0.0) for case in problem.cases)
        if sampled:
            problem = dataclasses.replace(problem, cases=problem.cases[:1])
        finals = verification.truth_final_states(
            problem, np.zeros((0, 4)), progress=self.progress, stage="uncontrolled", **self.options.truth_options
        )
        flown = terminal_metrics(problem, finals)
        self.uncontrolled = flown + [None] * (len(self.problem.cases) - len(flown))

    def check_interval(self) -> None:
        """With a dispersed burn time: the truth model across the whole burn-time interval."""
        self.interval = verification.interval_check(
            self.problem, self.profile, progress=self.progress, **self.options.truth_options
        )

    def compare_nominal(self) -> None:
        """Robust design: the cost of the design for the nominal body alone, for comparison.

        The same settings and predictor with only the nominal cases (a
        relaxation of the robust problem, so it is feasible when that is),
        solved from scratch and without truth-model corrections.
        """
        if not self.problem.robust:
            return
        nominal = dataclasses.replace(self.problem, cases=tuple(c for c in self.problem.cases if c.corner == "nominal"))
        if self.problem.mode == "pulses":
            tr = transcribe(nominal, signs=self.tr.signs, condensed=self.options.condensed)
            out = solve_transcription(tr, "ipopt", x0=tr.scaled(self.decision), options=self._solver_options)
        else:
            tr = transcribe(nominal, condensed=self.options.condensed)
            out = solve_transcription(
                tr, nominal.solver, qp_solver=self.options.qp_solver, options=self._solver_options
            )
        check(tr, out, "in the nominal design the robust one is compared with")
        profile = decode(tr, out)[1]
        effort, impulse = profile_integrals(profile)
        self.nominal_cost = effort if nominal.cost == "effort" else impulse

    # -- stage 4 ------------------------------------------------------------

    def result(self) -> OptimisationResult:
        """The typed result of the stages run so far."""
        problem = self.problem
        bodies = tuple(
            BodyResult(
                body=case.label,
                inertia=tuple(case.body[:3]),
                lam=case.body[3],
                predicted=self.predicted[k],
                verified=None if self.verified is None else self.verified[k],
                uncontrolled=None if self.uncontrolled is None else self.uncontrolled[k],
                time=case.time,
                burn_time=case.burn_time,
            )
            for k, case in enumerate(problem.cases)
        )
        return OptimisationResult(
            profile=self.profile,
            problem=problem,
            decision=self.decision,
            solver=self.out["solver"],
            status=self.out["status"],
            iterations=self.iterations,
            wall_time_s=self.wall,
            solve_time_s=self.solve_time,
            corrections=self.corrections,
            bodies=bodies,
            pulses=self.pulses,
            nominal_cost=self.nominal_cost,
            interval=self.interval,
            solver_state={
                "x": self.out["x"],
                "lam_x": self.out["lam_x"],
                "lam_g": self.out["lam_g"],
                "signs": self.tr.signs,
            },
        )


# ---------------------------------------------------------------------------
# The user entry point
# ---------------------------------------------------------------------------


def optimise(
    scenario: Scenario,
    verify: bool = True,
    warm_start=None,
    *,
    solver: str | None = None,
    corrections: int = 2,
    condensed: bool = True,
    qp_solver: str = "daqp",
    ipopt_options: dict | None = None,
    truth_options: dict | None = None,
    progress: Progress | None = None,
    **control: Any,
) -> OptimisationResult:
    """Design the transverse torque profile of a scenario.

    Parameters
    ----------
    scenario : spinaxis.scenario.Scenario
        Validated scenario; its ``[control]`` section (or the defaults)
        defines the problem (:mod:`spinaxis.controllers.design.settings`).
    verify : bool, default True
        Re-run the profile on the nonlinear truth model (and the
        uncontrolled case). False skips it, so the solve alone can be
        timed; ``verified`` and ``uncontrolled`` are then None.
    warm_start : OptimisationResult or array_like, optional
        A previous result (its solution and, for the same problem, its
        multipliers seed the solver) or a profile with rows
        ``t_start, t_end, M1, M2``.
    solver : {"ipopt", "qp"}, optional
        Overrides ``control.solver``.  ``"qp"``: the convex path
        (:mod:`spinaxis.controllers.design.qp`, segments mode, effort cost).
    corrections : int, default 2
        Truth-model corrections allowed when a verified metric misses its
        tolerance (module notes).
    condensed : bool, default True
        Pose the segments problem on the exact affine map of the closed
        form (see :func:`~spinaxis.controllers.design.transcription.transcribe`).
    qp_solver : str, default "daqp"
        Conic plugin of the QP path
        (:data:`~spinaxis.controllers.design.solvers.QP_SOLVERS`).
    ipopt_options : dict, optional
        Extra IPOPT options (``{"ipopt.max_iter": 100}``).
    truth_options : dict, optional
        Options of :func:`spinaxis.truth.propagate_schedule` for the verification.
    progress : callable, optional
        ``progress(stage, done, total)`` (:mod:`spinaxis.progress`):
        ``"starts"`` for the pulse-mode starts, ``"corners"`` and
        ``"uncontrolled"`` for the truth-model runs of each corner of a
        robust design (``done`` counts its cases), ``"interval"`` for the
        runs across the burn-time interval.
    **control
        Keys of ``[control]`` overriding the scenario's (``segments``,
        ``axes``, ``max_torque``, ``cost``, ``mode``, ``pulses``,
        ``impulse_budget``, ``margin``, ``terminal``, ``robust``).

    Returns
    -------
    OptimisationResult

    Raises
    ------
    ScenarioError
        A bad ``[control]`` value (the field is named), or pulse mode with a
        burn or an axial torque (``control.mode``).
    ModelError
        A bad argument.
    OptimisationError
        The solve failed or is infeasible, or the truth model misses a
        tolerance after the corrections; the message names the solver
        status and the tolerance.

    Examples
    --------
    >>> import spinaxis
    >>> from spinaxis.controllers import optimise
    >>> result = optimise(spinaxis.default_scenario())  # doctest: +SKIP
    >>> result.verified.coning <= 1e-5  # doctest: +SKIP
    True
    """
    if solver is not None:
        control["solver"] = solver
    if isinstance(corrections, bool) or not isinstance(corrections, int) or corrections < 0:
        raise ModelError(f"corrections: must be an integer >= 0, got {corrections!r}")
    started = time.perf_counter()
    problem = design_problem(scenario, **control)
    options = _Options(corrections, condensed, qp_solver, ipopt_options, dict(truth_options or {}))
    design = _Design(problem, options, progress, started)
    design.solve(warm_start)
    if verify:
        design.verify()
        design.compare_uncontrolled()
        design.check_interval()
    design.compare_nominal()
    result = design.result()
    if verify:
        result = dataclasses.replace(result, validity=_validity(scenario, result))
    return result


def _validity(scenario: Scenario, result: OptimisationResult):
    """The small-angle estimate of the designed run (nominal body), with its warning."""
    import warnings

    from spinaxis import guard, validity
    from spinaxis.errors import ValidityWarning
    from spinaxis.simulate import simulate, validity_grid

    from .verification import controlled_scenario

    flown = controlled_scenario(scenario, result)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ValidityWarning)
        run = simulate(flown, model="analytic", t=validity_grid(flown))  # refuses a diverging series
    estimate = run.validity
    validity.warn(estimate, stacklevel=3)
    # The burn predictor's truncation estimate is not in the trajectory estimate: flag it too.
    flag = guard.truncation_message(float(run.meta.get("truncation", 0.0)), estimate.threshold)
    if flag is not None:
        warnings.warn(
            ValidityWarning(f"the designed run: {flag}; check with --model numeric", ("series",)), stacklevel=3
        )
    return estimate
