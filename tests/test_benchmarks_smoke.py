"""Smoke test of benchmarks/bench_core.py: what its ``--quick`` run must produce.

The quick run is a few seconds at reduced sizes, so its goals (100x at 1e4
points, 4x of the phasor floor at 1e6 for the kernel and 3x for simulate,
the validity guard at most 10 % of simulate) are not judged here.  What is judged:
the JSON has its keys, every timing is positive and finite, the two models
computed the same trajectory (accuracy bounds below), the phasor frequencies
are those of the default body, the PASS/FAIL of each goal follows from its
measured value, and the ratios point the way the work does at any size: the
truth model's integration is slower than the closed form (about 200x at the
quick sizes), and the bare phasors are faster than the closed form that
evaluates them and more (about 7x on one thread at 1e4 points); simulate,
the kernel with its checks and its validity guard, is slower than the bare
kernel, and the guard timed alone is a part of it.
"""

from __future__ import annotations

import math

import benchrun
import pytest

from spinaxis.quantities import STATE_NAMES

#: Largest |closed form - truth| over the default scenario (60 s, DOP853 at
#: rtol 1e-10), SI units.  The closed form is the exact first-order solution:
#: rates agree to round-off (D1 = D2, M3 = 0, so r is constant) and r is
#: exact; the rest differs by the second-order terms, measured at about 1/20
#: of these bounds (psi 5e-7 rad, v3 1e-3 m/s, x3 0.03 m; docs/theory/seed-model.md,
#: "Accuracy to expect against the truth model").
ACCURACY_BOUNDS = {
    "p": 1e-9,
    "q": 1e-9,
    "r": 1e-12,
    "psi": 1e-5,
    "phi": 1e-5,
    "theta": 1e-2,
    "v1": 1e-4,
    "v2": 1e-4,
    "v3": 2e-2,
    "x1": 1e-3,
    "x2": 1e-3,
    "x3": 0.5,
}


def positive_finite(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) and x > 0


#: The module's tests share one quick run: on one pytest-xdist worker (--dist loadgroup).
pytestmark = pytest.mark.xdist_group("bench_core")


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench") / "core.json"
    stdout, data = benchrun.quick_run("bench_core.py", out, timeout=180)
    return stdout, data, out


def test_quick_run_writes_the_documented_keys(quick_run) -> None:
    stdout, data, out = quick_run
    assert set(data) == {"meta", "settings", "truth_comparison", "floor_comparison", "goals"}
    assert data["meta"]["quick"] is True
    assert data["meta"]["duration_s"] == 60.0
    assert data["settings"]["rtol"] == 1e-10 and data["settings"]["atol"] == 1e-12
    assert data["settings"]["method"] == "DOP853"
    assert data["settings"]["fast_repeats"] == 3 and data["settings"]["slow_repeats"] == 1
    assert set(data["goals"]) == {
        "speedup_vs_truth",
        "ratio_to_phasor_floor",
        "simulate_speedup_vs_truth",
        "simulate_ratio_to_phasor_floor",
        "guard_share",
        "guard_share_floor",
    }
    assert stdout.rstrip().splitlines()[-1] == f"wrote {out}"


def test_truth_comparison_timings_and_speedups_are_sane(quick_run) -> None:
    _, data, _ = quick_run
    rows = data["truth_comparison"]
    assert [row["points"] for row in rows] == [100, 1000]
    for row in rows:
        assert set(row) == {
            "points",
            "closed_form_s",
            "simulate_s",
            "guard_s",
            "guard_share",
            "truth_s",
            "speedup",
            "speedup_simulate",
            "max_abs_difference",
        }
        for key in ("closed_form_s", "simulate_s", "guard_s", "truth_s"):
            assert positive_finite(row[key]), key
        # simulate is the kernel plus the checks and the guard; the guard is part of it.
        assert row["closed_form_s"] < row["simulate_s"], row
        assert 0.0 < row["guard_share"] < 1.0 and row["guard_share"] == row["guard_s"] / row["simulate_s"], row
        assert row["speedup_simulate"] == row["truth_s"] / row["simulate_s"] > 1.0, row
        # Even a loaded machine integrates 60 s of spin far slower than it
        # evaluates the closed form (about 200x at these sizes).
        assert row["closed_form_s"] < row["truth_s"], row
        assert row["speedup"] > 1.0, row


def test_the_two_models_computed_the_same_trajectory(quick_run) -> None:
    _, data, _ = quick_run
    for row in data["truth_comparison"]:
        difference = row["max_abs_difference"]
        assert list(difference) == list(STATE_NAMES)
        for name, bound in ACCURACY_BOUNDS.items():
            assert 0.0 <= difference[name] < bound, (row["points"], name, difference[name])


