"""Run ``python -m spinaxis`` (or a script) as a user would, for the command-line tests.

Every run is a process of its own, with its own working folder, environment,
standard streams and exit code, exactly as the shell starts it.  What is
shared is the interpreter's start-up: each test process keeps one
*launcher*, an interpreter started once that has imported the third-party
libraries and spinaxis (:data:`PRELOAD`), and that forks a fresh child for
each run.  A fresh interpreter spends about 3 s of CPU on those imports
(python-control alone brings in SciPy's signal package and matplotlib),
more than most of the commands the tests run; a fork costs milliseconds.

The child runs the command the way the interpreter does: ``runpy`` with
``alter_sys`` (so ``sys.argv[0]`` is the module's file, as with ``-m``), a
``SystemExit`` becomes the exit code, any other exception prints its
traceback and exits 1, and the threads and ``atexit`` handlers are finished
before the process ends.  ``tests/test_cli.py`` still starts the installed
console script in a fresh interpreter, so the entry point itself is tested
without the launcher.
"""

from __future__ import annotations

import atexit
import json
import os
import selectors
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

__all__ = ["PRELOAD", "run_cli", "run_script"]

#: Modules the launcher imports once, before it forks the runs.
PRELOAD = (
    "numpy",
    "scipy.integrate",
    "scipy.linalg",
    "scipy.stats",
    "casadi",
    "control",
    "filterpy.kalman",
    "matplotlib.pyplot",
    "pydantic",
    "dask",
    "tqdm",
    "spinaxis",
    "spinaxis.cli",
    "spinaxis.simulate",
    "spinaxis.controllers.feedback.loop",
    "spinaxis.controllers.design.optimise",
    "spinaxis.estimators",
    "spinaxis.montecarlo",
)

#: The launcher: import PRELOAD, then for each request (one JSON line on its
#: stdin) fork a child that runs it, answer the child's pid, wait for it and
#: answer its exit status.  Its own answers go out on a copy of fd 1, so the
#: child can take fds 0, 1 and 2 for itself.
_LAUNCHER = r"""
import atexit, importlib, json, os, runpy, sys, threading, traceback
requests = os.fdopen(os.dup(0), "r", encoding="utf-8")
answers = os.fdopen(os.dup(1), "w", encoding="utf-8")
for name in sys.argv[1].split(","):
    importlib.import_module(name)

def exit_code(exc):
    code = exc.code
    if code is None:
        return 0
    if isinstance(code, int):
        return code
    print(code, file=sys.stderr)
    return 1

def run(request):
    os.chdir(request["cwd"])
    os.environ.clear()
    os.environ.update(request["env"])
    for fd, path, flags in ((0, os.devnull, os.O_RDONLY), (1, request["stdout"], os.O_WRONLY | os.O_TRUNC),
                            (2, request["stderr"], os.O_WRONLY | os.O_TRUNC)):
        os.dup2(os.open(path, flags), fd)
    try:
        if request["module"]:
            sys.argv = [request["module"], *request["args"]]
            sys.path[0] = os.getcwd()
            runpy.run_module(request["module"], run_name="__main__", alter_sys=True)
        else:
            sys.argv = [request["script"], *request["args"]]
            sys.path[0] = os.path.dirname(os.path.abspath(request["script"]))
            runpy.run_path(request["script"], run_name="__main__")
        code = 0
    except SystemExit as exc:
        code = exit_code(exc)
    except BaseException:
        traceback.print_exc()
        code = 1
    try:
        threading._shutdown()
        atexit._run_exitfuncs()
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
    return code

for line in requests:
    request = json.loads(line)
    sys.stdout.flush()
    sys.stderr.flush()
    pid = os.fork()
    if pid == 0:
        requests.close()
        answers.close()
        code = 1
        try:
            code = run(request)
        finally:
            os._exit(code)
    answers.write(json.dumps({"pid": pid}) + "\n")
    answers.flush()
    _, status = os.waitpid(pid, 0)
    answers.write(json.dumps({"status": os.waitstatus_to_exitcode(status)}) + "\n")
    answers.flush()
"""


