"""What a search returns: its candidate leaves and the answer to one contact set."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from grasp_ik_ros.core.tree import Node

__all__ = ['Candidate', 'SolveResult']


@dataclass
class Candidate:
    """A leaf reached by the search, with its cost (``warm``: a coherent solve's leaf from the last answer)."""

    assignment: tuple[int, ...]
    q: np.ndarray
    example_index: int
    cost: float
    terms: dict
    leaf: Node | None = None
    warm: bool = False


@dataclass
class SolveResult:
    """The answer to one contact set.

    Attributes:
        success: True when a verified solution was found.
        reason: why it failed ('' on success), a sentence a person can act on.
        assignment: ``assignment[i]`` = index of the contact held by finger i.
        joint_names: the robot's actuated joints (URDF names).
        positions: joint values, same order.
        fingertips: (n, 2) fingertip positions from FK, finger order.
        max_error: largest fingertip-to-contact distance (m), from FK.
        example: the chosen example: id, object, class, bag, stamp, d_F, d_T.
        cost: total cost (see module docstring), with its terms in ``cost_terms``.
        stats: tree statistics and times.
        alternatives: further distinct solutions (assignment, joints, cost, posture), best first.
        missing_features: features the query lacked (e.g. no contour).
        mode: the search mode used (its name).
        finger_names: the robot's fingers, in assignment order.
        coherence: ``'kept'`` when a coherent solve kept the last answer's assignment and posture, ``'switched'``
            when another was cheaper by the margin, ``''`` for a fresh solve (:mod:`grasp_ik_ros.core.coherence`).
    """

    success: bool
    reason: str = ''
    assignment: tuple[int, ...] | None = None
    joint_names: tuple[str, ...] = ()
    positions: tuple[float, ...] = ()
    fingertips: np.ndarray | None = None
    max_error: float = float('nan')
    example: dict | None = None
    cost: float = float('nan')
    cost_terms: dict = field(default_factory=dict)
    stats: dict = field(default_factory=dict)
    alternatives: list = field(default_factory=list)
    missing_features: tuple[str, ...] = ()
    mode: str = ''
    finger_names: tuple[str, ...] = ()
    coherence: str = ''
    #: The preference model's probabilities the search used (not in :meth:`to_dict`; a coherent stream keeps them).
    preferences: object = field(default=None, repr=False, compare=False)

    @property
    def joints(self) -> dict[str, float]:
        """Joint name to value."""
        return dict(zip(self.joint_names, self.positions))

    def summary(self) -> str:
        """One line a person can read (the node's service message)."""
        if not self.success:
            return f'failed: {self.reason}'
        ex = self.example or {}
        t = self.stats.get('time_ms', float('nan'))
        names = self.finger_names or tuple(f'finger {i + 1}' for i in range(len(self.assignment)))
        asg = ', '.join(f'{name}->contact {c}' for name, c in zip(names, self.assignment))
        kept = {'kept': '; kept the previous choice', 'switched': '; switched from the previous choice'}
        like = ('like the home posture (cold start: no examples)' if ex.get('cold_start') else
                f'like example {ex.get("id", "?")} ({ex.get("object_class") or "no class"})')
        return (f'solved: {asg}; {like}; '
                f'cost {self.cost:.4f}; max error {self.max_error:.1e} m; {t:.1f} ms ({self.mode})'
                f'{kept.get(self.coherence, "")}')

    def to_dict(self) -> dict:
        """JSON-friendly form (the CLI's ``--json`` answer)."""
        def clean(v):
            if isinstance(v, float) and not math.isfinite(v):
                return None
            return v

        return {
            'success': bool(self.success),
            'reason': self.reason,
            'mode': self.mode,
            'assignment': list(self.assignment) if self.assignment is not None else None,
            'joints': {k: float(v) for k, v in self.joints.items()},
            'joint_names': list(self.joint_names),
            'positions': [float(v) for v in self.positions],
            'fingertips': self.fingertips.tolist() if self.fingertips is not None else None,
            'max_error': clean(float(self.max_error)),
            'cost': clean(float(self.cost)),
            'cost_terms': {k: float(v) for k, v in self.cost_terms.items()},
            'example': self.example,
            'stats': self.stats,
            'alternatives': self.alternatives,
            'missing_features': list(self.missing_features),
            'coherence': self.coherence,
        }

