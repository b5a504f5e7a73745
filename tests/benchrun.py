"""Run a benchmark script's ``--quick`` smoke run, for the benchmark tests.

Shared by ``tests/test_*_bench.py`` and ``tests/test_benchmarks_smoke.py``:
each checks what the JSON holds, not how fast the machine was.  Each test
module runs its script once, in a module-scoped fixture, and marks its tests
with one ``xdist_group``, so that under ``pytest -n auto --dist loadgroup``
they run on one worker and the script still runs once.
"""

from __future__ import annotations

import json
from pathlib import Path

from clirun import run_script

__all__ = ["BENCHMARKS", "quick_run"]

#: The folder of the benchmark scripts.
BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"

#: Environment of the smoke runs: one OpenBLAS thread.  The suite runs one
#: worker per CPU, and OpenBLAS threads on a busy machine wait on each other:
#: there ``scipy.linalg.expm`` of a 16x16 matrix took 20 ms on two threads
#: and 0.025 ms on one.  The JSON records the setting (``meta``).
SMOKE_ENV = {"OPENBLAS_NUM_THREADS": "1"}


def quick_run(script: str, out: Path, timeout: float = 300.0) -> tuple[str, dict]:
    """Run ``benchmarks/<script> --quick --out <out>`` and read what it wrote.

    Parameters
    ----------
    script : str
        File name, for example ``"bench_burn.py"``.
    out : pathlib.Path
        The JSON file to write.
    timeout : float, default 300
        Longest the run may take, s.

    Returns
    -------
    stdout : str
        The printed report.
    data : dict
        The JSON results.
    """
    result = run_script(BENCHMARKS / script, "--quick", "--out", str(out), timeout=timeout, env=SMOKE_ENV)
    assert result.returncode == 0, result.stderr
    return result.stdout, json.loads(out.read_text(encoding="utf-8"))
