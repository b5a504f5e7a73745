"""Process models of spinaxis.estimators (spinaxis.estimators.process) against the core.

References: the closed form (spinaxis.analytic), the core's exact
discretisation (spinaxis.linear.discretise) and a quadrature of the Van Loan
integral.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg

import spinaxis
from spinaxis import analytic, linear
from spinaxis.estimators import ClosedFormTransition, EstimationProblem, LinearProcessModel
from spinaxis.estimators.process import closed_form_attitude
from spinaxis.model import Body, Loads, Schedule, Segment

DEFAULT = spinaxis.example_scenario("constant-mass")


def _with(scenario, **changes):
    return dataclasses.replace(scenario, **changes)


def _closed_form_step(problem, x, dt):
    """Closed form over dt from an estimator state (p, q, psi, phi, [u], M)."""
    names = problem.names
    get = dict(zip(names, x))
    theta0 = problem.theta0
    w0 = np.exp(1j * theta0) * complex(get.get("u_re", 0.0), get.get("u_im", 0.0))
    state = (get["p"], get["q"], problem.r0, get["psi"], get["phi"], theta0, w0.real, w0.imag, 0.0, 0.0, 0.0, 0.0)
    load = problem.segments[0][2]
    load6 = (get["M1"], get["M2"], 0.0, load[3], load[4], load[5])
    out = np.array(analytic.propagate(state, problem.body5, load6, dt), dtype=float)
    lin = linear.to_linear_state(out, theta=theta0 + problem.r0 * dt)
    values = {
        "p": out[0],
        "q": out[1],
        "psi": out[3],
        "phi": out[4],
        "u_re": lin[4],
        "u_im": lin[5],
        "M1": get["M1"],
        "M2": get["M2"],
    }
    return np.array([values[n] for n in names])


BODIES = {
    "default": (1000.0, 1000.0, 1600.0, 0.0, 1200.0),
    "gyrostat": (1000.0, 1000.0, 1600.0, 700.0, 1200.0),
    "near-symmetric": (1000.0, 1040.0, 1600.0, 50.0, 1200.0),
    "prolate": (1600.0, 1600.0, 1000.0, 0.0, 1200.0),
    # Resonance Omega = r0: D3 = 2 D1 with lam = 0 (docs/theory/seed-model.md, cases to survive).
    "resonance": (1000.0, 1000.0, 2000.0, 0.0, 1200.0),
}


@pytest.mark.parametrize("body_name", list(BODIES))
@pytest.mark.parametrize("velocity", [False, True])
def test_kf_transition_equals_the_closed_form_over_dt(body_name: str, velocity: bool) -> None:
    """F x + c of the kf reproduces the closed form over each dt to 1e-10."""
    d1, d2, d3, lam, mass = BODIES[body_name]
    scenario = _with(
        DEFAULT, body=Body((d1, d2, d3), lam, mass), loads=Loads((18.0, -6.0, 0.0), (42.0, -17.0, 12000.0))
    )
    problem = EstimationProblem.from_scenario(scenario, velocity=velocity)
    model = LinearProcessModel(problem)
    rng = np.random.default_rng(11)
    scale = {"p": 0.01, "q": 0.01, "psi": 3e-3, "phi": 3e-3, "u_re": 1.0, "u_im": 1.0, "M1": 20.0, "M2": 20.0}
    for dt in (0.02, 0.1, 1.0, 7.3):
        f, c, q = model.step(0.0, dt)
        for _ in range(4):
            x = np.array([scale[n] * rng.standard_normal() for n in problem.names])
            expected = _closed_form_step(problem, x, dt)
            got = f @ x + c
            size = np.array([scale[n] for n in problem.names])
            np.testing.assert_allclose(got / size, expected / size, rtol=0, atol=1e-10)
        assert not q.any()


def test_kf_transition_is_the_block_of_the_core_discretisation() -> None:
    problem = EstimationProblem.from_scenario(DEFAULT)
    f, c, _ = LinearProcessModel(problem).step(0.0, 0.02)
    load = DEFAULT.schedule().kernel()[0][2]
    f10, g10 = linear.discretise(problem.body5, problem.r0, (0.0, 0.0, 0.0, *load[3:]), 0.02)
    np.testing.assert_array_equal(f[:4, :4], f10[:4, :4])
    np.testing.assert_array_equal(f[:4, 4:6], g10[:4, :2])
    np.testing.assert_array_equal(f[4:, :], np.eye(6)[4:, :])
    assert not c.any()  # the force does not reach p, q, psi, phi


def test_transitions_are_cached_per_dt() -> None:
    model = LinearProcessModel(EstimationProblem.from_scenario(DEFAULT))
    first = model.step(0.0, 0.02)
    again = model.step(10.0, 10.0 + 0.02)  # same dt up to rounding of the times
    assert again[0] is first[0]
    assert len(model.cache) == 1
    model.step(0.0, 0.1)
    assert len(model.cache) == 2
    with pytest.raises(ValueError):
        first[0][0, 0] = 1.0  # cached arrays are read-only


def test_a_step_across_a_segment_boundary_is_split_exactly() -> None:
    schedule = Schedule(
        [
            Segment(0.0, 2.0, Loads((18.0, 0.0, 0.0), (42.0, 0.0, 12000.0))),
            Segment(2.0, 60.0, Loads((3.0, 1.0, 0.0), (0.0, 0.0, 0.0))),
        ]
    )
    scenario = _with(DEFAULT, loads=schedule)
    problem = EstimationProblem.from_scenario(scenario, velocity=True)
    model = LinearProcessModel(problem)
    f, c, _ = model.step(1.9, 2.05)
    f1, c1, _ = model.step(1.9, 2.0)
    f2, c2, _ = model.step(2.0, 2.05)
    jump = np.zeros(problem.n)
    jump[problem.index("M1")], jump[problem.index("M2")] = 3.0 - 18.0, 1.0 - 0.0
    np.testing.assert_allclose(f, f2 @ f1, rtol=0, atol=1e-15)
    np.testing.assert_allclose(c, f2 @ c1 + c2, rtol=0, atol=1e-14)
    # The boundary belongs to the first segment; the step leaving it carries
    # the jump of the prior torque mean: c2 = F2 J + (forcing of segment 1).
    assert problem.segment_of(2.0) == 0 and problem.pieces(2.0, 2.05) == [(pytest.approx(0.05), 1)]
    f_single, c_single, _ = model._single(0.05, 1)
    np.testing.assert_allclose(c2, f_single @ jump + c_single, rtol=0, atol=1e-14)
    assert jump[problem.index("M1")] == -15.0


def test_torque_random_walk_noise_matches_its_integral() -> None:
    problem = EstimationProblem.from_scenario(DEFAULT, torque_walk=0.5)
    model = LinearProcessModel(problem)
    dt = 0.4
    _f, _c, q = model.step(0.0, dt)
    a, _b = model.continuous(0)
    noise = np.zeros((problem.n, problem.n))
    for name in ("M1", "M2"):
        noise[problem.index(name), problem.index(name)] = 0.5**2
    # Q = integral_0^dt expm(A s) L L^T expm(A^T s) ds, by quadrature.
    integrand = lambda s: (scipy.linalg.expm(a * s) @ noise @ scipy.linalg.expm(a.T * s)).ravel()  # noqa: E731
    expected = scipy.integrate.quad_vec(integrand, 0.0, dt, epsabs=1e-16, epsrel=1e-12)[0].reshape(q.shape)
    np.testing.assert_allclose(q, expected, rtol=1e-9, atol=1e-18)
    assert np.all(np.linalg.eigvalsh(q) > -1e-18)


def test_known_torques_enter_as_forcing() -> None:
    problem = EstimationProblem.from_scenario(DEFAULT, torque_sigma=0.0)
    f, c, _ = LinearProcessModel(problem).step(0.0, 0.3)
    full = EstimationProblem.from_scenario(DEFAULT)
    ff, _, _ = LinearProcessModel(full).step(0.0, 0.3)
    np.testing.assert_allclose(c, ff[:4, 4:6] @ np.array([18.0, 0.0]), rtol=1e-15, atol=0)
    np.testing.assert_array_equal(f, ff[:4, :4])


@pytest.mark.parametrize("dt", [0.02, 0.5, 4.0])
def test_closed_form_table_reproduces_the_direct_closed_form(dt: float) -> None:
    body5 = (1000.0, 1000.0, 1600.0, 500.0, 1200.0)
    table = ClosedFormTransition(body5, 6.2832, 500.0, 1000.0)
    direct = ClosedFormTransition(body5, 6.2832, 500.0, 1000.0, mode="direct")
    rng = np.random.default_rng(5)
    lam = 500.0 + 300.0 * rng.standard_normal(15)
    x4 = np.column_stack([0.01 * rng.standard_normal((15, 2)), 3e-3 * rng.standard_normal((15, 2))])
    torque = 20.0 * rng.standard_normal((15, 2))
    reference = closed_form_attitude(x4, torque, lam, body5, 6.2832, dt)
    np.testing.assert_allclose(direct.propagate(x4, torque, lam, dt), reference, rtol=0, atol=1e-17)
    scale = np.max(np.abs(reference), axis=0)
    np.testing.assert_allclose(table.propagate(x4, torque, lam, dt) / scale, reference / scale, rtol=0, atol=1e-13)
    np.testing.assert_allclose(table.matrices(lam, dt), direct.matrices(lam, dt), rtol=0, atol=1e-13)


def test_closed_form_table_is_rebuilt_when_lam_leaves_it() -> None:
    body5 = (1000.0, 1000.0, 1600.0, 0.0, 1200.0)
    table = ClosedFormTransition(body5, 6.2832, 0.0, 10.0)
    lam = np.array([0.0, 35.0])
    phi = table.matrices(lam, 0.1)
    assert table.rebuilds == 1
    reference = ClosedFormTransition(body5, 6.2832, 0.0, 0.0, mode="direct").matrices(lam, 0.1)
    np.testing.assert_allclose(phi, reference, rtol=0, atol=1e-13)
