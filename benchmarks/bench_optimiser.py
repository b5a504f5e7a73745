#!/usr/bin/env python
"""Benchmark of the torque-profile optimiser.

Measured in one run, on the constant-mass example (the seed's 60 s burn as
constant loads) and on the burning default scenario (docs/theory/burn.md: 12 kN for
57 s with a 3 s tail-off, inertias and mass falling, jet damping), effort
cost, the default tolerances coning 1e-5 rad/s, drift 1e-3 m/s, pointing
1e-4 rad:

0. **The burn: closed form vs multiple shooting, 40 segments.**
   :func:`spinaxis.controllers.design.optimise` on the burning default (the
   burn predictor's exact affine map, IPOPT) against multiple shooting over
   the time-varying linearised equations of the burning body
   (:func:`spinaxis.controllers.design.shooting.burning_integrator`, CVODES,
   IPOPT), both from scratch.  Goal: at least 100x faster, same optimum
   (cost to 1e-6 relative).
1. **Closed form vs multiple shooting, 40 segments** (constant mass).
   :func:`spinaxis.controllers.design.optimise` (closed-form predictor, IPOPT)
   against :func:`spinaxis.controllers.design.shooting.solve_multiple_shooting`
   (CVODES over the linearised equations, IPOPT), both from scratch
   (transcription included; the closed form's per-piece CasADi functions
   are rebuilt, caches cleared).  Goal: at least 100x faster, same optimum
   (cost to 1e-6 relative).
2. **Scaling at 10, 40 and 160 segments**, the same pair.  With 10 segments
   each segment lasts 6 s = 12 half spin periods, so the body-fixed torques
   cannot steer the inertial drift or pointing (the optimiser says so); the
   scaling rows therefore constrain the coning only (1e-5 rad/s), which is
   feasible at every size.
3. **QP path vs IPOPT** on the problem of 1 (closed form both): the convex
   path (sequential QP through ``casadi.conic``/daqp) against IPOPT, cold
   (first call) and warm (per-piece functions cached).
4. **The QP path against the bare solve of its condensed form**, 40
   segments: ``optimise(..., solver="qp", verify=False)`` (transcription
   plus solve, warm) against the same sequential-QP algorithm run on the
   condensed matrices ``H, c, J`` built beforehand
   (:func:`spinaxis.controllers.design.qp.sequential_qp`, nothing of spinaxis in
   the timed call), and, for scale, against one single conic QP solve of
   the final subproblem.  Goal: within 5x of the bare condensed solve.

Times are the best of k runs of :func:`time.perf_counter`.  The script
prints a table and the ratios with PASS/FAIL and writes JSON; nothing fails
on a slow machine unless ``--strict``.

Usage::

    python benchmarks/bench_optimiser.py                 # full run (a few minutes)
    python benchmarks/bench_optimiser.py --quick --out tmp/optimiser.json
"""

from __future__ import annotations

import importlib
import sys
import time
from pathlib import Path

import casadi
import numpy as np
from _harness import best_of, machine_meta, run_main

from spinaxis import default_scenario, example_scenario
from spinaxis.scenario import CONSTANT_MASS_TOML, DEFAULT_SCENARIO_TOML, loads_scenario

optimiser = importlib.import_module("spinaxis.controllers.design.optimise")
problem_module = importlib.import_module("spinaxis.controllers.design.problem")
predictors = importlib.import_module("spinaxis.controllers.design.predictors")
transcription = importlib.import_module("spinaxis.controllers.design.transcription")
solvers = importlib.import_module("spinaxis.controllers.design.solvers")
qp_module = importlib.import_module("spinaxis.controllers.design.qp")
shooting = importlib.import_module("spinaxis.controllers.design.shooting")

#: Segments of the headline comparison and of the scaling study.
HEADLINE_SEGMENTS = 40
SCALING_SEGMENTS = (10, 40, 160)
SCALING_TERMINAL = {"coning": 1e-5}
#: ``--quick``: a 6 s horizon with 4 segments (1.5 s each, as in the full run;
#: the fewest with which the three default tolerances can be met at 1.5 s per
#: segment): the shooting baseline, most of the smoke run, grows in cost
#: with the horizon it integrates and with the segments.
QUICK_DURATION = 6.0
QUICK_SEGMENTS = 4
QUICK_SCALING_SEGMENTS = (QUICK_SEGMENTS,)

