"""Smoke test of the benchmark script: it runs and writes the expected JSON.

Timing values are machine-dependent and deliberately not checked here; the
benchmark is a script (``make bench``), not a timed test.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

BENCH = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_core.py"


def test_bench_core_quick_writes_expected_json(tmp_path) -> None:
    out = tmp_path / "core.json"
    result = subprocess.run(
        [sys.executable, str(BENCH), "--quick", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert result.returncode == 0, result.stderr
    assert "PASS" in result.stdout or "FAIL" in result.stdout
    data = json.loads(out.read_text(encoding="utf-8"))
    assert set(data) == {"meta", "settings", "truth_comparison", "floor_comparison", "goals"}
    assert data["meta"]["quick"] is True
    assert data["settings"]["rtol"] == 1e-10 and data["settings"]["atol"] == 1e-12
    assert data["settings"]["method"] == "DOP853"
    for row in data["truth_comparison"]:
        assert {"points", "closed_form_s", "truth_s", "speedup", "max_abs_difference"} <= set(row)
        # The two models computed the same outputs.
        assert row["max_abs_difference"]["p"] < 1e-8
    assert {"points", "closed_form_s", "phasor_floor_s", "ratio"} <= set(data["floor_comparison"])
    assert set(data["goals"]) == {"speedup_vs_truth", "ratio_to_phasor_floor"}
    for goal in data["goals"].values():
        assert {"points", "measured", "pass"} <= set(goal)
        assert isinstance(goal["pass"], bool)
