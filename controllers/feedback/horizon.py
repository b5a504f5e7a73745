r"""The model on the control grid: segment maps, the condensed horizon, the force's velocity.

The MPC predicts over segments of one control period ``h`` on the grid
``t_j = j h``, which runs through the run ``[0, T]`` and past its end.

Segment maps
    Over ``[t_j, t_{j+1}]`` the model's closed form is exactly affine in the
    regulated state ``z = (p, q, psi, phi, v1, v2)`` and in the transverse
    torque ``m = (M1, M2)`` held over the segment (docs/theory/burn.md, "The
    adiabatic closed form"; docs/theory/seed-model.md without a burn):

    .. math::

        z_{j+1} = A_j z_j + B_j m_j + c_j,

    in the frame turned about the inertial z axis so that ``theta(t_j) = 0``
    (the closed form commutes with that rotation).  ``A_j, B_j, c_j`` are
    :func:`spinaxis.burn.affine_map` of the model at the spin ``r_j``;
    ``c_j`` is the response to the known loads: the ``[loads]`` forces and,
    with ``[propulsion]``, the thrust and its misalignment torque.  The spin
    history ``r_j``, ``theta_j`` of the model follows from the same maps (the
    spin does not depend on the transverse motion).  Without a burn and with
    ``M3 = 0`` the maps inside the run are all the same, and equal the
    seed's closed form to rounding.

The horizon past the end of the run
    The model's loads end at ``T`` and the torquers stop there: past ``T``
    a segment carries zero loads, the motor as its thrust table says (none
    after burnout), and ``m_j = 0``, with the torque at its equilibrium (a
    thrust still burning past ``T`` has its misalignment torque cancelled,
    the mean over the segment).  So the predicted force follows the model,
    the drift reference (whose force velocity ``w_f`` below follows the
    same force) moves, or stops, with it, and a node past the end costs the
    state at ``T`` carried on by the torque-free motion: the terminal target
    is the state at ``T``, weighted by the nodes past it.  ``past_end="hold"``
    instead repeats the run's last segment (force on, torquers on), the
    constant-mass predictor's horizon before this was made consistent; it is
    kept to measure the difference.

Condensed horizon (:meth:`ModelGrid.horizon`)
    From grid index ``k`` over ``n`` segments, in inertial axes: the
    velocity rows of segment ``j`` turn by the model's ``theta_j``, and
    chaining gives

    .. math::

        X = c + J_s s + J_d M_d + J_u U,

    with ``X`` the stacked ``z`` at the end of each segment, ``s`` the
    initial ``z``, ``M_d`` the disturbance torque (on the segments inside the
    run) and ``U`` the control torques.

Force velocity (:meth:`ModelGrid.force_velocity`)
    ``w_f(t) = int_0^t e^{i theta} (f_1 + i f_2 + F (a_x + i a_y)) / m dtau``
    (seed eq. (13) with ``Gamma = 0``; the thrust of docs/theory/burn.md): Gauss-Legendre on
    each segment, with ``theta`` the model's spin angle
    (:class:`spinaxis.estimators.spin.SpinHistory`, the spin the estimator
    holds as known); zero force after the run and the burn.
"""

from __future__ import annotations

import dataclasses
import functools
import warnings

import numpy as np

from spinaxis import burn as adiabatic
from spinaxis.errors import ModelError, ValidityWarning
from spinaxis.estimators.spin import SpinHistory
from spinaxis.model import TIME_RTOL, time_tolerance

__all__ = ["REGULATED_STATE", "PAST_END", "OUTSIDE_DOMAIN", "TRUTH_STEPS", "SegmentMap", "Horizon", "ModelGrid"]

#: Indices of the regulated state ``p, q, psi, phi, v1, v2`` in the 12-state.
REGULATED_STATE = (0, 1, 3, 4, 6, 7)
#: What the horizon past the end of the run predicts (module notes).
PAST_END = ("coast", "hold")
#: What a segment does where the burn's closed form leaves its domain (``loop.outside_domain``).
OUTSIDE_DOMAIN = ("refuse", "truth")
#: Central-difference steps of the truth model's map (``loop.outside_domain = "truth"``): p, q
#: (rad/s), psi, phi (rad), v1, v2 (m/s), then M1, M2 (N m).  The truth model is linear in these to
#: second order, and the steps keep its curvature and its round-off (rtol 1e-10) below 1e-6 of a column.
TRUTH_STEPS = (1e-5, 1e-5, 1e-5, 1e-5, 1e-3, 1e-3, 1e-2)
#: Slots of :func:`spinaxis.burn.affine_map`: the regulated state, then M1, M2 of each piece.
_STATE_SLOTS = tuple(("state", k) for k in REGULATED_STATE)
#: Gauss-Legendre points per segment of the force-velocity quadrature.
_GAUSS = np.polynomial.legendre.leggauss(8)


