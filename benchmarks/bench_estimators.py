#!/usr/bin/env python
"""Benchmark of the estimators: filter throughput, and the closed-form ukf
against the same ukf with a ``solve_ivp`` process function.

Data: the default scenario (``spinaxis.example_scenario("constant-mass")``, 60 s, 50 Hz
gyro and 10 Hz attitude: 3001 filter steps), synthesised once from the truth
model with seed 1; the prior has the torque unknown (mean 0, sigma 20 N m)
and, for the ukf, ``lam`` unknown (sigma 100 N m s).

1. **kf throughput**, steps/s of :class:`spinaxis.estimators.KalmanEstimator`
   (filterpy ``KalmanFilter``, exact discretisation cached per dt).
   Goal: at least 20 000 steps/s.  Next to it, in the same run, the kf on
   the burning default (``spinaxis.default_scenario()``: 12 kN for 57 s and
   a 3 s tail-off, same sensors, synthesised with seed 1 from the burning
   truth), whose transition is a new exact discretisation of the model
   frozen on every step (no goal; reported).
2. **ukf throughput** of :class:`spinaxis.estimators.UnscentedEstimator`
   with its closed-form process function (the closed form's transition
   tabulated in ``lam``, the default ``mode="table"``), and with
   ``mode="direct"`` (one :func:`spinaxis.analytic.propagate` call on all
   sigma points per step).
3. **The same ukf with a solve_ivp process function**: the same small-angle
   equations (docs/theory/linear.md, eq. (eq-linear-model):
   ``p' = M1/D1 - a1 q``, ``q' = M2/D2 + a2 p``, ``psi' = p + r0 phi``,
   ``phi' = q - r0 psi`` with ``a1, a2`` from each sigma point's ``lam``)
   integrated over each step by one
   :func:`scipy.integrate.solve_ivp` call on all 15 sigma points at once
   (DOP853, rtol 1e-10, atol 1e-12, vectorised right-hand side), measured in
   the same run on the first steps of the same data.  The estimates of the
   two ukfs are compared (they must agree to the integration tolerance).
   Goal: the closed-form ukf at least 30x faster.

Times are the best of k runs of :func:`time.perf_counter`.  The script
prints a table with PASS/FAIL, writes JSON, and takes ``--quick`` (a smoke
run of a few seconds, goals not meaningful) and ``--strict`` (exit 1 when a
goal fails).

Usage::

    python benchmarks/bench_estimators.py
    python benchmarks/bench_estimators.py --quick --out tmp/estimators.json
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import filterpy
import numpy as np
from _harness import best_of, machine_meta, run_main
from scipy.integrate import solve_ivp

import spinaxis
from spinaxis.estimators import KalmanEstimator, Measurements, UnscentedEstimator, synthesize
from spinaxis.model import Loads

#: Integrator settings of the solve_ivp process function.
RTOL = 1e-10
ATOL = 1e-12
METHOD = "DOP853"

#: Prior sigma of lam for the ukf runs, N m s.
LAM_SIGMA = 100.0

#: Filter steps timed (full run / --quick).
KF_STEPS, QUICK_KF_STEPS = 3001, 400
UKF_STEPS, QUICK_UKF_STEPS = 3001, 200
DIRECT_STEPS, QUICK_DIRECT_STEPS = 300, 20
IVP_STEPS, QUICK_IVP_STEPS = 300, 20
#: Seconds synthesised in --quick mode (the full run synthesises the whole
#: scenario): 501 samples at 50 Hz, more than the largest quick step count.
QUICK_SYNTH_DURATION = 10.0

#: Goals.
KF_GOAL = 20_000.0
UKF_SPEEDUP_GOAL = 30.0

DEFAULT_OUT = Path(__file__).resolve().parent / "results" / "estimators.json"


def head(meas, n):
    """The first ``n`` rows of a measurement record."""
    return Measurements(meas.t[:n], {c: meas.column(c)[:n] for c in meas.columns})


def solve_ivp_process(problem):
    """A ukf process function that integrates the small-angle equations.

    Parameters
    ----------
    problem : spinaxis.estimators.EstimationProblem
        Built for the ukf with ``lam`` estimated; one load segment.

    Returns
    -------
    callable
        ``fx(sigmas, dt, t0, t1)`` on the (K, n) sigma points.
    """
    d1, d2, d3, _lam, _mass = problem.body5
    r0 = problem.r0
    i_m1, i_m2, i_lam = (problem.index(n) for n in ("M1", "M2", "lam"))

    def fx(sigmas, dt, t0, t1):
        k = sigmas.shape[0]
        lam = sigmas[:, i_lam]
        a1 = ((d3 - d2) * r0 + lam) / d1
        a2 = ((d3 - d1) * r0 + lam) / d2
        u1 = sigmas[:, i_m1] / d1
        u2 = sigmas[:, i_m2] / d2

        def rhs(_t, y):
            y = y.reshape(4, k, -1)
            p, q, psi, phi = y
            return np.concatenate(
                [
                    u1[:, None] - a1[:, None] * q,
                    u2[:, None] + a2[:, None] * p,
                    p + r0 * phi,
                    q - r0 * psi,
                ]
            ).reshape(4 * k, -1)

        y0 = sigmas[:, :4].T.reshape(-1)
        sol = solve_ivp(rhs, (t0, t1), y0, method=METHOD, rtol=RTOL, atol=ATOL, vectorized=True)
        out = sigmas.copy()
        out[:, :4] = sol.y[:, -1].reshape(4, k).T
        return out

    return fx


def per_point(fx):
    """The same process function called once per sigma point, as filterpy's
    own ``UnscentedKalmanFilter.compute_process_sigmas`` calls ``fx``."""

    def looped(sigmas, dt, t0, t1):
        return np.vstack([fx(s[None, :], dt, t0, t1) for s in sigmas])

    return looped


@dataclasses.dataclass(frozen=True)
class Sizes:
    """Filter steps of each timed run."""

    kf: int
    ukf: int
    direct: int
    ivp: int
    repeats: int
    #: Seconds of data synthesised (None: the whole scenario).
    duration: float | None = None

    @classmethod
    def of(cls, quick):
        """The full or the ``--quick`` sizes."""
        if quick:
            return cls(QUICK_KF_STEPS, QUICK_UKF_STEPS, QUICK_DIRECT_STEPS, QUICK_IVP_STEPS, 1, QUICK_SYNTH_DURATION)
        return cls(KF_STEPS, UKF_STEPS, DIRECT_STEPS, IVP_STEPS, 3)

    def data(self, scenario):
        """The measurements of ``scenario`` synthesised with seed 1, as many rows as the most steps timed or more."""
        meas = synthesize(scenario, seed=1, duration=self.duration).measurements
        steps = max(self.kf, self.ukf, self.direct, self.ivp)
        if meas.t.size < steps:
            raise ValueError(f"duration: {meas.t.size} samples synthesised, fewer than the {steps} steps timed")
        return meas


@dataclasses.dataclass(frozen=True)
class Timed:
    """One timed filter run: steps, best wall time (s) and its estimate."""

    steps: int
    wall_s: float
    estimate: object

    @property
    def steps_per_s(self):
        """Filter steps per second."""
        return self.steps / self.wall_s

    def row(self, **extra):
        """The JSON row ``{"steps", "wall_s", "steps_per_s", ...extra}``."""
        return {"steps": self.steps, "wall_s": self.wall_s, "steps_per_s": self.steps_per_s, **extra}


def timed(func, steps, repeats):
    """:func:`best_of` as a :class:`Timed`."""
    wall, estimate = best_of(func, repeats)
    return Timed(steps, wall, estimate)


def burning_kf_run(sizes):
    """The kf on the burning default: a frozen exact discretisation per step."""
    scenario = spinaxis.default_scenario()
    meas = head(sizes.data(scenario), sizes.kf)
    KalmanEstimator(scenario).run(head(meas, 20))
    return {"kf_burn": timed(lambda: KalmanEstimator(scenario).run(meas), sizes.kf, sizes.repeats)}


def closed_form_runs(prior, meas, sizes):
    """The kf, the closed-form ukf (lam table) and the ukf calling the closed form directly."""
    # Warm up imports and caches outside the timings.
    KalmanEstimator(prior).run(head(meas, 20))
    UnscentedEstimator(prior, lam_sigma=LAM_SIGMA).run(head(meas, 20))
    kf_meas, ukf_meas, direct_meas = head(meas, sizes.kf), head(meas, sizes.ukf), head(meas, sizes.direct)
    return {
        "kf": timed(lambda: KalmanEstimator(prior).run(kf_meas), sizes.kf, sizes.repeats),
        "ukf": timed(lambda: UnscentedEstimator(prior, lam_sigma=LAM_SIGMA).run(ukf_meas), sizes.ukf, sizes.repeats),
        "ukf_direct": timed(
            lambda: UnscentedEstimator(prior, lam_sigma=LAM_SIGMA, mode="direct").run(direct_meas), sizes.direct, 1
        ),
    }


def integrator_runs(prior, meas, sizes):
    """The ukf with a solve_ivp process function (batched and per point), and the
    closed-form ukf on the same steps for the comparison."""
    ivp_meas = head(meas, sizes.ivp)

    def integrator_ukf(process):
        ukf = UnscentedEstimator(prior, lam_sigma=LAM_SIGMA)
        ukf.filter.fx = process(ukf.problem)
        return ukf.run(ivp_meas)

    return {
        "ukf_solve_ivp_batched": timed(lambda: integrator_ukf(solve_ivp_process), sizes.ivp, 1),
        "ukf_solve_ivp": timed(lambda: integrator_ukf(lambda pb: per_point(solve_ivp_process(pb))), sizes.ivp, 1),
        "ukf_same_steps": timed(lambda: UnscentedEstimator(prior, lam_sigma=LAM_SIGMA).run(ivp_meas), sizes.ivp, 1),
    }


def sigmas_apart(a, b, n):
    """Largest difference of two estimates' means over the first ``n`` rows, in sigmas of ``b``."""
    return float(np.max(np.abs(a.x[:n] - b.x[:n]) / b.sd[:n]))


