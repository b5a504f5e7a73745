"""Smoke test of benchmarks/bench_closedloop.py: what its --quick run measures and writes.

The loops' timings are only required to be finite and positive: they have no
direction to check (on the burning scenario the truth plant and the kf's
per-step discretisation dominate, and the uncontrolled loop measured slower
than the MPC's).  What is judged is that every loop flew its control periods
and that feedback reduces the coning of the uncontrolled plant.
"""

from __future__ import annotations

import math

import benchrun

QUICK_DURATION_S = 2.0
QUICK_PERIODS = 10  # 2 s at 5 Hz
SCENARIOS = {"constant-mass", "burning"}


def test_bench_closedloop_quick_writes_expected_json(tmp_path) -> None:
    stdout, data = benchrun.quick_run("bench_closedloop.py", tmp_path / "closedloop.json", timeout=600)
    assert set(data) == {"meta", "settings", "loops", "goals"}
    assert data["meta"]["quick"] is True and data["meta"]["repeats"] == 1
    assert data["settings"]["duration_s"] == QUICK_DURATION_S and data["settings"]["control_rate_Hz"] == 5.0
    assert set(data["loops"]) == set(data["settings"]["truth"]) == SCENARIOS
    for name, loops in data["loops"].items():
        assert set(loops) == {"none", "lqr", "mpc"}, name
        assert f"{name}:" in stdout
        for kind, loop in loops.items():
            assert loop["simulated_s"] == QUICK_DURATION_S and loop["periods"] == QUICK_PERIODS, (name, kind)
            for key in ("wall_s", "wall_per_simulated_s", "real_time_factor"):
                assert math.isfinite(loop[key]) and loop[key] > 0.0, (name, kind, key)
            assert all(math.isfinite(v) and v >= 0.0 for v in loop["terminal"].values()), (name, kind)
        # Feedback reduces the coning of the uncontrolled plant ("none") over 2 s
        # (measured: from 0.015 and 0.013 rad/s to below 0.0013 rad/s).
        assert loops["mpc"]["terminal"]["coning"] < loops["none"]["terminal"]["coning"], name
        assert loops["lqr"]["terminal"]["coning"] < loops["none"]["terminal"]["coning"], name
        mpc = loops["mpc"]
        assert mpc["solves"] == QUICK_PERIODS
        assert 0.0 < mpc["solve_time_median_s"] <= mpc["solve_time_max_s"] < mpc["wall_s"]
        goal = data["goals"][f"mpc_real_time_factor_{name}"]
        assert goal["goal"] == 20.0 and goal["measured"] == mpc["real_time_factor"] > 0.0
        assert goal["pass"] is (goal["measured"] >= goal["goal"])
        assert f"MPC at 5 Hz, {name}: " in stdout
