"""The closed loop as an object: stepping, progress, typed results, files and figures.

Short seeded runs (4 s of the default scenario at 5 Hz, 20 control periods)
against the mismatched plant of ``tests/test_closedloop.py``.
"""

from __future__ import annotations

import dataclasses
import json
import re

import numpy as np
import pytest
import test_closedloop
from clirun import run_cli

from spinaxis import truth
from spinaxis.controllers.feedback import ClosedLoop, ClosedLoopResult, Metrics, closed_loop
from spinaxis.controllers.feedback.lqr import LoopMargins
from spinaxis.controllers.feedback.plots import closed_loop_figure
from spinaxis.estimators.sensors import SensorModel
from spinaxis.jsonio import json_safe
from spinaxis.plots import LOG_MARGIN_DECADES
from spinaxis.quantities import METRIC_NAMES, METRIC_UNITS
from spinaxis.scenario import CONSTANT_MASS_TOML, loads_scenario

SHORT = CONSTANT_MASS_TOML.replace("duration = 60.0", "duration = 4.0")
MISMATCH = test_closedloop.MISMATCH.replace("duration = 60.0", "duration = 4.0")
SEED = 1
PERIODS = 20  # 4 s at 5 Hz

#: ``summary.json`` keys, in file order.
SUMMARY_KEYS = [
    "controller",
    "terminal",
    "uncontrolled",
    "reduction",
    "control_effort_Nms",
    "control_energy_N2m2s",
    "peak_torque_Nm",
    "nees_final",
    "nees_dof",
    "estimate_final",
    "wall_time_s",
    "real_time_factor",
    "periods",
    "control_rate_Hz",
    "min_impulse_Nms",
    "delay",
    "truth_body",
    "truth_torque",
    "controller_summary",
]

#: Reference values of seeded 4 s runs (seed 1): rows, terminal metrics (METRIC_NAMES order),
#: control effort (N m s), final NEES, final truth state (kernel order).  The sensor noise is
#: drawn per instant in the order gyro, attitude, velocity; a change of the noise draws, the
#: row grid or the plant schedule moves these far beyond the stated tolerance.  The key is
#: (controller, min_impulse, the MPC's past_end): the 4 s horizon reaches past the end from
#: the first period, so "hold" (the run's last segment repeated, as the MPC predicted before
#: its horizon past the end was made consistent) keeps the constant-mass MPC's former numbers,
#: and "coast" (the default) gives its own.
REFERENCE = {
    ("lqr", 0.0, None): (
        201,
        (
            0.0004618323737690233,
            4.333305889603447e-05,
            0.00022709516518563705,
            0.03872698369008329,
            0.0009681746636204265,
        ),
        101.00223863622509,
        324.6307739117446,
        (
            7.35554962952081e-05,
            -0.0004559372000899866,
            6.283200672466416,
            -0.00022127713480267288,
            5.107488332622676e-05,
            25.132805571523985,
            0.03487269733885844,
            0.016842631802789977,
            39.999984553264646,
            0.0939277724925437,
            0.060416554632960896,
            79.99995684180031,
        ),
    ),
    ("mpc", 0.0, "hold"): (
        201,
        (
            0.0004494472553888743,
            4.233158423284002e-05,
            0.0008838898381466582,
            0.060301745031040264,
            0.0015075438843027132,
        ),
        94.848709315672,
        268.643341037532,
        (
            0.00013133983299727748,
            -0.00042982866777919695,
            6.283200693480659,
            -0.0004574933388315354,
            0.0007562811189019285,
            25.132805851737615,
            0.054144439582757185,
            0.026545811648125327,
            39.99996283793934,
            0.12261255121557807,
            0.07663138238396439,
            79.99991504092469,
        ),
    ),
    ("mpc", 0.5, "hold"): (
        259,
        (
            0.000575981053975454,
            5.395674699086111e-05,
            0.0010450510152140856,
            0.06336912193322475,
            0.0015842284613603746,
        ),
        91.82064402655425,
        335.6714950133404,
        (
            6.89281046786555e-06,
            -0.0005759398090968613,
            6.283200699377941,
            -0.0005451029470574258,
            0.0008916246296789493,
            25.132806026191208,
            0.05669287147433189,
            0.02831190453824664,
            39.999956107732,
            0.12585707866849677,
            0.07862313092009621,
            79.99990373213305,
        ),
    ),
    ("mpc", 0.0, "coast"): (
        201,
        (
            9.248471125021257e-05,
            8.773130056483519e-06,
            0.0013406880699904583,
            0.06508290866065045,
            0.00162707301744925,
        ),
        91.62053108873639,
        208.29492427830266,
        (
            -4.128994495192932e-05,
            8.275604063089197e-05,
            6.283200693949558,
            -0.0006373458450171438,
            0.001179506237046617,
            25.132806029315145,
            0.05833780774790475,
            0.028852819392549377,
            39.999957303635476,
            0.12609355831909613,
            0.07880135129289621,
            79.99990946753942,
        ),
    ),
    ("mpc", 0.5, "coast"): (
        247,
        (
            0.00012848233160580496,
            1.2679298210563097e-05,
            0.0015821122863486034,
            0.06842481441072565,
            0.0017106207314411645,
        ),
        89.180400315183,
        267.09640096287916,
        (
            -0.00011920206067574069,
            -4.7943490335196306e-05,
            6.283200699203628,
            -0.0008924714329685918,
            0.0013063592465508043,
            25.132806437921325,
            0.06068888430407453,
            0.031604027418493746,
            39.99995230443104,
            0.1289947032603598,
            0.08099622728685656,
            79.99990006254443,
        ),
    ),
}
#: Uncontrolled terminal metrics of the same plant.
REFERENCE_UNCONTROLLED = (
    0.008371205840171553,
    0.0008324926085489174,
    0.0018982767532498997,
    0.04985393643015003,
    0.001246349929377147,
)


