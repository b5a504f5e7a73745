"""Trajectories (time histories of the 12-component state) and terminal metrics.

The terminal metrics are defined **once**, here, and every other part of
spinaxis (optimiser, controllers, Monte Carlo) uses these definitions:

=========  =====================================================  ======
metric     definition (last sample ``T``, first sample ``0``)     unit
=========  =====================================================  ======
coning     ``sqrt(p^2 + q^2)``                                    rad/s
nutation   ``atan2(sqrt((D1 p)^2 + (D2 q)^2), D3 r + lam)``       rad
pointing   angle between body z and inertial z                    rad
drift      ``|(v1, v2)(T) - (v1, v2)(0)|``                        m/s
vpe        ``atan2(drift, v3(T) - v3(0))``                        rad
=========  =====================================================  ======

:func:`metrics_from_state` is the array kernel: it works elementwise on
floats or on arrays of states (for example the final states of a Monte Carlo
run, or a whole time history).
"""

from __future__ import annotations

import contextlib
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .csvio import csv_rows, numeric_rows, read_header, write_table
from .errors import InputFileError, ScenarioError
from .model import Body
from .quantities import CSV_COLUMNS

__all__ = [
    "Trajectory",
    "metrics_from_state",
    "coning",
    "nutation",
    "pointing",
    "drift",
    "vpe",
    "terminal_metrics",
    "max_abs_difference",
]


def _body5(body: Body | Sequence[Any]) -> tuple[Any, ...]:
    """Kernel body tuple from a :class:`Body` or an existing 5-sequence."""
    if isinstance(body, Body):
        return body.as_tuple()
    items = tuple(body)
    if len(items) != 5:
        raise ScenarioError("body", f"must be a Body or a 5-tuple (D1, D2, D3, lam, mass), got {len(items)} items")
    return items


def metrics_from_state(
    state_first: Sequence[Any],
    state_last: Sequence[Any],
    body5: Sequence[Any],
) -> dict[str, Any]:
    """Terminal metrics from the first and last state (array kernel).

    Every component may be a float or an ndarray; they broadcast together,
    so one call evaluates the metrics of many cases (or of every sample of a
    time history when ``state_last`` holds whole arrays).

    Parameters
    ----------
    state_first : sequence of 12
        State at the start, ``(p, q, r, psi, phi, theta, v1, v2, v3, x1, x2,
        x3)`` (rad/s, rad, m/s, m). Only the velocity is used.
    state_last : sequence of 12
        State at the end, same ordering.
    body5 : sequence of 5
        ``(D1, D2, D3, lam, mass)`` (kg m^2, N m s, kg).

    Returns
    -------
    dict
        ``coning`` (rad/s), ``nutation`` (rad), ``pointing`` (rad),
        ``drift`` (m/s) and ``vpe`` (rad), each a float or an ndarray of the
        broadcast shape.

    Notes
    -----
    With the body-to-inertial rotation ``R = R3(theta) R1(psi) R2(phi)``,
    the body z axis in inertial coordinates is
    ``R3(theta) (sin(phi), -sin(psi) cos(phi), cos(psi) cos(phi))``. ``R3``
    does not change the z component nor the transverse magnitude, so

    .. math::

        \\text{pointing} = \\operatorname{atan2}\\left(
            \\sqrt{\\sin^2\\phi + \\sin^2\\psi\\cos^2\\phi},\\;
            \\cos\\psi\\cos\\phi\\right).

    ``nutation`` is the angle between the spin axis and the total angular
    momentum ``(D1 p, D2 q, D3 r + lam)``. ``vpe`` (velocity pointing error)
    is the angle of the velocity change from the inertial z axis.
    """
    p, q, r, psi, phi = (state_last[i] for i in range(5))
    v1_first, v2_first, v3_first = state_first[6], state_first[7], state_first[8]
    v1, v2, v3 = state_last[6], state_last[7], state_last[8]
    d1, d2, d3, lam = body5[0], body5[1], body5[2], body5[3]

    coning_ = np.sqrt(p**2 + q**2)
    nutation_ = np.arctan2(np.sqrt((d1 * p) ** 2 + (d2 * q) ** 2), d3 * r + lam)
    sin_phi, cos_phi = np.sin(phi), np.cos(phi)
    sin_psi, cos_psi = np.sin(psi), np.cos(psi)
    pointing_ = np.arctan2(np.sqrt(sin_phi**2 + (sin_psi * cos_phi) ** 2), cos_psi * cos_phi)
    drift_ = np.sqrt((v1 - v1_first) ** 2 + (v2 - v2_first) ** 2)
    vpe_ = np.arctan2(drift_, v3 - v3_first)
    return {
        "coning": coning_,
        "nutation": nutation_,
        "pointing": pointing_,
        "drift": drift_,
        "vpe": vpe_,
    }


