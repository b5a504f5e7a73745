"""simulate(): dispatch, argument checks and the instability flag."""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest

from spinaxis import ModelError, ScenarioError, example_scenario, simulate
from spinaxis.errors import UnstableSpinWarning
from spinaxis.scenario import loads_scenario
from spinaxis.simulate import validity_grid

SHORT = "[time]\nduration = 2.0\nsteps = 21\n"


def test_unknown_model_names_the_argument() -> None:
    with pytest.raises(ModelError, match="model") as info:
        simulate(example_scenario("constant-mass"), model="exact")
    assert "analytic" in str(info.value)


def test_unknown_option_is_refused_before_any_kernel_runs() -> None:
    with pytest.raises(ModelError, match="rtol"):
        simulate(example_scenario("constant-mass"), model="analytic", rtol=1e-9)


@pytest.mark.parametrize(
    "t", [np.array([0.0, 2.0, 1.0]), np.array([-1.0, 0.0]), np.array([0.0, 61.0]), np.zeros((2, 2))]
)
def test_bad_time_grid_is_a_scenario_error(t: np.ndarray) -> None:
    with pytest.raises(ScenarioError) as info:
        simulate(example_scenario("constant-mass"), model="analytic", t=t)
    assert info.value.field == "t"


def test_models_agree_on_the_scenario_grid() -> None:
    scenario = loads_scenario("[body]\ninertia = [1000.0, 1000.0, 1600.0]\nmass = 1200.0\n" + SHORT)
    closed = simulate(scenario, model="analytic")
    lti = simulate(scenario, model="linear")
    for traj, name in ((closed, "analytic"), (lti, "linear")):
        assert traj.model == name and traj.body == scenario.body and not traj.unstable
        np.testing.assert_array_equal(traj.t, scenario.time_grid())
    np.testing.assert_allclose(closed.states, lti.states, rtol=1e-8, atol=1e-10)


def test_custom_time_grid_is_used() -> None:
    t = np.array([0.0, 0.5, 30.0, 60.0])
    traj = simulate(example_scenario("constant-mass"), model="analytic", t=t)
    np.testing.assert_array_equal(traj.t, t)
    assert traj.states.shape == (4, 12)


def test_intermediate_axis_spin_is_flagged_once() -> None:
    # D2 < D3 < D1 with lam = 0: spin about the intermediate axis, a1 a2 < 0.
    scenario = loads_scenario(
        "[body]\ninertia = [1200.0, 800.0, 1000.0]\nmass = 1200.0\n"
        "[loads]\ntorque = [0.0, 0.0, 0.0]\nforce = [0.0, 0.0, 0.0]\n"
        "[initial]\nrates = [1e-6, 0.0, 0.5]\n" + SHORT
    )
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        traj = simulate(scenario, model="analytic")
    unstable = [w for w in caught if issubclass(w.category, UnstableSpinWarning)]
    assert len(unstable) == 1
    assert traj.unstable
    assert np.all(np.isfinite(traj.states))


def test_numeric_model_is_not_flagged() -> None:
    scenario = loads_scenario(
        "[body]\ninertia = [1200.0, 800.0, 1000.0]\nmass = 1200.0\n[initial]\nrates = [1e-6, 0.0, 0.5]\n" + SHORT
    )
    with warnings.catch_warnings():
        warnings.simplefilter("error", UnstableSpinWarning)
        traj = simulate(scenario, model="numeric")
    assert not traj.unstable and traj.model == "numeric"


@pytest.mark.parametrize("duration", [61e-320, 1e-300, 1e-10])
def test_a_duration_too_short_to_mean_anything_is_refused_naming_the_field(duration: float) -> None:
    # 61e-320 s is a subnormal float: the sample spacing of its grid was 6e-320 s and the validity
    # estimate overflowed converting its samples per nutation period to an integer.
    text = "[body]\ninertia = [10.0, 10.0, 16.0]\nmass = 100.0\n" + f"[time]\nduration = {duration!r}\nsteps = 11\n"
    with pytest.raises(ScenarioError, match="ends at the instant it starts") as info:
        loads_scenario(text)
    assert info.value.field == "time.duration"
    with pytest.raises(ScenarioError, match="ends at the instant it starts") as info:
        dataclasses.replace(example_scenario("constant-mass"), duration=duration)
    assert info.value.field == "time.duration"


@pytest.mark.parametrize("spin", [0.0, 1e-310, 1e-12, 1e3])
@pytest.mark.parametrize("model", ["analytic", "linear"])
def test_a_run_just_over_the_time_resolution_holds_at_any_spin(model: str, spin: float) -> None:
    base = example_scenario("constant-mass")
    initial = dataclasses.replace(base.initial, rates=(*base.initial.rates[:2], spin))
    scenario = dataclasses.replace(base, duration=2e-9, steps=11, initial=initial)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UnstableSpinWarning)
        traj = simulate(scenario, model=model)
    assert np.all(np.isfinite(traj.states))
    assert np.isfinite(traj.validity.worst) and not traj.validity.flagged


@pytest.mark.parametrize("momentum", [1.5, 1e15])
def test_a_body_whose_frequencies_overflow_is_refused_as_a_model_error(momentum: float) -> None:
    # D1 = 1e-300 kg m^2: the nutation frequency (D3 - D1) r / D1 + lam / D1 is huge or infinite; the
    # squarings of the robust divided difference and the validity grid's sample count, converted to
    # integers from infinity, raised OverflowError.
    base = example_scenario("constant-mass")
    body = dataclasses.replace(base.body, inertia=(1e-300, 1e-300, 1.6e-300), rotor_momentum=momentum)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(ModelError, match="overflowed"):
            simulate(dataclasses.replace(base, body=body, duration=10.0, steps=11), model="analytic")


@pytest.mark.filterwarnings("ignore:invalid value:RuntimeWarning")  # inf * inf in the nutation frequency
def test_the_validity_grid_of_an_infinite_nutation_frequency_is_the_longest_allowed() -> None:
    # lam / D1 = 1e15 / 1e-300 overflows: the samples wanted are infinite, capped at the limit.
    base = example_scenario("constant-mass")
    body = dataclasses.replace(base.body, inertia=(1e-300, 1e-300, 1.6e-300), rotor_momentum=1e15)
    scenario = dataclasses.replace(base, body=body, duration=10.0, steps=200_000)
    assert validity_grid(scenario, limit=5000).size == 5000
    assert validity_grid(dataclasses.replace(scenario, steps=11)).size == 11
