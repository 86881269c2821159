"""The answer of one level of the IK tree: the valid values of a joint (paper Sec. IV-B1).

A partial IK returns, for the joint of a level and the joint values fixed above it, a
:class:`JointDomain`: no value, a single value, a finite set, or ranges (which the tree
discretizes at the resolution R). Every value in a domain has a completion: the joints below
can still put every fingertip on its contact.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

import numpy as np

from grasp_ik_ros.errors import InvalidParameterError


class DomainKind(str, Enum):
    """What a joint domain is (a ``str`` enum: ``DomainKind.RANGE == 'range'``)."""

    EMPTY = 'empty'
    SINGLE = 'single'
    FINITE = 'finite'
    RANGE = 'range'


@dataclass(frozen=True)
class JointDomain:
    """The valid values of one joint given the joints fixed before it.

    Attributes:
        joint: joint name.
        values: isolated valid values (sorted, distinct).
        intervals: (k, 2) valid ranges of positive length (sorted, disjoint).
    """

    joint: str
    values: np.ndarray
    intervals: np.ndarray

    @property
    def kind(self) -> DomainKind:
        """Empty, a single value, a finite set, or ranges (with any isolated values)."""
        if len(self.intervals):
            return DomainKind.RANGE
        if len(self.values) == 0:
            return DomainKind.EMPTY
        return DomainKind.SINGLE if len(self.values) == 1 else DomainKind.FINITE

    @property
    def empty(self) -> bool:
        """True when no value is valid."""
        return self.kind is DomainKind.EMPTY

    def discretize(self, resolution: int) -> np.ndarray:
        """Valid values for the tree: the isolated values plus the ranges discretized.

        ``resolution`` values are spread over the ranges in proportion to their lengths, each
        range getting at least its two end points (which are valid). Every returned value has
        a completion.
        """
        if resolution < 2:
            raise InvalidParameterError(f'resolution must be >= 2, got {resolution}')
        if not len(self.intervals):
            return self.values.copy()  # already sorted and distinct
        parts = [self.values]
        lengths = self.intervals[:, 1] - self.intervals[:, 0]
        total = float(lengths.sum())
        if len(lengths) == 1 and not len(self.values):  # one range (the common case): its grid, when increasing
            k = max(2, int(round(resolution * lengths[0] / total)))
            grid = linspace(float(self.intervals[0, 0]), float(self.intervals[0, 1]), k)
            if (grid[1:] > grid[:-1]).all():
                return grid  # (sorted and distinct: what the general lines below leave of it)
        for (lo, hi), ln in zip(self.intervals, lengths):
            k = max(2, int(round(resolution * ln / total)))
            parts.append(np.linspace(lo, hi, k))
        out = np.sort(np.concatenate(parts))
        return out[np.concatenate(([True], np.diff(out) > 0))]

    def contains(self, value: float, tol: float = 1e-9) -> bool:
        """True when ``value`` is one of the valid values or inside a range."""
        if len(self.values) and np.min(np.abs(self.values - value)) <= tol:
            return True
        return bool(np.any((self.intervals[:, 0] - tol <= value) & (value <= self.intervals[:, 1] + tol)))


def linspace(lo: float, hi: float, k: int) -> np.ndarray:
    """``np.linspace(lo, hi, k)`` (k >= 2) by its own operations (``i * step + lo``, the end ``hi``), less Python."""
    step = (hi - lo) / (k - 1)
    if not step != 0.0 or not math.isfinite(step):  # (numpy's special case of a zero step; NaN and inf: numpy's)
        return np.linspace(lo, hi, k)
    y = np.arange(k, dtype=float) * step
    y += lo
    y[-1] = hi
    return y


def merge_domain(joint: str, values: list[float], intervals: list[tuple[float, float]],
                 tol: float = 1e-10) -> JointDomain:
    """A domain from raw pieces: ranges sorted and merged, isolated values distinct and outside the ranges.

    Values are kept exactly as given (each was attained by a completion). Intervals no longer
    than ``tol`` count as isolated values.
    """
    ivs = sorted((lo, hi) for lo, hi in intervals if hi - lo > tol)
    merged: list[list[float]] = []
    for lo, hi in ivs:
        if merged and lo <= merged[-1][1] + tol:
            merged[-1][1] = max(merged[-1][1], hi)
        else:
            merged.append([lo, hi])
    singles = sorted([lo for lo, hi in intervals if hi - lo <= tol] + [float(v) for v in values])
    kept: list[float] = []
    for v in singles:
        if kept and v - kept[-1] <= 1e-12:
            continue  # the same value reached by several branches
        if any(lo - tol <= v <= hi + tol for lo, hi in merged):
            continue  # inside a range
        kept.append(v)
    return JointDomain(joint, np.asarray(kept, dtype=float), np.asarray(merged, dtype=float).reshape(-1, 2))
