"""Tests of the LTI state-space model (spinaxis.linear).

Independent references: scipy's expm and quadrature, python-control's own
simulation, the characteristic polynomial derived by hand, and the nonlinear
truth model (spinaxis.truth) in a convergence-order test.
"""

from __future__ import annotations

import control
import numpy as np
import pytest
import scipy.integrate
import scipy.linalg

from spinaxis import linear, truth
from spinaxis.errors import ModelError

REF_BODY = (10.0, 10.0, 16.0, 1.5, 100.0)
REF_LOAD = (0.02, -0.01, 0.0, 0.3, -0.2, 50.0)
REF_STATE = (0.01, -0.005, 2.0, 0.01, -0.02, 0.3, 0.1, -0.2, 1.0, 5.0, -3.0, 2.0)

BODIES = {
    "reference": (10.0, 10.0, 16.0, 1.5, 100.0),
    "near-symmetric": (10.0, 11.0, 16.0, 1.5, 100.0),
    "prolate": (16.0, 16.0, 10.0, 0.0, 100.0),
    "unstable": (10.0, 14.0, 12.0, 0.0, 80.0),  # spin about the intermediate axis
}


def test_matrices_entries():
    """Spot-check A and B against the equations of docs/theory/linear.md written by hand."""
    a, b = linear.matrices(REF_BODY, 2.0, REF_LOAD)
    a1 = a2 = ((16.0 - 10.0) * 2.0 + 1.5) / 10.0
    f1, f2, f3, m = 0.3, -0.2, 50.0, 100.0
    x = np.array([0.1, -0.2, 0.03, -0.04, 0.5, 0.6, 7.0, 8.0, 9.0, 10.0])
    p, q, psi, phi, ur, ui, rr, ri, v3, _x3 = x
    u = np.array([0.02, -0.01, f1, f2, f3])
    gamma = psi + 1j * phi
    f = f1 + 1j * f2
    du = -2j * (ur + 1j * ui) + (f - 1j * f3 * gamma) / m
    drho = (ur + 1j * ui) - 2j * (rr + 1j * ri)
    dgamma = (p + 1j * q) - 2j * gamma
    expected = [
        0.02 / 10.0 - a1 * q,
        -0.01 / 10.0 + a2 * p,
        dgamma.real,
        dgamma.imag,
        du.real,
        du.imag,
        drho.real,
        drho.imag,
        (f3 - (np.conj(f) * gamma).imag) / m,
        v3,
    ]
    np.testing.assert_allclose(a @ x + b @ u, expected, rtol=1e-14, atol=1e-16)


@pytest.mark.parametrize("name", sorted(BODIES))
def test_characteristic_polynomial_and_poles(name):
    """det(sI - A) = (s^2 + a1 a2) (s^2 + r0^2)^3 s^2: nutation +-i Omega
    (Omega^2 = a1 a2), the turning frame +-i r0 for attitude, velocity and
    position, and a double 0 for v3, x3."""
    body = BODIES[name]
    r0 = 2.0
    a1, a2 = linear.nutation_coefficients(body, r0)
    assert (a1 * a2 < 0) == (name == "unstable")
    a, _b = linear.matrices(body, r0, REF_LOAD)
    rng = np.random.default_rng(5)
    for s in rng.normal(size=6) + 1j * rng.normal(size=6):
        expected = (s**2 + a1 * a2) * (s**2 + r0**2) ** 3 * s**2
        np.testing.assert_allclose(np.linalg.det(s * np.eye(10) - a), expected, rtol=1e-12)
    # The poles: +-i r0 (triple) and 0 (double) are defective, so a numerical
    # eigensolver only finds them to ~eps^(1/3) ~ 1e-5.
    sys = linear.state_space(body, r0, REF_LOAD)
    omega = np.sqrt(complex(a1)) * np.sqrt(complex(a2))
    expected = np.array([1j * omega, -1j * omega] + [1j * r0, -1j * r0] * 3 + [0.0, 0.0])
    poles = sys.poles()
    for pole in expected:
        assert np.min(np.abs(poles - pole)) < 1e-4
    if name == "unstable":
        assert np.max(poles.real) > 0.1


