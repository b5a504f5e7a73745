r"""Measurement model of the estimators: ``z = H(t) x + v`` for the fused sensor columns.

Which rows of ``H`` and ``R`` a sample has depends on which sensors have a
sample at that time (an empty field is skipped, never read as zero): each
combination of available columns gets an integer code
(:meth:`MeasurementModel.pattern_codes`) and its matrices are cached.  The
sensor equations are those of :mod:`spinaxis.estimators.sensors`.

Outliers
--------
Before an update, :meth:`MeasurementModel.gate_sensors` tests each sensor's
samples on their own (gyro ``p, q``; attitude ``psi, phi``; velocity ``x,
y``): with the prior innovation ``y = z - H x^-`` and its covariance ``S = H
P^- H^T + R``, the sensor's normalised innovation ``y_s^T S_ss^-1 y_s``
(``S_ss`` its block of ``S``) is chi-square with ``m_s`` degrees of freedom
when the samples are good.  A sensor passing the quantile of that
distribution at the tail probability of a normal deviate beyond
``estimator.gate`` sigmas (two-sided: ``gate**2`` for one column, 60.8 for
two at the default 7.5) is an outlier: its samples at that time are not fused
and are counted.  The others are fused together.  A consistent filter
rejects a share of good samples equal to that tail probability (6.4e-14 at
7.5 sigma); rejections of good data mean the filter is overconfident (a model
error outside its budget), not that the sensor is bad.

An outlier is an isolated bad sample.  A sensor that fails the gate again
at its next sample time (:data:`GATE_RUN` successive failures) is telling
the filter that its model is wrong (the plant burns longer than the model,
say): its samples are then fused, although they fail the gate, until one
passes it, since a filter gated off a sensor would only drift further from
it.  The filters count those samples apart
(:attr:`RunInfo.persistent <spinaxis.estimators.result.RunInfo>`) and warn.
Measured on the closed loop whose plant burns 3 % longer than its model
(no budget for it): the MPC's coning reduction is 102x with the gate and
111x without (the first failing gyro sample of each disagreement is lost);
gating every failing sample instead starves the filter (29x).

Examples
--------
>>> import spinaxis
>>> from spinaxis.estimators import EstimationProblem
>>> model = MeasurementModel(EstimationProblem.from_scenario(spinaxis.default_scenario()))
>>> model.columns
('gyro_p', 'gyro_q', 'att_psi', 'att_phi')
"""

from __future__ import annotations

import math

import numpy as np
import scipy.stats

from .problem import EstimationProblem

__all__ = ["FUSED_COLUMNS", "SENSOR_OF", "GATE_RUN", "MeasurementModel"]

#: Measurement columns an estimator fuses.  ``gyro_r`` is not read by the
#: filters: the spin is known (``r0``, or the burn's spin solution) and is
#: a parameter of the linearisation, not a state, so a spin-gyro sample has
#: nothing to correct.  The column stays in the measurement file format.
FUSED_COLUMNS = ("gyro_p", "gyro_q", "att_psi", "att_phi", "vel_x", "vel_y")

#: The sensor of each fused column, in the order of :data:`FUSED_COLUMNS`:
#: the columns of one sensor are gated together.
SENSOR_OF = {"gyro_p": "gyro", "gyro_q": "gyro", "att_psi": "att", "att_phi": "att", "vel_x": "vel", "vel_y": "vel"}

#: Successive sample times a sensor may fail the outlier gate and be gated
#: out; from the next failure on its samples are fused again (module notes):
#: an outlier is isolated, a run of failures is model error.
GATE_RUN = 1


