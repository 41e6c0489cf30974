"""The machine a run ran on, and a calibration of its speed, so that stored runs made on different machines (whose
speed differs up to threefold from one day to the next) can be compared in calibrated units as well as seconds.

Calibration: the median CPU time of the calling thread over calls of a fixed reference kernel, a 2D pair sum with
the cubic spline's shape over a fixed particle set (the kind of work the solvers' time goes into). A run's
calibrated cost is its CPU seconds over that time. CPU time, not wall time: on a shared machine another process
on the same core stretches the wall time (twofold, measured here with a campaign running beside it) but not the
CPU time, which is what a run's cost is counted in.

The record also names the build that compiled the kernels (comparisons/build.py), which decides a run's last bits
beside its code.
"""
from __future__ import annotations

import functools
import os
import platform
import time

import numpy as np
from numba import njit

from comparisons.build import build

REFERENCE_POINTS = 2048
REFERENCE_REPEATS = 5


@njit(cache=True)
def _reference_kernel(x, y, h):
    """sum_ij w(|r_i - r_j| / h) with w(q) = (1 - q/2)^3 (q < 2): a fixed all-pairs workload, one thread."""
    total = 0.0
    n = x.shape[0]
    for i in range(n):
        for j in range(n):
            q = np.sqrt((x[i] - x[j]) ** 2 + (y[i] - y[j]) ** 2) / h
            if q < 2.0:
                total += (1.0 - 0.5 * q) ** 3
    return total


def calibration_seconds() -> float:
    """Median thread CPU seconds of the reference kernel (compiled first) over REFERENCE_REPEATS calls."""
    rng = np.random.default_rng(12345)
    x, y = rng.random(REFERENCE_POINTS), rng.random(REFERENCE_POINTS)
    _reference_kernel(x[:8], y[:8], 0.1)
    times = []
    for _ in range(REFERENCE_REPEATS):
        start = time.thread_time()
        _reference_kernel(x, y, 0.1)
        times.append(time.thread_time() - start)
    return float(np.median(times))


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


@functools.lru_cache(maxsize=1)
def _fixed() -> dict:
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    return {"cpu": _cpu_model(), "cores": cores, "calibration_s": calibration_seconds(), **build()}


def machine() -> dict:
    """CPU model, cores this process may use, Numba threads, the calibration (timed once per process) and the
    build (`comparisons.build.build`)."""
    import numba
    return {**_fixed(), "threads": numba.get_num_threads()}
