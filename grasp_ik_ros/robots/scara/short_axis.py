"""Reductions over a short last axis (the fingers, a coordinate pair) as column operations.

numpy's reductions over a short last axis cost several times a column-wise ufunc (measured with
numpy 2.4 on this project's machine: ``x.min(axis=-1)`` of a (113, 2, 3) array 17.7 us, the two
``np.minimum`` of its columns 3.2 us), and the closed form reduces over the fingers in every
evaluation. These functions give the same bits as the numpy reductions they replace: min, max,
any and all are exact (NaN propagates through ``np.minimum`` as through ``min``), and a sum of
fewer than :data:`SEQUENTIAL_TERMS` terms adds the columns from the first to the last, starting
from +0.0, as numpy does below its pairwise-summation block (longer axes go to ``np.sum``). Pinned
by ``test/robots/scara/test_short_axis.py``.
"""

from __future__ import annotations

import numpy as np

#: numpy adds fewer than this many terms of a reduction one after the other (pairwise beyond).
SEQUENTIAL_TERMS = 8


def min_last(x: np.ndarray) -> np.ndarray:
    """``np.min(x, axis=-1)`` (a new array)."""
    n = x.shape[-1]
    if n == 1:
        return x[..., 0].copy()
    out = np.minimum(x[..., 0], x[..., 1])
    for i in range(2, n):
        np.minimum(out, x[..., i], out=out)
    return out


def any_last(x: np.ndarray) -> np.ndarray:
    """``np.any(x, axis=-1)`` of a bool array (a new array)."""
    n = x.shape[-1]
    if n == 1:
        return x[..., 0].copy()
    out = x[..., 0] | x[..., 1]
    for i in range(2, n):
        out |= x[..., i]
    return out


def all_last(x: np.ndarray) -> np.ndarray:
    """``np.all(x, axis=-1)`` of a bool array (a new array)."""
    n = x.shape[-1]
    if n == 1:
        return x[..., 0].copy()
    out = x[..., 0] & x[..., 1]
    for i in range(2, n):
        out &= x[..., i]
    return out


def sum_last(x: np.ndarray) -> np.ndarray:
    """``np.sum(x, axis=-1)`` of a float array (a new array), bit for bit."""
    n = x.shape[-1]
    if n >= SEQUENTIAL_TERMS or n < 2:
        return np.sum(x, axis=-1)
    out = x[..., 0] + 0.0  # numpy starts the sum at +0.0 (an all-zero sum is +0.0)
    for i in range(1, n):
        out += x[..., i]
    return out