def agreement(runs, sizes):
    """How far apart the estimates of the different ukfs (and the kf's torque) are."""
    same, per_point_est = runs["ukf_same_steps"].estimate, runs["ukf_solve_ivp"].estimate
    kf_est, ukf_est = runs["kf"].estimate, runs["ukf"].estimate
    return {
        "steps": sizes.ivp,
        "closed_form_vs_solve_ivp_max_sigmas": sigmas_apart(same, per_point_est, sizes.ivp),
        "closed_form_vs_batched_solve_ivp_max_sigmas": sigmas_apart(
            same, runs["ukf_solve_ivp_batched"].estimate, sizes.ivp
        ),
        "table_vs_direct_max_sigmas": sigmas_apart(ukf_est, runs["ukf_direct"].estimate, sizes.direct),
        "ukf_vs_kf_torque_N_m": float(abs(ukf_est.value("M1")[-1] - kf_est.value("M1")[-1])),
    }


def final_estimates(runs):
    """The last torque and lam estimates of the timed kf and ukf, with their 1-sigma."""
    kf_est, ukf_est = runs["kf"].estimate, runs["ukf"].estimate
    return {
        "kf_M1_N_m": float(kf_est.value("M1")[-1]),
        "kf_sd_M1_N_m": float(kf_est.sigma("M1")[-1]),
        "ukf_M1_N_m": float(ukf_est.value("M1")[-1]),
        "ukf_sd_M1_N_m": float(ukf_est.sigma("M1")[-1]),
        "ukf_lam_N_m_s": float(ukf_est.value("lam")[-1]),
        "ukf_sd_lam_N_m_s": float(ukf_est.sigma("lam")[-1]),
    }


