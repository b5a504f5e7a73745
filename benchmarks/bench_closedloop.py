"""Benchmark the closed loop: wall time per simulated second, MPC solve times.

Runs two scenarios closed loop at 5 Hz, each with the controller disabled
(the baseline: truth plant, sensors and kf only, so the controller's own
share is visible), the LQR and the MPC, and measures

* wall time per simulated second of each loop (goal: MPC >= 20x faster
  than real time, i.e. <= 0.05 s of wall time per simulated second);
* the MPC's QP solve time per control period (median, max).

The scenarios, in the same run:

* ``constant-mass``: the seed's case with the mismatched ``[truth]`` plant
  of ``tests/test_closedloop.py`` (the MPC's predictor is built once);
* ``burning``: the burning default (docs/theory/burn.md) with the plant of
  ``tests/test_closedloop_burn.py`` (transverse inertias 3 % off at ignition
  and at burnout, 2.7 N m of unknown torque): the MPC's predictor follows
  the burn, one segment map per control period.

Usage: ``python benchmarks/bench_closedloop.py [--quick] [--out PATH] [--strict]``;
JSON goes to ``benchmarks/results/closedloop.json`` by default.
"""

from __future__ import annotations

from pathlib import Path

from _harness import best_of, machine_meta, run_main

from spinaxis.controllers.feedback import closed_loop
from spinaxis.scenario import CONSTANT_MASS_TOML, DEFAULT_SCENARIO_TOML, loads_scenario

#: The plant of each scenario (``[truth]`` over the model).
TRUTH = {
    "constant-mass": "[truth]\ninertia = [1030.0, 970.0, 1648.0]\ntorque = [20.7, 0.0, 0.0]\n",
    "burning": "[truth]\ninertia = [1030.0, 970.0, 1600.0]\ninertia_burnout = [875.0, 825.0, 1400.0]\n"
    "torque = [2.7, 0.0, 0.0]\n",
}
MODELS = {"constant-mass": CONSTANT_MASS_TOML, "burning": DEFAULT_SCENARIO_TOML}
KINDS = ("none", "lqr", "mpc")
GOAL_REAL_TIME = 20.0
#: Simulated flight of the full run and of ``--quick`` (10 control periods: a smoke run), s.
DURATION, QUICK_DURATION = 60.0, 2.0
#: Flight of the ``--quick`` warm-up (two control periods: imports and CasADi, not the timings), s.
QUICK_WARM_UP = 0.4
DEFAULT_OUT = Path(__file__).parent / "results" / "closedloop.json"


def _run(scenario, kind: str, repeats: int) -> dict:
    wall, res = best_of(lambda: closed_loop(scenario, kind, seed=0, uncontrolled=False), repeats)
    out = {
        "wall_s": wall,
        "simulated_s": scenario.duration,
        "wall_per_simulated_s": wall / scenario.duration,
        "real_time_factor": scenario.duration / wall,
        "periods": res.periods,
        "terminal": res.metrics.to_dict(),
    }
    if kind == "mpc":
        out["solve_time_median_s"] = res.mpc.solve_time_median_s
        out["solve_time_max_s"] = res.mpc.solve_time_max_s
        out["solves"] = res.mpc.solves
    return out


def _scenario(name: str, duration: float):
    return loads_scenario(MODELS[name].replace("duration = 60.0", f"duration = {duration}") + TRUTH[name])


def run(quick=False):
    """Time the three loops on both scenarios, each with its ``[truth]`` plant.

    Parameters
    ----------
    quick : bool, optional
        :data:`QUICK_DURATION` of flight, one repeat and a short warm-up
        instead of :data:`DURATION`, three repeats and a warm-up of the
        whole flight.

    Returns
    -------
    dict
        JSON-ready results: ``meta``, ``settings``, ``loops`` (per scenario,
        one entry per loop kind) and ``goals`` (the MPC's real-time factor on
        each scenario).
    """
    duration = QUICK_DURATION if quick else DURATION
    repeats = 1 if quick else 3
    scenarios = {name: _scenario(name, duration) for name in MODELS}
    for name, scenario in scenarios.items():  # warm-up (imports, CasADi)
        warm = _scenario(name, QUICK_WARM_UP) if quick else scenario
        closed_loop(warm, "mpc", seed=0, uncontrolled=False, control_rate=5.0)
    loops = {name: {kind: _run(sc, kind, repeats) for kind in KINDS} for name, sc in scenarios.items()}
    goals = {}
    for name in MODELS:
        factor = loops[name]["mpc"]["real_time_factor"]
        goal = {"goal": GOAL_REAL_TIME, "measured": factor, "pass": factor >= GOAL_REAL_TIME}
        goals[f"mpc_real_time_factor_{name}"] = goal
    return {
        "meta": machine_meta(quick, repeats=repeats),
        "settings": {
            "control_rate_Hz": 5.0,
            "duration_s": duration,
            "horizon": 20,
            "truth": {name: text.strip() for name, text in TRUTH.items()},
        },
        "loops": loops,
        "goals": goals,
    }


def report(data):
    """One line per scenario and loop and the PASS/FAIL line of each MPC goal.

    Parameters
    ----------
    data : dict
        Output of :func:`run`.

    Returns
    -------
    str
        The report, lines joined by newlines.
    """
    lines = []
    for name, loops in data["loops"].items():
        lines.append(f"{name}:")
        for kind, r in loops.items():
            extra = ""
            if kind == "mpc":
                extra = (
                    f", QP solve median {1e3 * r['solve_time_median_s']:.2f} ms, "
                    f"max {1e3 * r['solve_time_max_s']:.2f} ms"
                )
            lines.append(
                f"{kind:>5}: {r['wall_per_simulated_s'] * 1e3:.1f} ms wall per simulated s "
                f"({r['real_time_factor']:.1f}x real time){extra}"
            )
    for key, goal in data["goals"].items():
        name = key.removeprefix("mpc_real_time_factor_")
        lines.append(
            f"MPC at 5 Hz, {name}: {goal['measured']:.1f}x real time (goal {GOAL_REAL_TIME:g}x): "
            f"{'PASS' if goal['pass'] else 'FAIL'}"
        )
    return "\n".join(lines)


def main(argv=None) -> int:
    """Command line: ``[--quick] [--out JSON] [--strict]``; returns the exit status."""
    return run_main(
        argv,
        description=__doc__.splitlines()[0],
        quick_help=f"{QUICK_DURATION:g} s of flight, one repeat (smoke run)",
        default_out=DEFAULT_OUT,
        run=run,
        report=report,
    )


if __name__ == "__main__":
    raise SystemExit(main())