@dataclasses.dataclass(frozen=True)
class SegmentMap:
    """The model over one grid segment, in the frame with ``theta = 0`` at its start.

    Attributes
    ----------
    A : ndarray, shape (6, 6)
        ``d z_{j+1} / d z_j`` (regulated state of :data:`REGULATED_STATE`).
    B : ndarray, shape (6, 2)
        Response to ``M1, M2`` held over the segment's part inside the run,
        per N m.
    c : ndarray, shape (6,)
        Response to the known loads from ``z = 0`` (rad/s, rad, m/s), the
        thrust's misalignment cancelled on the part past the end.
    r_end : float
        Spin at the segment's end, rad/s.
    turn : float
        ``theta`` gained over the segment, rad.
    active : bool
        The segment starts inside the run (the torquers act on it).
    known_torque : ndarray, shape (2,)
        Mean known transverse torque (the thrust's misalignment) over the
        segment's part inside the run, N m.
    """

    A: np.ndarray
    B: np.ndarray
    c: np.ndarray
    r_end: float
    turn: float
    active: bool
    known_torque: np.ndarray


@dataclasses.dataclass(frozen=True)
class Horizon:
    """The condensed predictor of ``n`` segments from grid index ``k``.

    Attributes
    ----------
    c : ndarray, shape (6 n,)
    Js : ndarray, shape (6 n, 6)
    Jd : ndarray, shape (6 n, 2)
    Ju : ndarray, shape (6 n, 2 n)
        ``vec(X) = c + Js s + Jd M_d + Ju U`` node by node (``X`` the
        regulated state at the end of each segment, velocity in inertial
        axes).
    active : ndarray of bool, shape (n,)
        Segments on which the torquers act.
    known_torque : ndarray, shape (2 n,)
        Mean known torque of each segment, N m.
    times : ndarray, shape (n,)
        End time of each segment, s.
    """

    c: np.ndarray
    Js: np.ndarray
    Jd: np.ndarray
    Ju: np.ndarray
    active: np.ndarray
    known_torque: np.ndarray
    times: np.ndarray


def _turned(matrix: np.ndarray, angle: float, columns: int | None = None) -> np.ndarray:
    """``matrix`` with its velocity rows (4, 5 of the regulated state) turned by ``angle`` about z.

    Only the first ``columns`` columns turn (all by default): a segment
    map's velocity rows are ``w_a`` plus a turned increment.
    """
    out = np.array(matrix, dtype=float)
    cols = slice(None) if columns is None else slice(0, columns)
    cos, sin = np.cos(angle), np.sin(angle)
    v1, v2 = out[4, cols].copy(), out[5, cols].copy()
    out[4, cols], out[5, cols] = cos * v1 - sin * v2, sin * v1 + cos * v2
    return out


