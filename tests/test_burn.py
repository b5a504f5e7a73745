"""The closed form of a burn (spinaxis.burn) against the burning truth model.

References: the nonlinear truth model (spinaxis.truth, DOP853 at rtol 1e-11),
the Fresnel-integral solution of a spin-up by an axial torque (Tsiotras and
Longuski 1991, written out here with scipy.special.fresnel), the exact
jet-damping decay of docs/theory/burn.md, "Checks that need no code of ours", the
seed's divided-difference closed form
(spinaxis.analytic) where the coefficients do not change, and a case-by-case
loop for the vectorised final state.

The tolerances are the issue's: rates and attitude within 0.1 % of their
motion (the largest change of each variable over the run) at every sample,
velocity within 1 %.  The attitude error is the small-angle (second-order)
error of the linearisation, as for the seed's closed form.
"""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import quad
from scipy.special import fresnel

import spinaxis
from spinaxis import analytic, truth
from spinaxis import burn as adiabatic
from spinaxis.propulsion import G0, Propulsion

BODY = (1000.0, 1000.0, 1600.0, 0.0, 1200.0)
NO_LOADS = (0.0,) * 6

#: (motor, duration s, spin rad/s): the default burn, a short high-thrust
#: burn and a long burn whose spin rises by about 10 %.
BURNS = {
    "default": (
        Propulsion(((0.0, 12000.0), (57.0, 12000.0), (60.0, 0.0)), 290.0, (850.0, 850.0, 1400.0), (1.2, 1.1), 0.05,
                   (0.0, 0.0015), (0.0035, 0.0)),
        70.0,
        6.2832,
    ),
    "short": (
        Propulsion(((0.0, 60000.0), (10.0, 60000.0), (11.0, 0.0)), 280.0, (860.0, 860.0, 1420.0), (1.3, 1.2), 0.05,
                   (0.001, 0.0005), (0.001, -0.002)),
        15.0,
        6.2832,
    ),
    "long": (
        Propulsion(((0.0, 4000.0), (145.0, 4000.0), (150.0, 0.0)), 285.0, (870.0, 870.0, 1455.0), (1.2, 1.05), 0.0,
                   (0.0, 0.002), (0.002, 0.0)),
        150.0,
        3.0,
    ),
}  # fmt: skip

RATES_ANGLES = (0, 1, 3, 4)
VELOCITY = (6, 7, 8)


def _relative_errors(out, ref):
    """Largest error of each component over the run, relative to its motion."""
    motion = np.ptp(ref, axis=0)
    return np.max(np.abs(out - ref), axis=0) / np.where(motion > 0, motion, 1.0)