def test_state_space_names_and_shape():
    sys = linear.state_space(REF_BODY, 2.0, REF_LOAD)
    assert isinstance(sys, control.StateSpace)
    assert sys.state_labels == list(linear.LINEAR_STATES)
    assert sys.input_labels == ["M1", "M2", "f1", "f2", "f3"]
    assert sys.output_labels == list(linear.LINEAR_STATES)
    np.testing.assert_array_equal(sys.C, np.eye(10))
    np.testing.assert_array_equal(sys.D, np.zeros((10, 5)))


@pytest.mark.parametrize("dt", [0.05, 1.0, 7.3])
def test_discretise_matches_expm_and_quadrature(dt):
    a, b = linear.matrices(REF_BODY, 2.0, REF_LOAD)
    f, g = linear.discretise(REF_BODY, 2.0, REF_LOAD, dt)
    np.testing.assert_allclose(f, scipy.linalg.expm(a * dt), rtol=1e-12, atol=1e-13)
    g_quad, _err = scipy.integrate.quad_vec(lambda s: scipy.linalg.expm(a * s) @ b, 0.0, dt, epsabs=1e-14, epsrel=1e-13)
    np.testing.assert_allclose(g, g_quad, rtol=1e-10, atol=1e-13 * max(dt, 1.0) ** 2)


@pytest.mark.parametrize("name", sorted(BODIES))
def test_propagate_equals_chained_discrete_steps(name):
    body = BODIES[name]
    dt, steps = 0.1, 300
    r0 = REF_STATE[2]
    f, g = linear.discretise(body, r0, REF_LOAD, dt)
    u = linear.input_vector(REF_LOAD)
    x = [linear.to_linear_state(np.asarray(REF_STATE))]
    for _ in range(steps):
        x.append(f @ x[-1] + g @ u)
    x = np.array(x)
    t = dt * np.arange(steps + 1)
    exact = linear.to_linear_state(np.stack(linear.propagate(REF_STATE, body, REF_LOAD, t), -1))
    scale = np.max(np.abs(exact), axis=0)
    assert np.max(np.abs(x - exact) / scale) < 1e-10


def test_python_control_forced_response_matches_propagate():
    """python-control simulates the StateSpace on its own (matrix exponential per
    step with the input held); it must match propagate."""
    t = np.linspace(0.0, 60.0, 601)
    sys = linear.state_space(REF_BODY, REF_STATE[2], REF_LOAD)
    x0 = linear.to_linear_state(np.asarray(REF_STATE))
    inputs = np.repeat(linear.input_vector(REF_LOAD)[:, None], t.size, axis=1)
    response = control.forced_response(sys, t, inputs, initial_state=x0)
    exact = linear.to_linear_state(np.stack(linear.propagate(REF_STATE, REF_BODY, REF_LOAD, t), -1))
    scale = np.maximum(np.max(np.abs(exact), axis=0), 1.0)
    # Measured: 1.3e-13 relative to each state's largest value.
    assert np.max(np.abs(response.states.T - exact) / scale) < 1e-8
    np.testing.assert_allclose(response.outputs, response.states, rtol=0, atol=0)


def test_python_control_initial_response_zero_load():
    t = np.linspace(0.0, 30.0, 301)
    zero = (0.0,) * 6
    sys = linear.state_space(REF_BODY, REF_STATE[2], zero)
    x0 = linear.to_linear_state(np.asarray(REF_STATE))
    response = control.initial_response(sys, t, x0)
    exact = linear.to_linear_state(np.stack(linear.propagate(REF_STATE, REF_BODY, zero, t), -1))
    scale = np.maximum(np.max(np.abs(exact), axis=0), 1.0)
    assert np.max(np.abs(response.states.T - exact) / scale) < 1e-8


def test_linear_state_round_trip_and_zero_time():
    rng = np.random.default_rng(6)
    states = rng.normal(size=(7, 12))
    x10 = linear.to_linear_state(states)
    back = np.stack(linear.from_linear_state(x10, states[:, 2], states[:, 5]), -1)
    np.testing.assert_allclose(back, states, rtol=1e-14, atol=1e-15)
    out = np.array(linear.propagate(REF_STATE, REF_BODY, REF_LOAD, 0.0))
    np.testing.assert_allclose(out, REF_STATE, rtol=1e-15, atol=1e-16)
    assert np.shape(linear.propagate(REF_STATE, REF_BODY, REF_LOAD, np.zeros((2, 3)))[0]) == (2, 3)


