"""The seeded cases of the validity calibration and the error each one measures.

Shared by ``benchmarks/bench_calibration.py`` (the full stratified set) and
``tests/test_calibration.py`` (a seeded subset).  Each case is a scenario
built through the public API (:func:`spinaxis.scenario.validate_scenario_dict`)
from a seed, a stratum and an index, so a case is the same whatever order or
process it runs in.  :func:`measure` runs it as a user does,
``spinaxis.simulate(s, model="analytic")``, whose ``traj.validity`` is the
estimate, and the truth model, ``spinaxis.simulate(s, model="numeric",
rtol=1e-10)``, and forms the measured error of each quantity as a fraction of
its motion exactly as :func:`spinaxis.validity.estimate` does: the largest
error over the samples divided by the largest change of the closed-form
quantity from its start (``rates`` ``p + i q``, ``attitude`` ``psi + i phi``,
``velocity`` the larger of ``v1 + i v2`` and ``v3``).

The strata (:data:`STRATA`) reach beyond the constant-mass set the factor was
first calibrated on: burns, low spin down to where the burning closed form
is refused, initial tilts up to :data:`spinaxis.validity.TILT_LIMIT`, near
resonance (``D3/D1`` near 1, and ``|r - Omega|`` small through the rotor
momentum), large transverse torques and an axial torque.
"""

from __future__ import annotations

import copy
import math
import warnings

import numpy as np

import spinaxis
from spinaxis import validity
from spinaxis.errors import ModelError, ScenarioError
from spinaxis.scenario import scenario_to_dict, validate_scenario_dict

__all__ = ["FLOOR", "SEED", "STRATA", "TRUTH", "case", "cases", "measure", "measured_errors"]

#: Seed of the whole set; case ``k`` of a stratum draws from ``(SEED, stratum, k)``.
SEED = 20261222

#: Truth-model options (``spinaxis.simulate(..., model="numeric", **TRUTH)``):
#: DOP853 at rtol 1e-10 (atol 1e-12, the default), quaternion kinematics so
#: that no tilt meets the 3-1-2 singularity.
TRUTH = {"rtol": 1e-10, "kinematics": "quaternion"}

#: An error at most this fraction of its motion counts as covered whatever
#: the estimate: a tenth of the default flag threshold.  Below it the
#: dropped small-angle terms are no longer the whole error (the adiabatic
#: series of a spin change, the truth model's own tolerance), and no flag acts.
FLOOR = 0.1 * validity.THRESHOLD

#: Samples per period of the faster of the spin and the nutation, and the
#: bounds on the samples of a case.
PER_PERIOD = 30
STEPS = (601, 4001)

#: The default burn's motor, the base of the burning strata.
_DEFAULT = scenario_to_dict(spinaxis.default_scenario())


def _log_uniform(rng, low, high):
    return float(10 ** rng.uniform(math.log10(low), math.log10(high)))


def _sign(rng):
    return float(rng.choice([-1.0, 1.0]))


def _body(rng, d3_ratio, asymmetry=0.05, lam=None):
    d1 = 1000.0
    d2 = d1 * (1.0 + rng.uniform(-asymmetry, asymmetry))
    d3 = min(d1 * d3_ratio, 0.999 * (d1 + d2))
    lam = float(rng.choice([0.0, rng.uniform(-200.0, 200.0)])) if lam is None else lam
    return {"inertia": [d1, d2, d3], "rotor_momentum": lam, "mass": 1200.0}


def _d3_ratio(rng):
    return float(rng.choice([rng.uniform(0.3, 0.9), rng.uniform(1.1, 1.8)]))


def _rates(rng, spin, low=10**-3.5, high=0.5):
    amplitude = _log_uniform(rng, low, high) * abs(spin)
    angle = rng.uniform(0.0, 2.0 * math.pi)
    return [amplitude * math.cos(angle), amplitude * math.sin(angle), spin]


