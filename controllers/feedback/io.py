"""Files of the closed loop: ``run.csv`` and ``summary.json``.

``run.csv`` has the header ``t,p,q,r,psi,phi,theta,vx,vy,vz,x,y,z`` (truth
state; s, rad/s, rad, m/s, m), then ``est_<name>`` for each estimated
quantity, then ``cmd_M1,cmd_M2,app_M1,app_M2`` (N m).  ``app_*`` is the
control torque (without the disturbance) applied from that row to the next,
so the plant can be re-integrated from the file with the ``[truth]`` loads.
The file is read and written through :mod:`spinaxis.csvio`, like every CSV
file of the package.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

import numpy as np

from spinaxis.csvio import csv_rows, numeric_rows, read_header, write_table
from spinaxis.jsonio import write_json

from .result import ClosedLoopResult

__all__ = ["write_run", "read_run", "write_summary"]


def write_run(result: ClosedLoopResult, path: str | os.PathLike[str]) -> Path:
    """Write ``run.csv`` (``repr`` floats, round-trip exact), atomically.

    Parameters
    ----------
    result : ClosedLoopResult
        The run.
    path : str or path-like
        Output file.

    Returns
    -------
    Path
        The file written (:func:`spinaxis.csvio.write_table`: replaced whole
        once complete).

    Raises
    ------
    ModelError
        A value that is not finite; nothing is written.
    """
    return write_table(path, result.columns, result.table())


def read_run(path: str | os.PathLike[str]) -> dict[str, np.ndarray]:
    """Read a ``run.csv`` back into ``{column: array}``.

    Parameters
    ----------
    path : str or path-like
        A file written by :func:`write_run`.

    Returns
    -------
    dict of str to ndarray
        One array per column, in file order.

    Raises
    ------
    InputFileError
        An empty file, a row with the wrong number of fields (its line) or
        a field that is not a finite number (line and column named).
    """
    source = os.fspath(path)
    with contextlib.closing(csv_rows(path)) as table:
        _, header = read_header(table, source, describe="t,p,q,r,psi,phi,theta,vx,vy,vz,x,y,z,...")
        rows = [values for _, values in numeric_rows(table, source, header)]
    data = np.array(rows, dtype=float).reshape(-1, len(header))
    return {name: data[:, j] for j, name in enumerate(header)}


def write_summary(result: ClosedLoopResult, path: str | os.PathLike[str]) -> Path:
    """Write ``summary.json`` (non-finite values as null).

    Parameters
    ----------
    result : ClosedLoopResult
        The run (:meth:`ClosedLoopResult.to_dict`).
    path : str or path-like
        Output file.

    Returns
    -------
    Path
    """
    return write_json(path, result.to_dict())
