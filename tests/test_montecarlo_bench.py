"""Smoke test of benchmarks/bench_montecarlo.py: the --quick run writes the
expected JSON with sane values (finite positive timings and speeds, identical
statistics on every executor, goals consistent with the measurements, the
burning study's spot-check within its expected error), and its report states
each goal's verdict as the JSON does.  Timings are judged only where the
work differs by far more than a busy machine's noise: a truth-model case
costs more than 100 closed-form cases (about 1e4 at the quick size, on both
scenarios), a burning case more than a constant-mass one (about 3x), the
validity count is a part of its run, and the stages of a run, timed apart,
add up to less than the run."""

from __future__ import annotations

import math

import benchrun
import pytest


def _positive(value) -> bool:
    return isinstance(value, (int, float)) and math.isfinite(value) and value > 0


#: The module's tests share one quick run: on one pytest-xdist worker (--dist loadgroup).
pytestmark = pytest.mark.xdist_group("bench_montecarlo")


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    return benchrun.quick_run("bench_montecarlo.py", tmp_path_factory.mktemp("bench") / "mc.json")


def test_quick_run_writes_every_section(quick) -> None:
    _, data = quick
    assert set(data) == {"meta", "settings", "in_process", "breakdown", "local_cluster", "truth", "burn", "goals"}
    assert data["meta"]["quick"] is True and data["meta"]["cpu_count"] >= 1
    settings = data["settings"]
    assert settings["workers"] == 2 and settings["method"] == "DOP853"
    assert settings["cases"] == 20_000 and settings["repeats"] == 1 and settings["truth_cases"] == 1
    assert settings["chunk_cases"] == 32768 and settings["seed"] == 1
    assert settings["rtol"] == 1e-10 and settings["atol"] == 1e-12
    assert settings["scenario"] == "constant-mass" and settings["burn_scenario"] == "default"
    assert settings["burn_repeats"] == 1 and settings["burn_breakdown_cases"] == 4 * 32768


def test_timings_and_speeds_are_finite_and_positive(quick) -> None:
    _, data = quick
    cases = data["settings"]["cases"]
    ip, lc, tr = data["in_process"], data["local_cluster"], data["truth"]
    for value in (ip["seconds"], ip["cases_per_s"], ip["one_thread_seconds"], ip["one_thread_cases_per_s"]):
        assert _positive(value)
    assert ip["threads"] >= 1 and ip["redrawn"] == 0
    assert set(data["breakdown"]) == {"sampling_s", "closed_form_s", "metrics_s", "statistics_s"}
    assert all(_positive(value) for value in data["breakdown"].values())
    # The stages timed apart (without the validity count) take less than the run on one thread.
    assert sum(data["breakdown"].values()) < ip["one_thread_seconds"], (data["breakdown"], ip)
    for value in (lc["seconds"], lc["cases_per_s"], lc["startup_s"], lc["speedup_vs_in_process"]):
        assert _positive(value)
    # The closed form is orders of magnitude cheaper than the truth model.
    assert _positive(tr["seconds_per_case"]) and _positive(tr["closed_form_seconds_per_case"])
    assert tr["seconds_per_case"] > 100.0 * tr["closed_form_seconds_per_case"], tr
    assert tr["ratio"] > 100.0 and _positive(tr["extrapolated_monte_carlo_s"])
    assert len(tr["cases"]) == 1 and 0 <= tr["cases"][0] < cases


def test_the_validity_count_is_timed_on_both_scenarios(quick) -> None:
    _, data = quick
    cases = data["settings"]["cases"]
    for run in (data["in_process"], data["burn"]):
        cost = run["validity"]
        assert set(cost) == {"seconds", "share", "candidates", "confirmed", "flagged", "flagged_range", "method"}
        assert _positive(cost["seconds"]) and cost["seconds"] < run["seconds"]
        assert 0 < cost["share"] < 1
        assert 0 < cost["confirmed"] <= min(200, cost["candidates"]) and cost["candidates"] <= cases
        low, high = cost["flagged_range"]
        assert 0 <= low <= cost["flagged"] <= high <= cost["candidates"]
        assert cost["method"] == ("trajectory" if cost["confirmed"] == cost["candidates"] else "sampled")
    assert data["in_process"]["validity"]["flagged"] == 0  # the constant-mass example stays in the domain


def test_every_executor_reproduces_the_statistics(quick) -> None:
    _, data = quick
    assert data["local_cluster"]["identical_statistics"] is True
    assert data["in_process"]["identical_statistics_one_thread"] is True
    assert data["burn"]["identical_statistics_one_thread"] is True


def test_the_burning_study_is_timed_and_checked_against_the_burning_truth(quick) -> None:
    _, data = quick
    bn = data["burn"]
    assert {"isp", "burn_time", "le", "dx", "dy", "ax", "ay"} <= set(bn["dispersed"])
    for key in ("seconds", "cases_per_s", "one_thread_seconds", "one_thread_cases_per_s", "truth_seconds_per_case"):
        assert _positive(bn[key]), key
    # Per case, against the constant-mass run of the same size on one thread:
    # a burn costs more, but stays a closed form.
    assert data["in_process"]["one_thread_seconds"] < bn["one_thread_seconds"], bn
    assert 1.0 < bn["cost_ratio_vs_constant_mass"] < 1000.0
    assert bn["truth_seconds_per_case"] > 100.0 * bn["closed_form_seconds_per_case"], bn
    assert bn["truth_ratio"] > 100.0
    assert set(bn["breakdown"]) == {"sampling_s", "inputs_s", "predictor_s", "metrics_s"}
    assert all(_positive(value) for value in bn["breakdown"].values())
    assert bn["breakdown"]["predictor_s"] == max(bn["breakdown"].values())
    assert sum(bn["breakdown"].values()) < bn["one_thread_seconds"], bn
    spot = bn["spot_check"]
    assert len(spot["cases"]) == data["settings"]["truth_cases"]
    assert all(0.0 <= value < 1.0 for value in spot["ratio"].values())  # within the expected error
    assert all(0.0 <= value < 1e-2 for value in spot["max_rel_difference"].values())


def test_goals_follow_the_measurements_and_the_report_says_so(quick) -> None:
    out, data = quick
    goals = data["goals"]
    assert list(goals) == ["cases_per_s", "truth_ratio", "burn_cost_ratio", "burn_truth_ratio"]
    assert goals["cases_per_s"]["goal"] == 1.2e6 and goals["truth_ratio"]["goal"] == 1e4
    assert goals["burn_cost_ratio"]["goal"] == 3.0 and goals["burn_truth_ratio"]["goal"] == 1e4
    assert goals["cases_per_s"]["measured"] == data["in_process"]["cases_per_s"]
    assert goals["truth_ratio"]["measured"] == data["truth"]["ratio"]
    assert goals["burn_cost_ratio"]["measured"] == data["burn"]["cost_ratio_vs_constant_mass"]
    assert goals["burn_truth_ratio"]["measured"] == data["burn"]["truth_ratio"]
    for goal in goals.values():
        # The cost ratio is a ceiling, the others are floors.
        met = goal["measured"] <= goal["goal"] if goal.get("at_most") else goal["measured"] >= goal["goal"]
        assert goal["pass"] is met
    verdicts = [line.split()[-1] for line in out.splitlines() if line.startswith("goal:")]
    assert verdicts == ["PASS" if goal["pass"] else "FAIL" for goal in goals.values()]
    assert "wrote" in out