class _Launcher:
    """The launcher process of this test process, started on first use."""

    def __init__(self) -> None:
        self.process: subprocess.Popen | None = None

    def start(self) -> subprocess.Popen:
        if self.process is None or self.process.poll() is not None:
            self.process = subprocess.Popen(
                [sys.executable, "-c", _LAUNCHER, ",".join(PRELOAD)],
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                text=True,
                bufsize=1,
            )
            atexit.register(self.stop)
        return self.process

    def stop(self) -> None:
        if self.process is not None and self.process.poll() is None:
            self.process.stdin.close()
            self.process.wait(timeout=30)

    def answer(self, process: subprocess.Popen, deadline: float | None) -> dict | None:
        """The next answer line, or None when ``deadline`` (s from now) passed first."""
        with selectors.DefaultSelector() as selector:
            selector.register(process.stdout, selectors.EVENT_READ)
            if not selector.select(deadline):
                return None
        line = process.stdout.readline()
        if not line:
            raise RuntimeError("the command-line launcher ended unexpectedly")
        return json.loads(line)

    def run(self, request: dict, timeout: float) -> subprocess.CompletedProcess:
        process = self.start()
        with tempfile.TemporaryDirectory() as scratch:
            out, err = Path(scratch, "stdout"), Path(scratch, "stderr")
            out.touch()
            err.touch()
            process.stdin.write(json.dumps({**request, "stdout": str(out), "stderr": str(err)}) + "\n")
            process.stdin.flush()
            pid = self.answer(process, 60.0)["pid"]
            done = self.answer(process, timeout)
            if done is None:
                os.kill(pid, signal.SIGKILL)
                self.answer(process, None)
                raise subprocess.TimeoutExpired(request["args"], timeout)
            stdout = out.read_text(encoding="utf-8", errors="replace")
            stderr = err.read_text(encoding="utf-8", errors="replace")
        command = [sys.executable, *(["-m", request["module"]] if request["module"] else [request["script"]])]
        return subprocess.CompletedProcess([*command, *request["args"]], done["status"], stdout, stderr)


_LAUNCHER_OF_THIS_PROCESS = _Launcher()


def _request(args, cwd, env) -> dict:
    return {
        "args": [str(a) for a in args],
        "cwd": str(Path(cwd or os.getcwd()).resolve()),
        "env": {**os.environ, **(env or {})},
    }


def run_cli(
    *args: str, cwd: Path | str | None = None, env: dict[str, str] | None = None, timeout: float = 300.0
) -> subprocess.CompletedProcess:
    """Run ``python -m spinaxis ARGS`` in a process of its own and capture its output.

    Parameters
    ----------
    *args : str
        The command line after ``spinaxis``.
    cwd : path-like, optional
        Working directory (default: the current one).
    env : dict, optional
        Variables added to this process's environment.
    timeout : float, default 300
        Longest the run may take, s; past it the run is killed and
        :class:`subprocess.TimeoutExpired` raised.

    Returns
    -------
    subprocess.CompletedProcess
        With ``stdout`` and ``stderr`` as text; the exit code is not checked.
    """
    request = {**_request(args, cwd, env), "module": "spinaxis", "script": None}
    return _LAUNCHER_OF_THIS_PROCESS.run(request, timeout)


def run_script(
    script: Path | str,
    *args: str,
    cwd: Path | str | None = None,
    env: dict[str, str] | None = None,
    timeout: float = 300.0,
) -> subprocess.CompletedProcess:
    """Run ``python SCRIPT ARGS`` in a process of its own, as :func:`run_cli` runs the command line.

    Parameters
    ----------
    script : path-like
        The script; its folder is first on ``sys.path``, as for ``python SCRIPT``.
    *args : str
        Its arguments.
    cwd, env, timeout
        As for :func:`run_cli`.

    Returns
    -------
    subprocess.CompletedProcess
    """
    request = {**_request(args, cwd, env), "module": None, "script": str(Path(script).resolve())}
    return _LAUNCHER_OF_THIS_PROCESS.run(request, timeout)
