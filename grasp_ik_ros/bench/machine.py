"""Where the numbers come from (the machine, the commit) and how they are written (JSON, percentiles)."""

from __future__ import annotations

import math
import os
import platform
import subprocess
import time
from pathlib import Path

import numpy as np


def repository_root() -> Path:
    """The folder that holds the ``grasp_ik_ros`` package (the repository in a checkout)."""
    return Path(__file__).resolve().parents[2]


def machine_info() -> dict:
    """The machine, the software and the commit the numbers come from."""
    cpu = ''
    try:
        for line in Path('/proc/cpuinfo').read_text().splitlines():
            if line.startswith('model name'):
                cpu = line.split(':', 1)[1].strip()
                break
    except OSError:
        cpu = platform.processor()
    try:
        affinity = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        affinity = os.cpu_count()
    commit = ''
    dirty = None
    try:
        here = repository_root()
        commit = subprocess.run(['git', 'rev-parse', 'HEAD'], cwd=here, capture_output=True, text=True,
                                timeout=10).stdout.strip()
        dirty = bool(subprocess.run(['git', 'status', '--porcelain'], cwd=here, capture_output=True, text=True,
                                    timeout=10).stdout.strip())
    except (OSError, subprocess.SubprocessError):
        pass
    import matplotlib

    return {
        'nproc': os.cpu_count(), 'cpus_usable': affinity, 'cpu_model': cpu, 'platform': platform.platform(),
        'python': platform.python_version(), 'numpy': np.__version__, 'matplotlib': matplotlib.__version__,
        'load_average_start': list(os.getloadavg()), 'git_commit': commit, 'git_dirty': dirty,
        'date': time.strftime('%Y-%m-%d %H:%M:%S %Z'),
    }


def speed_probe(repeat: int = 5) -> float:
    """The machine's speed at the moment: ms of a fixed pure-Python loop (``sum(range(100_000))``), best of ``repeat``.

    On this project's 2-core VM it reads about 1.8 ms when the machine runs at its usual speed and up
    to 3 ms a few seconds later: the benchmark's times move with it.
    """
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        sum(range(100_000))
        best = min(best, time.perf_counter() - t0)
    return best * 1e3


def jsonable(value):
    """A JSON-friendly copy (numpy scalars and arrays, non-finite floats as None, tuples as lists)."""
    if isinstance(value, dict):
        return {str(k): jsonable(x) for k, x in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(x) for x in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, (np.bool_, bool)):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, (float, np.floating)):
        f = float(value)
        return f if math.isfinite(f) else None
    return value


def percentile(values, p: float) -> float | None:
    """The p-th percentile of the finite values (None values skipped), None when there are none."""
    vals = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    return float(np.percentile(vals, p)) if vals else None
