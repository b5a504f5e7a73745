"""The truth plant of the closed loop: the model with the ``[truth]`` overrides.

:func:`truth_plant` reads ``[truth]`` (:class:`~spinaxis.controllers.feedback.settings.TruthSection`)
over the model: the plant's body at ignition, its disturbance loads and its
motor (the model's ``[propulsion]`` with the ``[truth]`` motor keys changed).
The plant is then flown by :func:`spinaxis.truth.propagate_schedule` with
``burn=`` its own :class:`~spinaxis.propulsion.Burn` (the equations of
docs/theory/burn.md),
while the estimator and the controllers keep the model's.

Examples
--------
>>> from spinaxis.scenario import default_scenario
>>> plant = truth_plant(default_scenario())
>>> plant.body, plant.burn is not None
((1000.0, 1000.0, 1600.0, 0.0, 1200.0), True)
"""

from __future__ import annotations

import dataclasses

from spinaxis import linear
from spinaxis.errors import ScenarioError
from spinaxis.propulsion import Burn, Propulsion
from spinaxis.scenario import Scenario

from .settings import TruthSection

__all__ = ["TruthPlant", "truth_plant"]


@dataclasses.dataclass(frozen=True)
class TruthPlant:
    """What the truth plant is made of.

    Attributes
    ----------
    body : tuple of 5 float
        ``D1, D2, D3, lam, mass`` at ignition (kg m^2, N m s, kg).
    schedule : list of (t_start, t_end, load6)
        Disturbance loads (s; N m, N), without the thrust (the kernels add it).
    propulsion : Propulsion or None
        The plant's motor (None without ``[propulsion]``).
    """

    body: tuple
    schedule: list
    propulsion: Propulsion | None = None

    @property
    def burn(self) -> Burn | None:
        """The plant's motor in the kernels' form (``burn=``), or None."""
        return None if self.propulsion is None else self.propulsion.kernel(self.body)

    def body_at(self, t: float) -> tuple:
        """The plant's body at an instant (:func:`spinaxis.linear.frozen`).

        Parameters
        ----------
        t : float
            Time, s.

        Returns
        -------
        tuple of 5 float
            ``D1, D2, D3`` (kg m^2) and the mass (kg) at ``t``; ``lam`` (N m s).
        """
        return linear.frozen(self.body, self.burn, self.schedule[0][2], t)[0]


def _motor(scenario: Scenario, truth: TruthSection, body: tuple) -> Propulsion | None:
    """The model's motor with the ``[truth]`` motor keys, checked against the plant's body."""
    given = truth.motor_overrides()
    if scenario.propulsion is None:
        if given:
            key = next(iter(given))
            raise ScenarioError(
                f"truth.{key}",
                "overrides a [propulsion] key, but the scenario has no [propulsion] section "
                "(the plant's motor is the model's with the [truth] keys changed)",
            )
        return None
    try:
        motor = dataclasses.replace(scenario.propulsion, **given)
        motor.check_body(body[:3], body[4])
    except ScenarioError as exc:
        # The propellant depends on the thrust table and the isp: name the one [truth] gives.
        field = exc.field if exc.field in given or "isp" not in given else "isp"
        raise ScenarioError(f"truth.{field}", exc.reason) from None
    return motor


def truth_plant(scenario: Scenario) -> TruthPlant:
    """The plant: ``[truth]`` over the model's body, loads and motor.

    Parameters
    ----------
    scenario : Scenario
        The model and its ``[truth]`` section.

    Returns
    -------
    TruthPlant
        ``D1, D2, D3`` from ``truth.inertia`` (else ``body.inertia``),
        ``lam`` and the mass of the model; the model's loads with
        ``truth.torque`` on every segment; the model's motor with the
        ``[truth]`` motor keys.

    Raises
    ------
    ScenarioError
        Naming ``truth.<key>``: a motor key without ``[propulsion]``, or a
        plant motor that burns the whole mass.
    """
    truth = scenario.settings(TruthSection)
    body = scenario.body.as_tuple()
    if truth.inertia is not None:
        body = (*(float(v) for v in truth.inertia), body[3], body[4])
    body = tuple(float(v) for v in body)
    schedule = [(float(a), float(b), tuple(float(v) for v in ld)) for a, b, ld in scenario.schedule().kernel()]
    if truth.torque is not None:
        schedule = [(a, b, (*(float(v) for v in truth.torque), *ld[3:])) for a, b, ld in schedule]
    return TruthPlant(body, schedule, _motor(scenario, truth, body))
