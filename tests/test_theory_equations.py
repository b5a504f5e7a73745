"""The displayed equations of docs/theory/ evaluated on both sides, on the shipped scenarios.

Each test takes one labelled equation (or one stated figure) of a theory page
and evaluates it against a reference that does not share its derivation:
the nonlinear truth model (spinaxis.truth, DOP853), scipy quadrature of the
thrust table, scipy's Euler-angle rotations, or the page's own figure.
Tolerances are stated per test; the scenarios are spinaxis.default_scenario()
(the burn) and the seed's reference case of docs/theory/seed-model.md.
"""

from __future__ import annotations

import control
import numpy as np
import pytest
from scipy.integrate import quad, simpson
from scipy.spatial.transform import Rotation

import spinaxis
from spinaxis import analytic, linear, truth
from spinaxis import burn as adiabatic
from spinaxis.burn.modes import rate_modes
from spinaxis.burn.series import Calculus
from spinaxis.controllers.feedback.mpc import MPCController
from spinaxis.controllers.feedback.regulation import Regulation
from spinaxis.propulsion import G0
from spinaxis.scenario import DEFAULT_SCENARIO_TOML, loads_scenario
from spinaxis.trajectory import metrics_from_state

#: The default burn with its thrust line on the centre of mass and untilted: no torque acts.
FREE_BURN_TOML = DEFAULT_SCENARIO_TOML.replace("thrust_offset = [0.0, 0.0015]", "thrust_offset = [0.0, 0.0]").replace(
    "thrust_tilt = [0.0035, 0.0]", "thrust_tilt = [0.0, 0.0]"
)
assert FREE_BURN_TOML != DEFAULT_SCENARIO_TOML