@pytest.fixture(scope="module")
def scenario():
    return loads_scenario(MISMATCH)


@pytest.fixture(scope="module")
def runs(scenario):
    return {kind: closed_loop(scenario, kind, seed=SEED) for kind in ("mpc", "lqr")}


@pytest.mark.parametrize("kind, min_impulse, past_end", list(REFERENCE))
def test_seeded_run_reproduces_its_reference(scenario, kind, min_impulse, past_end):
    rows, terminal, effort, nees, final = REFERENCE[(kind, min_impulse, past_end)]
    options = {} if past_end is None else {"mpc_options": {"past_end": past_end}}
    res = closed_loop(scenario, kind, seed=SEED, min_impulse=min_impulse, **options)
    assert res.t.size == rows and res.periods == PERIODS
    # Feedback amplifies rounding (about 1e-11 relative over a run); a different noise draw moves them by 1e-2.
    np.testing.assert_allclose([getattr(res.metrics, n) for n in METRIC_NAMES], terminal, rtol=1e-7)
    np.testing.assert_allclose([getattr(res.uncontrolled, n) for n in METRIC_NAMES], REFERENCE_UNCONTROLLED, rtol=1e-9)
    np.testing.assert_allclose(res.control_effort_Nms, effort, rtol=1e-7)
    np.testing.assert_allclose(res.nees_final, nees, rtol=1e-6)
    np.testing.assert_allclose(res.truth[-1], final, rtol=1e-7, atol=1e-10)


def test_stepping_by_hand_is_the_convenience_function(scenario):
    calls = []
    ref = closed_loop(scenario, "lqr", seed=SEED, progress=lambda *a: calls.append(a))
    assert calls == [("periods", k, PERIODS) for k in range(1, PERIODS + 1)]
    loop = ClosedLoop(scenario, "lqr", seed=SEED)
    assert loop.periods == PERIODS and not loop.done
    while not loop.done:
        rows = len(loop.recorder)
        loop.step()
        assert len(loop.recorder) > rows
    res = loop.result()
    for name in ("t", "truth", "estimate", "estimate_sd", "nav", "command", "applied", "control_times"):
        np.testing.assert_array_equal(getattr(res, name), getattr(ref, name), err_msg=name)
    np.testing.assert_array_equal(loop.state, res.truth[-1])
    assert res.t[-1] == scenario.duration and not res.applied[-1].any()


