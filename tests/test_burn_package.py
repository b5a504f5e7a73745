"""The burn predictor as a package (spinaxis.burn): same numbers, one public face.

References:

* ``tests/data/burn_reference.npz``: the results of the single-module
  predictor, written before the split by ``tests/data/make_burn_reference.py``
  (never regenerated to make this test pass), on the default, short and long
  burns of ``tests/test_burn.py`` for a symmetric body and a gyrostat.  The
  package must reproduce them exactly (same numpy and BLAS; a column's last
  bit in a BLAS product can depend on its position, so this checks that the
  refactor kept every operation and its order).
* Independent paths that must agree bit for bit: the final state of a
  schedule against the same schedule cut at a thrust-table row and chained;
  the samples after that row against a run started there; the analytic
  module's entry points against the package's kernels.
* The affine map against the final state at the same inputs (a linear
  combination, so to round-off: 1e-12 of each component's size).
"""

from __future__ import annotations

import ast
import importlib.util
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from test_burn import BODY, BURNS

import spinaxis.burn
from spinaxis import analytic
from spinaxis import burn as adiabatic

ROOT = Path(__file__).resolve().parents[1]
DATA = Path(__file__).resolve().parent / "data"


def _generator():
    spec = importlib.util.spec_from_file_location("make_burn_reference", DATA / "make_burn_reference.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


GENERATOR = _generator()


@pytest.fixture(scope="module")
def arrays():
    return GENERATOR.reference_arrays()


@pytest.fixture(scope="module")
def reference():
    with np.load(DATA / "burn_reference.npz") as stored:
        return {name: stored[name] for name in stored.files}


@pytest.mark.parametrize("name", list(BURNS))
def test_the_package_reproduces_the_single_module_exactly(name, arrays, reference) -> None:
    keys = [key for key in reference if key.startswith(name + "_")]
    assert sorted(keys) == [f"{name}_{part}" for part in ("affine", "errors", "final", "samples")]
    assert sorted(key for key in arrays if key.startswith(name + "_")) == sorted(keys)
    for key in keys:
        assert arrays[key].shape == reference[key].shape, key
        difference = np.nanmax(np.abs(arrays[key] - reference[key]))
        assert np.array_equal(arrays[key], reference[key], equal_nan=True), f"{key}: max difference {difference}"


def _split(name):
    """A burn's motor, schedule and start state, and the schedule cut at the thrust table's second row."""
    motor, duration, spin = BURNS[name]
    burn = motor.kernel(BODY)
    schedule = GENERATOR.schedule_of(duration)
    cut = float(np.asarray(burn.times)[1])
    assert schedule[0][1] < cut < duration
    first = [schedule[0], (schedule[1][0], cut, schedule[1][2])]
    second = [(cut, duration, schedule[1][2])]
    return burn, GENERATOR.start_of(spin), schedule, first, second


@pytest.mark.parametrize("name", list(BURNS))
def test_a_schedule_cut_at_a_table_row_chains_bit_for_bit(name) -> None:
    """The intervals of the cut schedule are those of the whole one, so the chain is the same arithmetic."""
    burn, state0, schedule, first, second = _split(name)
    whole, error = adiabatic.final_state(state0, BODY, schedule, burn=burn)
    middle, error_first = adiabatic.final_state(state0, BODY, first, burn=burn)
    end, error_second = adiabatic.final_state(tuple(middle), BODY, second, burn=burn)
    for k in range(12):
        assert np.array_equal(whole[k], end[k]), (k, float(whole[k] - end[k]))
    assert np.array_equal(error, np.fmax(error_first, error_second))


@pytest.mark.parametrize("name", list(BURNS))
def test_the_samples_after_a_table_row_equal_a_run_started_there(name) -> None:
    """The sampled run carries the state across the row by the sampler's end values, the final state by
    the node values of ``propagate_interval``: the same numbers, and the same samples after the row."""
    burn, state0, schedule, first, second = _split(name)
    cut, duration = second[0][0], second[0][1]
    t = np.linspace(0.0, duration, 61)
    t = np.union1d(t, [cut])
    whole, _ = adiabatic.propagate_schedule(state0, BODY, schedule, t, burn=burn)
    middle, _ = adiabatic.final_state(state0, BODY, first, burn=burn)
    later = t >= cut
    restarted, _ = adiabatic.propagate_schedule(tuple(middle), BODY, second, t[later], burn=burn)
    assert np.array_equal(np.stack(whole)[:, later], np.stack(restarted))


@pytest.mark.parametrize("name", list(BURNS))
def test_the_analytic_entry_points_are_the_package_kernels(name) -> None:
    burn, state0, schedule, _first, _second = _split(name)
    t = GENERATOR.sample_times(schedule[-1][1])
    direct, _ = adiabatic.propagate_schedule(state0, BODY, schedule, t, burn=burn)
    through = analytic.propagate_schedule(state0, BODY, schedule, t, burn=burn)
    assert np.array_equal(direct.stack(), through.stack())
    direct, _ = adiabatic.final_state(state0, BODY, schedule, burn=burn, positions=False)
    through = analytic.final_state(state0, BODY, schedule, burn=burn, positions=False)
    assert all(np.array_equal(a, b) for a, b in zip(direct[:9], through[:9]))
    assert through[9:] == (None, None, None)


@pytest.mark.parametrize("name", list(BURNS))
def test_the_affine_map_is_the_final_state_at_its_inputs(name) -> None:
    burn, state0, schedule, _first, _second = _split(name)
    # p, q, psi, v1 and M1, M2 of the first segment (a transverse force as well would make v3 bilinear).
    slots = [slot for slot in GENERATOR.SLOTS if slot != ("load", 0, 3)]
    base, jacobian = adiabatic.affine_map(state0, BODY, schedule, slots, burn=burn)
    rng = np.random.default_rng(11)
    values = np.array([0.01, -0.004, 0.002, 0.5, 3.0, -1.5]) * (1.0 + 0.1 * rng.standard_normal(len(slots)))
    state = list(state0)
    loads = [list(segment[2]) for segment in schedule]
    for (kind, *where), value in zip(slots, values):
        if kind == "state":
            state[where[0]] = value
        else:
            loads[where[0]][where[1]] = value
    moved = [(a, b, tuple(load)) for (a, b, _), load in zip(schedule, loads)]
    final, _ = adiabatic.final_state(tuple(state), BODY, moved, burn=burn)
    final = np.array([float(v) for v in final])
    np.testing.assert_allclose(base + jacobian @ values, final, rtol=1e-12, atol=1e-12 * np.max(np.abs(final)))
    # The CasADi face: the same map with symbols in the first segment's torques and p.
    torque, p0 = ca.SX.sym("m", 2), ca.SX.sym("p0")
    symbolic = [(schedule[0][0], schedule[0][1], (torque[0], torque[1], *schedule[0][2][2:])), schedule[1]]
    expression = adiabatic.affine_final_state((p0, *state0[1:]), BODY, symbolic, burn=burn)
    evaluate = ca.Function("final", [torque, p0], [ca.vertcat(*expression)])
    got = np.array(evaluate([values[4], values[5]], values[0])).ravel()
    point = [(schedule[0][0], schedule[0][1], (values[4], values[5], *schedule[0][2][2:])), schedule[1]]
    expected, _ = adiabatic.final_state((values[0], *state0[1:]), BODY, point, burn=burn)
    expected = np.array([float(v) for v in expected])
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12 * np.max(np.abs(expected)))


