"""Names, order and units of every quantity the package passes around.

This is the one place that defines them (``docs/architecture.md``):

* the **state**: 12 components ``p, q, r, psi, phi, theta, v1, v2, v3, x1,
  x2, x3`` (rad/s, rad, m/s, m; velocity and position inertial), returned
  by every kernel as a :class:`States` tuple;
* the **body**: ``D1, D2, D3, lam, mass`` (kg m^2, N m s, kg), with
  ``lam = lambda3 - e H l^2 cos(sigma)`` (docs/theory/seed-model.md, "Symbols");
* the **load**: ``M1, M2, M3, f1, f2, f3`` (N m, N; body-fixed, constant
  on a segment);
* the **terminal metrics** of :func:`spinaxis.trajectory.metrics_from_state`.

Examples
--------
>>> STATE_UNITS["theta"], METRIC_UNITS["drift"]
('rad', 'm/s')
>>> States(*range(12)).psi
3
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

__all__ = [
    "STATE_NAMES",
    "STATE_UNITS",
    "CSV_COLUMNS",
    "BODY_NAMES",
    "LOAD_NAMES",
    "METRIC_NAMES",
    "METRIC_UNITS",
    "States",
]

#: The 12 state components, in kernel order.
STATE_NAMES: tuple[str, ...] = ("p", "q", "r", "psi", "phi", "theta", "v1", "v2", "v3", "x1", "x2", "x3")

#: Unit of each state component.
STATE_UNITS: dict[str, str] = {
    "p": "rad/s",
    "q": "rad/s",
    "r": "rad/s",
    "psi": "rad",
    "phi": "rad",
    "theta": "rad",
    "v1": "m/s",
    "v2": "m/s",
    "v3": "m/s",
    "x1": "m",
    "x2": "m",
    "x3": "m",
}

#: Header of a trajectory CSV: ``t`` (s), then the state in kernel order
#: under its file names (``vx`` is ``v1``, ``x`` is ``x1``, ...).
CSV_COLUMNS: tuple[str, ...] = ("t", "p", "q", "r", "psi", "phi", "theta", "vx", "vy", "vz", "x", "y", "z")

#: The kernel body tuple: inertias (kg m^2), effective axial momentum (N m s), mass (kg).
BODY_NAMES: tuple[str, ...] = ("D1", "D2", "D3", "lam", "mass")

#: The kernel load tuple: body-fixed torque (N m) and force (N).
LOAD_NAMES: tuple[str, ...] = ("M1", "M2", "M3", "f1", "f2", "f3")

#: Terminal metrics (:func:`spinaxis.trajectory.metrics_from_state`), in report order.
METRIC_NAMES: tuple[str, ...] = ("coning", "nutation", "pointing", "drift", "vpe")

#: Unit of each terminal metric.
METRIC_UNITS: dict[str, str] = {
    "coning": "rad/s",
    "nutation": "rad",
    "pointing": "rad",
    "drift": "m/s",
    "vpe": "rad",
}


class States(NamedTuple):
    """The 12 state components, as every kernel returns them.

    Each field is a float, an ndarray (broadcast over time and parameters)
    or, from the CasADi closed form, a symbolic expression.  The
    displacements are None when a kernel was asked to skip them.

    Attributes
    ----------
    p, q, r : float, ndarray or casadi.SX
        Body angular velocity, rad/s.
    psi, phi, theta : float, ndarray or casadi.SX
        3-1-2 Euler angles, rad.
    v1, v2, v3 : float, ndarray or casadi.SX
        Inertial velocity, m/s.
    x1, x2, x3 : float, ndarray, casadi.SX or None
        Inertial position, m.
    """

    p: Any
    q: Any
    r: Any
    psi: Any
    phi: Any
    theta: Any
    v1: Any
    v2: Any
    v3: Any
    x1: Any
    x2: Any
    x3: Any

    def stack(self) -> np.ndarray:
        """The components as one array, state last.

        Returns
        -------
        ndarray, shape (..., 12)
            The components broadcast together and stacked along a new last
            axis; for a time history of N samples that is (N, 12).

        Raises
        ------
        ValueError
            If the displacements were skipped (None).
        """
        if any(value is None for value in self):
            raise ValueError("these states have no displacements (they were skipped); nothing to stack")
        return np.stack(np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in self)), axis=-1)