def test_stepping_past_the_end_or_asking_early_raises(scenario):
    loop = ClosedLoop(scenario, "none", seed=SEED)
    with pytest.raises(RuntimeError, match="0 of its 20 periods"):
        loop.result()
    loop.run()
    with pytest.raises(RuntimeError, match="all its periods"):
        loop.step()


def test_sensor_noise_is_one_draw_per_sample(scenario):
    # Every sample of every sensor draws its noise once from the run's generator, and nothing else draws.
    rng = np.random.default_rng(7)
    closed_loop(scenario, "none", rng=rng, uncontrolled=False)
    sensors = SensorModel.from_scenario(scenario)
    draws = sum(times.size * len(sensors.columns(kind)) for kind, times in sensors.times(scenario.duration).items())
    assert draws == 201 * 3 + 41 * 2 + 5 * 2  # 50 Hz gyro, 10 Hz attitude, 1 Hz velocity over 4 s
    assert rng.standard_normal() == np.random.default_rng(7).standard_normal(draws + 1)[-1]


def test_summary_is_to_dict_with_the_file_keys(runs):
    res = runs["lqr"]
    data = res.to_dict()
    assert list(data) == SUMMARY_KEYS
    assert list(data["terminal"]) == list(METRIC_NAMES)
    assert res.summary == data
    assert json.loads(json.dumps(json_safe(data))) == json_safe(data)
    assert data["terminal"] == res.metrics.to_dict()
    assert data["periods"] == res.periods == PERIODS
    assert data["nees_dof"] == len(res.estimate_names) == 8
    assert data["estimate_final"]["M1"] == {"value": res.estimate[-1, 6], "sd": res.estimate_sd[-1, 6]}
    free = closed_loop(loads_scenario(MISMATCH), "none", seed=SEED, uncontrolled=False)
    assert "uncontrolled" not in free.to_dict() and free.reduction is None
    assert free.to_dict()["controller_summary"] == {} and free.lqr is None and free.mpc is None


def test_metrics_are_named_and_united_by_the_quantities(runs):
    res = runs["mpc"]
    assert tuple(f.name for f in dataclasses.fields(Metrics)) == METRIC_NAMES
    assert Metrics.UNITS is METRIC_UNITS
    for name in METRIC_NAMES:
        assert getattr(res.reduction, name) == getattr(res.uncontrolled, name) / getattr(res.metrics, name)
    assert isinstance(res, ClosedLoopResult)


def test_lqr_result_holds_complex_poles_and_margins_per_channel(runs):
    lqr = runs["lqr"].lqr
    assert runs["lqr"].mpc is None
    assert lqr.poles.dtype.kind == "c" and np.all(lqr.poles.real < 0.0)
    assert lqr.discrete_poles.shape == (8,) and lqr.discrete_pole_radius == np.max(np.abs(lqr.discrete_poles)) < 1.0
    assert set(lqr.margins) == set(lqr.discrete_margins) == {"M1", "M2"}
    assert all(isinstance(m, LoopMargins) for m in lqr.discrete_margins.values())
    saved = runs["lqr"].to_dict()["controller_summary"]
    assert saved["poles"] == [[p.real, p.imag] for p in lqr.poles]
    assert saved["discrete_margins"]["M1"]["phase_margin_deg"] == lqr.discrete_margins["M1"].phase_margin_deg
    assert saved["K"] == lqr.K.tolist() and saved["stable"] is True


def test_mpc_result_holds_the_qp_statistics(runs):
    mpc = runs["mpc"].mpc
    assert runs["mpc"].lqr is None
    assert mpc.solves == mpc.solve_times.size == PERIODS and mpc.horizon == 20
    assert 0.0 < mpc.solve_time_median_s <= mpc.solve_time_max_s == float(np.max(mpc.solve_times))
    assert sum(mpc.statuses.values()) == PERIODS
    saved = runs["mpc"].to_dict()["controller_summary"]
    assert list(saved) == ["solver", "horizon", "solves", "solve_time_median_s", "solve_time_max_s", "statuses"]
    assert saved["solver"] == f"qp ({mpc.solver})" and saved["solves"] == PERIODS


