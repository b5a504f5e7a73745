"""Smoke test of benchmarks/bench_optimiser.py: what the ``--quick`` run must write.

Timings are machine-dependent, so they are required to be finite and
positive and, where the work differs by far more than a busy machine's
noise, to point the right way: the closed form is faster than multiple
shooting (about 300x at the quick size), the bare condensed sequential QP
faster than the QP path that transcribes and then solves it (about 3x, best
of 10), and one conic QP faster than the sequence of them (about 30x).  The
agreement of the optimum between the closed form, the multiple-shooting
baseline (over the constant-mass and the burning linearised equations) and
the QP path is checked to its tolerance.
"""

from __future__ import annotations

import math

import benchrun
import pytest

#: The quick run: a 6 s horizon with 4 segments.
QUICK_SEGMENTS = 4
#: Same optimum: relative cost difference between any two of the solvers.
SAME_OPTIMUM_RTOL = 1e-6

COMPARISON_KEYS = {
    "segments",
    "terminal",
    "closed_form_s",
    "closed_form_iterations",
    "closed_form_cost",
    "shooting_s",
    "shooting_build_s",
    "shooting_iterations",
    "shooting_status",
    "shooting_variables",
    "shooting_cost",
    "cost_relative_difference",
    "max_torque_difference_N_m",
    "speedup",
}


def _positive_time(value) -> bool:
    return isinstance(value, float) and math.isfinite(value) and value > 0.0


#: The module's tests share one quick run: on one pytest-xdist worker (--dist loadgroup).
pytestmark = pytest.mark.xdist_group("bench_optimiser")


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    stdout, data = benchrun.quick_run("bench_optimiser.py", tmp_path_factory.mktemp("bench") / "optimiser.json")
    return data, stdout


def test_quick_run_writes_every_section(quick):
    data, stdout = quick
    assert set(data) == {
        "meta",
        "settings",
        "burn_vs_shooting",
        "closed_form_vs_shooting",
        "scaling",
        "qp_vs_ipopt",
        "condensed_floor",
        "goals",
    }
    assert data["meta"]["quick"] is True and data["meta"]["cpu_count"] >= 1
    assert data["settings"]["tolerances"] == {"coning": 1e-5, "drift": 1e-3, "pointing": 1e-4}
    assert data["settings"]["repeats"] == 1 and data["settings"]["qp_plugin"] == "daqp"
    assert "wrote " in stdout


def test_closed_form_and_shooting_reach_the_same_optimum_faster(quick):
    data, _ = quick
    rows = [data["burn_vs_shooting"], data["closed_form_vs_shooting"]] + data["scaling"]
    assert [row["segments"] for row in rows] == [QUICK_SEGMENTS] * 3
    assert rows[0]["terminal"] == rows[1]["terminal"] == {"coning": 1e-5, "drift": 1e-3, "pointing": 1e-4}
    assert rows[2]["terminal"] == {"coning": 1e-5}
    # The burning plant is another problem: its optimum differs from the constant-mass one.
    assert abs(rows[0]["closed_form_cost"] - rows[1]["closed_form_cost"]) > 1e-3 * rows[1]["closed_form_cost"]
    for row in rows:
        assert set(row) == COMPARISON_KEYS
        for key in ("closed_form_s", "shooting_s", "shooting_build_s", "speedup"):
            assert _positive_time(row[key]), (key, row[key])
        assert row["closed_form_s"] < row["shooting_s"] and row["speedup"] > 1.0, row
        assert row["shooting_status"] == "Solve_Succeeded"
        assert row["closed_form_iterations"] > 0 and row["shooting_iterations"] > 0
        assert row["shooting_variables"] > QUICK_SEGMENTS * 2  # torques plus the shooting nodes
        assert row["closed_form_cost"] > 0.0
        assert row["cost_relative_difference"] < SAME_OPTIMUM_RTOL
        assert 0.0 <= row["max_torque_difference_N_m"] < 1e-4 * 50.0


def test_qp_path_matches_ipopt(quick):
    versus = quick[0]["qp_vs_ipopt"]
    for solver in ("ipopt", "qp"):
        row = versus[solver]
        for key in ("cold_s", "warm_s", "solve_s"):
            assert _positive_time(row[key]), (solver, key)
        assert row["iterations"] > 0 and row["cost"] > 0.0
    assert versus["ipopt"]["solver"] == "ipopt" and versus["qp"]["solver"] == "qp (daqp)"
    assert versus["qp"]["iterations"] <= 10  # QP solves
    assert _positive_time(versus["ipopt_over_qp_warm"]) and _positive_time(versus["ipopt_over_qp_cold"])
    assert versus["cost_relative_difference"] < SAME_OPTIMUM_RTOL


def test_condensed_floor_is_the_same_problem(quick):
    floor = quick[0]["condensed_floor"]
    for key in ("qp_path_s", "qp_path_solve_s", "bare_condensed_s", "single_qp_s"):
        assert _positive_time(floor[key]), key
    # The bare solve is the floor of the path, one QP the floor of the sequence.
    assert floor["bare_condensed_s"] < floor["qp_path_s"] and floor["ratio_to_bare_condensed"] > 1.0, floor
    assert floor["bare_condensed_qp_solves"] >= 1 and floor["single_qp_s"] < floor["bare_condensed_s"], floor
    assert floor["bare_cost"] == pytest.approx(floor["cost"], rel=1e-9)


def test_goals_report_the_measured_ratios(quick):
    data, _ = quick
    goals = data["goals"]
    assert set(goals) == {"speedup_vs_shooting_burn", "speedup_vs_shooting", "qp_path_vs_bare_condensed"}
    speedup, floor = goals["speedup_vs_shooting"], goals["qp_path_vs_bare_condensed"]
    assert speedup["measured"] == data["closed_form_vs_shooting"]["speedup"] and speedup["goal"] == 100.0
    assert speedup["same_optimum"] is True
    burn = goals["speedup_vs_shooting_burn"]
    assert burn["measured"] == data["burn_vs_shooting"]["speedup"] and burn["goal"] == 100.0
    assert burn["same_optimum"] is True
    assert floor["measured"] == data["condensed_floor"]["ratio_to_bare_condensed"] and floor["goal"] == 5.0
    for goal in goals.values():
        assert goal["segments"] == QUICK_SEGMENTS and isinstance(goal["pass"], bool)
        assert _positive_time(goal["measured"])
