"""Smoke test of benchmarks/bench_estimators.py: the ``--quick`` run writes the
expected JSON with sane values.  Timings are machine-dependent, so they are
checked for sign and finiteness (the goals are for the full run, ``make
bench``) and, where the work differs by far more than a busy machine's
noise, for the direction of their ratios: the closed-form ukf is faster per
step than the ukf calling the closed form directly (about 25x) and than the
ukf integrating with solve_ivp per sigma point (about 25x), the batched
solve_ivp faster than the per-point one (about 7x), and the constant-mass kf
(transitions cached per dt) faster than the burning one (a new exact
discretisation per step, about 5x).  The agreement of the closed-form and the
integrator ukfs and the final estimates against the truth are numbers, and
are checked."""

from __future__ import annotations

import math

import benchrun
import pytest

#: Rows of timed filter runs and their step counts in a --quick run.
QUICK_STEPS = {
    "kf": 400,
    "kf_burn": 400,
    "ukf": 200,
    "ukf_direct": 20,
    "ukf_solve_ivp": 20,
    "ukf_solve_ivp_batched": 20,
}


#: The module's tests share one quick run: on one pytest-xdist worker (--dist loadgroup).
pytestmark = pytest.mark.xdist_group("bench_estimators")


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    return benchrun.quick_run("bench_estimators.py", tmp_path_factory.mktemp("bench") / "estimators.json")


def _positive(value) -> bool:
    return isinstance(value, int | float) and math.isfinite(value) and value > 0


def test_quick_run_writes_every_section(quick) -> None:
    stdout, data = quick
    assert set(data) == {"meta", "settings", *QUICK_STEPS, "agreement", "final", "goals"}
    assert data["meta"]["quick"] is True and data["meta"]["cpu_count"] >= 1
    assert data["settings"]["method"] == "DOP853" and data["settings"]["rtol"] == 1e-10
    assert data["settings"]["atol"] == 1e-12 and data["settings"]["repeats"] == 1
    assert "wrote " in stdout


@pytest.mark.parametrize("key", list(QUICK_STEPS))
def test_timed_runs_have_positive_finite_timings(quick, key) -> None:
    _stdout, data = quick
    row = data[key]
    assert row["steps"] == QUICK_STEPS[key]
    assert _positive(row["wall_s"]) and _positive(row["steps_per_s"])
    if key in ("ukf", "ukf_direct"):
        assert row["mode"] == ("table" if key == "ukf" else "direct")
    if key == "kf_burn":
        # Measured in the same run as the constant-mass kf; one new transition per step of the burn.
        assert _positive(row["ratio_to_constant_mass"]) and row["cached_steps"] == row["steps"] - 1


def test_the_cheaper_filters_are_faster_per_step(quick) -> None:
    _stdout, data = quick
    rate = {key: data[key]["steps_per_s"] for key in QUICK_STEPS}
    assert rate["ukf"] > rate["ukf_direct"], rate
    assert rate["ukf"] > rate["ukf_solve_ivp"], rate
    assert rate["ukf_solve_ivp_batched"] > rate["ukf_solve_ivp"], rate
    assert rate["kf"] > rate["kf_burn"], rate
    assert 0.0 < data["kf_burn"]["ratio_to_constant_mass"] < 1.0, data["kf_burn"]


def test_goals_are_measured_with_positive_speeds(quick) -> None:
    _stdout, data = quick
    goals = data["goals"]
    assert set(goals) == {"kf_steps_per_s", "ukf_speedup_vs_solve_ivp"}
    assert goals["kf_steps_per_s"]["target_min"] == 20_000.0
    assert goals["kf_steps_per_s"]["measured"] == data["kf"]["steps_per_s"]
    speedup = goals["ukf_speedup_vs_solve_ivp"]
    assert speedup["target_min"] == 30.0 and speedup["baseline"] == "ukf_solve_ivp"
    assert speedup["measured"] > 1.0, speedup  # the closed form is the faster one
    for goal in goals.values():
        assert _positive(goal["measured"]) and goal["pass"] is (goal["measured"] >= goal["target_min"])


def test_the_ukfs_agree_and_the_estimates_are_the_truth(quick) -> None:
    _stdout, data = quick
    agreement = data["agreement"]
    assert agreement["steps"] == QUICK_STEPS["ukf_solve_ivp"]
    # The closed-form and the integrator ukfs computed the same estimates.
    assert 0.0 <= agreement["closed_form_vs_solve_ivp_max_sigmas"] < 1e-6
    assert 0.0 <= agreement["closed_form_vs_batched_solve_ivp_max_sigmas"] < 1e-6
    assert 0.0 <= agreement["table_vs_direct_max_sigmas"] < 1e-6
    final = data["final"]
    # 8 s (kf) and 4 s (ukf) of the default scenario: the 18 N m torque to 1%
    # and within 3 of each filter's sigmas (measured 0.1 and 0.9 sigma); the
    # truth has lam = 0, and the ukf's estimate is within 3 of its sigmas.
    for kind in ("kf", "ukf"):
        value, sd = final[f"{kind}_M1_N_m"], final[f"{kind}_sd_M1_N_m"]
        assert value == pytest.approx(18.0, rel=0.01), kind
        assert _positive(sd) and abs(value - 18.0) < 3.0 * sd, (kind, value, sd)
    # The two filters agree on the torque within 3 of the ukf's sigmas (it has
    # half the data and lam unknown).
    assert 0.0 <= agreement["ukf_vs_kf_torque_N_m"] < 3.0 * final["ukf_sd_M1_N_m"], (agreement, final)
    assert _positive(final["ukf_sd_lam_N_m_s"]) and final["ukf_sd_lam_N_m_s"] < 100.0
    assert abs(final["ukf_lam_N_m_s"]) < 3.0 * final["ukf_sd_lam_N_m_s"]