def test_plant_schedule_replays_a_disturbance_step_inside_a_period():
    # The plant's torque steps at 2.1 s, inside the control period [2.0, 2.2).
    loads = """[[loads.segments]]
t_start = 0.0
t_end = 2.1
torque = [18.0, 0.0, 0.0]
force = [42.0, 0.0, 12000.0]
[[loads.segments]]
t_start = 2.1
t_end = 4.0
torque = [10.0, 2.0, 0.0]
force = [42.0, 0.0, 12000.0]
"""
    text = SHORT.replace("torque = [18.0, 0.0, 0.0]            # M1, M2, M3, N m, body-fixed\n", "")
    text = text.replace("force = [42.0, 0.0, 12000.0]         # f1, f2, f3, N, body-fixed\n", loads)
    res = closed_loop(loads_scenario(text), "lqr", seed=SEED, uncontrolled=False)
    plant = res.plant_schedule()
    assert plant[0][0] == 0.0 and plant[-1][1] == 4.0
    assert all(a[1] == b[0] for a, b in zip(plant[:-1], plant[1:]))
    step = [k for k, piece in enumerate(plant) if piece[0] == 2.1]
    assert len(step) == 1
    before, after = plant[step[0] - 1][2], plant[step[0]][2]
    np.testing.assert_allclose(np.subtract(before[:2], after[:2]), [8.0, -2.0], atol=1e-12)  # same control torque
    replay = truth.propagate_schedule(tuple(res.truth[0]), res.truth_body, plant, res.t).stack()
    np.testing.assert_allclose(replay[:, :2], res.truth[:, :2], atol=1e-8)
    np.testing.assert_allclose(replay[:, 6:8], res.truth[:, 6:8], atol=1e-7)


def test_figure_log_axes_span_only_the_data(runs):
    results = [runs["mpc"], runs["lqr"]]
    fig = closed_loop_figure(results)
    coning_ax, gamma_ax, drift_ax, torque_ax = fig.axes[:4]
    pad = 10.0**LOG_MARGIN_DECADES
    drift = np.concatenate([np.hypot(r.truth[:, 6] - r.truth[0, 6], r.truth[:, 7] - r.truth[0, 7]) for r in results])
    assert drift[0] == 0.0  # the exact zero at t = 0 is not drawn
    lo, hi = drift_ax.get_ylim()
    np.testing.assert_allclose([lo, hi], [drift[drift > 0].min() / pad, drift.max() * pad], rtol=1e-12)
    coning = np.concatenate([np.hypot(r.truth[:, 0], r.truth[:, 1]) for r in results])
    np.testing.assert_allclose(coning_ax.get_ylim(), [coning.min() / pad, coning.max() * pad], rtol=1e-12)
    for ax, unit in ((coning_ax, "rad/s"), (gamma_ax, "rad"), (drift_ax, "m/s"), (torque_ax, "N m")):
        assert ax.get_ylabel().endswith(f"[{unit}]")
    assert torque_ax.get_xlabel().endswith("[s]")
    assert [t.get_text() for t in coning_ax.get_legend().get_texts()] == ["mpc", "lqr"]


def test_cli_quiet_writes_the_files_and_no_progress(tmp_path):
    path = tmp_path / "short.toml"
    path.write_text(MISMATCH)
    out, summary, plot = tmp_path / "run.csv", tmp_path / "summary.json", tmp_path / "fig.png"
    command = ["closed-loop", str(path), "--controller", "lqr", "--seed", "1"]
    command += ["--out", str(out), "--summary", str(summary), "--plot", str(plot), "--quiet"]
    proc = run_cli(*command)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""
    data = json.loads(summary.read_text())
    assert list(data) == SUMMARY_KEYS and data["periods"] == PERIODS
    assert "closed loop (lqr), 20 periods at 5 Hz" in proc.stdout
    for name in METRIC_NAMES:
        assert re.search(rf"^{name}\s+{data['terminal'][name]:.3e}\s", proc.stdout, re.M), proc.stdout
    assert out.read_text().count("\n") == 202 and plot.stat().st_size > 0
