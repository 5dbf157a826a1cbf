"""Timing helpers shared by the benchmarks: medians, interleaved rounds, machine facts.

The machine is shared and noisy, so every comparison is made in one process
with the compared paths interleaved round by round, and the median kept.
"""

from __future__ import annotations

import datetime
import importlib.metadata
import os
import platform
import resource
import sys
import time
from collections.abc import Callable, Mapping

import numpy as np

PACKAGES = ("numpy", "scipy", "cholespy", "pypardiso", "mkl", "libigl", "pymeshlab", "usd-core", "numba")


def progress(*parts) -> None:
    """Print a progress line on stderr (stdout may carry JSON)."""
    print("[bench]", *parts, file=sys.stderr, flush=True)


def timed(fn: Callable[[], object]) -> tuple[float, object]:
    """Run ``fn`` once; return (seconds, result)."""
    t = time.perf_counter()
    out = fn()
    return time.perf_counter() - t, out


def interleaved(paths: Mapping[str, Callable[[], object]], repeat: int) -> dict[str, float]:
    """Median seconds of each path, the paths run in turn ``repeat`` times.

    Parameters
    ----------
    paths : mapping of name to a zero-argument callable
    repeat : int
        Rounds; each round runs every path once, in order.

    Returns
    -------
    dict of name to median seconds
    """
    times: dict[str, list[float]] = {k: [] for k in paths}
    for _ in range(repeat):
        for k, fn in paths.items():
            times[k].append(timed(fn)[0])
    return {k: float(np.median(v)) for k, v in times.items()}


def peak_rss_mb() -> float:
    """This process's peak resident set size in MB (``ru_maxrss`` is in kB on Linux)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def fit_exponent(n, t) -> float:
    """Least-squares slope k of ``log t = k log n + c``.

    Examples
    --------
    >>> round(fit_exponent([1, 10, 100], [2, 20, 200]), 6)
    1.0
    """
    return float(np.polyfit(np.log(np.asarray(n, float)), np.log(np.asarray(t, float)), 1)[0])


def machine() -> dict:
    """Core count, Python, library versions and the date, for the report header."""
    versions = {}
    for p in PACKAGES:
        try:
            versions[p] = importlib.metadata.version(p)
        except importlib.metadata.PackageNotFoundError:
            versions[p] = "not installed"
    return {"cpu_count": os.cpu_count(), "python": platform.python_version(),
            "versions": versions, "date": datetime.date.today().isoformat()}
