"""Scenario sections of the estimators: ``[sensors]`` and ``[estimator]``.

Typed, defaulted :class:`~spinaxis.scenario.Section` models, registered
through the ``spinaxis.sections`` entry points.  Both sections are optional;
an omitted section or key takes the default below.  ``spinaxis.estimators``
reads them with ``scenario.settings(SensorsSection)`` and
``scenario.settings(EstimatorSection)``.

.. code-block:: toml

    [sensors]
    gyro_rate = 50.0              # Hz
    gyro_noise = 1e-4             # rad/s, 1 sigma
    gyro_bias = [0.0, 0.0, 0.0]   # rad/s, true bias used by `synth`
    attitude_rate = 10.0          # Hz
    attitude_noise = 1e-3         # rad, 1 sigma
    velocity_rate = 0.0           # Hz, transverse velocity sensor; 0 = none
    velocity_noise = 0.01         # m/s, 1 sigma
    [estimator]
    filter = "kf"                 # "kf" | "ukf"
    torque_sigma = 20.0           # N m, prior 1 sigma of each unknown disturbance torque
    lam_sigma = 0.0               # N m s, prior 1 sigma of lam (ukf)
    nozzle_sigma = 0.0            # m, prior 1 sigma of the nozzle distance at ignition (ukf, burn)
    rate_sigma = 0.01             # rad/s, prior 1 sigma of p, q
    angle_sigma = 0.01            # rad, prior 1 sigma of psi, phi
    bias_sigma = 0.0              # rad/s, prior 1 sigma of the p, q gyro bias; 0 = not estimated
    velocity = false              # kf: also estimate the transverse velocity
    velocity_sigma = 1.0          # m/s, prior 1 sigma of the transverse velocity
    torque_walk = 0.0             # N m/sqrt(s), random walk of the torques; 0 = constant
    inertia_uncertainty = 0.0     # relative 1 sigma of each of D1, D2, D3 (consider parameters); 0 = exact
    gate = 7.5                    # sigmas, outlier gate on each sensor's innovation (chi-square); 0 = no gate

"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, Strict, model_validator

from spinaxis.scenario import NonNegativeReal, PositiveReal, Section, fail, vector

__all__ = [
    "SensorsSection",
    "EstimatorSection",
    "FILTERS",
]

#: Accepted values of ``estimator.filter``.
FILTERS = ("kf", "ukf")


class SensorsSection(Section):
    """``[sensors]``: sample rates (Hz) and 1-sigma white noise of each sensor.

    Attributes
    ----------
    gyro_rate : float
        Rate gyro sample rate, Hz (> 0).  The gyro measures ``p, q, r``;
        the filters fuse ``p, q`` and do not read ``r`` (``gyro_r``): the
        spin is known (``initial.rates[2]``, or the burn's spin solution)
        and is a parameter of their model, not a state.
    gyro_noise : float
        Gyro white noise per sample, rad/s, 1 sigma (> 0).
    gyro_bias : list of 3 float
        True constant gyro bias on ``p, q, r``, rad/s, used by ``synth``
        only: the estimator does not know it.
    attitude_rate : float
        Attitude sensor (``psi, phi``) sample rate, Hz (> 0).
    attitude_noise : float
        Attitude sensor white noise per sample, rad, 1 sigma (> 0).
    velocity_rate : float
        Transverse velocity sensor (inertial ``v1, v2``, e.g. ranging or
        GNSS) sample rate, Hz; 0 (default) means no such sensor.  A filter
        fuses it with the velocity state only (``estimator.velocity = true``,
        kf): a rate > 0 without that state is refused.
    velocity_noise : float
        Velocity sensor white noise per sample, m/s, 1 sigma (> 0).
    """

    section = "sensors"
    order = 20

    gyro_rate: PositiveReal = Field(50.0, description="Hz")
    gyro_noise: PositiveReal = Field(1e-4, description="rad/s, 1 sigma")
    gyro_bias: vector() = Field([0.0, 0.0, 0.0], description="rad/s, true bias used by `synth`")
    attitude_rate: PositiveReal = Field(10.0, description="Hz")
    attitude_noise: PositiveReal = Field(1e-3, description="rad, 1 sigma")
    velocity_rate: NonNegativeReal = Field(0.0, description="Hz, transverse velocity sensor; 0 = none")
    velocity_noise: PositiveReal = Field(0.01, description="m/s, 1 sigma")


class EstimatorSection(Section):
    """``[estimator]``: the filter and its prior.

    The prior mean is the scenario itself: ``[initial]`` for the state,
    ``[loads].torque`` for the disturbance torques and ``[body]`` /
    ``[charge]`` for ``lam``.  The values here are its 1-sigma spreads.

    Attributes
    ----------
    filter : {"kf", "ukf"}
        Linear Kalman filter on the exact discretisation, or unscented
        Kalman filter on the closed form.
    torque_sigma : float
        Prior 1 sigma of each unknown disturbance torque ``M1, M2``, N m
        (>= 0; 0 means the torques are known and not estimated).
    lam_sigma : float
        Prior 1 sigma of ``lam``, N m s (>= 0).  The ukf estimates ``lam``
        when it is > 0; the kf keeps ``lam`` fixed.
    nozzle_sigma : float
        Prior 1 sigma of the nozzle distance at ignition,
        ``propulsion.nozzle_distance[0]``, m (>= 0); the burnout value moves
        by the same amount.  The ukf estimates it when it is > 0: it sets
        the jet damping ``mdot le^2`` (docs/theory/burn.md).  It needs ``[propulsion]``
        and the ukf (the kf refuses it).
    rate_sigma : float
        Prior 1 sigma of ``p, q`` at t = 0, rad/s (> 0).
    angle_sigma : float
        Prior 1 sigma of ``psi, phi`` at t = 0, rad (> 0).
    bias_sigma : float
        Prior 1 sigma of the gyro bias on ``p, q``, rad/s (>= 0); when > 0
        the bias is estimated as two constant states.
    velocity : bool
        kf only: add the transverse velocity (in the frame turning with
        theta) to the state, for a velocity sensor.
    velocity_sigma : float
        Prior 1 sigma of each transverse velocity component, m/s (> 0).
    torque_walk : float
        Random-walk intensity of the torques, N m / sqrt(s) (>= 0): the
        torques' variance grows by ``torque_walk**2 * dt`` per step.  0
        (default) models them as unknown constants.
    inertia_uncertainty : float
        Relative 1 sigma of each principal inertia ``D1, D2, D3`` of the
        model (>= 0; 0.03 for 3 %).  When > 0 the three relative errors
        are consider parameters of the filter: not estimated, but their
        effect on the rate equations is carried in the covariance
        (:mod:`spinaxis.estimators.budget`).
    gate : float
        Outlier gate on the innovation of each sensor, in sigmas (>= 0;
        0 disables it).  A sensor's samples are outliers, counted and not
        fused, when their normalised innovation passes the chi-square
        quantile (one degree of freedom per column) whose tail probability
        is that of a normal deviate beyond ``gate`` sigmas on either side:
        ``gate**2`` for one column, 60.8 for two at the default 7.5 (tail
        probability 6.4e-14).  So a good sample is never rejected in
        practice, a 10-sigma outlier on one column is (99 % of the time
        once the filter has converged: its own noise may pull it back
        inside), one of 12 sigma always, and a filter made somewhat
        overconfident by model error outside its budget is not starved of
        good samples (a 4-sigma gate, tail 6e-5, would reject about one in
        16000 good samples, and many more of an overconfident filter's).
    outside_domain : {"refuse", "truth"}
        What the ukf's process model does in a burn where its closed form
        leaves its domain (the adiabatic series diverges or the result is
        not finite, :func:`spinaxis.guard.closed_form`): ``"refuse"`` stops
        the estimate with a :class:`~spinaxis.errors.ModelError` naming the
        spin; ``"truth"`` propagates that step's sigma points with the
        nonlinear truth model (:func:`spinaxis.truth.propagate_schedule`,
        point by point: slower) and warns once per run.
    """

    section = "estimator"
    order = 21

    filter: Literal["kf", "ukf"] = Field("kf", description='"kf" | "ukf"')
    torque_sigma: NonNegativeReal = Field(20.0, description="N m, prior 1 sigma of each unknown disturbance torque")
    lam_sigma: NonNegativeReal = Field(0.0, description="N m s, prior 1 sigma of lam (ukf)")
    nozzle_sigma: NonNegativeReal = Field(
        0.0, description="m, prior 1 sigma of the nozzle distance at ignition (ukf, burn)"
    )
    rate_sigma: PositiveReal = Field(0.01, description="rad/s, prior 1 sigma of p, q")
    angle_sigma: PositiveReal = Field(0.01, description="rad, prior 1 sigma of psi, phi")
    bias_sigma: NonNegativeReal = Field(
        0.0, description="rad/s, prior 1 sigma of the p, q gyro bias; 0 = not estimated"
    )
    velocity: Annotated[bool, Strict()] = Field(False, description="kf: also estimate the transverse velocity")
    velocity_sigma: PositiveReal = Field(1.0, description="m/s, prior 1 sigma of the transverse velocity")
    torque_walk: NonNegativeReal = Field(0.0, description="N m/sqrt(s), random walk of the torques; 0 = constant")
    inertia_uncertainty: NonNegativeReal = Field(
        0.0, description="relative 1 sigma of each of D1, D2, D3 (consider parameters); 0 = exact"
    )
    gate: NonNegativeReal = Field(
        7.5, description="sigmas, outlier gate on each sensor's innovation (chi-square); 0 = no gate"
    )
    outside_domain: Literal["refuse", "truth"] = Field(
        "refuse", description='ukf in a burn, where its closed form diverges: "refuse" | "truth" (fall back)'
    )

    @model_validator(mode="after")
    def _torque_known_and_walking(self) -> EstimatorSection:
        if self.torque_sigma == 0.0 and self.torque_walk > 0.0:
            raise fail("torque_walk", "must be 0 when torque_sigma = 0 (known torques)")
        return self