def _as_1d(name: str, values: Any, n: int | None = None) -> np.ndarray:
    array = np.array(values, dtype=float)
    if array.ndim != 1:
        raise ScenarioError(name, f"must be 1-D, got shape {array.shape}")
    if n is not None and array.shape[0] != n:
        raise ScenarioError(name, f"must have {n} samples like t, got {array.shape[0]}")
    return array


def _as_n3(name: str, values: Any, n: int) -> np.ndarray:
    array = np.array(values, dtype=float)
    if array.shape != (n, 3):
        raise ScenarioError(name, f"must have shape ({n}, 3), got {array.shape}")
    return array


@dataclass(eq=False)
class Trajectory:
    """Time history of the 12-component state.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Sample times, in s.
    p, q, r : ndarray, shape (N,)
        Body angular velocity components, in rad/s.
    psi, phi, theta : ndarray, shape (N,)
        3-1-2 Euler angles, in rad.
    velocity : ndarray, shape (N, 3)
        Inertial velocity ``(v1, v2, v3)``, in m/s.
    position : ndarray, shape (N, 3)
        Inertial position ``(x1, x2, x3)``, in m.
    body : Body or None, default None
        Body the trajectory was computed for (needed by :func:`nutation`).
    model : str, default ""
        Name of the model that produced it (``"analytic"``, ``"numeric"``,
        ``"linear"``, or ``"csv"``).
    unstable : bool, default False
        True if the linearised spin is unstable (``a1 a2 < 0``); the
        small-angle solution is then valid only while the angles are small.
    meta : dict, default {}
        Free-form extra information (for example solver statistics or wall
        time); not written to CSV.
    validity : spinaxis.validity.Validity or None, default None
        For a small-angle model: the estimate of its own error against the
        nonlinear motion (set by :func:`spinaxis.simulate`).

    Examples
    --------
    >>> import numpy as np
    >>> t = np.linspace(0.0, 1.0, 3)
    >>> traj = Trajectory.from_states(t, np.zeros((3, 12)))
    >>> traj.states.shape
    (3, 12)
    """

    t: np.ndarray
    p: np.ndarray
    q: np.ndarray
    r: np.ndarray
    psi: np.ndarray
    phi: np.ndarray
    theta: np.ndarray
    velocity: np.ndarray
    position: np.ndarray
    body: Body | None = None
    model: str = ""
    unstable: bool = False
    meta: dict[str, Any] = field(default_factory=dict)
    validity: Any = None

    def __post_init__(self) -> None:
        self.t = _as_1d("t", self.t)
        n = self.t.shape[0]
        if n < 1:
            raise ScenarioError("t", "a trajectory needs at least one sample")
        for name in ("p", "q", "r", "psi", "phi", "theta"):
            setattr(self, name, _as_1d(name, getattr(self, name), n))
        self.velocity = _as_n3("velocity", self.velocity, n)
        self.position = _as_n3("position", self.position, n)
        self.unstable = bool(self.unstable)

    # -- construction ------------------------------------------------------

    @classmethod
    def from_states(
        cls,
        t: Any,
        states: Any,
        body: Body | None = None,
        model: str = "",
        unstable: bool = False,
    ) -> Trajectory:
        """Build from the kernel state ordering.

        Parameters
        ----------
        t : array_like, shape (N,)
            Sample times, in s.
        states : ndarray, shape (N, 12), or sequence of 12 array_like
            Either a 2-D array whose columns are ``p, q, r, psi, phi, theta,
            v1, v2, v3, x1, x2, x3`` or the 12-tuple of components returned
            by the kernels; each component is broadcast to shape (N,) (a
            kernel may return a scalar for a constant component).
        body, model, unstable
            Metadata, see :class:`Trajectory`.

        Returns
        -------
        Trajectory
        """
        t = _as_1d("t", t)
        n = t.shape[0]
        if isinstance(states, np.ndarray) and states.ndim == 2:
            if states.shape != (n, 12):
                raise ScenarioError("states", f"must have shape ({n}, 12), got {states.shape}")
            columns = [states[:, k] for k in range(12)]
        else:
            components = list(states)
            if len(components) != 12:
                raise ScenarioError("states", f"must have 12 components, got {len(components)}")
            columns = [np.broadcast_to(np.asarray(c, dtype=float), (n,)) for c in components]
        return cls(
            t=t,
            p=columns[0],
            q=columns[1],
            r=columns[2],
            psi=columns[3],
            phi=columns[4],
            theta=columns[5],
            velocity=np.column_stack(columns[6:9]),
            position=np.column_stack(columns[9:12]),
            body=body,
            model=model,
            unstable=unstable,
        )

    # -- views ---------------------------------------------------------------

    def __len__(self) -> int:
        return self.t.shape[0]

    @property
    def states(self) -> np.ndarray:
        """All states, ndarray of shape (N, 12) in kernel order."""
        return np.column_stack([self.p, self.q, self.r, self.psi, self.phi, self.theta, self.velocity, self.position])

    def state_at(self, index: int) -> tuple[float, ...]:
        """The state of one sample.

        Parameters
        ----------
        index : int
            Sample index (negative indices count from the end).

        Returns
        -------
        tuple of 12 float
            ``p, q, r, psi, phi, theta, v1, v2, v3, x1, x2, x3`` (rad/s,
            rad, m/s, m), the kernel order.
        """
        return tuple(float(v) for v in self.states[index])

    # -- CSV I/O -------------------------------------------------------------

    def to_csv(self, path: str | os.PathLike[str]) -> None:
        """Write the trajectory as CSV.

        The header is exactly ``t,p,q,r,psi,phi,theta,vx,vy,vz,x,y,z`` and
        every value is written with ``repr`` precision, so
        :meth:`from_csv` reads back the identical floats.

        Parameters
        ----------
        path : str or path-like
            Output file; replaced whole once written
            (:func:`spinaxis.csvio.write_table`).

        Raises
        ------
        ModelError
            A sample that is not finite; nothing is written.
        """
        write_table(path, CSV_COLUMNS, self.table())

    def table(self) -> np.ndarray:
        """The rows of the CSV file: ``t`` and the 12 states.

        Returns
        -------
        ndarray, shape (N, 13)
            Columns in the order of
            :data:`~spinaxis.quantities.CSV_COLUMNS` (s, rad/s, rad, m/s, m).
        """
        return np.column_stack([self.t, self.states])

    @classmethod
    def from_csv(
        cls,
        path: str | os.PathLike[str],
        body: Body | None = None,
        model: str = "csv",
    ) -> Trajectory:
        """Read a trajectory written by :meth:`to_csv`.

        Parameters
        ----------
        path : str or path-like
            CSV file with header ``t,p,q,r,psi,phi,theta,vx,vy,vz,x,y,z``.
        body : Body or None, default None
            Metadata to attach.
        model : str, default "csv"
            Metadata to attach.

        Returns
        -------
        Trajectory

        Raises
        ------
        InputFileError
            If the header differs, a row has the wrong number of columns, a
            value is not a finite number, the file is not UTF-8 text or not
            well-formed CSV, or there are no data rows (with the line and
            column).
        """
        source = os.fspath(path)
        with contextlib.closing(csv_rows(path)) as table:
            read_header(table, source, CSV_COLUMNS)
            rows = [values for _, values in numeric_rows(table, source, CSV_COLUMNS)]
        if not rows:
            raise InputFileError(source, None, None, "no data rows")
        data = np.array(rows, dtype=float)
        return cls.from_states(data[:, 0], data[:, 1:], body=body, model=model)