#: Goals.
SPEEDUP_GOAL = 100.0
CONDENSED_GOAL = 5.0
SAME_OPTIMUM_RTOL = 1e-6

DEFAULT_OUT = Path(__file__).resolve().parent / "results" / "optimiser.json"


#: The cached closed-form pieces and maps of the predictors.
CACHED = (
    "segment_map",
    "segment_jacobian_map",
    "free_time_segment_map",
    "_step_response",
    "_condensed_cached",
    "_burning_condensed_cached",
)


def clear_caches():
    """Forget the per-piece closed-form CasADi functions and the condensed maps (a cold start)."""
    for name in CACHED:
        getattr(predictors, name).cache_clear()


def compare_with_shooting(scenario, segments, terminal=None, repeats=1):
    """Closed form (cold) against multiple shooting on one problem.

    Parameters
    ----------
    scenario : Scenario
    segments : int
    terminal : dict, optional
        Tolerances (default: the scenario's).
    repeats : int
        Timed repeats of the closed form (the baseline runs once).

    Returns
    -------
    dict
        Times (s), costs, relative cost difference, iterations, ratio.
    """
    overrides = {"segments": segments}
    if terminal is not None:
        overrides["terminal"] = terminal

    def closed():
        clear_caches()
        return optimiser.optimise(scenario, verify=False, **overrides)

    closed_s, closed_result = best_of(closed, repeats)
    problem = problem_module.design_problem(scenario, **overrides)
    start = time.perf_counter()
    baseline = shooting.solve_multiple_shooting(problem)
    shooting_s = time.perf_counter() - start
    cost = closed_result.cost
    return {
        "segments": segments,
        "terminal": dict(problem.tolerances),
        "closed_form_s": closed_s,
        "closed_form_iterations": closed_result.iterations,
        "closed_form_cost": cost,
        "shooting_s": shooting_s,
        "shooting_build_s": baseline["build_time_s"],
        "shooting_iterations": baseline["iterations"],
        "shooting_status": baseline["status"],
        "shooting_variables": baseline["n_variables"],
        "shooting_cost": baseline["cost"],
        "cost_relative_difference": abs(baseline["cost"] - cost) / abs(cost),
        "max_torque_difference_N_m": float(np.max(np.abs(baseline["torques"] - closed_result.decision))),
        "speedup": shooting_s / closed_s,
    }


def qp_against_ipopt(scenario, segments, repeats):
    """Cold and warm wall times of the two solvers on the same closed-form problem."""
    rows = {}
    for solver in ("ipopt", "qp"):
        clear_caches()
        start = time.perf_counter()
        optimiser.optimise(scenario, verify=False, solver=solver, segments=segments)
        cold_s = time.perf_counter() - start
        warm_s, warm = best_of(
            lambda solver=solver: optimiser.optimise(scenario, verify=False, solver=solver, segments=segments), repeats
        )
        rows[solver] = {
            "cold_s": cold_s,
            "warm_s": warm_s,
            "solve_s": warm.solve_time_s,
            "iterations": warm.iterations,
            "cost": warm.cost,
            "solver": warm.solver,
        }
    rows["ipopt_over_qp_warm"] = rows["ipopt"]["warm_s"] / rows["qp"]["warm_s"]
    rows["ipopt_over_qp_cold"] = rows["ipopt"]["cold_s"] / rows["qp"]["cold_s"]
    rows["cost_relative_difference"] = abs(rows["ipopt"]["cost"] - rows["qp"]["cost"]) / abs(rows["qp"]["cost"])
    return rows


