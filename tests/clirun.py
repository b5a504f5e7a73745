"""Run ``python -m spinaxis`` as a user would, for the command-line tests."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

__all__ = ["run_cli"]


def run_cli(
    *args: str, cwd: Path | str | None = None, env: dict[str, str] | None = None, timeout: float = 300.0
) -> subprocess.CompletedProcess:
    """Run ``python -m spinaxis ARGS`` in this interpreter and capture its output.

    Parameters
    ----------
    *args : str
        The command line after ``spinaxis``.
    cwd : path-like, optional
        Working directory (default: the current one).
    env : dict, optional
        Variables added to this process's environment.
    timeout : float, default 300
        Longest the run may take, s.

    Returns
    -------
    subprocess.CompletedProcess
        With ``stdout`` and ``stderr`` as text; the exit code is not checked.
    """
    return subprocess.run(
        [sys.executable, "-m", "spinaxis", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=timeout,
        env={**os.environ, **(env or {})},
        check=False,
    )