def _run(name, subdivide=1, t=None):
    motor, duration, r0 = BURNS[name]
    burn = motor.kernel(BODY)
    state0 = (0.01, 0.005, r0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    schedule = [(0.0, duration, NO_LOADS)]
    t = np.linspace(0.0, duration, 1201) if t is None else t
    out = analytic.propagate_schedule(state0, BODY, schedule, t, burn=burn, subdivide=subdivide).stack()
    ref = truth.propagate_schedule(state0, BODY, schedule, t, burn=burn, rtol=1e-11, atol=1e-13).stack()
    return out, ref


@pytest.fixture(scope="module")
def truth_runs():
    return {name: _run(name) for name in BURNS}


@pytest.mark.parametrize("name", list(BURNS))
def test_the_closed_form_follows_the_burning_truth(name, truth_runs) -> None:
    out, ref = truth_runs[name]
    errors = _relative_errors(out, ref)
    assert np.max(errors[list(RATES_ANGLES)]) < 1e-3, errors
    assert np.max(errors[list(VELOCITY)]) < 1e-2, errors
    # The spin follows d(D3 r)/dt = M3 - mdot re2 r exactly (D1 = D2 here).
    np.testing.assert_allclose(out[:, 2], ref[:, 2], rtol=1e-9)


def test_the_long_burn_spins_up_by_about_ten_per_cent(truth_runs) -> None:
    _out, ref = truth_runs["long"]
    assert 1.08 < ref[-1, 2] / ref[0, 2] < 1.12


@pytest.mark.parametrize("subdivide", [1, 2, 4, 8])
def test_more_intervals_keep_the_accuracy(subdivide) -> None:
    """The adiabatic closed form needs one interval per thrust segment; more
    intervals cost time and change the error by round-off only (measured:
    the short burn's rates 4.0e-6 to 4.3e-6, attitude 5.2e-4, velocity
    1.5e-4 of their motion for 1 to 8 intervals)."""
    out, ref = _run("short", subdivide=subdivide, t=np.linspace(0.0, 15.0, 301))
    errors = _relative_errors(out, ref)
    assert np.max(errors[list(RATES_ANGLES)]) < 1e-3
    assert np.max(errors[list(VELOCITY)]) < 1e-2


def test_a_spin_up_matches_the_fresnel_solution() -> None:
    """Tsiotras and Longuski (1991): a symmetric body under constant body-fixed
    torques with r = r0 + (M3/D3) t has omega = e^{i phi}(omega0 + (M/D)
    int e^{-i phi}), phi = k (r0 t + M3 t^2 / 2 D3), k = (D3 - D)/D: a
    quadratic phase, so Fresnel integrals."""
    d, d3 = 1000.0, 1600.0
    m1, m2, m3 = 5.0, -2.0, 50.0
    r0, p0, q0 = 2.0, 0.01, 0.0
    t = np.linspace(0.0, 60.0, 1201)
    state0 = (p0, q0, r0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    out = analytic.propagate_schedule(state0, (d, d, d3, 0.0, 1200.0), [(0.0, 60.0, (m1, m2, m3, 0.0, 0.0, 100.0))], t)
    k, alpha = (d3 - d) / d, m3 / d3
    scale = np.sqrt(k * alpha / np.pi)
    s1, c1 = fresnel(scale * (t + r0 / alpha))
    s0, c0 = fresnel(scale * r0 / alpha)
    integral = np.exp(1j * k * r0**2 / (2 * alpha)) / scale * ((c1 - c0) - 1j * (s1 - s0))
    omega = np.exp(1j * k * (r0 * t + 0.5 * alpha * t**2)) * ((p0 + 1j * q0) + (m1 + 1j * m2) / d * integral)
    assert np.max(np.abs(out.p + 1j * out.q - omega)) < 1e-6 * np.ptp(np.abs(omega))
    np.testing.assert_allclose(out.r, r0 + alpha * t, rtol=1e-13)


def test_jet_damping_decays_the_rate_as_the_exact_solution_says() -> None:
    """|p + iq| = |p + iq|(0) exp(-int (D1' + mdot le^2)/D1) for a symmetric
    body with no torque (docs/theory/burn.md, "Checks that need no code of
    ours"), to the closed form's accuracy (1e-6 here)."""
    motor = dataclasses.replace(BURNS["default"][0], thrust_offset=(0.0, 0.0), thrust_tilt=(0.0, 0.0))
    burn = motor.kernel(BODY)
    t = np.array([0.0, 20.0, 57.0, 59.0, 60.0, 70.0])
    state0 = (0.01, 0.005, 6.2832, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    out = analytic.propagate_schedule(state0, BODY, [(0.0, 70.0, NO_LOADS)], t, burn=burn)

    def rate(s):
        now = burn.at(s)
        return float((now.inertia_rate[0] + now.mass_flow * now.nozzle**2) / now.inertia[0])

    exponent = [quad(rate, 0.0, end, points=[57.0, 60.0], epsabs=0, epsrel=1e-12, limit=200)[0] for end in t]
    np.testing.assert_allclose(np.hypot(out.p, out.q), np.hypot(0.01, 0.005) * np.exp(-np.array(exponent)), rtol=1e-6)


def test_an_axial_burn_follows_the_rocket_equation() -> None:
    burn = dataclasses.replace(BURNS["default"][0], thrust_offset=(0.0, 0.0), thrust_tilt=(0.0, 0.0)).kernel(BODY)
    t = np.linspace(0.0, 70.0, 71)
    state0 = (0.0, 0.0, 6.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    out = analytic.propagate_schedule(state0, BODY, [(0.0, 70.0, NO_LOADS)], t, burn=burn)
    impulse = 12000.0 * np.clip(t, 0, 57) + 12000.0 * np.clip(t - 57, 0, 3) - 2000.0 * np.clip(t - 57, 0, 3) ** 2
    rocket = G0 * 290.0 * np.log(1200.0 / (1200.0 - impulse / (G0 * 290.0)))
    np.testing.assert_allclose(out.v3, rocket, rtol=1e-9, atol=1e-9 * rocket[-1])


def test_constant_coefficients_give_the_seed_closed_form() -> None:
    """With no mass flow and constant loads the adiabatic form is the seed's
    closed form (docs/theory/seed-model.md): checked against the
    divided-difference form to 1e-12 of each component's motion, for a
    symmetric and a near-symmetric gyrostat."""
    t = np.linspace(0.0, 60.0, 601)
    state0 = (0.01, 0.005, 6.2832, 0.001, -0.002, 0.3, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0)
    load = (18.0, -4.0, 0.0, 42.0, 7.0, 12000.0)
    for body in (BODY, (1000.0, 980.0, 1600.0, 30.0, 1200.0)):
        seed = analytic.propagate_schedule(state0, body, [(0.0, 60.0, load)], t).stack()
        out, _error = adiabatic.propagate_schedule(state0, body, [(0.0, 60.0, load)], t)
        motion = np.ptp(seed, axis=0)
        err = np.max(np.abs(out.stack() - seed), axis=0)
        moving = motion > 0
        assert np.all(err[moving] < 1e-12 * motion[moving] + 1e-12), err / np.where(moving, motion, 1.0)


def test_a_motor_that_loses_no_mass_is_a_constant_load() -> None:
    """isp -> infinity: no mass flow, constant inertia and thrust; the burn is
    then the seed's constant loads (its thrust and misalignment torque), to
    the size of the remaining mass flow (isp = 1e12 s)."""
    motor = Propulsion(((0.0, 1000.0), (60.0, 1000.0)), 1e12, BODY[:3], (1.2, 1.2), 0.05, (0.0, 0.0015), (0.0035, 0.0))
    t = np.linspace(0.0, 59.0, 301)
    state0 = (0.01, 0.005, 6.2832, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    burning = analytic.propagate_schedule(state0, BODY, [(0.0, 60.0, NO_LOADS)], t, burn=motor.kernel(BODY)).stack()
    thrust = 1000.0
    load = (thrust * 0.0015, -thrust * 1.2 * 0.0035, -thrust * 0.0015 * 0.0035, thrust * 0.0035, 0.0, thrust)
    seed = analytic.propagate_schedule(state0, BODY, [(0.0, 60.0, load)], t).stack()
    motion = np.ptp(seed, axis=0)
    assert np.all(np.max(np.abs(burning - seed), axis=0) <= 1e-9 * motion + 1e-12)


def test_the_affine_map_is_the_closed_form_with_casadi_symbols() -> None:
    burn = spinaxis.default_scenario().burn()
    m = ca.SX.sym("m", 4)
    p0 = ca.SX.sym("p0")
    symbolic = [(0.0, 20.0, (m[0], m[1], 0.0, 0.0, 0.0, 0.0)), (20.0, 60.0, (m[2], m[3], 0.0, 0.0, 0.0, 0.0))]
    state = (p0, 0.005, 6.2832, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    final = analytic.final_state(state, BODY, symbolic, burn=burn)
    evaluate = ca.Function("final", [m, p0], [ca.vertcat(*final)])
    torques = [1.0, -2.0, 3.0, 0.5]
    got = np.array(evaluate(torques, 0.01)).ravel()
    numeric = [(0.0, 20.0, (1.0, -2.0, 0.0, 0.0, 0.0, 0.0)), (20.0, 60.0, (3.0, 0.5, 0.0, 0.0, 0.0, 0.0))]
    expected = analytic.final_state((0.01, *state[1:]), BODY, numeric, burn=burn).stack()
    np.testing.assert_allclose(got, expected, rtol=1e-10, atol=1e-12)
    with pytest.raises(spinaxis.ModelError, match="M3 and f3"):
        adiabatic.affine_map(state, BODY, numeric, [("load", 0, 2)], burn=burn)


def test_a_vectorised_final_state_equals_one_case_at_a_time() -> None:
    """Per-case burn times (a (K, cases) thrust table), inertias and nozzle
    distances, against a loop over the cases; 1e-10 relative."""
    burn = spinaxis.default_scenario().burn()
    rng = np.random.default_rng(7)
    n = 6
    stretch = 1.0 + 0.02 * rng.standard_normal(n)
    d1 = 1000.0 + 10.0 * rng.standard_normal(n)
    le0 = 1.2 + 0.02 * rng.standard_normal(n)
    cases = dataclasses.replace(
        burn,
        times=np.asarray(burn.times)[:, None] * stretch,
        thrust=np.asarray(burn.thrust)[:, None] / stretch,
        inertia0=(d1, np.full(n, 1000.0), np.full(n, 1600.0)),
        le0=le0,
        le_bo=le0 - 0.1,
    )
    state0 = (0.01, 0.005, 6.2832, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    schedule = [(0.0, 62.0, NO_LOADS)]
    together, _ = adiabatic.final_state(state0, (d1, 1000.0, 1600.0, 0.0, 1200.0), schedule, burn=cases)
    for k in range(n):
        one = dataclasses.replace(
            burn,
            times=np.asarray(burn.times) * stretch[k],
            thrust=np.asarray(burn.thrust) / stretch[k],
            inertia0=(d1[k], 1000.0, 1600.0),
            le0=le0[k],
            le_bo=le0[k] - 0.1,
        )
        alone, _ = adiabatic.final_state(state0, (d1[k], 1000.0, 1600.0, 0.0, 1200.0), schedule, burn=one)
        np.testing.assert_allclose([v[k] for v in together], list(alone), rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("length", [1e-6, 1e-4, 1e-3, 1e-2, 0.1])
def test_a_short_interval_keeps_its_digits(length) -> None:
    """A step of a filter or a controller (down to a microsecond) inside the
    burn, against the burning truth at rtol 1e-13: the series stops before
    differentiation on the short interval multiplies its round-off."""
    scenario = spinaxis.default_scenario()
    burn, body = scenario.burn(), scenario.body.as_tuple()
    start = truth.propagate_schedule(
        scenario.initial.as_tuple(), body, scenario.schedule().kernel(), np.array([0.0, 30.0]), burn=burn, rtol=1e-12
    ).stack()[-1]
    segment = [(30.0, 30.0 + length, NO_LOADS)]
    ref = truth.propagate_schedule(
        tuple(start), body, segment, np.array([30.0, 30.0 + length]), burn=burn, rtol=1e-13, atol=1e-15
    ).stack()[-1]
    out, error = adiabatic.final_state(tuple(start), body, segment, burn=burn)
    got = np.array([float(np.asarray(v)) for v in out])
    # Rates (rad/s) and tilt (rad); theta differs by the small-angle model's
    # own second-order term (it grows with the length, not with round-off).
    assert np.all(np.abs(got[:5] - ref[:5]) < 1e-9)
    assert np.all(np.abs(got[6:9] - ref[6:9]) < 1e-7)  # velocity, m/s
    # The estimate is a fraction of the step's own motion (docs/theory/burn.md, eq. (eq-burn-reach)):
    # small, and above the measured error of the rates (1.6e-3 of their motion over 1 us, where the
    # series keep their leading term only; 1e-4 over 1e-4 s).  In units of the quasi-static scale
    # (the interval's Coefficients.error) it is below 1e-3 at every length.
    motion = abs(complex(ref[0] - start[0], ref[1] - start[1]))
    assert abs(complex(got[0] - ref[0], got[1] - ref[1])) / motion <= float(error) < 1e-2
    coef = adiabatic.coefficients(start[2], body, NO_LOADS, burn, 30.0, 30.0 + length)
    assert 0.0 <= float(coef.error) < 1e-3
