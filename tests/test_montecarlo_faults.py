"""Faults under a Monte Carlo run: a worker process killed mid-run (real
LocalClusters, a real SIGKILL), a scheduler lost or unreachable, a study too
large for memory, and writes interrupted half-way.  Every random draw is
seeded."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
import warnings
from pathlib import Path

import matplotlib.figure
import numpy as np
import pytest

import spinaxis
from spinaxis import cli, plots
from spinaxis import montecarlo as mc
from spinaxis.errors import ScenarioError, ValidityWarning
from spinaxis.montecarlo import io, runner
from spinaxis.montecarlo import plots as mc_plots
from spinaxis.montecarlo.dask import ClusterError, DaskExecutor

#: The burning default in small chunks, so the run lasts long enough on one
#: worker to be killed in the middle: 16 chunks.
CASES, CHUNK = 16384, 1024
OPTIONS = {"cases": CASES, "seed": 7, "chunk_cases": CHUNK, "keep_inputs": True}


def _quiet_run(scenario, **options):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ValidityWarning)
        return mc.run(scenario, **options)


@pytest.fixture(scope="module")
def in_process():
    return _quiet_run(spinaxis.default_scenario(), executor=1, **OPTIONS)


def _killer(client, after_chunks: int):
    """A progress callback that SIGKILLs the first worker process once
    ``after_chunks`` chunks are in, and the record of what it killed."""
    pids = client.run(os.getpid)
    victim = pids[sorted(pids)[0]]
    killed: list[tuple[int, int, int]] = []

    def progress(stage: str, done: int, total: int) -> None:
        if stage == "cases" and done >= after_chunks * CHUNK and not killed:
            os.kill(victim, signal.SIGKILL)
            killed.append((victim, done, total))

    return progress, killed


@pytest.mark.parametrize("workers", [1, 2])
def test_a_killed_worker_leaves_the_in_process_statistics(workers, in_process) -> None:
    # One worker: every copy of the plan dies with it, and the nanny's new
    # worker must get it again; two workers: the other carries on.
    with DaskExecutor.local(workers) as executor:
        progress, killed = _killer(executor.client, after_chunks=2)
        remote = _quiet_run(spinaxis.default_scenario(), executor=executor, progress=progress, **OPTIONS)
        after = executor.client.run(os.getpid)
    assert len(killed) == 1
    victim, done, total = killed[0]
    assert done < total  # killed in the middle of the run
    assert victim not in after.values()  # a real kill: the process is gone
    assert remote.stats == in_process.stats  # exactly
    for name in remote.metrics:
        np.testing.assert_array_equal(remote.metrics[name], in_process.metrics[name])
    for name in remote.deltas:
        np.testing.assert_array_equal(remote.deltas[name], in_process.deltas[name])
    assert remote.validity == in_process.validity
    assert remote.to_dict() == in_process.to_dict()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _outputs(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.suffix != ".toml")


def test_a_scheduler_lost_mid_run_is_one_line_exit_1_and_no_file(tmp_path, capfd, monkeypatch) -> None:
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
    scheduler = subprocess.Popen(
        [sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", str(port)]
        + ["--no-dashboard"],
        **quiet,
    )
    worker = subprocess.Popen(
        [sys.executable, "-m", "distributed.cli.dask_worker", address, "--nthreads", "1", "--no-dashboard"], **quiet
    )
    report = runner.report
    lost = []

    def kill_scheduler(progress, stage, done, total):
        report(progress, stage, done, total)
        if stage == "cases" and done > 0 and not lost:
            scheduler.send_signal(signal.SIGKILL)
            lost.append(done)

    monkeypatch.setattr(runner, "report", kill_scheduler)
    out = tmp_path / "out"
    out.mkdir()
    try:
        status = cli.main(
            ["montecarlo", "--cases", "200000", "--seed", "2", "--scheduler", address, "--quiet"]
            + ["--out", str(out / "stats.json"), "--samples", str(out / "s.npz"), "--plot", str(out / "mc.png")]
        )
    finally:
        for process in (worker, scheduler):
            process.kill()
            process.wait(timeout=30)
    assert lost and lost[0] < 200000  # the scheduler died in the middle of the run
    assert status == 1
    err = capfd.readouterr().err.splitlines()
    assert len(err) == 1, err
    assert err[0].startswith(f"spinaxis: error: scheduler: lost the connection to {address} during the run")
    assert _outputs(out) == []  # no stats.json, no samples, no figure, no temporary file


def test_an_unreachable_scheduler_leaves_no_file(tmp_path, capfd, monkeypatch) -> None:
    from spinaxis.montecarlo import dask as montecarlo_dask

    monkeypatch.setattr(montecarlo_dask, "CONNECT_TIMEOUT_S", 1.0)
    address = f"tcp://127.0.0.1:{_free_port()}"  # nothing listens there
    status = cli.main(
        ["montecarlo", "--cases", "100", "--scheduler", address, "--out", str(tmp_path / "stats.json")]
        + ["--plot", str(tmp_path / "mc.png")]
    )
    assert status == 1
    err = capfd.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith(f"spinaxis: error: scheduler: cannot connect to {address}")
    assert _outputs(tmp_path) == []
    with pytest.raises(ClusterError) as info:
        DaskExecutor.connect(address)
    assert info.value.exit_code == 1


# -- memory ------------------------------------------------------------------------


def test_a_study_that_cannot_fit_in_memory_is_refused_before_it_starts(tmp_path, capsys, monkeypatch) -> None:
    def never(*args, **kwargs):
        raise AssertionError("a chunk ran: the study was not refused before it started")

    monkeypatch.setattr(runner, "run_chunk", never)
    monkeypatch.setenv("SPINAXIS_MEMORY_LIMIT", "160M")
    out = tmp_path / "stats.json"
    started = time.perf_counter()
    assert cli.main(["montecarlo", "--cases", "100000000", "--out", str(out), "--threads", "1"]) == 2
    assert time.perf_counter() - started < 10.0
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1
    assert err[0].startswith("spinaxis: error: montecarlo.cases: needs about 4.53 GiB of memory")
    assert "more than the limit of 160.00 MiB" in err[0] and "lower --cases" in err[0]
    assert not out.exists()
    # The same study in the library, by its field.
    with pytest.raises(ScenarioError) as info:
        mc.run(spinaxis.default_scenario(), cases=10**8, executor=1)
    assert info.value.field == "montecarlo.cases"


def test_the_estimate_counts_the_kept_inputs(tmp_path, capsys, monkeypatch) -> None:
    # 1e6 cases fit in 160 MiB on one thread; keeping their inputs for
    # --samples does not (8 bytes per case and dispersed parameter).
    plan = mc.make_plan(spinaxis.default_scenario(), cases=10**6)
    lean = mc.memory_estimate(plan, threads=1)
    kept = mc.memory_estimate(plan, keep_inputs=True, threads=1)
    assert lean == 10**6 * runner.CASE_BYTES + CHUNK_MEMORY  # bytes
    assert kept - lean == 10**6 * 8 * (len(plan.dispersed) + 2)
    assert lean < 160 * 2**20 < kept
    monkeypatch.setattr(runner, "run_chunk", None)  # never reached
    monkeypatch.setenv("SPINAXIS_MEMORY_LIMIT", "160M")
    samples = tmp_path / "s.npz"
    args = ["montecarlo", "--cases", "1000000", "--out", str(tmp_path / "stats.json"), "--threads", "1"]
    assert cli.main([*args, "--samples", str(samples)]) == 2
    err = capsys.readouterr().err
    assert "montecarlo.cases: needs about 216.59 MiB" in err and "--samples" in err
    assert not samples.exists()


#: One thread's chunk of the default plan (32768 cases) while it is evaluated, bytes.
CHUNK_MEMORY = mc.CHUNK_CASES * runner.CHUNK_BYTES_PER_CASE


# -- interrupted writes ---------------------------------------------------------------


def _interrupted(write_some):
    """A writer that writes part of its output, then is interrupted (Ctrl-C)."""

    def writer(*args, **kwargs):
        write_some(*args, **kwargs)
        raise KeyboardInterrupt

    return writer


def _partial_savez(file, *args, **kwargs):
    if hasattr(file, "write"):
        file.write(b"PK\x03\x04 half an archive")
    else:
        Path(file if str(file).endswith(".npz") else f"{file}.npz").write_bytes(b"PK\x03\x04 half an archive")


def _partial_savefig(self, fname, *args, **kwargs):
    if hasattr(fname, "write"):
        fname.write(b"\x89PNG\r\n\x1a\n half an image")
    else:
        Path(fname).write_bytes(b"\x89PNG\r\n\x1a\n half an image")


@pytest.fixture(scope="module")
def small():
    return _quiet_run(spinaxis.default_scenario(), cases=500, seed=1, keep_inputs=True, executor=1)


def _write_samples(result, path):
    return io.write_samples(result, path)


def _write_figure(result, path):
    return mc_plots.dispersion_figure(result, path)


def _write_core_figure(result, path):
    traj = spinaxis.simulate(spinaxis.example_scenario("constant-mass"), model="analytic", t=np.linspace(0, 60, 301))
    return plots.coning_figure([traj], ["analytic"], path)


@pytest.mark.parametrize(
    ("name", "target", "patch", "write"),
    [
        ("samples", np, ("savez", _interrupted(_partial_savez)), _write_samples),
        ("mc.png", matplotlib.figure.Figure, ("savefig", _interrupted(_partial_savefig)), _write_figure),
        ("coning.png", matplotlib.figure.Figure, ("savefig", _interrupted(_partial_savefig)), _write_core_figure),
        ("stats.json", os, ("fsync", _interrupted(lambda fd: None)), lambda r, p: mc.write_stats(r, p)),
    ],
)
def test_an_interrupted_write_leaves_the_previous_file(
    small, tmp_path, monkeypatch, name, target, patch, write
) -> None:
    final = tmp_path / (name + ".npz" if name == "samples" else name)
    final.write_bytes(b"the previous, complete file")
    monkeypatch.setattr(target, *patch)
    with pytest.raises(KeyboardInterrupt):
        write(small, tmp_path / name)
    assert final.read_bytes() == b"the previous, complete file"  # never a truncated file
    assert sorted(p.name for p in tmp_path.iterdir()) == [final.name]  # no temporary file left
    final.unlink()
    with pytest.raises(KeyboardInterrupt):
        write(small, tmp_path / name)
    assert list(tmp_path.iterdir()) == []  # none at all rather than a truncated one


def test_the_files_of_a_run_are_whole(small, tmp_path) -> None:
    samples = io.write_samples(small, tmp_path / "s")
    assert samples.name == "s.npz"
    np.testing.assert_array_equal(np.load(samples)["vpe"], small.metrics["vpe"])
    figure = mc_plots.dispersion_figure(small, tmp_path / "mc")  # no extension: PNG under that very name
    assert figure == tmp_path / "mc" and figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mc", "s.npz"]
