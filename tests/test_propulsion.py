"""The burn physics on the truth model, against checks that need no code of ours.

docs/theory/burn.md, "Checks that need no code of ours": the rocket equation for an
axial burn, and the exact jet-damping decay of a symmetric body's transverse
rate.  The references are closed-form expressions evaluated here, and a
high-resolution quadrature of the damping exponent.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad

from spinaxis import truth
from spinaxis.errors import ScenarioError
from spinaxis.propulsion import G0, Propulsion, propellant_mass
from spinaxis.scenario import CONSTANT_MASS_TOML, loads_scenario, scenario_to_toml

BODY = (1000.0, 1000.0, 1600.0, 0.0, 1200.0)
TABLE = ((0.0, 12000.0), (57.0, 12000.0), (60.0, 0.0))
MOTOR = Propulsion(
    TABLE, isp=290.0, inertia_burnout=(850.0, 850.0, 1400.0), nozzle_distance=(1.2, 1.1), exit_radius2=0.05
)
PROPULSION = """[propulsion]
thrust = [[0.0, 12000.0], [57.0, 12000.0], [60.0, 0.0]]
isp = 290.0
inertia_burnout = [850.0, 850.0, 1400.0]
nozzle_distance = [1.2, 1.1]
exit_radius2 = 0.05
thrust_offset = [0.0, 0.0015]
thrust_tilt = [0.0035, 0.0]
"""
NO_LOADS = (0.0,) * 6
IMPULSE = 12000.0 * 57.0 + 0.5 * 12000.0 * 3.0  # N s, the table's area


def _impulse(t):
    """Impulse of TABLE at t, written out by hand (the reference)."""
    t = np.asarray(t, dtype=float)
    tail = np.clip(t - 57.0, 0.0, 3.0)
    return 12000.0 * np.clip(t, 0.0, 57.0) + 12000.0 * tail - 2000.0 * tail**2


def _consumed(t):
    return _impulse(t) / IMPULSE


def test_the_thrust_table_integrates_exactly() -> None:
    burn = MOTOR.kernel(BODY)
    assert MOTOR.total_impulse() == pytest.approx(IMPULSE, rel=1e-15)
    assert propellant_mass(TABLE, 290.0) == pytest.approx(IMPULSE / (G0 * 290.0), rel=1e-15)
    t = np.array([0.0, 30.0, 57.0, 58.5, 60.0, 80.0])
    np.testing.assert_allclose(burn.thrust_at(t), [12000.0, 12000.0, 12000.0, 6000.0, 0.0, 0.0])
    np.testing.assert_allclose(burn.impulse_at(t), _impulse(t), rtol=1e-15)
    now = burn.at(t)
    np.testing.assert_allclose(now.thrust, burn.thrust_at(t), rtol=1e-15)
    np.testing.assert_allclose(now.mass, 1200.0 - _impulse(t) / (G0 * 290.0), rtol=1e-15)
    np.testing.assert_allclose(now.inertia[2], 1600.0 - 200.0 * _consumed(t), rtol=1e-15)
    np.testing.assert_allclose(now.nozzle, 1.2 - 0.1 * _consumed(t), rtol=1e-15)
    np.testing.assert_allclose([d[-1] for d in now.inertia], (850.0, 850.0, 1400.0), rtol=1e-15)


def test_an_axial_burn_follows_the_rocket_equation() -> None:
    """v3 = g0 isp ln(m0 / m): no transverse motion, no misalignment."""
    burn = MOTOR.kernel(BODY)
    state0 = (0.0, 0.0, 6.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    t = np.linspace(0.0, 70.0, 71)
    out = truth.propagate_schedule(state0, BODY, [(0.0, 70.0, NO_LOADS)], t, burn=burn, rtol=1e-12, atol=1e-14)
    rocket = G0 * 290.0 * np.log(1200.0 / (1200.0 - _impulse(t) / (G0 * 290.0)))
    np.testing.assert_allclose(out.v3, rocket, rtol=1e-9, atol=1e-12)
    # After burnout the body coasts at the burnout speed.
    assert out.v3[-1] == pytest.approx(rocket[60], rel=1e-9)


def test_jet_damping_decays_the_transverse_rate_exactly() -> None:
    """|p + iq| = |p + iq|(0) exp(-int (D1' + mdot le^2) / D1) for a symmetric body."""
    burn = MOTOR.kernel(BODY)
    state0 = (0.01, 0.005, 6.2832, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    t = np.array([0.0, 20.0, 57.0, 59.0, 60.0, 70.0])
    out = truth.propagate_schedule(state0, BODY, [(0.0, 70.0, NO_LOADS)], t, burn=burn, rtol=1e-12, atol=1e-15)

    propellant = IMPULSE / (G0 * 290.0)

    def rate(s):
        """(D1' + mdot le^2) / D1 from the symbols of docs/theory/burn.md, written out here."""
        mdot = float(np.interp(s, [0.0, 57.0, 60.0, 70.0], [12000.0, 12000.0, 0.0, 0.0])) / (G0 * 290.0)
        c = float(_consumed(s))
        inertia, speed = 1000.0 - 150.0 * c, -150.0 * mdot / propellant
        le = 1.2 - 0.1 * c
        return (speed + mdot * le * le) / inertia

    exponent = [quad(rate, 0.0, end, points=[57.0, 60.0], epsabs=0, epsrel=1e-13, limit=200)[0] for end in t]
    reference = np.hypot(0.01, 0.005) * np.exp(-np.array(exponent))
    np.testing.assert_allclose(np.hypot(out.p, out.q), reference, rtol=1e-9)
    # Jet damping beats the shrinking inertia here: the net exponent is positive.
    assert exponent[-1] > 0.0


def test_the_misalignment_torque_follows_the_thrust_through_tail_off() -> None:
    motor = Propulsion(TABLE, 290.0, (850.0, 850.0, 1400.0), (1.2, 1.1), 0.05, (0.0, 0.0015), (0.0035, 0.0))
    burn = motor.kernel(BODY)
    t = np.array([10.0, 58.5, 61.0])
    thrust = np.array([12000.0, 6000.0, 0.0])
    le = 1.2 - 0.1 * _consumed(t)
    m1, m2, m3 = burn.at(t).torque
    np.testing.assert_allclose(m1, thrust * 0.0015)
    np.testing.assert_allclose(m2, -thrust * le * 0.0035)
    np.testing.assert_allclose(m3, -thrust * 0.0015 * 0.0035)
    assert m1[-1] == m2[-1] == 0.0  # out after burnout
    assert burn.at(t).force[0][1] == pytest.approx(6000.0 * 0.0035)


def test_a_stretched_burn_keeps_its_impulse() -> None:
    longer = MOTOR.with_burn_time(0.03)
    assert longer.total_impulse() == pytest.approx(MOTOR.total_impulse(), rel=1e-14)
    assert longer.burnout == pytest.approx(60.0 * 1.03)
    assert longer.kernel(BODY).thrust_at(30.0) == pytest.approx(12000.0 / 1.03)


def test_propulsion_reads_and_writes_back() -> None:
    scenario = loads_scenario(CONSTANT_MASS_TOML + PROPULSION)
    assert scenario.propulsion.thrust == TABLE
    assert scenario.propulsion.thrust_tilt == (0.0035, 0.0)
    assert loads_scenario(scenario_to_toml(scenario)) == scenario
    assert loads_scenario(CONSTANT_MASS_TOML).propulsion is None


@pytest.mark.parametrize(
    ("line", "replacement", "field", "fragment"),
    [
        ("thrust = ", "thrust = [[0.0, 12000.0], [0.0, 0.0]]", "propulsion.thrust", "increase"),
        ("thrust = ", "thrust = [[0.0, -5.0], [10.0, 0.0]]", "propulsion.thrust", ">= 0 N"),
        ("thrust = ", "thrust = [[0.0, 12000.0]]", "propulsion.thrust", "at least 2 rows"),
        ("isp = ", "isp = 0.0", "propulsion.isp", "> 0"),
        ("thrust = ", "thrust = [[0.0, 12000.0], [500.0, 12000.0]]", "propulsion.thrust", "burnout mass"),
        ("inertia_burnout = ", "inertia_burnout = [100.0, 100.0, 1400.0]", "propulsion.inertia_burnout", "triangle"),
        ("inertia_burnout = ", "inertia_burnout = [0.0, 850.0, 850.0]", "propulsion.inertia_burnout", "> 0"),
        ("nozzle_distance = ", "nozzle_distance = [1.2, -0.1]", "propulsion.nozzle_distance", "> 0"),
        ("inertia_burnout = ", "inertia_burnout = [850.0, 850.0, 1700.0]", "propulsion.inertia_burnout", "raise"),
        ("isp = ", "isp = nan", "propulsion.isp", "finite"),
        ("isp = ", 'isp = "290"', "propulsion.isp", "number"),
    ],
)
def test_bad_propulsion_names_the_field(line: str, replacement: str, field: str, fragment: str) -> None:
    lines = [replacement if ln.startswith(line) else ln for ln in PROPULSION.splitlines()]
    with pytest.raises(ScenarioError) as info:
        loads_scenario(CONSTANT_MASS_TOML + "\n".join(lines) + "\n")
    assert info.value.field == field
    assert fragment in info.value.reason


def test_a_python_built_motor_is_checked_too() -> None:
    with pytest.raises(ScenarioError, match="isp"):
        Propulsion(TABLE, 0.0, (850.0, 850.0, 1400.0), (1.2, 1.1))
    with pytest.raises(ScenarioError, match="burnout mass"):
        MOTOR.check_body((1000.0, 1000.0, 1600.0), 100.0)