def _angles(rng, low=1e-4, high=0.2):
    size = _log_uniform(rng, low, high)
    angle = rng.uniform(0.0, 2.0 * math.pi)
    return [size * math.cos(angle), size * math.sin(angle), 0.0]


def _loads(rng, torque_range=(1e-2, 10**1.5), axial=0.0):
    torque = _log_uniform(rng, *torque_range) * rng.standard_normal(2) / math.sqrt(2.0)
    force = [50.0 * rng.standard_normal(), 50.0 * rng.standard_normal(), rng.uniform(0.0, 12000.0)]
    return {"torque": [float(torque[0]), float(torque[1]), axial], "force": [float(f) for f in force]}


def _motor(rng, variant):
    """A ``[propulsion]`` table: the default motor or one of its variants."""
    motor = copy.deepcopy(_DEFAULT["propulsion"])
    if variant == "default":
        return motor, 60.0
    if variant == "short":  # short, high thrust
        thrust, burn = rng.uniform(40000.0, 60000.0), rng.uniform(8.0, 12.0)
    elif variant == "long":
        thrust, burn = rng.uniform(3000.0, 5000.0), rng.uniform(120.0, 150.0)
    else:  # "inertia": the default thrust, other inertia ratios at ignition and burnout
        thrust, burn = 12000.0, 57.0
    motor["thrust"] = [[0.0, thrust], [burn, thrust], [burn + min(3.0, 0.1 * burn), 0.0]]
    motor["isp"] = 290.0 * 57.0 * 12000.0 / (burn * thrust)  # about the same propellant
    motor["thrust_offset"] = [float(x) for x in 0.002 * rng.standard_normal(2)]
    motor["thrust_tilt"] = [float(x) for x in 0.004 * rng.standard_normal(2)]
    return motor, burn + min(3.0, 0.1 * burn)


def _burn_case(rng, spin):
    variant = str(rng.choice(["default", "short", "long", "inertia"]))
    motor, duration = _motor(rng, variant)
    data = copy.deepcopy(_DEFAULT)
    data["propulsion"] = motor
    if variant == "inertia":
        ratio = _d3_ratio(rng)
        shrink = rng.uniform(0.75, 0.95)
        data["body"]["inertia"] = [1000.0, 1000.0, 1000.0 * ratio]
        motor["inertia_burnout"] = [1000.0 * shrink, 1000.0 * shrink, 1000.0 * ratio * shrink * rng.uniform(0.9, 1.0)]
    data["initial"]["rates"] = _rates(rng, spin, high=0.05)
    data["initial"]["angles"] = _angles(rng, high=0.05)
    return data, duration, variant


def _constant_mass(rng):
    spin = _log_uniform(rng, 0.3, 10.0) * _sign(rng)
    data = {
        "body": _body(rng, _d3_ratio(rng)),
        "loads": _loads(rng),
        "initial": {"rates": _rates(rng, spin), "angles": _angles(rng)},
    }
    return data, rng.uniform(20.0, 80.0), "constant-mass"


def _burn(rng):
    return _burn_case(rng, _log_uniform(rng, 2.0, 10.0))


def _low_spin(rng):
    spin = _log_uniform(rng, 1e-3, 0.3) * _sign(rng)
    if rng.uniform() < 0.5:
        data, duration, variant = _burn_case(rng, abs(spin))
        return data, duration, f"burn {variant}"
    data = {
        "body": _body(rng, _d3_ratio(rng)),
        "loads": _loads(rng),
        "initial": {"rates": _rates(rng, spin, low=1e-3, high=0.5), "angles": _angles(rng)},
    }
    return data, rng.uniform(20.0, 80.0), "constant-mass"


def _large_tilt(rng):
    spin = _log_uniform(rng, 0.3, 10.0) * _sign(rng)
    size = rng.uniform(0.2, validity.TILT_LIMIT)
    angle = rng.uniform(0.0, 2.0 * math.pi)
    data = {
        "body": _body(rng, _d3_ratio(rng)),
        "loads": _loads(rng),
        "initial": {
            "rates": _rates(rng, spin, high=0.05),
            "angles": [size * math.cos(angle), size * math.sin(angle), 0.0],
        },
    }
    return data, rng.uniform(20.0, 80.0), "constant-mass"


