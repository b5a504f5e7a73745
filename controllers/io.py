"""Files of the optimiser: the torque profile (CSV) and the summary (JSON)."""

from __future__ import annotations

import json
import math
import os
from typing import Any

import numpy as np

from spinaxis.errors import InputFileError

__all__ = ["PROFILE_COLUMNS", "write_profile_csv", "read_profile_csv", "write_summary_json", "json_safe"]

#: Header of ``profile.csv``: segment start and end (s), control torques (N m).
PROFILE_COLUMNS = ("t_start", "t_end", "M1", "M2")


def write_profile_csv(profile, path: str | os.PathLike[str]) -> str:
    """Write a control profile as CSV.

    Parameters
    ----------
    profile : OptimisationResult or array_like, shape (n, 4)
        Rows ``t_start, t_end, M1, M2`` (s, s, N m, N m): the control torque
        only, without the disturbance.
    path : str or path-like
        Output file; overwritten.

    Returns
    -------
    str
        The path written.
    """
    rows = np.asarray(getattr(profile, "profile", profile), dtype=float)
    with open(path, "w", encoding="utf-8", newline="") as handle:
        handle.write(",".join(PROFILE_COLUMNS) + "\n")
        for row in rows.tolist():
            handle.write(",".join(map(repr, row)) + "\n")
    return os.fspath(path)


def read_profile_csv(path: str | os.PathLike[str]) -> np.ndarray:
    """Read a profile written by :func:`write_profile_csv`.

    Parameters
    ----------
    path : str or path-like

    Returns
    -------
    ndarray, shape (n, 4)

    Raises
    ------
    InputFileError
        A wrong header, a row of the wrong length, a value that is not a
        finite number, rows that do not follow each other, or no rows.
    """
    # The core's reader (spinaxis.montecarlo applies profiles too) parses and
    # checks each row; a warm start additionally needs contiguous rows.
    from spinaxis.montecarlo import read_profile

    profile = read_profile(path)
    rows = np.array(profile.rows, dtype=float)
    for k in range(1, len(rows)):
        if abs(rows[k, 0] - rows[k - 1, 1]) > 1e-9 * max(1.0, abs(rows[k, 0])):
            raise InputFileError(
                profile.path, profile.lines[k], 1, f"t_start must equal the previous t_end = {float(rows[k - 1, 1])!r}"
            )
    return rows


def json_safe(value: Any) -> Any:
    """Plain JSON values: numpy scalars and arrays converted, NaN and inf as None.

    Parameters
    ----------
    value : any
        Nested dicts, lists, numbers, strings.

    Returns
    -------
    any
    """
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        number = float(value)
        return number if math.isfinite(number) else None
    return value


def write_summary_json(summary: dict, path: str | os.PathLike[str]) -> str:
    """Write an optimisation summary as JSON.

    Parameters
    ----------
    summary : dict
        :attr:`OptimisationResult.summary` (solver, status, iterations, wall
        time, cost, predicted / verified / uncontrolled metrics...).
    path : str or path-like

    Returns
    -------
    str
        The path written.
    """
    with open(path, "w", encoding="utf-8") as handle:
        json.dump(json_safe(summary), handle, indent=2, allow_nan=False)
        handle.write("\n")
    return os.fspath(path)
