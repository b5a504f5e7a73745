"""Monte Carlo dispersion analysis with the closed forms (``spinaxis.montecarlo``).

A dispersion study draws many cases around a scenario's nominal values
(inertias, rotor momentum, initial rates and angles, and either the torque
and force biases of a constant-mass body or, with ``[propulsion]``, the
motor's isp, burn time, nozzle distance, thrust offset and tilt, as set in
``[dispersions]``), propagates every case to ``t = duration`` with the
closed form (the burn predictor of :mod:`spinaxis.burn` for a burning body,
docs/theory/burn.md), optionally with a torque profile added, and reports statistics of
the terminal metrics (coning, nutation, pointing, drift, vpe;
:data:`spinaxis.quantities.METRIC_NAMES`).  The closed form broadcasts over
parameter arrays, so a chunk of tens of thousands of cases is a few
vectorised evaluations; chunks run on threads or on a ``dask.distributed``
cluster with identical statistics for the same seed.  The cases whose own
error estimate (:mod:`spinaxis.validity`) says they leave the small-angle
domain are counted, as the unstable ones are (:mod:`.screen`), and a study
too large for memory is refused before it starts.  A few cases can be
re-run on the nonlinear (burning) truth model to check the closed form.

* :mod:`.settings` - the ``[dispersions]`` and ``[montecarlo]`` sections;
* :mod:`.plan` - :func:`make_plan` and the :class:`Plan` of a study;
* :mod:`.sampling` - the per-chunk random streams, redraws of non-physical
  cases and the kernel inputs of a set of cases;
* :mod:`.motor` - the per-case burn and the body at the end of a run;
* :mod:`.executor` - :class:`LocalExecutor` and the ``executor=`` argument;
* :mod:`.runner` - :func:`run_chunk`, :func:`run_plan` and :func:`run`, and
  the memory a study needs (:func:`memory_estimate`);
* :mod:`.screen` - the validity count (:class:`ValidityCount`);
* :mod:`.result` - :class:`MonteCarloResult` (``stats.json`` content);
* :mod:`.stats` - statistics and sensitivity of each metric;
* :mod:`.verify` - the truth spot-check and its :class:`VerifyReport`;
* :mod:`.io` - ``stats.json`` and ``samples.npz``;
* :mod:`.dask` - :class:`~spinaxis.montecarlo.dask.DaskExecutor`;
* :mod:`.plots`, :mod:`.cli` - figures and ``spinaxis montecarlo``.

Examples
--------
>>> import spinaxis
>>> from spinaxis import montecarlo
>>> result = montecarlo.run(spinaxis.default_scenario(), cases=2000, seed=1)  # the burn
>>> result.cases, result.redrawn, result.plan.motor is not None
(2000, 0, True)
"""

from spinaxis.lazy import lazy_exports

_EXPORTS = {
    "Executor": ".executor",
    "LocalExecutor": ".executor",
    "default_threads": ".executor",
    "write_samples": ".io",
    "write_stats": ".io",
    "CHUNK_CASES": ".plan",
    "PARAMETER_UNITS": ".plan",
    "PARAMETERS": ".plan",
    "MOTOR_PARAMETERS": ".plan",
    "Dispersion": ".plan",
    "Plan": ".plan",
    "make_plan": ".plan",
    "MonteCarloResult": ".result",
    "ChunkResult": ".runner",
    "memory_estimate": ".runner",
    "CONFIRM_CASES": ".screen",
    "ValidityCount": ".screen",
    "run": ".runner",
    "run_chunk": ".runner",
    "run_plan": ".runner",
    "case_inputs": ".sampling",
    "CaseInputs": ".sampling",
    "PREDICTOR": ".motor",
    "SUB_CASES": ".motor",
    "case_burn": ".motor",
    "end_body": ".motor",
    "sample_chunk": ".sampling",
    "STATISTICS": ".stats",
    "MetricStatistics": ".stats",
    "Sensitivity": ".stats",
    "most_sensitive": ".stats",
    "sensitivity": ".stats",
    "statistics": ".stats",
    "MetricCheck": ".verify",
    "TruthCase": ".verify",
    "VerifyReport": ".verify",
    "truth_case": ".verify",
    "verify_cases": ".verify",
    "verify_indices": ".verify",
}

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)

__all__ = [
    "PARAMETERS",
    "PARAMETER_UNITS",
    "MOTOR_PARAMETERS",
    "STATISTICS",
    "CHUNK_CASES",
    "Dispersion",
    "Plan",
    "make_plan",
    "sample_chunk",
    "CaseInputs",
    "case_inputs",
    "PREDICTOR",
    "SUB_CASES",
    "case_burn",
    "end_body",
    "Executor",
    "LocalExecutor",
    "default_threads",
    "ChunkResult",
    "memory_estimate",
    "CONFIRM_CASES",
    "ValidityCount",
    "run_chunk",
    "run_plan",
    "run",
    "MonteCarloResult",
    "MetricStatistics",
    "statistics",
    "Sensitivity",
    "sensitivity",
    "most_sensitive",
    "TruthCase",
    "MetricCheck",
    "VerifyReport",
    "verify_indices",
    "truth_case",
    "verify_cases",
    "write_stats",
    "write_samples",
]