# docs/theory/seed-model.md, "Accuracy to expect against the truth model".
REF_BODY = (10.0, 10.0, 16.0, 1.5, 100.0)
REF_LOAD = (0.02, -0.01, 0.0, 0.3, -0.2, 50.0)
REF_STATE = (0.01, -0.005, 2.0, 0.01, -0.005, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def _free_burn(**initial):
    """The torque-free default burn, with the ``[initial]`` lines replaced by ``initial``."""
    text = FREE_BURN_TOML
    for key, value in initial.items():
        old = {"rates": "rates = [0.01, 0.005, 6.2832]", "angles": "angles = [0.0, 0.0, 0.0]"}[key]
        assert old in text
        text = text.replace(old, f"{key} = {list(value)}")
    return loads_scenario(text)


def _propellant(burn):
    """m_p from the thrust table alone: the trapezoid integral of F over g0 Isp (exact for a piecewise-linear F)."""
    times, thrust = np.asarray(burn.times, dtype=float), np.asarray(burn.thrust, dtype=float)
    return float(np.sum(0.5 * (thrust[1:] + thrust[:-1]) * np.diff(times)) / (G0 * float(burn.isp)))


def _integral_of_sigma(burn, a, b):
    """int_a^b sigma_1 dt = m_p int (le^2 - k^2) / D1 dc over the propellant consumed.

    docs/theory/burn.md, eq. (eq-burn-free-decay), its second form.
    """
    m_p = _propellant(burn)
    d10, d1bo = burn.inertia0[0], burn.inertia_bo[0]
    k2 = (d10 - d1bo) / m_p
    le0, lebo = burn.le0, burn.le_bo
    consumed = [float(burn.impulse_at(t) / burn.total_impulse) for t in (a, b)]
    integrand = lambda c: ((le0 + c * (lebo - le0)) ** 2 - k2) / (d10 + c * (d1bo - d10))  # noqa: E731
    return m_p * quad(integrand, *consumed, epsabs=0.0, epsrel=1e-13)[0]


# -- docs/theory/burn.md -------------------------------------------------------------------------


def test_jet_damping_radius_of_gyration():
    """D1' = -mdot k^2 with k^2 = (D1,0 - D1,bo) / m_p, and sigma_1 D1 = mdot (le^2 - k^2).

    docs/theory/burn.md, eq. (eq-burn-jet-damping).

    m_p comes from the thrust table; the right-hand sides from the burn state the truth model integrates.
    Tolerance 1e-12 relative (the same arithmetic written two ways).  The page's figures: k^2 = 0.61 m^2,
    not the vehicle's D1/m = 0.83 m^2.
    """
    burn = spinaxis.default_scenario().burn()
    m_p = _propellant(burn)
    assert m_p == pytest.approx(float(burn.propellant), rel=1e-12)
    k2 = (burn.inertia0[0] - burn.inertia_bo[0]) / m_p
    assert round(k2, 2) == 0.61
    assert burn.inertia0[0] / burn.mass0 == pytest.approx(0.8333, abs=1e-4)
    t = np.array([0.0, 10.0, 33.3, 56.9, 58.0, 59.5])  # full thrust and the tail-off
    now = burn.at(t)
    np.testing.assert_allclose(-now.inertia_rate[0], now.mass_flow * k2, rtol=1e-12)
    np.testing.assert_allclose(now.drag[0], now.mass_flow * (now.nozzle**2 - k2), rtol=1e-12)
    assert np.all(now.nozzle**2 > k2)  # the nozzle is aft of k: the jet damps the coning


def test_free_decay_of_the_transverse_rate():
    """|p + iq| falls by exp(-int sigma_1), with no factor sqrt(Omega0/Omega).

    docs/theory/burn.md, eq. (eq-burn-free-decay).

    int sigma_1 from the propellant integral of the page; the truth model (rtol 1e-10) and the closed form
    at 30 s, 57 s and burnout.  Tolerance 1e-9 relative (the truth's integration; the closed form holds it
    to round-off).  The page's figures: int sigma = 0.1906, ratio 0.8265, and the sqrt(Omega0/Omega)
    factor would put it 10 % low.
    """
    sc = _free_burn()
    burn = sc.burn()
    decay = np.exp(-_integral_of_sigma(burn, 0.0, 60.0))
    assert round(_integral_of_sigma(burn, 0.0, 60.0), 4) == 0.1906 and round(decay, 4) == 0.8265
    t = np.array([0.0, 30.0, 57.0, 60.0])
    numeric = spinaxis.simulate(sc, "numeric", t, rtol=1e-10).states
    closed = spinaxis.simulate(sc, "analytic", t).states
    for states in (numeric, closed):
        ratio = np.hypot(states[:, 0], states[:, 1]) / np.hypot(states[0, 0], states[0, 1])
        expected = [np.exp(-_integral_of_sigma(burn, 0.0, tk)) for tk in t]
        np.testing.assert_allclose(ratio, expected, rtol=1e-9)
    # The nutation frequency rises with the spin; a sqrt(Omega0/Omega) factor is 10 % off.
    d_start, d_end = burn.at(0.0).inertia, burn.at(60.0).inertia
    omega = [(d[2] - d[1]) * r / d[0] for d, r in ((d_start, numeric[0, 2]), (d_end, numeric[-1, 2]))]
    assert omega[0] == pytest.approx(3.770, abs=1e-3) and omega[1] == pytest.approx(4.608, abs=1e-3)
    wrong = np.sqrt(omega[0] / omega[1]) * decay
    assert round(wrong, 3) == 0.748 and (decay - wrong) / decay > 0.09


def test_nutation_rate():
    """Phi = int Lambda: Re Phi = ln(Omega / Omega(a)) - int sigma, Im Phi = int Omega for a symmetric body.

    docs/theory/burn.md, eq. (eq-burn-nutation-rate) with delta = 0.

    The code's nutation phase on the full-thrust interval of the default burn, against the spin of the truth
    model (rtol 1e-10, 401 samples), the propellant integral of sigma and Simpson's rule for int Omega.
    Tolerance 1e-10 for the real part (the log term, 0.19, is as large as the decay) and 1e-7 relative for
    the imaginary part (Simpson's rule on the samples).
    """
    sc = spinaxis.default_scenario()
    body, burn = sc.body.as_tuple(), sc.burn()
    coef = adiabatic.coefficients(sc.initial.rates[2], body, (0.0,) * 6, burn, 0.0, 57.0)
    t = np.linspace(0.0, 57.0, 401)
    spin_t = truth.propagate_schedule(sc.initial.as_tuple(), body, [(0.0, 57.0, (0.0,) * 6)], t, burn=burn).stack()
    spin = spin_t[[0, -1], 2]
    now = burn.at(t)
    omega_t = (now.inertia[2] - now.inertia[1]) * spin_t[:, 2] / now.inertia[0]
    assert abs(np.ravel(coef.nutation_phase)[-1].imag - simpson(omega_t, x=t)) < 1e-7 * simpson(omega_t, x=t)
    d_a, d_b = burn.at(0.0).inertia, burn.at(57.0).inertia
    omega_a, omega_b = ((d[2] - d[1]) * r / d[0] for d, r in ((d_a, spin[0]), (d_b, spin[1])))
    expected = np.log(omega_b / omega_a) - _integral_of_sigma(burn, 0.0, 57.0)
    phase = np.ravel(coef.nutation_phase)
    assert abs(phase[0]) < 1e-12
    assert abs(phase[-1].real - expected) < 1e-10
    assert np.log(omega_b / omega_a) > 0.1
    assert abs(float(np.ravel(coef.r)[-1]) - spin[1]) < 1e-10  # the spin of eq-burn-spin


def test_precession_mode_turns_against_the_spin():
    """With no transverse rate Gamma = Gamma(a) e^{-i vartheta}, not e^{+i vartheta}.

    docs/theory/burn.md, eq. (eq-burn-attitude), its d term.

    The torque-free default burn from a tilt of 1 mrad and p = q = 0, truth model (rtol 1e-10) every 10 s.
    Tolerance: 1e-6 of the tilt for the truth (its third-order terms in the 1e-3 rad angles), 1e-9 for the
    closed form on its own phase; the other sign is off by more than the tilt.
    """
    sc = _free_burn(rates=(0.0, 0.0, 6.2832), angles=(1e-3, 0.0, 0.0))
    t = np.linspace(0.0, 60.0, 7)
    x = spinaxis.simulate(sc, "numeric", t, rtol=1e-10).states
    gamma, vartheta = x[:, 3] + 1j * x[:, 4], x[:, 5] - x[0, 5]
    assert vartheta[-1] > 300.0  # 60 s of a spin rising from 6.28 rad/s
    mode = gamma[0] * np.exp(-1j * vartheta)
    np.testing.assert_allclose(gamma, mode, rtol=0, atol=1e-6 * abs(gamma[0]))
    assert np.max(np.abs(gamma - gamma[0] * np.exp(1j * vartheta))) > abs(gamma[0])
    closed = spinaxis.simulate(sc, "analytic", t).states
    own = gamma[0] * np.exp(-1j * (closed[:, 5] - closed[0, 5]))  # its own precession phase, int r
    np.testing.assert_allclose(closed[:, 3] + 1j * closed[:, 4], own, rtol=0, atol=1e-9 * abs(gamma[0]))
    np.testing.assert_allclose(closed[:, 3] + 1j * closed[:, 4], mode, rtol=0, atol=1e-6 * abs(gamma[0]))


@pytest.mark.parametrize("d3", [16.0, 6.0])  # oblate and prolate
def test_sign_of_omega_between_the_two_pages(d3):
    """The positive Omega of the burn page and the seed's s1 s2: both pages' rates turn the same way.

    docs/theory/burn.md, "The adiabatic closed form" (its paragraph on the sign of Omega), and
    docs/theory/seed-model.md, eq. (eq-nutation-frequency).

    Torque-free symmetric body at constant spin 2 rad/s: the truth's p + iq turns exactly at the seed's
    s1 s2; the burn page's Omega is positive, and its rho_+ (oblate) or rho_- (prolate) carries the rates,
    turning as e^{+i Omega t} or e^{-i Omega t}.  Tolerance 1e-9 rad/s of phase rate.
    """
    body = (10.0, 10.0, d3, 0.0, 100.0)
    state = (0.01, 0.005, 2.0) + (0.0,) * 9
    t = np.linspace(0.0, 5.0, 501)
    x = truth.propagate_schedule(state, body, [(0.0, 5.0, (0.0,) * 6)], t, rtol=1e-12, atol=1e-14).stack()
    rate = np.polyfit(t, np.unwrap(np.angle(x[:, 0] + 1j * x[:, 1])), 1)[0]
    seed = analytic.nutation_frequency(body, 2.0)
    assert abs(rate - seed.real) < 1e-9 and abs(seed.imag) < 1e-15
    ones = np.ones((1, 5))
    nodal = tuple(v * ones for v in body)
    modes = rate_modes(nodal, (0 * ones,) * 3, 2.0 * ones, Calculus(np.array([1.0]), 5))
    omega = float(modes.omega[0, 0])
    assert omega > 0 and abs(omega - abs(seed.real)) < 1e-14
    rho_plus, rho_minus = complex(modes.rho_plus[0, 0]), complex(modes.rho_minus[0, 0])
    if d3 > 10.0:  # oblate: p + iq = rho_+ z, z ~ e^{+i Omega t}
        assert rho_minus == 0 and rho_plus == pytest.approx(1j / omega)
        assert seed.real == pytest.approx(omega)
    else:  # prolate: p + iq = rho_- conj(z) ~ e^{-i Omega t}, the seed's s1 s2 = -Omega
        assert rho_plus == 0 and rho_minus == pytest.approx(-1j / omega)
        assert seed.real == pytest.approx(-omega)


def test_burn_accuracy_figures():
    """The accuracy figures of the burning closed form against the truth model (rtol 1e-10).

    docs/theory/burn.md, "The adiabatic closed form" (its accuracy on the default scenario).

    Each group's worst error as a fraction of its motion is within 20 % of the page's figure (rates 3.5e-8,
    attitude 5.2e-4, velocity 9.1e-6; 2001 samples over 60 s).
    """
    sc = spinaxis.default_scenario()
    closed = spinaxis.simulate(sc, model="analytic").states
    ref = spinaxis.simulate(sc, model="numeric", rtol=1e-10).states
    fraction = np.abs(closed - ref).max(axis=0) / np.abs(ref - ref[0]).max(axis=0)
    for columns, figure in (((0, 1), 3.5e-8), ((3, 4), 5.2e-4), ((6, 7, 8), 9.1e-6)):
        assert fraction[list(columns)].max() == pytest.approx(figure, rel=0.2), columns


# -- docs/theory/mpc.md --------------------------------------------------------------------------


def test_mpc_qp_is_the_cost_with_the_known_torque_and_is_rebuilt_along_the_burn():
    """The MPC's QP is its cost with the known torque: J(U) - J(0) = 2 (U^T H U / 2 + g^T U).

    docs/theory/mpc.md, eq. (eq-mpc-cost) and eq. (eq-mpc-qp), on the default burn.

    The cost is evaluated directly from the horizon's predicted nodes; H and g are the controller's.
    Tolerance 1e-9 of the cost change.  The Hessian at 10 s and at 50 s differs by more than 1 %.
    """
    sc = spinaxis.default_scenario()
    body, burn, period, n = sc.body.as_tuple(), sc.burn(), 0.2, 10
    reg = Regulation(
        body, sc.initial.as_tuple(), sc.schedule().kernel(), (1e-4, 1e-3, 1e-2, 20.0), burn=burn, period=period
    )
    mpc = MPCController(reg, [50.0, 50.0], period, n, delay=False)
    assert mpc.H is None and mpc.predictor is None  # no constant Hessian with a burn
    rng = np.random.default_rng(7)
    nav = np.array(sc.initial.as_tuple())
    nav[[0, 1, 3, 4]] += 1e-3 * rng.standard_normal(4)
    md = np.array([2.0, -1.0])
    hessians = {}
    for k in (50, 250):
        t = k * period
        h, g, _ub = mpc._horizon_qp(t, k, nav, md, np.zeros(2))
        h = np.array(h)
        hessians[k] = h
        hz = reg.model.horizon(k, n)
        known = hz.known_torque
        assert np.abs(known).max() > 10.0  # N m: the thrust misalignment at full thrust
        ref = np.zeros((n, 6))
        for j, t_node in enumerate(hz.times):
            w = reg.drift_offset(float(t_node))
            ref[j, 4], ref[j, 5] = w.real, w.imag
        s6 = nav[[0, 1, 3, 4, 6, 7]]
        weights, r_weight = np.diag(reg.Q), reg.R

        def cost(u, hz=hz, s6=s6, ref=ref, known=known, weights=weights, r_weight=r_weight):
            y = (hz.c + hz.Js @ s6 + hz.Jd @ md + hz.Ju @ u).reshape(n, 6) - ref
            torque = (u + np.tile(md, n) + known).reshape(n, 2)
            return float(np.sum(y * y * weights) + np.einsum("ja,ab,jb->", torque, r_weight, torque))

        zero = np.zeros(2 * n)
        for _ in range(3):
            u = 20.0 * rng.standard_normal(2 * n)
            qp = 2.0 * (0.5 * u @ h @ u + g @ u)
            assert cost(u) - cost(zero) == pytest.approx(qp, rel=1e-9)
            # Without M_k the cost is not the controller's (2e-4 of it here): the test sees the known torque.
            assert abs(cost(u, known=0.0) - cost(zero, known=0.0) - qp) > 1e-6 * abs(qp)
    assert np.abs(hessians[250] - hessians[50]).max() > 0.01 * np.abs(hessians[50]).max()


# -- docs/theory/linear.md -----------------------------------------------------------------------


def test_linear_model_holds_f3_in_its_state_matrix():
    """state_space built with another f3 is wrong: the force is a coefficient of A as well as an input.

    docs/theory/linear.md, eq. (eq-linear-model) and the paragraph after it.

    The constant-mass example, 60 s, driven with its own input vector; truth model at rtol 1e-10.  With the
    right A the transverse velocity follows the truth to 1e-5 m/s (page: 3.6e-6); with f3 = 0 in A it misses
    by the whole motion (page: 0.76 m/s), with f3 10 % low by a tenth of it (page: 0.076 m/s).
    """
    sc = spinaxis.example_scenario("constant-mass")
    body, x0, load = sc.body.as_tuple(), sc.initial.as_tuple(), sc.schedule().kernel()[0][2]
    r0 = x0[2]
    t = np.linspace(0.0, 60.0, 601)
    ref = truth.propagate_schedule(x0, body, [(0.0, 60.0, load)], t, rtol=1e-10).stack()
    w_ref = ref[:, 6] + 1j * ref[:, 7]
    inputs = np.repeat(linear.input_vector(load)[:, None], t.size, axis=1)
    misses = {}
    for f3 in (load[5], 0.0, 0.9 * load[5]):
        system = linear.state_space(body, r0, (*load[:5], f3))
        states = control.forced_response(system, T=t, U=inputs, X0=linear.to_linear_state(x0)).states
        out = np.array([linear.from_linear_state(states[:, k], r0, x0[5] + r0 * t[k]) for k in range(t.size)])
        misses[f3] = np.abs(out[:, 6] + 1j * out[:, 7] - w_ref).max()
        assert np.abs(out[:, 8] - ref[:, 8]).max() < 2e-3  # v3 follows the f3 input whichever A
    motion = np.abs(w_ref - w_ref[0]).max()
    assert misses[load[5]] < 1e-5
    assert misses[0.0] == pytest.approx(motion, rel=0.05) and round(misses[0.0], 2) == 0.76
    assert misses[0.9 * load[5]] == pytest.approx(0.1 * misses[0.0], rel=0.05)


# -- docs/theory/seed-model.md -------------------------------------------------------------------


def test_seed_reference_case_figures():
    """The figures of the seed's reference case.

    docs/theory/seed-model.md, "Accuracy to expect against the truth model".

    Truth DOP853 at rtol 1e-11, atol 1e-13, 2001 samples over 60 s.  Each figure within 20 % (the rates
    below 1e-12 rad/s); the cosine loss of eq-cosine-loss cuts the axial velocity error below 1e-7 m/s.
    """
    t = np.linspace(0.0, 60.0, 2001)
    ref = truth.propagate_schedule(REF_STATE, REF_BODY, [(0.0, 60.0, REF_LOAD)], t, rtol=1e-11, atol=1e-13).stack()
    first = np.asarray(analytic.propagate(REF_STATE, REF_BODY, REF_LOAD, t)).T
    second = np.asarray(analytic.propagate(REF_STATE, REF_BODY, REF_LOAD, t, second_order=True)).T
    error = np.abs(first - ref).max(axis=0)
    motion = np.abs(ref - ref[0]).max(axis=0)
    assert error[:2].max() < 1e-12
    assert error[[3, 4]].max() == pytest.approx(1.3e-5, rel=0.2) and motion[3] == pytest.approx(0.024, rel=0.05)
    w = ref[:, 6] + 1j * ref[:, 7]
    assert np.abs(first[:, 6] + 1j * first[:, 7] - w).max() == pytest.approx(1.2e-5, rel=0.2)
    assert np.abs(w - w[0]).max() == pytest.approx(0.34, rel=0.05)
    assert error[8] == pytest.approx(2.1e-3, rel=0.2) and motion[8] == pytest.approx(30.0, rel=0.01)
    assert np.abs(second[:, 8] - ref[:, 8]).max() < 1e-7
    assert np.abs(second[:, 11] - ref[:, 11]).max() < 2e-6 < error[11]


def test_cosine_loss_is_quadrature_of_the_closed_form_cone_angle():
    """J1 = int |Gamma|^2, J2 = int J1, against scipy's adaptive quadrature of the closed form.

    docs/theory/seed-model.md, eq. (eq-cosine-loss).

    Tolerance 1e-10 relative: spinaxis's Gauss-Legendre panels are at round-off.
    """
    t_end = 17.3

    def cone2(tau):
        out = analytic.propagate(REF_STATE, REF_BODY, REF_LOAD, np.array([tau]))
        return float(out[3][0] ** 2 + out[4][0] ** 2)

    j1_ref = quad(cone2, 0.0, t_end, epsabs=0.0, epsrel=1e-12, limit=400)[0]
    j2_ref = quad(lambda tau: (t_end - tau) * cone2(tau), 0.0, t_end, epsabs=0.0, epsrel=1e-12, limit=400)[0]
    j1, j2 = analytic.cosine_loss(REF_STATE, REF_BODY, REF_LOAD, np.array([0.0, t_end]))
    assert float(j1[-1]) == pytest.approx(j1_ref, rel=1e-10)
    assert float(j2[-1]) == pytest.approx(j2_ref, rel=1e-10)


# -- docs/theory/index.md ------------------------------------------------------------------------


def test_euler_sequence_and_the_names():
    """R = R3(theta) R1(psi) R2(phi), coning and nutation as the theory index names them.

    docs/theory/index.md, "Names and conventions".

    The rotation against scipy's intrinsic z-x-y sequence; the body z axis in inertial axes to first order
    against -i e^{i theta} Gamma; coning and nutation against their definitions.  Tolerance 1e-14, and
    second order (1e-5 of a 1e-3 rad tilt) for the first-order tilt.
    """
    rng = np.random.default_rng(11)
    psi, phi, theta = rng.uniform(-1.0, 1.0, 3)
    expected = Rotation.from_euler("ZXY", [theta, psi, phi]).as_matrix()
    np.testing.assert_allclose(truth.rotation_matrix(psi, phi, theta), expected, atol=1e-14)
    small = 1e-3 * rng.uniform(-1.0, 1.0, 2)
    spin_axis = truth.rotation_matrix(small[0], small[1], theta)[:, 2]
    tilt = -1j * np.exp(1j * theta) * (small[0] + 1j * small[1])
    assert abs(complex(spin_axis[0], spin_axis[1]) - tilt) < 1e-5 * abs(tilt)
    body = (1000.0, 900.0, 1600.0, 5.0, 1200.0)
    state = (0.01, -0.02, 6.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    metrics = metrics_from_state(state, state, body)
    momentum = np.array([body[0] * state[0], body[1] * state[1], body[2] * state[2] + body[3]])
    assert metrics["coning"] == pytest.approx(abs(complex(state[0], state[1])), rel=1e-14)
    assert metrics["nutation"] == pytest.approx(np.arccos(momentum[2] / np.linalg.norm(momentum)), rel=1e-10)