def condensed_floor(scenario, segments, repeats):
    """The QP path against the bare sequential-QP solve of the condensed matrices."""
    full_s, full = best_of(lambda: optimiser.optimise(scenario, verify=False, solver="qp", segments=segments), repeats)
    problem = problem_module.design_problem(scenario, segments=segments)
    tr = transcription.transcribe(problem)
    qp = qp_module.condensed_qp(tr)  # the condensed matrices, built before the timing
    options = solvers.QP_SOLVERS["daqp"]
    bare_s, bare = best_of(lambda: qp_module.sequential_qp(qp, qp_solver="daqp", qp_options=options), repeats)

    # One conic QP: the final subproblem (Lagrangian Hessian and linearised
    # tolerances at the optimum), solved from scratch.
    x = bare["x"]
    mu = bare["lam_g"][: len(bare["names"])]
    values, grads, _, curv = qp_module._cones(qp, x, None, mu)
    n = x.shape[0]
    H = np.diag(qp.hessian) + curv
    H = 0.5 * (H + H.T) + 1e-12 * np.eye(n)
    norms = np.linalg.norm(grads, axis=1)
    A = grads / norms[:, None]
    conic = casadi.conic(
        "final_subproblem",
        "daqp",
        {"h": casadi.DM.ones(n, n).sparsity(), "a": casadi.DM.ones(*A.shape).sparsity()},
        dict(options, error_on_fail=False),
    )
    single_s, _ = best_of(
        lambda: conic(h=H, g=qp.hessian * x, a=A, lba=-np.inf, uba=-values / norms, lbx=qp.lbx - x, ubx=qp.ubx - x),
        max(repeats, 20),
    )
    return {
        "segments": segments,
        "qp_path_s": full_s,
        "qp_path_solve_s": full.solve_time_s,
        "bare_condensed_s": bare_s,
        "bare_condensed_qp_solves": bare["iterations"],
        "single_qp_s": single_s,
        "ratio_to_bare_condensed": full_s / bare_s,
        "ratio_to_single_qp": full_s / single_s,
        "cost": full.cost,
        "bare_cost": 0.5 * float(bare["x"] @ (qp.hessian * bare["x"])) * tr.cost_scale,
    }


def _speedup_goal(row):
    """The goal of a closed-form-versus-shooting row: the speed-up, at the same optimum."""
    same = row["cost_relative_difference"] <= SAME_OPTIMUM_RTOL
    return {
        "segments": row["segments"],
        "measured": row["speedup"],
        "goal": SPEEDUP_GOAL,
        "same_optimum": same,
        "pass": bool(row["speedup"] >= SPEEDUP_GOAL and same),
    }


def run(quick=False):
    """Measure everything and return a JSON-ready dict.

    Parameters
    ----------
    quick : bool, default False
        A :data:`QUICK_DURATION` horizon with :data:`QUICK_SEGMENTS`
        segments and single repeats (a smoke run); the goals are then not
        meaningful.

    Returns
    -------
    dict
        Keys ``meta``, ``settings``, ``burn_vs_shooting``,
        ``closed_form_vs_shooting``, ``scaling``, ``qp_vs_ipopt``,
        ``condensed_floor`` and ``goals``.
    """
    if quick:
        shorter = f"duration = {QUICK_DURATION} "
        scenario = loads_scenario(CONSTANT_MASS_TOML.replace("duration = 60.0 ", shorter))
        burning = loads_scenario(DEFAULT_SCENARIO_TOML.replace("duration = 60.0 ", shorter))
        headline, sizes, repeats = QUICK_SEGMENTS, QUICK_SCALING_SEGMENTS, 1
    else:
        scenario, burning = example_scenario("constant-mass"), default_scenario()
        headline, sizes, repeats = HEADLINE_SEGMENTS, SCALING_SEGMENTS, 3
    optimiser.optimise(scenario, verify=False, segments=headline)  # imports and CasADi plugins loaded
    burn = compare_with_shooting(burning, headline, repeats=repeats)
    head = compare_with_shooting(scenario, headline, repeats=repeats)
    scaling = [compare_with_shooting(scenario, n, terminal=SCALING_TERMINAL, repeats=repeats) for n in sizes]
    versus = qp_against_ipopt(scenario, headline, repeats=max(repeats, 5))
    floor = condensed_floor(scenario, headline, repeats=max(repeats, 10))
    goals = {
        "speedup_vs_shooting_burn": _speedup_goal(burn),
        "speedup_vs_shooting": _speedup_goal(head),
        "qp_path_vs_bare_condensed": {
            "segments": headline,
            "measured": floor["ratio_to_bare_condensed"],
            "goal": CONDENSED_GOAL,
            "pass": bool(floor["ratio_to_bare_condensed"] <= CONDENSED_GOAL),
        },
    }
    return {
        "meta": machine_meta(quick, casadi=casadi.__version__),
        "settings": {
            "scenario": "constant-mass" if not quick else f"constant-mass, duration {QUICK_DURATION} s",
            "burn_scenario": "default (burning)" if not quick else f"default (burning), duration {QUICK_DURATION} s",
            "cost": "effort",
            "tolerances": dict(problem_module.design_problem(scenario).tolerances),
            "ipopt": {k: v for k, v in solvers.IPOPT_OPTIONS.items() if k.startswith("ipopt.")},
            "integrator": "cvodes",
            "integrator_options": shooting.INTEGRATOR_OPTIONS["cvodes"],
            "qp_plugin": "daqp",
            "repeats": repeats,
        },
        "burn_vs_shooting": burn,
        "closed_form_vs_shooting": head,
        "scaling": scaling,
        "qp_vs_ipopt": versus,
        "condensed_floor": floor,
        "goals": goals,
    }