class ModelGrid:
    """The model flown on the control grid, through the run and past its end (module notes).

    Parameters
    ----------
    body5 : sequence of 5 float
        Model body ``D1, D2, D3, lam, mass`` (at ignition with a burn;
        kg m^2, N m s, kg).
    state0 : sequence of 12 float
        Model initial state (its ``r`` and ``theta`` start the spin history).
    schedule : sequence of (t_start, t_end, load6)
        The model's loads over ``[0, T]`` (s; N m, N).
    burn : spinaxis.propulsion.Burn or None
        The model's motor.
    period : float
        Grid step (the control period), s.
    past_end : {"coast", "hold"}, default "coast"
        What a segment past ``T`` is (module notes).
    outside_domain : {"refuse", "truth"}, default "refuse"
        A segment whose burning closed form is refused
        (:func:`spinaxis.burn.affine_map`, a diverging series or a
        non-finite map): raise the :class:`~spinaxis.errors.ModelError`, or
        take the truth model's map there (central differences of
        :func:`spinaxis.truth.propagate_schedule`, :data:`TRUTH_STEPS`) with
        one :class:`~spinaxis.errors.ValidityWarning`.

    Attributes
    ----------
    duration : float
        ``T``, the end of the schedule, s.
    tolerance : float
        Times closer than this are the same instant, s
        (:data:`spinaxis.model.TIME_RTOL` ``* max(1, T)``).
    last_active : int
        Grid index of the last segment that starts inside the run.
    """

    def __init__(
        self, body5, state0, schedule, burn, period: float, past_end: str = "coast", outside_domain: str = "refuse"
    ) -> None:
        if past_end not in PAST_END:
            raise ModelError(f"past_end: must be one of {', '.join(map(repr, PAST_END))}, got {past_end!r}")
        if outside_domain not in OUTSIDE_DOMAIN:
            raise ModelError(
                f"outside_domain: must be one of {', '.join(map(repr, OUTSIDE_DOMAIN))}, got {outside_domain!r}"
            )
        self.outside_domain = outside_domain
        self.truth_segments = 0
        self.body5 = tuple(float(v) for v in body5)
        self.schedule = [(float(a), float(b), tuple(float(v) for v in ld)) for a, b, ld in schedule]
        self.burn = burn
        self.period = float(period)
        self.past_end = past_end
        self.duration = self.schedule[-1][1]
        self.tolerance = time_tolerance(self.duration)
        # The last segment that starts inside the run.
        self.last_active = max(0, int(np.ceil(self.duration / self.period - TIME_RTOL)) - 1)
        self._r = [float(state0[2])]
        self._theta = [float(state0[5])]
        self._maps: list[SegmentMap] = []
        self._cache: dict = {}
        self._known: dict[int, np.ndarray] = {}
        self._turned: dict[int, tuple] = {}
        self._wf = [0j]

    # -- the grid ---------------------------------------------------------------

    def index(self, t: float) -> int:
        """Grid index of a control time ``t = k h``.

        Parameters
        ----------
        t : float
            A grid time, s.

        Returns
        -------
        int
        """
        return int(round(float(t) / self.period))

    def spin(self, j: int) -> tuple[float, float]:
        """The model's spin at ``t_j``.

        Parameters
        ----------
        j : int
            Grid index (>= 0).

        Returns
        -------
        r : float
            Spin rate, rad/s.
        theta : float
            Spin angle, rad.
        """
        self._extend(j)
        return self._r[j], self._theta[j]

    def segment(self, j: int) -> SegmentMap:
        """The segment map of ``[t_j, t_{j+1}]``.

        Parameters
        ----------
        j : int
            Grid index (>= 0).

        Returns
        -------
        SegmentMap
        """
        self._extend(j + 1)
        return self._maps[j]

    def _extend(self, j: int) -> None:
        """Compute the segment maps (and the spin they carry) up to grid index ``j``."""
        while len(self._r) <= j:
            k = len(self._maps)
            held = self.past_end == "hold" and k > self.last_active
            new = self._maps[self.last_active] if held else self._map(k)
            self._maps.append(new)
            self._r.append(self._r[k] if held else new.r_end)
            self._theta.append(self._theta[k] + new.turn)

    def _pieces(self, j: int) -> list[tuple[float, float, tuple, bool]]:
        """The model's loads on segment ``j``: ``(a, b, load6, inside the run)``, zero past ``T``."""
        a, b = j * self.period, (j + 1) * self.period
        pieces = []
        for lo, hi, load in self.schedule:
            lo, hi = max(lo, a), min(hi, b)
            if hi - lo > self.tolerance:
                pieces.append((lo, hi, load, True))
        if b - max(a, self.duration) > self.tolerance:
            pieces.append((max(a, self.duration), b, (0.0,) * 6, False))
        return pieces

    def _map(self, j: int) -> SegmentMap:
        """:func:`spinaxis.burn.affine_map` of segment ``j`` at the model's spin there."""
        pieces = self._pieces(j)
        r_j = self._r[j]
        key = None
        if self.burn is None:  # time-invariant but for the spin and the loads: reuse equal segments
            key = (r_j, tuple((b - a, load, inside) for a, b, load, inside in pieces))
            if key in self._cache:
                return self._cache[key]
        state = (0.0, 0.0, r_j, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        slots = list(_STATE_SLOTS) + [("load", i, k) for i in range(len(pieces)) for k in (0, 1)]
        schedule = [(a, b, (0.0, 0.0, *load[2:])) for a, b, load, _inside in pieces]
        try:
            base, jac = adiabatic.affine_map(state, self.body5, schedule, slots, burn=self.burn, positions=False)
        except ModelError as exc:
            where = f"[{pieces[0][0]:g}, {pieces[-1][1]:g}] s"
            if self.outside_domain != "truth":
                raise ModelError(
                    f'{exc} (the MPC\'s model on {where}; loop.outside_domain = "truth" takes the truth model there)'
                ) from None
            if self.truth_segments == 0:
                warnings.warn(
                    ValidityWarning(
                        f"the MPC's closed form leaves its domain on {where} ({exc}); the truth model's map is "
                        "taken there (loop.outside_domain)",
                        ("series",),
                    ),
                    stacklevel=2,
                )
            self.truth_segments += 1
            base, jac = self._truth_map(state, schedule, len(slots))
        if not (np.all(np.isfinite(base[:9])) and np.all(np.isfinite(jac[:9]))):
            raise ModelError(f"the model's closed form is not finite on [{pieces[0][0]:g}, {pieces[-1][1]:g}] s")
        rows = list(REGULATED_STATE)
        per_piece = jac[rows, 6:].reshape(6, len(pieces), 2)
        inside = np.array([piece[3] for piece in pieces])
        # Past the end the torque equilibrium holds: the thrust's misalignment there is cancelled.
        outside = [(a, b) for a, b, _load, flag in pieces if not flag]
        c = base[rows] - per_piece[:, ~inside].sum(axis=1) @ self._mean_thrust_torque(outside)
        new = SegmentMap(
            A=jac[rows, :6].copy(),
            B=per_piece[:, inside].sum(axis=1),
            c=c,
            r_end=float(base[2]),
            turn=float(base[5]),
            active=bool(inside.any()),
            known_torque=self.known_torque(j),
        )
        if key is not None:
            self._cache[key] = new
        return new

    def _truth_map(self, state, schedule, n_slots: int) -> tuple[np.ndarray, np.ndarray]:
        """The map of :func:`spinaxis.burn.affine_map` taken from the truth model (central differences).

        The slots are those of :meth:`_map`: the regulated state, then ``M1, M2`` of each piece."""
        from spinaxis import truth

        end = float(schedule[-1][1])

        def final(state_, schedule_):
            out = truth.propagate_schedule(state_, self.body5, schedule_, [end], burn=self.burn)
            return out.stack()[-1]

        base = final(state, schedule)
        jac = np.empty((12, n_slots))
        for n in range(n_slots):
            step = TRUTH_STEPS[min(n, len(TRUTH_STEPS) - 1)]
            moved = []
            for sign in (1.0, -1.0):
                if n < len(_STATE_SLOTS):
                    k = _STATE_SLOTS[n][1]
                    changed = [*state[:k], state[k] + sign * step, *state[k + 1 :]]
                    moved.append(final(changed, schedule))
                else:
                    piece, k = divmod(n - len(_STATE_SLOTS), 2)
                    a, b, load = schedule[piece]
                    load = tuple(v + sign * step if i == k else v for i, v in enumerate(load))
                    moved.append(final(state, [*schedule[:piece], (a, b, load), *schedule[piece + 1 :]]))
            jac[:, n] = (moved[0] - moved[1]) / (2.0 * step)
        base[9:] = np.nan  # positions=False, as the closed form's map
        return base, jac

    def known_torque(self, j: int) -> np.ndarray:
        """Mean thrust misalignment torque over segment ``j``'s part inside the run.

        Parameters
        ----------
        j : int
            Grid index (>= 0).

        Returns
        -------
        ndarray, shape (2,)
            ``M1, M2``, N m (zero without a burn and past the end).
        """
        if j not in self._known:
            self._known[j] = self._mean_thrust_torque([(a, b) for a, b, _load, flag in self._pieces(j) if flag])
        return self._known[j]

    def _mean_thrust_torque(self, spans) -> np.ndarray:
        """Mean misalignment torque ``M1, M2`` of the burn over time spans ``(a, b)``, N m (Gauss-Legendre)."""
        total, length = np.zeros(2), 0.0
        x, w = _GAUSS
        for a, b in spans if self.burn is not None else ():
            now = self.burn.at(a + 0.5 * (b - a) * (x + 1.0))
            total += 0.5 * (b - a) * np.array([w @ now.torque[0], w @ now.torque[1]])
            length += b - a
        return total / length if length > 0 else total

    # -- the condensed horizon --------------------------------------------------

    def _inertial(self, j: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``A, B, c`` of segment ``j`` with its velocity rows turned by ``theta_j`` (inertial axes)."""
        if j not in self._turned:
            seg = self.segment(j)
            angle = self._theta[j]
            self._turned[j] = (_turned(seg.A, angle, 4), _turned(seg.B, angle), _turned(seg.c[:, None], angle)[:, 0])
        return self._turned[j]

    def horizon(self, k: int, count: int) -> Horizon:
        """The condensed predictor of ``count`` segments from grid index ``k`` (module notes).

        Parameters
        ----------
        k : int
            First segment's grid index.
        count : int
            Number of segments.

        Returns
        -------
        Horizon
        """
        maps = [self.segment(k + j) for j in range(count)]
        n = 2 * count
        # Columns: s (6) | M_d (2) | U (2 count) | constant (1).
        row = np.zeros((6, 6 + 2 + n + 1))
        row[:, :6] = np.eye(6)
        nodes = np.empty((count, 6, row.shape[1]))
        for j in range(count):
            A, B, c = self._inertial(k + j)
            row = A @ row
            row[:, 6:8] += B  # zero where the torquers do not act
            row[:, 8 + 2 * j : 10 + 2 * j] += B
            row[:, -1] += c
            nodes[j] = row
        stacked = nodes.reshape(6 * count, -1)
        return Horizon(
            c=stacked[:, -1].copy(),
            Js=stacked[:, :6].copy(),
            Jd=stacked[:, 6:8].copy(),
            Ju=stacked[:, 8:-1].copy(),
            active=np.array([seg.active for seg in maps]),
            known_torque=np.concatenate([seg.known_torque for seg in maps]),
            times=(k + 1 + np.arange(count)) * self.period,
        )

    # -- the force's velocity ---------------------------------------------------

    def force_velocity(self, t: float) -> complex:
        """``w_f(t)``: the velocity the model's transverse force gives with ``Gamma = 0`` (module notes).

        Parameters
        ----------
        t : float
            Time (>= 0), s; past the end of the run and of the burn the
            force is zero and ``w_f`` constant.

        Returns
        -------
        complex
            ``v1 + i v2``, m/s.
        """
        t = min(float(t), self._force_end)
        j = max(0, int(np.floor(t / self.period + TIME_RTOL)))
        while len(self._wf) <= j:
            i = len(self._wf) - 1
            self._wf.append(self._wf[i] + self._force_velocity_gain(i, (i + 1) * self.period))
        partial = t - j * self.period
        return self._wf[j] + (self._force_velocity_gain(j, t) if partial > self.tolerance else 0j)

    def _force_velocity_gain(self, j: int, t: float) -> complex:
        """``w_f(t) - w_f(t_j)`` for ``t`` in segment ``j``: Gauss-Legendre on the pieces."""
        x, w = _GAUSS
        total = 0j
        for a, b, load, _inside in self._pieces(j):
            b = min(b, t, self._force_end)
            if b - a <= self.tolerance:
                continue
            tau = a + 0.5 * (b - a) * (x + 1.0)
            force = np.full(tau.shape, complex(load[3], load[4]))
            mass = np.full(tau.shape, self.body5[4])
            if self.burn is not None:
                now = self.burn.at(tau)
                force = force + now.force[0] + 1j * now.force[1]
                mass = now.mass
            total += 0.5 * (b - a) * np.sum(w * np.exp(1j * self.spin_history.angle(tau)) * force / mass)
        return complex(total)

    @functools.cached_property
    def spin_history(self) -> SpinHistory:
        """The model's spin over the run and the rest of the burn (:class:`~spinaxis.estimators.spin.SpinHistory`)."""
        schedule = list(self.schedule)
        if self._force_end > self.duration:
            schedule.append((self.duration, self._force_end, (0.0,) * 6))
        return SpinHistory.build(self._r[0], self._theta[0], self.body5, schedule, self.burn)

    @functools.cached_property
    def _force_end(self) -> float:
        """The end of the model's force: the end of the run, or the burnout if it is later, s."""
        return max(self.duration, 0.0 if self.burn is None else float(self.burn.burnout))