def goals(runs):
    """The two goals, measured."""
    kf_rate = runs["kf"].steps_per_s
    speedup = runs["ukf"].steps_per_s / runs["ukf_solve_ivp"].steps_per_s
    return {
        "kf_steps_per_s": {"target_min": KF_GOAL, "measured": kf_rate, "pass": bool(kf_rate >= KF_GOAL)},
        "ukf_speedup_vs_solve_ivp": {
            "target_min": UKF_SPEEDUP_GOAL,
            "measured": speedup,
            "pass": bool(speedup >= UKF_SPEEDUP_GOAL),
            "baseline": "ukf_solve_ivp",
        },
    }


def meta(quick):
    """Versions, machine and data of the run."""
    return machine_meta(
        quick,
        filterpy=filterpy.__version__,
        scenario="example constant-mass, prior torque 0 +- 20 N m, lam 0 +- 100 N m s (ukf); "
        "kf_burn: the burning default, prior torque 0 +- 20 N m",
    )


def run(quick=False):
    """Measure everything and return a JSON-ready dict.

    Parameters
    ----------
    quick : bool, default False
        Fewer steps, single repeats and :data:`QUICK_SYNTH_DURATION` of
        data (smoke run).

    Returns
    -------
    dict
        Keys ``meta``, ``settings``, ``kf``, ``kf_burn``, ``ukf``,
        ``ukf_direct``, ``ukf_solve_ivp``, ``ukf_solve_ivp_batched``,
        ``agreement``, ``final`` and ``goals``.
    """
    scenario = spinaxis.example_scenario("constant-mass")
    prior = dataclasses.replace(scenario, loads=Loads((0.0, 0.0, 0.0), scenario.loads.force))
    sizes = Sizes.of(quick)
    meas = sizes.data(scenario)
    runs = {**closed_form_runs(prior, meas, sizes), **burning_kf_run(sizes), **integrator_runs(prior, meas, sizes)}
    settings = {
        "rtol": RTOL,
        "atol": ATOL,
        "method": METHOD,
        "repeats": sizes.repeats,
        "sigma_points": "MerweScaledSigmaPoints(n=7, alpha=1, beta=2, kappa=0)",
        "timer": "time.perf_counter, best of repeats",
    }
    return {
        "meta": meta(quick),
        "settings": settings,
        "kf": runs["kf"].row(),
        "kf_burn": runs["kf_burn"].row(
            ratio_to_constant_mass=runs["kf_burn"].steps_per_s / runs["kf"].steps_per_s,
            cached_steps=runs["kf_burn"].estimate.info.cached_steps,
        ),
        "ukf": runs["ukf"].row(mode="table"),
        "ukf_direct": runs["ukf_direct"].row(mode="direct"),
        "ukf_solve_ivp": runs["ukf_solve_ivp"].row(calls="one solve_ivp per sigma point (filterpy's fx convention)"),
        "ukf_solve_ivp_batched": runs["ukf_solve_ivp_batched"].row(calls="one solve_ivp on all sigma points per step"),
        "agreement": agreement(runs, sizes),
        "final": final_estimates(runs),
        "goals": goals(runs),
    }