# ---------------------------------------------------------------------------
# Terminal metrics of a Trajectory (thin wrappers over metrics_from_state)
# ---------------------------------------------------------------------------


def _terminal(traj: Trajectory, body: Body | Sequence[Any] | None) -> dict[str, Any]:
    if body is None:
        body = traj.body
    if body is None:
        # Only nutation needs the body; the others ignore these placeholders.
        body5: tuple[Any, ...] = (math.nan,) * 5
    else:
        body5 = _body5(body)
    states = traj.states
    return metrics_from_state(states[0], states[-1], body5)


def coning(traj: Trajectory) -> float:
    """Terminal coning rate ``sqrt(p^2 + q^2)`` at the last sample, in rad/s.

    Parameters
    ----------
    traj : Trajectory
        The trajectory; its first and last samples are used.

    Returns
    -------
    float
        Coning rate, rad/s.
    """
    return float(_terminal(traj, None)["coning"])


def nutation(traj: Trajectory, body: Body | Sequence[Any] | None = None) -> float:
    """Terminal nutation angle at the last sample, in rad.

    Parameters
    ----------
    traj : Trajectory
        The trajectory; its first and last samples are used.
    body : Body or 5-sequence or None
        Body (or kernel tuple ``(D1, D2, D3, lam, mass)``); defaults to
        ``traj.body``.

    Returns
    -------
    float
        Angle between the spin axis and the angular momentum, rad.

    Raises
    ------
    ScenarioError
        If no body is given and the trajectory carries none.
    """
    if body is None and traj.body is None:
        raise ScenarioError("body", "nutation needs a body: pass body= or use a trajectory with .body")
    return float(_terminal(traj, body)["nutation"])