def test_floor_comparison_is_sane(quick_run) -> None:
    _, data, _ = quick_run
    floor = data["floor_comparison"]
    assert set(floor) == {
        "points",
        "closed_form_s",
        "phasor_floor_s",
        "ratio",
        "simulate_s",
        "ratio_simulate",
        "guard_s",
        "guard_share",
        "closed_form_threads",
        "closed_form_single_thread_s",
        "ratio_single_thread",
        "frequencies_rad_s",
    }
    assert floor["points"] == 10_000
    for key in ("closed_form_s", "phasor_floor_s", "closed_form_single_thread_s", "simulate_s", "guard_s"):
        assert positive_finite(floor[key]), key
    assert floor["ratio_simulate"] == floor["simulate_s"] / floor["phasor_floor_s"] > 1.0, floor
    assert 0.0 < floor["guard_share"] < 1.0 and floor["guard_share"] == floor["guard_s"] / floor["simulate_s"], floor
    # No evaluation of the solution does less than the four phasors: the floor
    # is faster than the closed form, on its threads and on one.
    assert floor["phasor_floor_s"] < floor["closed_form_s"], floor
    assert floor["phasor_floor_s"] < floor["closed_form_single_thread_s"], floor
    assert floor["ratio"] > 1.0 and floor["ratio_single_thread"] > 1.0, floor
    assert isinstance(floor["closed_form_threads"], int) and floor["closed_form_threads"] >= 1
    # Omega, r0 + Omega, r0, r0 - Omega of the default scenario (stable: real):
    # D1 = D2 = 1000, D3 = 1600 kg m^2, lam = 0, so Omega = a1 = (D3 - D2) r0 / D1
    # (docs/theory/seed-model.md, "The small-angle closed forms").
    frequencies = floor["frequencies_rad_s"]
    assert len(frequencies) == 4 and all(len(w) == 2 and w[1] == 0.0 for w in frequencies)
    omega, plus, r0, minus = (w[0] for w in frequencies)
    assert r0 == pytest.approx(6.2832, rel=1e-15)
    assert omega == pytest.approx((1600.0 - 1000.0) * r0 / 1000.0, rel=1e-14)
    assert plus == pytest.approx(r0 + omega, rel=1e-15) and minus == pytest.approx(r0 - omega, rel=1e-15)


def test_each_goal_is_judged_from_its_measured_value(quick_run) -> None:
    stdout, data, _ = quick_run
    speed = data["goals"]["speedup_vs_truth"]
    assert speed["points"] == 1000  # quick: the largest size measured
    assert speed["target_min"] == 100.0
    assert speed["measured"] == data["truth_comparison"][-1]["speedup"]
    assert speed["pass"] is (speed["measured"] >= speed["target_min"])
    floor = data["goals"]["ratio_to_phasor_floor"]
    assert floor["points"] == 10_000 and floor["target_max"] == 4.0
    assert floor["measured"] == data["floor_comparison"]["ratio"]
    assert floor["pass"] is (floor["measured"] <= floor["target_max"])
    goals = data["goals"]
    assert goals["simulate_speedup_vs_truth"]["points"] == 1000
    assert goals["simulate_speedup_vs_truth"]["measured"] == data["truth_comparison"][-1]["speedup_simulate"]
    assert goals["simulate_ratio_to_phasor_floor"]["target_max"] == 3.0
    assert goals["simulate_ratio_to_phasor_floor"]["measured"] == data["floor_comparison"]["ratio_simulate"]
    assert goals["guard_share"]["measured"] == data["truth_comparison"][-1]["guard_share"]
    assert goals["guard_share_floor"]["measured"] == data["floor_comparison"]["guard_share"]
    for key in ("simulate_speedup_vs_truth",):
        assert goals[key]["pass"] is (goals[key]["measured"] >= goals[key]["target_min"])
    for key in ("simulate_ratio_to_phasor_floor", "guard_share", "guard_share_floor"):
        assert goals[key]["target_max"] == (0.1 if key.startswith("guard") else 3.0)
        assert goals[key]["pass"] is (goals[key]["measured"] <= goals[key]["target_max"])
    lines = stdout.splitlines()
    for goal, line_start in (
        (speed, "goal: closed form >= 100x"),
        (floor, "goal: closed form within 4x"),
        (goals["simulate_speedup_vs_truth"], "goal: simulate >= 100x"),
        (goals["simulate_ratio_to_phasor_floor"], "goal: simulate within 3x"),
        (goals["guard_share"], "goal: validity guard <= 10% of simulate at 1000 points"),
        (goals["guard_share_floor"], "goal: validity guard <= 10% of simulate at 10000 points"),
    ):
        line = next(line for line in lines if line.startswith(line_start))
        assert line.endswith("PASS" if goal["pass"] else "FAIL"), line