def format_report(results):
    """The printed table of a :func:`run` result (str)."""
    meta = results["meta"]
    lines = [
        f"spinaxis {meta['spinaxis_version']}, python {meta['python']}, numpy {meta['numpy']}, "
        f"scipy {meta['scipy']}, filterpy {meta['filterpy']}, {meta['machine']}"
        + ("  [QUICK smoke run: sizes reduced, goals not meaningful]" if meta["quick"] else ""),
        f"data: {meta['scenario']}; best of {results['settings']['repeats']}",
        "",
        f"{'filter':<34} {'steps':>6} {'wall [s]':>9} {'steps/s':>10}",
    ]
    rows = [
        ("kf (exact discretisation)", results["kf"]),
        ("kf, burning default (per step)", results["kf_burn"]),
        ("ukf, closed form (lam table)", results["ukf"]),
        ("ukf, closed form (direct call)", results["ukf_direct"]),
        (f"ukf, solve_ivp {results['settings']['method']} fx per point", results["ukf_solve_ivp"]),
        (f"ukf, solve_ivp {results['settings']['method']} fx batched", results["ukf_solve_ivp_batched"]),
    ]
    for label, row in rows:
        lines.append(f"{label:<34} {row['steps']:>6d} {row['wall_s']:>9.3f} {row['steps_per_s']:>10.0f}")
    a = results["agreement"]
    lines += [
        "",
        f"closed-form vs solve_ivp ukf estimates over {a['steps']} steps: "
        f"max {a['closed_form_vs_solve_ivp_max_sigmas']:.1e} sigma apart "
        f"(batched: {a['closed_form_vs_batched_solve_ivp_max_sigmas']:.1e})",
        f"kf on the burn: {results['kf_burn']['ratio_to_constant_mass']:.2f} of the constant-mass kf's steps/s",
        f"lam table vs direct closed form: max {a['table_vs_direct_max_sigmas']:.1e} sigma apart",
        f"direct closed form vs lam table: {results['ukf']['steps_per_s'] / results['ukf_direct']['steps_per_s']:.0f}x "
        "slower per step",
        "",
    ]
    g = results["goals"]["kf_steps_per_s"]
    lines.append(f"goal: kf >= {g['target_min']:.0f} steps/s: {g['measured']:.0f}  {'PASS' if g['pass'] else 'FAIL'}")
    g = results["goals"]["ukf_speedup_vs_solve_ivp"]
    lines.append(
        f"goal: closed-form ukf >= {g['target_min']:g}x faster than the solve_ivp ukf (per point): "
        f"{g['measured']:.1f}x  {'PASS' if g['pass'] else 'FAIL'}"
    )
    batched = results["ukf"]["steps_per_s"] / results["ukf_solve_ivp_batched"]["steps_per_s"]
    lines.append(f"      (against one batched solve_ivp call per step: {batched:.1f}x)")
    return "\n".join(lines)


def main(argv=None):
    """Command-line entry point; returns the exit status."""
    return run_main(
        argv,
        description=__doc__.split("\n\n")[0],
        quick_help="few steps, one repeat (smoke run)",
        default_out=DEFAULT_OUT,
        run=run,
        report=format_report,
    )


if __name__ == "__main__":
    sys.exit(main())