def pointing(traj: Trajectory) -> float:
    """Terminal angle of body z from inertial z at the last sample, in rad.

    Parameters
    ----------
    traj : Trajectory
        The trajectory; its first and last samples are used.

    Returns
    -------
    float
        Angle of body z from inertial z, rad.
    """
    return float(_terminal(traj, None)["pointing"])


def drift(traj: Trajectory) -> float:
    """Transverse velocity change ``|(v1, v2)(T) - (v1, v2)(0)|``, in m/s.

    Parameters
    ----------
    traj : Trajectory
        The trajectory; its first and last samples are used.

    Returns
    -------
    float
        Transverse velocity change, m/s.
    """
    return float(_terminal(traj, None)["drift"])


def vpe(traj: Trajectory) -> float:
    """Velocity pointing error ``atan2(drift, v3(T) - v3(0))``, in rad.

    Parameters
    ----------
    traj : Trajectory
        The trajectory; its first and last samples are used.

    Returns
    -------
    float
        Velocity pointing error, rad.
    """
    return float(_terminal(traj, None)["vpe"])


def terminal_metrics(traj: Trajectory, body: Body | Sequence[Any] | None = None) -> dict[str, float]:
    """All terminal metrics of a trajectory.

    Parameters
    ----------
    traj : Trajectory
        The trajectory; its first and last samples are used.
    body : Body or 5-sequence or None
        Defaults to ``traj.body``.

    Returns
    -------
    dict
        Keys ``coning`` (rad/s), ``nutation`` (rad), ``pointing`` (rad),
        ``drift`` (m/s), ``vpe`` (rad); Python floats.

    Raises
    ------
    ScenarioError
        If no body is given and the trajectory carries none.
    """
    if body is None and traj.body is None:
        raise ScenarioError("body", "terminal_metrics needs a body: pass body= or use a trajectory with .body")
    return {name: float(value) for name, value in _terminal(traj, body).items()}


def max_abs_difference(a: Trajectory, b: Trajectory) -> dict[str, float]:
    """Largest absolute difference per state variable between two trajectories.

    Parameters
    ----------
    a, b : Trajectory
        Sampled on the same time grid.

    Returns
    -------
    dict
        Keys are the CSV column names after ``t`` (``p, ..., z``); values in
        the variable's unit.

    Raises
    ------
    ScenarioError
        If the time grids differ.
    """
    if a.t.shape != b.t.shape or not np.array_equal(a.t, b.t):
        raise ScenarioError("t", "trajectories must share the same time grid")
    diff = np.abs(a.states - b.states)
    return {name: float(np.max(diff[:, k])) for k, name in enumerate(CSV_COLUMNS[1:])}
