"""Memory and disk a run will need, checked before anything is allocated.

A grid of ``time.steps`` samples, a Monte Carlo of ``--cases`` cases or a
long telemetry file needs memory in proportion; asking for more than the
machine has must end in one line that names the field, the estimate and the
limit, not in an allocation error deep inside numpy.  The limit is a share
(:data:`MEMORY_SHARE`) of the memory available when the run starts, or the
``SPINAXIS_MEMORY_LIMIT`` environment variable (bytes, or with a ``K``,
``M``, ``G`` or ``T`` suffix) when that is set.

:func:`reuse_freed_memory` is about time rather than room: it lets the C
allocator reuse the memory numpy frees instead of handing it back to the
system, which a study's many large temporaries would otherwise fault in
again, page by page, in every chunk.
"""

from __future__ import annotations

import ctypes
import os
import shutil
import sys
from pathlib import Path

from .errors import ScenarioError

__all__ = [
    "BYTES_PER_SAMPLE",
    "CSV_BYTES_PER_SAMPLE",
    "HEAP_REQUESTS",
    "KEEP_FREE",
    "MEMORY_SHARE",
    "available_memory",
    "check_disk",
    "check_memory",
    "format_bytes",
    "memory_limit",
    "reuse_freed_memory",
]

#: Share of the available memory one run may plan to use.
MEMORY_SHARE = 0.8

#: Memory a trajectory sample costs on the way through a model (the 12
#: states, their time, the kernels' temporaries and the result), bytes;
#: measured for the analytic and numeric models on 1e5 samples and rounded up.
BYTES_PER_SAMPLE = 1024

#: Disk a trajectory CSV row takes (13 numbers at ``repr`` precision), bytes.
CSV_BYTES_PER_SAMPLE = 13 * 24

_SUFFIXES = {"": 1, "K": 2**10, "M": 2**20, "G": 2**30, "T": 2**40}

#: Requests below this many bytes come from the C allocator's heap instead of
#: a mapping of their own (glibc's ``M_MMAP_THRESHOLD``), after
#: :func:`reuse_freed_memory`.
HEAP_REQUESTS = 4 * 2**20

#: Free memory the C heap keeps at its top before it returns any to the
#: system, bytes (glibc's ``M_TRIM_THRESHOLD``), after
#: :func:`reuse_freed_memory`: above the temporaries of one Monte Carlo chunk
#: of 32768 constant-mass cases (48 MiB, :data:`spinaxis.montecarlo.runner.CHUNK_BYTES_PER_CASE`).
KEEP_FREE = 64 * 2**20

#: glibc's ``mallopt`` parameters.
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3

_reusing: bool | None = None


def reuse_freed_memory() -> bool:
    """Let the C allocator reuse the memory numpy frees (glibc), once per process.

    numpy takes every large temporary from the C allocator.  With glibc's
    defaults a block of a few hundred kB is mapped on its own and unmapped
    when freed, or trimmed off the top of the heap, so the next temporary of
    the same size faults in fresh zeroed pages.  In the Monte Carlo's closed
    form that was 12 000 page faults per chunk of 32768 cases and two thirds
    of its time (measured on the 2-core machine: 55 ms per chunk, 17 ms
    without the faults).  After this call, requests below
    :data:`HEAP_REQUESTS` come from the heap, and the heap gives memory back
    to the system only beyond :data:`KEEP_FREE` free at its top: the process
    keeps up to that much freed memory per allocator arena (one per thread
    that allocates) for its next temporaries.  The setting lasts as long as
    the process.

    Returns
    -------
    bool
        True where it applies (Linux with glibc, the first call and every
        later one); False elsewhere, where nothing changes.
    """
    global _reusing
    if _reusing is None:
        _reusing = False
        if sys.platform.startswith("linux"):
            try:
                libc = ctypes.CDLL(None)
            except OSError:
                return False
            if not (hasattr(libc, "gnu_get_libc_version") and hasattr(libc, "mallopt")):
                return False  # not glibc (musl's mallopt does nothing)
            mallopt = libc.mallopt
            mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
            _reusing = bool(mallopt(_M_MMAP_THRESHOLD, HEAP_REQUESTS)) and bool(mallopt(_M_TRIM_THRESHOLD, KEEP_FREE))
    return _reusing


def format_bytes(n: float) -> str:
    """``n`` bytes in binary units (``"745 GiB"``).

    Parameters
    ----------
    n : float
        Bytes.

    Returns
    -------
    str

    Examples
    --------
    >>> format_bytes(800e9)
    '745 GiB'
    """
    for unit, size in (("TiB", 2**40), ("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return f"{n:.0f} B"


def available_memory() -> int:
    """Memory available to a new allocation, bytes (``MemAvailable``, else the physical memory).

    Returns
    -------
    int
    """
    try:
        with open("/proc/meminfo", encoding="ascii") as handle:
            for line in handle:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, OSError, ValueError):
        return 2**34  # 16 GiB when the platform cannot say


def memory_limit() -> int:
    """The memory one run may plan to use, bytes.

    Returns
    -------
    int
        ``SPINAXIS_MEMORY_LIMIT`` when set, else :data:`MEMORY_SHARE` of
        :func:`available_memory`.

    Raises
    ------
    ScenarioError
        If ``SPINAXIS_MEMORY_LIMIT`` is not a size.
    """
    text = os.environ.get("SPINAXIS_MEMORY_LIMIT", "").strip().upper().removesuffix("B").removesuffix("I")
    if not text:
        return int(MEMORY_SHARE * available_memory())
    suffix = text[-1] if text[-1] in _SUFFIXES else ""
    try:
        value = float(text[: len(text) - len(suffix)])
    except ValueError:
        value = -1.0
    if not value > 0:
        raise ScenarioError("SPINAXIS_MEMORY_LIMIT", f"must be a size such as 2G or 500M, got {text!r}")
    return int(value * _SUFFIXES[suffix])


def check_memory(field: str, needed: float, *, hint: str = "") -> None:
    """Refuse a run whose estimated memory passes the limit.

    Parameters
    ----------
    field : str
        The input that sets the size (``"time.steps"``, ``"--cases"``).
    needed : float
        Estimated bytes.
    hint : str, optional
        What to do instead, appended to the message.

    Raises
    ------
    ScenarioError
        Naming ``field``, the estimate and the limit.
    """
    limit = memory_limit()
    if needed > limit:
        raise ScenarioError(
            field,
            f"needs about {format_bytes(needed)} of memory, more than the limit of {format_bytes(limit)} "
            f"({MEMORY_SHARE:.0%} of the available memory, or SPINAXIS_MEMORY_LIMIT)" + (f"; {hint}" if hint else ""),
        )


def check_disk(field: str, needed: float, path: str | os.PathLike[str]) -> None:
    """Refuse to start writing a file that cannot fit on its disk.

    Parameters
    ----------
    field : str
        The input that sets the size.
    needed : float
        Estimated bytes of the file.
    path : str or path-like
        The file to write (its folder is measured).

    Raises
    ------
    ScenarioError
        Naming ``field``, the estimate and the free space.
    """
    folder = Path(path).resolve().parent
    try:
        free = shutil.disk_usage(folder).free
    except OSError:
        return
    if needed > free:
        raise ScenarioError(
            field,
            f"the output {Path(path).name} would take about {format_bytes(needed)}, more than the "
            f"{format_bytes(free)} free in {folder}",
        )