def _burn_attributes_used(path: Path) -> set[str]:
    """Attributes read from the burn module in one file, under whatever name it imports it."""
    text = path.read_text(encoding="utf-8")
    if "import burn" not in text and "spinaxis.burn" not in text:
        return set()
    tree = ast.parse(text)
    aliases = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            # from spinaxis import burn [as x], or from . / .. import burn inside spinaxis
            if (node.module == "spinaxis" and node.level == 0) or (node.module is None and node.level > 0):
                aliases.update(alias.asname or alias.name for alias in node.names if alias.name == "burn")
        elif isinstance(node, ast.Import):
            aliases.update(alias.asname for alias in node.names if alias.name == "spinaxis.burn" and alias.asname)
    return {
        node.attr
        for node in ast.walk(tree)
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in aliases
    }


def test_every_burn_name_other_modules_use_is_public() -> None:
    """``spinaxis.burn.__all__`` lists what the rest of the project calls, and each name is its submodule's."""
    files = [
        path
        for folder in ("src", "controllers", "estimators", "benchmarks", "tests")
        for path in sorted((ROOT / folder).rglob("*.py"))
        if "spinaxis/burn/" not in path.as_posix()
    ]
    used = {}
    for path in files:
        for name in _burn_attributes_used(path):
            used.setdefault(name, []).append(path.relative_to(ROOT).as_posix())
    assert {"final_state", "affine_map", "coefficients", "intervals", "propagate_schedule"} <= set(used)
    missing = {name: where for name, where in used.items() if name not in spinaxis.burn.__all__}
    assert not missing, missing
    for name in spinaxis.burn.__all__:
        obj = getattr(spinaxis.burn, name)
        owner = getattr(obj, "__module__", None)
        if owner is not None and not isinstance(obj, tuple):
            assert owner.startswith("spinaxis.burn."), (name, owner)