def test_pure_spin_translation_is_exact():
    """With p = q = psi = phi = 0 and M = 0 the linearisation is exact, so
    w = w0 + e^{i theta0} f (e^{i r0 t} - 1)/(i r0 m) and v3 = v30 + f3 t/m."""
    r0, theta0, mass = 2.0, 0.4, REF_BODY[4]
    f, f3 = 0.3 - 0.2j, 50.0
    state0 = (0.0, 0.0, r0, 0.0, 0.0, theta0, 0.1, -0.3, 2.0, 5.0, 1.0, -3.0)
    t = np.linspace(0.0, 30.0, 61)
    out = linear.propagate(state0, REF_BODY, (0, 0, 0, f.real, f.imag, f3), t)
    k = np.exp(1j * theta0) * f / (1j * r0 * mass)
    w = (0.1 - 0.3j) + k * (np.exp(1j * r0 * t) - 1)
    xi = (5.0 + 1.0j) + (0.1 - 0.3j) * t + k * ((np.exp(1j * r0 * t) - 1) / (1j * r0) - t)
    np.testing.assert_allclose(out[6] + 1j * out[7], w, rtol=0, atol=1e-13)
    np.testing.assert_allclose(out[8], 2.0 + f3 * t / mass, rtol=1e-14)
    np.testing.assert_allclose(out[9] + 1j * out[10], xi, rtol=0, atol=1e-12)
    np.testing.assert_allclose(out[11], -3.0 + 2.0 * t + f3 * t**2 / (2 * mass), rtol=1e-14)
    np.testing.assert_allclose(out[5], theta0 + r0 * t, rtol=1e-15)


def test_schedule_chaining():
    t = np.linspace(0.0, 60.0, 121)
    one = np.stack(linear.propagate_schedule(REF_STATE, REF_BODY, [(0.0, 60.0, REF_LOAD)], t), -1)
    two = np.stack(
        linear.propagate_schedule(REF_STATE, REF_BODY, [(0.0, 23.7, REF_LOAD), (23.7, 60.0, REF_LOAD)], t),
        -1,
    )
    direct = np.stack(linear.propagate(REF_STATE, REF_BODY, REF_LOAD, t), -1)
    scale = np.maximum(np.max(np.abs(one), axis=0), 1.0)
    assert np.max(np.abs(one - direct) / scale) < 1e-14
    assert np.max(np.abs(one - two) / scale) < 1e-12
    # Different loads: the second segment starts from the first's end state.
    load_b = (-0.05, 0.03, 0.0, 0.0, 0.1, 40.0)
    chained = np.stack(
        linear.propagate_schedule(REF_STATE, REF_BODY, [(0.0, 20.0, REF_LOAD), (20.0, 60.0, load_b)], t),
        -1,
    )
    mid = np.array(linear.propagate(REF_STATE, REF_BODY, REF_LOAD, 20.0))
    late = np.stack(linear.propagate(mid, REF_BODY, load_b, t[t > 20.0] - 20.0), -1)
    np.testing.assert_allclose(chained[t > 20.0], late, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(chained[t == 20.0][0], mid, rtol=1e-15, atol=0)


def test_axial_torque_is_refused_by_the_time_invariant_forms():
    load = (0.0, 0.0, 0.1, 0.0, 0.0, 50.0)
    with pytest.raises(ModelError, match=r"M3 = 0.*model='numeric'"):
        linear.propagate(REF_STATE, REF_BODY, load, [0.0, 1.0])
    for build in (linear.matrices, linear.state_space):
        with pytest.raises(ModelError, match="M3"):
            build(REF_BODY, 2.0, load)


def test_an_axial_torque_makes_the_schedule_time_varying():
    """With M3 the spin changes: the schedule is frozen per interval and the
    spin follows D3 r' = M3 exactly (D1 = D2, so (D2 - D1) p q = 0)."""
    load = (0.0, 0.0, 0.1, 0.0, 0.0, 50.0)
    t = np.linspace(0.0, 2.0, 5)
    out = linear.propagate_schedule(REF_STATE, REF_BODY, [(0.0, 1.0, REF_LOAD), (1.0, 2.0, load)], t)
    spin = np.where(t <= 1.0, REF_STATE[2], REF_STATE[2] + 0.1 * (t - 1.0) / REF_BODY[2])
    np.testing.assert_allclose(out.r, spin, rtol=1e-12, atol=0)


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: linear.discretise(REF_BODY, 2.0, REF_LOAD, 0.0), "dt"),
        (lambda: linear.matrices(REF_BODY, float("nan"), REF_LOAD), "r0"),
        (lambda: linear.matrices((10.0, 10.0, 16.0, 1.5), 2.0, REF_LOAD), "body: must have 5"),
        (lambda: linear.propagate(REF_STATE[:6], REF_BODY, REF_LOAD, 1.0), "state0: must have 12"),
        (lambda: linear.propagate(REF_STATE, REF_BODY, REF_LOAD, [np.inf]), "t"),
        (lambda: linear.propagate_schedule(REF_STATE, REF_BODY, [(0.0, 1.0, REF_LOAD)], [2.0]), "t: must lie within"),
    ],
)
def test_bad_arguments_name_the_argument(call, message):
    with pytest.raises(ModelError, match=message):
        call()


