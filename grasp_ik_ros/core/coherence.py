"""Coherence for a stream of contact sets: keep the last answer's choices while the contacts barely move.

A pipeline tracking an object sends the same grasp 10-30 times a second, each copy a little
different. :class:`Coherence` keeps the last answer (:class:`Previous`); when the next contact set
is *close* to the one it answered (:func:`close_to`: the same frame and number of contacts, every
point within ``coherence_tolerance`` of its counterpart, same index, every normal within
:data:`COHERENCE_ANGLE_DEG`), :meth:`GraspSolver.solve <grasp_ik_ros.core.solver.GraspSolver.solve>`
gets it as ``previous``:

* the last joints are put onto the new contacts (minimum-norm Gauss-Newton steps; refined too with
  ``refine: 1``, :mod:`grasp_ik_ros.core.refine`): the search's first leaf, in the last assignment;
* that leaf stays the answer unless another (of any assignment or posture) is cheaper by
  ``coherence_margin`` (hysteresis), so the joints follow the contacts continuously; the search's
  branch and bound starts from that bar, which prunes more than a fresh search does;
* the answer says what happened: ``SolveResult.coherence`` is ``'kept'`` or ``'switched'``
  (``''`` for a fresh solve: coherence off, no last answer, or a set not close to it).

``coherence_tolerance: 0`` turns it off (every solve fresh, nothing compared). The node keeps one
:class:`Coherence` for its solves; ``grasp-ik solve --coherent`` one for a JSONL batch's lines.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from grasp_ik_ros.core.contacts import ContactSet

__all__ = ['COHERENCE_ANGLE_DEG', 'Coherence', 'Previous', 'close_to']

#: Largest angle (degrees) between a normal and its counterpart in the last set for the sets to be close.
COHERENCE_ANGLE_DEG = 5.0


@dataclass(frozen=True)
class Previous:
    """The last answer a coherent solve prefers.

    Attributes:
        contacts: the contact set it answered.
        assignment: its finger assignment.
        posture: its posture class.
        q: its joint vector.
    """

    contacts: ContactSet
    assignment: tuple[int, ...]
    posture: str
    q: np.ndarray

    @classmethod
    def of(cls, robot, contacts: ContactSet, result) -> Previous | None:
        """The previous answer of a successful result (None for a failed one)."""
        if not result.success:
            return None
        q = np.asarray(result.positions, dtype=float)
        return cls(contacts, tuple(result.assignment), robot.posture(q), q)


def close_to(previous: Previous | None, contacts: ContactSet, tolerance: float,
             angle_deg: float = COHERENCE_ANGLE_DEG) -> bool:
    """True when ``contacts`` is close to the set ``previous`` answered (see the module docstring).

    Always False when ``tolerance`` is 0 (coherence off) or there is no previous answer.
    """
    if previous is None or not tolerance > 0:
        return False
    last = previous.contacts
    if (last.frame_id or '') != (contacts.frame_id or '') or last.points.shape != contacts.points.shape:
        return False
    if float(np.max(np.linalg.norm(last.points - contacts.points, axis=1))) > tolerance:
        return False
    a, b = last.normals, contacts.normals
    cos = np.sum(a * b, axis=1) / np.maximum(np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1), 1e-300)
    return bool(np.all(cos >= math.cos(math.radians(angle_deg))))


class Coherence:
    """The last answer of a stream, and coherent solves with it (see the module docstring).

    Args:
        solver: the :class:`~grasp_ik_ros.core.solver.GraspSolver`.
    """

    def __init__(self, solver):
        """No last answer yet."""
        self.solver = solver
        self.last: Previous | None = None

    def reset(self) -> None:
        """Forget the last answer (the next solve is fresh)."""
        self.last = None

    def solve(self, contacts: ContactSet, **overrides):
        """Solve ``contacts``, preferring the last answer's choices when the set is close to the last one.

        A failed solve forgets the last answer. With ``coherence_tolerance`` 0 this is a plain solve.
        """
        params = self.solver.params.replaced(**overrides) if overrides else self.solver.params
        previous = self.last if close_to(self.last, contacts, params.coherence_tolerance) else None
        result = self.solver.solve(contacts, previous=previous, **overrides)
        self.last = Previous.of(self.solver.robot, contacts, result) if params.coherence_tolerance > 0 else None
        return result