def report(data):
    """Human-readable table of :func:`run`'s result."""
    lines = ["closed form (IPOPT) vs multiple shooting (CVODES + IPOPT), cold, same problem:"]
    lines.append(
        f"  {'plant':<13} {'segments':>8} {'terminal':<28} {'closed s':>10} {'shooting s':>11} {'speedup':>9} "
        f"{'cost rel diff':>14}"
    )
    rows = [("burning", data["burn_vs_shooting"])]
    rows += [("constant mass", row) for row in [data["closed_form_vs_shooting"]] + data["scaling"]]
    for plant, row in rows:
        terminal = ",".join(sorted(row["terminal"]))
        lines.append(
            f"  {plant:<13} {row['segments']:>8} {terminal:<28} {row['closed_form_s']:>10.4f} "
            f"{row['shooting_s']:>11.3f} {row['speedup']:>8.0f}x {row['cost_relative_difference']:>14.1e}"
        )
    v = data["qp_vs_ipopt"]
    lines.append(
        f"QP path vs IPOPT ({data['closed_form_vs_shooting']['segments']} segments): cold {v['qp']['cold_s']:.4f} s vs "
        f"{v['ipopt']['cold_s']:.4f} s, warm {v['qp']['warm_s']:.4f} s vs {v['ipopt']['warm_s']:.4f} s "
        f"(IPOPT/QP {v['ipopt_over_qp_warm']:.1f}x warm); cost rel diff {v['cost_relative_difference']:.1e}"
    )
    f = data["condensed_floor"]
    lines.append(
        f"QP path {f['qp_path_s'] * 1e3:.2f} ms vs bare condensed sequential QP {f['bare_condensed_s'] * 1e3:.2f} ms "
        f"({f['bare_condensed_qp_solves']} QP solves): {f['ratio_to_bare_condensed']:.2f}x; "
        f"vs one conic QP {f['single_qp_s'] * 1e3:.3f} ms: {f['ratio_to_single_qp']:.1f}x"
    )
    for name, goal in data["goals"].items():
        lines.append(
            f"goal {name}: measured {goal['measured']:.3g} (goal {goal['goal']:g}) {'PASS' if goal['pass'] else 'FAIL'}"
        )
    return "\n".join(lines)


def main(argv=None):
    """Command line: ``[--quick] [--out JSON] [--strict]``."""
    return run_main(
        argv,
        description=__doc__.split("\n\n")[0],
        quick_help=f"smoke run ({QUICK_DURATION:g} s horizon, {QUICK_SEGMENTS} segments)",
        default_out=DEFAULT_OUT,
        run=run,
        report=report,
    )


if __name__ == "__main__":
    sys.exit(main())