# ---------------------------------------------------------------------------
# Linear model against the nonlinear truth model: convergence order
# ---------------------------------------------------------------------------


def _linearisation_errors(body, scale, force):
    """Max |truth - linear| per state over 60 s when the initial transverse rates,
    angles and the transverse torques are multiplied by ``scale``."""
    state0 = (0.01 * scale, -0.008 * scale, 2.0, 0.02 * scale, -0.015 * scale, 0.3, 0.1, -0.2, 1.0, 5.0, -3.0, 2.0)
    load = (0.02 * scale, -0.01 * scale, 0.0) + force
    t = np.linspace(0.0, 60.0, 601)
    exact = truth.propagate_schedule(state0, body, [(0.0, 60.0, load)], t, rtol=1e-13, atol=1e-15).stack()
    approx = np.stack(linear.propagate(state0, body, load, t), -1)
    return np.max(np.abs(exact - approx), axis=0)


@pytest.mark.parametrize("name", ["reference", "near-symmetric"])
def test_linearisation_error_is_second_order(name):
    """With amplitude eps (initial p, q, psi, phi and M1, M2 all scaled by eps)
    and no force, the neglected terms are quadratic and cubic in eps.  The
    truth equations are odd under (p, q, psi, phi, M1, M2) -> -(...), and theta
    and r are even, so the errors separate cleanly:

    * theta (and r when D1 != D2): error ~ eps^2, it falls 4x when eps halves;
    * psi, phi (and p, q when D1 != D2): error ~ eps^3 against motion ~ eps,
      so the relative error is second order: absolute error falls 8x;
    * p, q for D1 = D2: exact (r is constant, seed eq. (1) is then linear).

    Measured orders over eps = 1, 1/2 (log2 of the error ratio): theta 2.000,
    psi and phi 3.000; r and p, q (D1 != D2) 2.00 and 3.00.
    """
    body = BODIES[name]
    zero_force = (0.0, 0.0, 0.0)
    big, small = (_linearisation_errors(body, s, zero_force) for s in (1.0, 0.5))
    with np.errstate(divide="ignore", invalid="ignore"):  # exact components give 0/0
        order = np.log2(big / small)
    assert big[5] > 1e-4, "theta error must be far above the truth model's tolerance"
    assert abs(order[5] - 2.0) < 0.05  # theta
    np.testing.assert_allclose(order[3:5], 3.0, atol=0.05)  # psi, phi
    if name == "reference":
        assert np.max(big[0:2]) < 1e-12
    else:
        assert abs(order[2] - 2.0) < 0.05  # r
        np.testing.assert_allclose(order[0:2], 3.0, atol=0.05)
    # With zero force the translation is exactly linear: w constant, x linear.
    assert np.max(big[6:12]) < 1e-10


def test_linearisation_axial_velocity_error_is_second_order():
    """With thrust f3 the axial velocity misses the cosine loss
    -(f3/2m) int |Gamma|^2 (docs/theory/seed-model.md, "Beyond the paper: the
    cosine loss"): an eps^2 error that falls 4x."""
    body = BODIES["reference"]
    big, small = (_linearisation_errors(body, s, (0.3, -0.2, 50.0)) for s in (1.0, 0.5))
    assert abs(np.log2(big[8] / small[8]) - 2.0) < 0.05
    assert abs(np.log2(big[11] / small[11]) - 2.0) < 0.05
