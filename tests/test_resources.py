"""Runs that cannot fit are refused before they allocate; long grids stream; files are written whole."""

from __future__ import annotations

import ctypes
import os
import stat
import subprocess
import sys
import types
import warnings

import numpy as np
import pytest
from clirun import run_cli

import spinaxis
from spinaxis import resources
from spinaxis.atomic import replacing
from spinaxis.errors import ModelError, ResourceCheckWarning, ScenarioError
from spinaxis.scenario import CONSTANT_MASS_TOML, load_scenario
from spinaxis.simulate import simulate_chunks


def _scenario(tmp_path, steps):
    path = tmp_path / "s.toml"
    path.write_text(CONSTANT_MASS_TOML.replace("steps = 2001", f"steps = {steps}"))
    return path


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


def test_sizes_are_parsed_with_bare_suffixes_binary() -> None:
    assert resources.parse_size("1M") == 2**20 and resources.parse_size("10k") == 10 * 2**10
    assert resources.parse_size("1.5 G") == 3 * 2**29 and resources.parse_size("2T") == 2 * 2**40
    assert resources.parse_size("500MB") == 500 * 10**6 and resources.parse_size("2GiB") == 2 * 2**30
    assert resources.parse_size("123456") == 123456
    for bad in ("lots", "0", "-1M", "1X"):
        with pytest.raises(ValueError, match="not a size"):
            resources.parse_size(bad)


def test_the_limit_is_a_share_of_what_psutil_says_is_available(monkeypatch) -> None:
    import psutil

    monkeypatch.delenv("SPINAXIS_MEMORY_LIMIT", raising=False)
    available = 10 * 2**30
    monkeypatch.setattr(
        psutil, "virtual_memory", lambda: types.SimpleNamespace(available=available, total=2 * available)
    )
    assert resources.memory_limit() == int(resources.MEMORY_SHARE * available)
    with pytest.raises(ScenarioError, match=r"^t: needs about 9.00 GiB of memory, more than the limit of 8.00 GiB"):
        resources.check_memory("t", 9 * 2**30)
    resources.check_memory("t", 7 * 2**30)  # fits


def test_an_unknown_memory_size_is_stated_not_assumed(monkeypatch) -> None:
    import psutil

    def broken():
        raise OSError("/proc/meminfo: permission denied")

    monkeypatch.delenv("SPINAXIS_MEMORY_LIMIT", raising=False)
    monkeypatch.setattr(psutil, "virtual_memory", broken)
    with pytest.warns(ResourceCheckWarning) as caught:
        resources.check_memory("time.steps", 100 * 2**40)  # not refused: there is no limit to compare with
    (message,) = [str(w.message) for w in caught]
    assert message.startswith("time.steps: needs about 100.00 TiB of memory, not checked against a limit")
    assert "available memory is unknown" in message and "permission denied" in message
    assert "SPINAXIS_MEMORY_LIMIT" in message
    with pytest.warns(ResourceCheckWarning, match="no memory limit is applied"):
        assert resources.memory_limit() is None
    # A limit that is set is used without asking psutil.
    monkeypatch.setenv("SPINAXIS_MEMORY_LIMIT", "1M")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ScenarioError, match=r"time\.steps: needs about 2.00 MiB of memory, more than the limit"):
            resources.check_memory("time.steps", 2 * 2**20)


def test_an_unreadable_disk_is_stated_not_assumed(tmp_path, monkeypatch) -> None:
    def broken(folder):
        raise PermissionError(13, "Permission denied", str(folder))

    monkeypatch.setattr(resources.shutil, "disk_usage", broken)
    with pytest.warns(ResourceCheckWarning, match=r"^time\.steps: the output out\.csv would take about 1.00 GiB") as w:
        resources.check_disk("time.steps", 2**30, tmp_path / "out.csv")
    assert str(tmp_path) in str(w[0].message) and "Permission denied" in str(w[0].message)


def test_a_file_beyond_the_free_disk_is_refused(tmp_path) -> None:
    free = resources.shutil.disk_usage(tmp_path).free
    with pytest.raises(ScenarioError, match=r"^time\.steps: the output big\.csv would take about .* free in "):
        resources.check_disk("time.steps", 2 * free + 2**40, tmp_path / "big.csv")
    resources.check_disk("time.steps", 1, tmp_path / "small.csv")


def test_cli_refuses_in_one_line_and_writes_nothing(tmp_path) -> None:
    _scenario(tmp_path, 100_000_000_000)
    result = run_cli("simulate", "s.toml", "--out", "huge.csv", cwd=tmp_path)
    assert result.returncode == 2, result.stderr
    assert result.stderr.count("\n") == 1 and "time.steps" in result.stderr and "Traceback" not in result.stderr
    _scenario(tmp_path, 5000)
    result = run_cli("simulate", "s.toml", "--out", "a.csv", cwd=tmp_path, env={"SPINAXIS_MEMORY_LIMIT": "1M"})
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
    result = run_cli("simulate", "s.toml", "--out", "long.csv", "--quiet", cwd=tmp_path)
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

    if not hasattr(ctypes.CDLL(None), "gnu_get_libc_version"):
        pytest.skip("the C library is not glibc: reuse_freed_memory leaves its allocator alone")
    assert resources.reuse_freed_memory() is True  # on glibc the settings must take
    default, reused = faults("default"), faults("reuse")
    assert default > 4000
    assert reused < default / 4
    assert resources.reuse_freed_memory() is True  # once per process, then the same answer
