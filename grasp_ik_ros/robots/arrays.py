"""Array helpers shared by the robots' compiled (numba) kernels."""

from __future__ import annotations

import numpy as np


def writable(x) -> np.ndarray:
    """``x`` as a writable C-contiguous float array.

    numba compiles once per array type: a read-only or broadcast array would be a type of its own,
    compiled (or loaded) again in the middle of a solve.
    """
    if type(x) is np.ndarray and x.dtype == np.float64:
        flags = x.flags
        if flags.c_contiguous and flags.writeable:
            return x  # what np.require would return, without its generic checks
    return np.require(x, dtype=float, requirements=('C', 'W'))
