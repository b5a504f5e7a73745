"""Runs that cannot fit are refused before they allocate; long grids stream; files are written whole."""

from __future__ import annotations

import os
import stat
import subprocess
import sys
import warnings

import numpy as np
import pytest

import spinaxis
from spinaxis import resources
from spinaxis.atomic import replacing
from spinaxis.errors import ModelError, ScenarioError
from spinaxis.scenario import CONSTANT_MASS_TOML, load_scenario
from spinaxis.simulate import simulate_chunks


def _scenario(tmp_path, steps):
    path = tmp_path / "s.toml"
    path.write_text(CONSTANT_MASS_TOML.replace("steps = 2001", f"steps = {steps}"))
    return path


def _cli(*args, cwd, env=None):
    return subprocess.run(
        [sys.executable, "-m", "spinaxis", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=300,
        env={**os.environ, **(env or {})},
    )


def test_a_grid_beyond_memory_is_refused_naming_time_steps(tmp_path) -> None:
    scenario = load_scenario(_scenario(tmp_path, 100_000_000_000))
    with pytest.raises(ScenarioError, match=r"time\.steps: needs about 9[0-9.]* TiB of memory, more than the limit"):
        spinaxis.simulate(scenario)


def test_the_limit_can_be_set_and_is_checked(tmp_path, monkeypatch) -> None:
    scenario = load_scenario(_scenario(tmp_path, 5000))
    monkeypatch.setenv("SPINAXIS_MEMORY_LIMIT", "1M")
    assert resources.memory_limit() == 2**20
    with pytest.raises(ScenarioError, match=r"time\.steps: needs about 4.88 MiB"):
        spinaxis.simulate(scenario)
    monkeypatch.setenv("SPINAXIS_MEMORY_LIMIT", "lots")
    with pytest.raises(ScenarioError, match="SPINAXIS_MEMORY_LIMIT"):
        resources.memory_limit()


def test_cli_refuses_in_one_line_and_writes_nothing(tmp_path) -> None:
    _scenario(tmp_path, 100_000_000_000)
    result = _cli("simulate", "s.toml", "--out", "huge.csv", cwd=tmp_path)
    assert result.returncode == 2, result.stderr
    assert result.stderr.count("\n") == 1 and "time.steps" in result.stderr and "Traceback" not in result.stderr
    _scenario(tmp_path, 5000)
    result = _cli("simulate", "s.toml", "--out", "a.csv", cwd=tmp_path, env={"SPINAXIS_MEMORY_LIMIT": "1M"})
    assert result.returncode == 2 and "time.steps" in result.stderr and "MiB" in result.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]


@pytest.mark.parametrize(("model", "tolerance"), [("analytic", 1e-9), ("numeric", 1e-6), ("linear", 1e-9)])
def test_pieces_join_to_the_whole_run(tmp_path, model, tolerance) -> None:
    scenario = spinaxis.default_scenario() if model != "linear" else spinaxis.example_scenario("constant-mass")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        whole = spinaxis.simulate(scenario, model=model)
        pieces = list(simulate_chunks(scenario, model, chunk=700))
    assert [len(p) for p in pieces] == [700, 700, 601]
    joined_t = np.concatenate([p.t for p in pieces])
    joined = np.concatenate([p.states for p in pieces])
    np.testing.assert_allclose(joined_t, whole.t, rtol=0, atol=1e-12)
    motion = np.ptp(whole.states, axis=0)
    assert np.all(np.abs(joined - whole.states) <= tolerance * np.fmax(motion, 1e-300))


def test_simulate_chunks_checks_its_arguments() -> None:
    with pytest.raises(ModelError, match="chunk"):
        next(simulate_chunks(spinaxis.default_scenario(), chunk=1))


def test_a_long_grid_streams_to_csv(tmp_path) -> None:
    _scenario(tmp_path, 120_001)
    result = _cli("simulate", "s.toml", "--out", "long.csv", "--quiet", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    data = np.loadtxt(tmp_path / "long.csv", delimiter=",", skiprows=1)
    assert data.shape == (120_001, 13)
    assert np.all(np.diff(data[:, 0]) > 0) and data[-1, 0] == 60.0
    scenario = load_scenario(tmp_path / "s.toml")
    check = spinaxis.simulate(scenario, t=data[[0, 50_000, 100_000, -1], 0])
    motion = np.ptp(data[:, 1:], axis=0)
    assert np.all(np.abs(check.states - data[[0, 50_000, 100_000, -1], 1:]) <= 1e-9 * np.fmax(motion, 1e-300))
    assert "validity:" in result.stdout and "terminal: coning" in result.stdout


def test_an_interrupted_write_leaves_the_old_file(tmp_path) -> None:
    target = tmp_path / "out.csv"
    target.write_text("old\n")
    with pytest.raises(RuntimeError), replacing(target) as handle:
        handle.write("half a fi")
        raise RuntimeError("interrupted")
    assert target.read_text() == "old\n"
    assert [p.name for p in tmp_path.iterdir()] == ["out.csv"]
    with replacing(target, encoding="utf-8") as handle:
        handle.write("new\n")
    assert target.read_text() == "new\n"
    mask = os.umask(0)
    os.umask(mask)
    assert stat.S_IMODE(target.stat().st_mode) == 0o666 & ~mask


_FAULTS = """
import resource, sys
import spinaxis
from spinaxis import montecarlo, resources
from spinaxis.montecarlo import runner

if sys.argv[1] == "default":
    runner.reuse_freed_memory = lambda: False  # glibc's own settings
plan = montecarlo.make_plan(spinaxis.example_scenario("constant-mass"), cases=2 * 32768, seed=1)
runner.run_chunk(plan, 0)
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
runner.run_chunk(plan, 1)
print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's allocator settings")
def test_a_chunk_reuses_the_memory_its_kernels_freed() -> None:
    # A second chunk of 32768 constant-mass cases, each in a fresh process: with glibc's
    # defaults it faults its temporaries in again (about 12 000 pages measured); after
    # reuse_freed_memory (what run_chunk calls) it takes them from the memory the first freed.
    def faults(mode):
        run = subprocess.run([sys.executable, "-c", _FAULTS, mode], capture_output=True, text=True, timeout=300)
        assert run.returncode == 0, run.stderr
        return int(run.stdout)

    if not resources.reuse_freed_memory():
        pytest.skip("not glibc")
    default, reused = faults("default"), faults("reuse")
    assert default > 4000
    assert reused < default / 4
    assert resources.reuse_freed_memory() is True  # once per process, then the same answer
