"""Write ``burn_reference.npz``: the burn predictor's results on the three burns of ``tests/test_burn.py``.

The arrays were written by this script on the code *before*
``spinaxis.burn`` was split into a package (one module, ``burn.py``, at
commit ec07162), so ``tests/test_burn_package.py`` can check that the
package computes the same numbers bit for bit.  Do not run it again to make
a failing test pass: a difference there is a change of the numerics, to be
explained, not a reference to be refreshed.

For each burn (the default, the short and the long one) and two bodies (the
symmetric body of ``tests/test_burn.py`` and a near-symmetric gyrostat, whose
conjugate nutation mode is not zero), with transverse loads on the first part
of the schedule: :func:`spinaxis.burn.propagate_schedule` with ``burn=`` at
9 sample times, :func:`spinaxis.burn.final_state` with and without the
displacements, and, for the symmetric body, :func:`spinaxis.burn.affine_map`
and :func:`spinaxis.burn.affine_final_state` (its CasADi result evaluated at
fixed inputs).  Twelve arrays, about 10 kB.

usage: python tests/data/make_burn_reference.py
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
OUTPUT = HERE / "burn_reference.npz"

#: A near-symmetric gyrostat (D1 != D2, a rotor): both nutation modes move.
GYROSTAT = (1000.0, 980.0, 1600.0, 30.0, 1200.0)
#: Transverse torques and forces on the first 40 % of each schedule (N m, N).
LOAD = (18.0, -4.0, 0.0, 42.0, 7.0, 0.0)
#: Start state: every component non-zero except the transverse position's first.
STATE0 = (0.01, 0.005, None, 0.001, -0.002, 0.3, 1.0, 2.0, 3.0, 0.0, 5.0, 6.0)
#: Inputs of the affine map: ``p, q, psi, v1`` and ``M1, M2, f1`` of the first segment.
SLOTS = (("state", 0), ("state", 1), ("state", 3), ("state", 6), ("load", 0, 0), ("load", 0, 1), ("load", 0, 3))
#: Values of the CasADi symbols of :func:`affine_final_state`: ``p0`` and ``M1, M2`` of each segment.
SYMBOL_VALUES = (0.01, 1.0, -2.0, 3.0, 0.5)


def _burn_scenarios():
    """``BODY`` and ``BURNS`` of ``tests/test_burn.py`` (loaded by path: the tests are no package)."""
    spec = importlib.util.spec_from_file_location("_burn_scenarios", HERE.parent / "test_burn.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.BODY, module.BURNS


def _stack(states) -> np.ndarray:
    """12 components as one float array (NaN for the skipped displacements)."""
    shape = np.shape(states[0])
    return np.stack([np.full(shape, np.nan) if v is None else np.asarray(v, dtype=float) for v in states])


def schedule_of(duration: float) -> list:
    """The load schedule of a burn: :data:`LOAD`, then none."""
    return [(0.0, 0.4 * duration, LOAD), (0.4 * duration, duration, (0.0,) * 6)]


def start_of(spin: float) -> tuple:
    """:data:`STATE0` at the burn's spin rate."""
    return tuple(spin if v is None else v for v in STATE0)


def sample_times(duration: float) -> np.ndarray:
    """9 sample times over the run, one at its end."""
    return np.linspace(0.0, duration, 9)


def reference_arrays() -> dict[str, np.ndarray]:
    """The reference arrays, four per burn.

    Returns
    -------
    dict of str to ndarray
        ``<burn>_samples``, shape (2, 12, 9): the samples of the symmetric
        body and of :data:`GYROSTAT`; ``<burn>_final``, shape (5, 12): the
        final state of the symmetric body with and without the displacements
        (NaN), its :func:`affine_final_state` at :data:`SYMBOL_VALUES`, then
        the gyrostat's final state with and without the displacements;
        ``<burn>_errors``, shape (4,): the truncation estimates of the
        symmetric body's samples and final state, then the gyrostat's;
        ``<burn>_affine``, shape (12, 1 + len(SLOTS)): the symmetric body's
        affine map, base then Jacobian.
    """
    import casadi as ca

    from spinaxis import burn as adiabatic

    body_sym, burns = _burn_scenarios()
    out = {}
    for name, (motor, duration, spin) in burns.items():
        state0, schedule = start_of(spin), schedule_of(duration)
        samples, finals, errors = [], [], []
        for body in (body_sym, GYROSTAT):
            burn = motor.kernel(body)
            states, error = adiabatic.propagate_schedule(state0, body, schedule, sample_times(duration), burn=burn)
            samples.append(_stack(states))
            errors.append(float(error))
            states, error = adiabatic.final_state(state0, body, schedule, burn=burn)
            finals.append(_stack(states))
            errors.append(float(error))
            states, _ = adiabatic.final_state(state0, body, schedule, burn=burn, positions=False)
            finals.append(_stack(states))
            if body is not body_sym:
                continue
            base, jacobian = adiabatic.affine_map(state0, body, schedule, list(SLOTS), burn=burn)
            out[f"{name}_affine"] = np.column_stack([base, jacobian])
            torque, p0 = ca.SX.sym("m", 4), ca.SX.sym("p0")
            symbolic = [
                (schedule[0][0], schedule[0][1], (torque[0], torque[1], *LOAD[2:])),
                (schedule[1][0], schedule[1][1], (torque[2], torque[3], 0.0, 0.0, 0.0, 0.0)),
            ]
            final = adiabatic.affine_final_state((p0, *state0[1:]), body, symbolic, burn=burn)
            evaluate = ca.Function("final", [torque, p0], [ca.vertcat(*final)])
            finals.append(np.array(evaluate(SYMBOL_VALUES[1:], SYMBOL_VALUES[0])).ravel())
        out[f"{name}_samples"] = np.stack(samples)
        out[f"{name}_final"] = np.stack(finals)
        out[f"{name}_errors"] = np.array(errors)
    return out


def main() -> int:
    arrays = reference_arrays()
    np.savez_compressed(OUTPUT, **arrays)
    print(f"wrote {len(arrays)} arrays to {OUTPUT} ({OUTPUT.stat().st_size} bytes)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
