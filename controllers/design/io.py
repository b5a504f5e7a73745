"""Files of the optimiser: the torque profile (CSV) and the summary (JSON).

The profile is written and read by the one profile file of the package,
:mod:`spinaxis.torque_profile` (header ``t_start,t_end,M1,M2``); the summary by
:func:`spinaxis.jsonio.write_json`.
"""

from __future__ import annotations

import os

import numpy as np

from spinaxis.jsonio import write_json
from spinaxis.torque_profile import read_profile, write_profile

__all__ = ["write_result", "read_warm_start"]


def write_result(result, profile_path: str | os.PathLike[str], summary_path: str | os.PathLike[str]) -> list[str]:
    """Write a design's ``profile.csv`` and ``summary.json``.

    Parameters
    ----------
    result : OptimisationResult
        Its ``profile`` (rows ``t_start, t_end, M1, M2`` in s, s, N m, N m:
        the control only) and :meth:`~OptimisationResult.to_dict`.
    profile_path : str or path-like
        Profile CSV; overwritten.
    summary_path : str or path-like
        Summary JSON; overwritten.

    Returns
    -------
    list of str
        The two paths written.
    """
    write_profile(result.profile, profile_path)
    write_json(summary_path, result.to_dict())
    return [os.fspath(profile_path), os.fspath(summary_path)]


def read_warm_start(path: str | os.PathLike[str]) -> np.ndarray:
    """A profile CSV of an earlier run, as the rows of a warm start.

    Parameters
    ----------
    path : str or path-like
        Written by ``spinaxis optimise --out``.

    Returns
    -------
    ndarray, shape (n, 4)
        Rows ``t_start, t_end, M1, M2`` (s, s, N m, N m).

    Raises
    ------
    InputFileError
        A wrong header, a bad value, or rows that do not follow each other
        (:func:`spinaxis.torque_profile.read_profile` with ``contiguous=True``).
    """
    return read_profile(path, contiguous=True).array()
