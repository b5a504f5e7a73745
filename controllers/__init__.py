"""Controllers for spinning spacecraft (``spinaxis.controllers``).

The torque-profile optimiser (issue 3): :func:`optimise` designs transverse
control torques that null coning and drift at burnout at the least effort
or fuel, with the closed-form model as the predictor inside a CasADi
problem, and re-checks the answer on the nonlinear truth model.

* :mod:`~spinaxis.controllers.problem` - the design problem and its
  closed-form transcription;
* :mod:`~spinaxis.controllers.optimise` - :func:`optimise` and its result;
* :mod:`~spinaxis.controllers.shooting` - the multiple-shooting baseline
  (a CasADi integrator over the linearised equations);
* :mod:`~spinaxis.controllers.io`, :mod:`~spinaxis.controllers.plots`,
  :mod:`~spinaxis.controllers.cli` - files, figures, ``spinaxis optimise``.

The spinaxis core never imports from here.
"""

from .errors import OptimisationError
from .optimise import OptimisationResult, controlled_scenario, optimise
from .problem import DesignProblem, design_problem

__all__ = [
    "optimise",
    "OptimisationResult",
    "OptimisationError",
    "DesignProblem",
    "design_problem",
    "controlled_scenario",
]