def _near_resonance(rng):
    spin = _log_uniform(rng, 0.3, 10.0) * _sign(rng)
    if rng.uniform() < 0.5:  # D3/D1 near 1: a slow nutation
        body = _body(rng, 1.0 + rng.uniform(-0.05, 0.05), asymmetry=0.01, lam=0.0)
        kind = "D3/D1 near 1"
    else:  # |r - Omega| small: the rotor momentum brings the nutation to the spin
        ratio = rng.uniform(1.3, 1.8)
        detune = _log_uniform(rng, 1e-3, 0.1) * _sign(rng)
        lam = (2.0 - ratio + detune) * 1000.0 * spin
        body = _body(rng, ratio, asymmetry=0.01, lam=float(lam))
        kind = "|r - Omega| small"
    data = {"body": body, "loads": _loads(rng), "initial": {"rates": _rates(rng, spin), "angles": _angles(rng)}}
    return data, rng.uniform(20.0, 80.0), kind


def _transverse_torque(rng):
    spin = _log_uniform(rng, 0.3, 10.0) * _sign(rng)
    data = {
        "body": _body(rng, _d3_ratio(rng)),
        "loads": _loads(rng, torque_range=(30.0, 1000.0)),
        "initial": {"rates": _rates(rng, spin, high=0.05), "angles": _angles(rng, high=0.05)},
    }
    return data, rng.uniform(20.0, 80.0), "constant-mass"


def _axial_torque(rng):
    spin = _log_uniform(rng, 1.0, 10.0) * _sign(rng)
    body = _body(rng, _d3_ratio(rng))
    duration = rng.uniform(20.0, 80.0)
    # At most a 30 % change of the spin over the run, either way.
    axial = rng.uniform(-0.3, 0.3) * abs(spin) * body["inertia"][2] / duration
    data = {
        "body": body,
        "loads": _loads(rng, axial=float(axial)),
        "initial": {"rates": _rates(rng, spin, high=0.2), "angles": _angles(rng)},
    }
    return data, duration, "constant-mass"


#: The strata, each a draw ``rng -> (scenario sections, duration s, kind)``.
STRATA = {
    "constant mass": _constant_mass,
    "burn": _burn,
    "low spin": _low_spin,
    "large tilt": _large_tilt,
    "near resonance": _near_resonance,
    "transverse torque": _transverse_torque,
    "axial torque": _axial_torque,
}


def _steps(data, duration):
    """Samples that resolve the faster of the spin and the nutation (:data:`PER_PERIOD`)."""
    d1, _, d3 = data["body"]["inertia"]
    spin = abs(data["initial"]["rates"][2])
    nutation = abs((d3 - d1) * spin + data["body"]["rotor_momentum"]) / d1
    wanted = duration * max(spin, nutation) / (2.0 * math.pi) * PER_PERIOD
    return int(min(max(math.ceil(wanted), STEPS[0]), STEPS[1]))


def case(stratum, index, seed=SEED):
    """Case ``index`` of ``stratum``: its scenario and what kind it is.

    Parameters
    ----------
    stratum : str
        A key of :data:`STRATA`.
    index : int
        Case number within the stratum, >= 0.
    seed : int, optional
        Seed of the set.

    Returns
    -------
    scenario : spinaxis.Scenario
    kind : str
        The variant drawn (``"constant-mass"``, ``"default"``, ``"short"``, ...).
    """
    rng = np.random.default_rng([seed, list(STRATA).index(stratum), index])
    data, duration, kind = STRATA[stratum](rng)
    data = copy.deepcopy(data)
    data.setdefault("initial", {}).setdefault("angles", [0.0, 0.0, 0.0])
    data["time"] = {"duration": float(duration), "steps": _steps(data, duration)}
    return validate_scenario_dict(data), kind