class MeasurementModel:
    r"""Linear measurements ``z = H(t) x + v`` of the fused columns.

    Parameters
    ----------
    problem : EstimationProblem
        State layout, noise sigmas and the spin.

    Attributes
    ----------
    columns : tuple of str
        The fused columns for this layout: ``gyro_p, gyro_q, att_psi,
        att_phi`` and, with the velocity state, ``vel_x, vel_y``.
    sensors : tuple of str
        The sensors of :attr:`columns` (``"gyro"``, ``"att"``, ``"vel"``),
        each once.
    gate : float
        ``estimator.gate``, the outlier gate in sigmas (0: none).
    sensor_bits : dict of str to int
        Bit mask of each sensor's columns in a pattern code.

    Notes
    -----
    * gyro: ``gyro_p = p + bias_p``, ``gyro_q = q + bias_q`` (bias terms
      only when estimated), noise ``gyro_noise``;
    * attitude sensor: ``att_psi = psi``, ``att_phi = phi``, noise
      ``attitude_noise``;
    * velocity sensor (inertial): ``vel_x + i vel_y = e^{i theta(t)} u`` with
      the known spin angle ``theta(t)`` (``theta0 + r0 t`` without a burn,
      :class:`~spinaxis.estimators.spin.SpinHistory`; docs/theory/linear.md:
      ``w = e^{i theta} u``), noise ``velocity_noise``.

    ``R`` is diagonal: the sensors' noises are independent.
    """

    def __init__(self, problem: EstimationProblem) -> None:
        self.problem = problem
        names = problem.names
        cols = list(FUSED_COLUMNS[:4])
        if "u_re" in names:
            cols += FUSED_COLUMNS[4:]
        self.columns = tuple(cols)
        n = problem.n
        rows = np.zeros((len(cols), n))
        rows[0, names.index("p")] = 1.0
        rows[1, names.index("q")] = 1.0
        if "bias_p" in names:
            rows[0, names.index("bias_p")] = 1.0
            rows[1, names.index("bias_q")] = 1.0
        rows[2, names.index("psi")] = 1.0
        rows[3, names.index("phi")] = 1.0
        self._rows = rows
        self._var = np.array([problem.noise_sigma(c) ** 2 for c in cols])
        self._velocity = "u_re" in names
        if self._velocity:
            self._iu = (names.index("u_re"), names.index("u_im"))
        self._cache: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self.sensors = tuple(dict.fromkeys(SENSOR_OF[c] for c in cols))
        self.sensor_bits = {
            kind: sum(1 << j for j, c in enumerate(cols) if SENSOR_OF[c] == kind) for kind in self.sensors
        }
        self.gate = float(problem.estimator.gate)
        self._limits = None
        if self.gate > 0.0:
            tail = 2.0 * float(scipy.stats.norm.sf(self.gate))
            self._limits = {m: float(scipy.stats.chi2.isf(tail, m)) for m in (1, 2)}

    def pattern_codes(self, available: np.ndarray) -> np.ndarray:
        """Integer code of each row's set of available columns.

        Parameters
        ----------
        available : ndarray of bool, shape (N, len(columns))

        Returns
        -------
        ndarray of int, shape (N,)
            ``sum_j available[:, j] 2^j``.
        """
        weights = 1 << np.arange(available.shape[1])
        return available.astype(np.int64) @ weights

    def matrices(self, code: int, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``H``, ``R`` and the column selection of one sample.

        Parameters
        ----------
        code : int
            Available-column code (:meth:`pattern_codes`).
        t : float
            Sample time, s (used by the velocity rows).

        Returns
        -------
        H : ndarray, shape (m, n)
        R : ndarray, shape (m, m)
        select : ndarray of int, shape (m,)
            Indices into :attr:`columns` of the m available columns.
        """
        hit = self._cache.get(code)
        if hit is None:
            select = np.array([j for j in range(len(self.columns)) if code >> j & 1], dtype=int)
            hit = (self._rows[select].copy(), np.diag(self._var[select]), select)
            for arr in hit:
                arr.setflags(write=False)
            self._cache[code] = hit
        h, r, select = hit
        if self._velocity and (code >> 4) & 3:
            h = h.copy()
            theta = self.problem.spin.angle(t)
            c, s = math.cos(theta), math.sin(theta)
            iu, iv = self._iu
            for row, j in enumerate(select):
                if j == 4:
                    h[row, iu], h[row, iv] = c, -s
                elif j == 5:
                    h[row, iu], h[row, iv] = s, c
        return h, r, select

    def gate_sensors(self, code: int, z: np.ndarray, x: np.ndarray, P: np.ndarray, t: float) -> tuple[int, int]:
        """Split a sample's columns into those to fuse and the outliers (module notes).

        Parameters
        ----------
        code : int
            Available-column code of the sample (:meth:`pattern_codes`).
        z : ndarray, shape (len(columns),)
            The sample row (NaN where missing).
        x : ndarray, shape (n,)
            Prior mean at ``t``.
        P : ndarray, shape (n, n)
            Prior covariance at ``t``.
        t : float
            Sample time, s.

        Returns
        -------
        kept : int
            Code of the columns that pass the gate.
        failed : int
            Code of the columns of the sensors that fail it (0 when none).
        """
        if self._limits is None or code == 0:
            return code, 0
        h, r, select = self.matrices(code, t)
        y = z[select] - h @ x
        s = h @ P @ h.T + r
        rejected = 0
        for bits in self.sensor_bits.values():
            rows = [i for i, j in enumerate(select.tolist()) if bits >> j & 1]
            if not rows:
                continue
            block = s[np.ix_(rows, rows)]
            ys = y[rows]
            if float(ys @ np.linalg.solve(block, ys)) > self._limits[len(rows)]:
                rejected |= bits & code
        return code & ~rejected, rejected

    def sensor_counts(self, rejected: np.ndarray) -> dict[str, int]:
        """Number of samples of each sensor in a set of rejected-column codes.

        Parameters
        ----------
        rejected : ndarray of int
            Codes from :meth:`gate_sensors`, one per sample time.

        Returns
        -------
        dict of str to int
            ``{sensor: times at which its samples were gated out}`` for
            every sensor of :attr:`sensors`.
        """
        rejected = np.asarray(rejected, dtype=np.int64)
        return {kind: int(np.count_nonzero(rejected & bits)) for kind, bits in self.sensor_bits.items()}