def cases(per_stratum):
    """``(stratum, index)`` of the first ``per_stratum`` cases of every stratum.

    Parameters
    ----------
    per_stratum : int or dict
        Cases per stratum (a dict: per stratum name).

    Returns
    -------
    list of (str, int)
    """
    counts = per_stratum if isinstance(per_stratum, dict) else dict.fromkeys(STRATA, int(per_stratum))
    return [(name, k) for name in STRATA for k in range(counts[name])]


def _pair(states, k):
    return states[:, k] + 1j * states[:, k + 1]


def _fraction(error, values):
    """``validity``'s measure: the largest error over the largest change from the start."""
    change = float(np.max(np.abs(values - values[0])))
    worst = float(np.max(error))
    if change > 0:
        return worst / change
    return math.inf if worst > 0 else 0.0


def measured_errors(closed, reference):
    """Measured error of each quantity as a fraction of its closed-form motion.

    Parameters
    ----------
    closed, reference : ndarray, shape (N, 12)
        Closed-form and truth-model states on the same samples.

    Returns
    -------
    dict
        ``rates``, ``attitude``, ``velocity`` (the larger of ``v1 + i v2``
        and ``v3``), as :func:`spinaxis.validity.estimate` forms its fractions.
    """
    out = {}
    for name, k in (("rates", 0), ("attitude", 3)):
        out[name] = _fraction(np.abs(_pair(closed, k) - _pair(reference, k)), _pair(closed, k))
    transverse = _fraction(np.abs(_pair(closed, 6) - _pair(reference, 6)), _pair(closed, 6))
    axial = _fraction(np.abs(closed[:, 8] - reference[:, 8]), closed[:, 8])
    out["velocity"] = max(transverse, axial)
    return out


def _ratio(measured, estimated):
    if estimated > 0:
        return measured / estimated
    return math.inf if measured > 0 else 0.0


def measure(stratum, index, seed=SEED):
    """Run case ``index`` of ``stratum`` through both models and compare.

    Parameters
    ----------
    stratum : str
        A key of :data:`STRATA`.
    index : int
        Case number.
    seed : int, optional
        Seed of the set.

    Returns
    -------
    dict
        ``stratum``, ``index``, ``kind``, ``steps``, ``duration`` (s) and
        ``status``: ``"refused"`` (the closed form raised a ModelError or a
        ScenarioError; ``reason`` holds its message), ``"truth failed"`` (the
        truth model raised; ``reason``) or ``"accepted"``, then also
        ``flagged`` (bool), ``estimate`` and ``measured`` (fractions of the
        motion per quantity) and ``ratio`` (measured over the estimate, per
        quantity, with the estimate as reported: it includes
        :data:`spinaxis.validity.SAFETY`) and ``seconds`` (wall time of both
        models).
    """
    import time

    scenario, kind = case(stratum, index, seed)
    row = {"stratum": stratum, "index": int(index), "kind": kind, "steps": scenario.steps}
    row["duration"] = scenario.duration
    start = time.perf_counter()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # validity and unstable-spin warnings: the estimate is read below
            closed = spinaxis.simulate(scenario, model="analytic")
    except (ModelError, ScenarioError) as error:
        return {**row, "status": "refused", "reason": str(error)}
    try:
        reference = spinaxis.simulate(scenario, model="numeric", **TRUTH)
    except (ModelError, ScenarioError) as error:
        return {**row, "status": "truth failed", "reason": str(error)}
    seconds = time.perf_counter() - start
    measured = measured_errors(closed.states, reference.states)
    estimate = {name: float(getattr(closed.validity, name)) for name in validity.QUANTITIES}
    ratio = {name: _ratio(measured[name], estimate[name]) for name in validity.QUANTITIES}
    return {
        **row,
        "status": "accepted",
        "flagged": bool(closed.validity.flagged),
        "estimate": estimate,
        "measured": measured,
        "ratio": ratio,
        "seconds": seconds,
    }
