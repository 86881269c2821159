"""Coherence for a stream of contact sets: keep the last answer's choices while the contacts barely move.

A pipeline tracking an object sends the same grasp 10-30 times a second, each copy a little
different. :class:`Coherence` keeps the last answer (:class:`Previous`); when the next contact set
is *close* to the one it answered (:func:`close_to`: the same frame and number of contacts, every
point within ``coherence_tolerance`` of its counterpart, same index, every normal within
:data:`COHERENCE_ANGLE_DEG`), :meth:`GraspSolver.solve <grasp_ik_ros.core.solver.GraspSolver.solve>`
gets it as ``previous``:

* the joints of the answer where the stream took its choice (else the last joints) are put onto the
  new contacts (below a closed form's first level, the exact leaf at that joint's value nearest them; else
  minimum-norm Gauss-Newton steps, refined too with ``refine: 1``, :mod:`grasp_ik_ros.core.refine`; when that
  leaf fails the check, the numeric partial IK's own completion from it, which holds the friction cones: an
  answer on a cone's edge leaves the cone when a normal turns by a degree): the search's first leaf, in the
  last assignment;
* that leaf, or any leaf the search finds in the last assignment and posture (they count the margin too, so a
  failed warm start does not hand the choice to whichever basin the search finds first), stays the answer
  unless another (of any assignment or posture) is cheaper by
  ``coherence_margin`` (hysteresis), so the joints follow the contacts continuously; a leaf of the last assignment
  and posture in another branch of the arm (:func:`same_branch`: a joint beyond a tenth of its span from the warm
  start's) is another choice: it counts no margin and is a switch (a redundant arm's cost can be cheaper in
  another basin by more than the margin: the joints would jump 3 rad within a kept choice); the search's
  branch and bound starts from that bar, which prunes more than a fresh search does, and the last
  assignment itself is not searched when none of its other postures can come under the bar (its leaves in
  the kept posture are the same choice); a kept leaf is not refined further. So a coherent solve costs
  less than a fresh one (measured by ``bench.stability``);
* a switch is made only when :data:`CONFIRM_SETS` consecutive sets find the other choice cheaper by the margin:
  until then, each set is solved again holding the last choice (its answer says so in ``stats['notes']``) and
  the other choice is remembered (``Previous.seen``) and projected onto the next set as a leaf of its search; after a
  switch, ``before`` remembers the choice left, so an answer whose joints fail on the next copy goes back to it,
  and ``left`` lists the choices left: the stream does not switch back to one by cost alone (an answer that
  passes the check on some copies and fails it on others, such as a self-collision a fraction of a millimetre
  deep, would make it flicker). A switch not taken costs a second solve;
* the answer says what happened: ``SolveResult.coherence`` is ``'kept'`` or ``'switched'``
  (``''`` for a fresh solve: coherence off, no last answer, or a set not close to it).

``coherence_tolerance: 0`` turns it off (every solve fresh, nothing compared). The node keeps one
:class:`Coherence` for its solves; ``grasp-ik solve --coherent`` one for a JSONL batch's lines.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from grasp_ik_ros.core.contacts import ContactSet

__all__ = ['BRANCH_SPAN', 'COHERENCE_ANGLE_DEG', 'CONFIRM_SETS', 'Coherence', 'Previous', 'close_to', 'same_branch']

#: Largest angle (degrees) between a normal and its counterpart in the last set for the sets to be close.
COHERENCE_ANGLE_DEG = 5.0
#: A leaf with a joint farther than this share of the joint's span from another's is of another branch of the arm:
#: the warm start's own rule for its projections (``SearchContext._warm_leaves``, ``_warm_completions``), one rule.
BRANCH_SPAN = 0.1


def same_branch(q: np.ndarray, ref: np.ndarray, spans: np.ndarray) -> bool | np.ndarray:
    """Whether joints ``q`` ((m,), or (N, m): one a row) are in the branch of ``ref`` (a bool, or one a row).

    In it: every joint within :data:`BRANCH_SPAN` of its span (``spans``, (m,)) of ``ref``'s.
    """
    return np.all(np.abs(np.asarray(q, dtype=float) - ref) <= BRANCH_SPAN * spans, axis=-1)


@dataclass(frozen=True)
class Previous:
    """The last answer a coherent solve prefers.

    Attributes:
        contacts: the contact set it answered.
        assignment: its finger assignment.
        posture: its posture class.
        q: its joint vector.
        joint_names: the robot's joints it is of (another robot's answer is never close).
        anchor: the joints of the *anchor* answer, where the stream took this choice (a kept answer keeps
            the anchor of the one before it while its set is close to the anchor's): the warm start projects
            from it first, so the joints are a function of the contacts, not a walk along the redundancy.
        anchor_contacts: the anchor answer's contact set.
        references: the anchor answer's T examples (database indices): while the set stays close to the
            anchor's, the search imitates the same examples, so the costs of keeping and of switching are
            measured alike (a noisy copy can change the T nearest, and with them every cost, by more than
            the margin).
        database: the example database those indices are of.
        preferences: the anchor answer's posture and assignment probabilities (the preference model's vote
            can flip between noisy copies of a set that lies between its examples), kept with the references.
        before: the previous answer the stream held before it switched to this choice (None for a fresh one): a
            solve whose last choice no longer passes the check tries it (:meth:`SearchContext._warm_start
            <grasp_ik_ros.core.search.SearchContext._warm_start>`) while the set is close to its anchor's.
        seen: an answer of another choice solves found cheaper by the margin (it was not taken): projected onto
            the next set, a switch to it is confirmed when :data:`CONFIRM_SETS` consecutive sets found it cheaper.
        sightings: of a ``seen`` answer, on how many consecutive sets it was found cheaper.
        left: the (assignment, posture) choices the stream has switched away from while its sets stayed close to
            the anchor's: no switch back to one of them by cost alone (only when the last choice fails), so an
            answer that passes the check on some copies and fails on others does not make the stream flicker.
    """

    contacts: ContactSet
    assignment: tuple[int, ...]
    posture: str
    q: np.ndarray
    joint_names: tuple[str, ...] = ()
    anchor: np.ndarray | None = None
    anchor_contacts: ContactSet | None = None
    references: tuple[int, ...] = ()
    database: object = None
    preferences: object = None
    before: Previous | None = None
    seen: Previous | None = None
    left: tuple = ()
    sightings: int = 1

    @classmethod
    def of(cls, robot, contacts: ContactSet, result, before: Previous | None = None,
           database=None) -> Previous | None:
        """The previous answer of a successful result (None for a failed one).

        ``before``: the previous answer the solve was given (a kept answer keeps its anchor); ``database``: the
        solver's examples (the references' indices are of it).
        """
        if not result.success:
            return None
        q = np.asarray(result.positions, dtype=float)
        kept = (before is not None and before.anchor is not None and result.coherence == 'kept'
                and before.assignment == tuple(result.assignment))
        refs = tuple(result.stats.get('references', ()))
        if kept:
            return cls(contacts, tuple(result.assignment), robot.posture(q), q, tuple(robot.joint_names),
                       before.anchor, before.anchor_contacts, before.references or refs, before.database,
                       before.preferences if before.preferences is not None else result.preferences, before.before,
                       before.seen, before.left)
        switched = before is not None and result.coherence == 'switched'
        held = replace(before, before=None, seen=None, left=()) if switched else None
        left = (before.left + ((before.assignment, before.posture),) if switched
                else before.left if before is not None and result.coherence == 'kept' else ())
        return cls(contacts, tuple(result.assignment), robot.posture(q), q, tuple(robot.joint_names), q, contacts,
                   refs, database, result.preferences, held, None, left)


def close_to(previous: Previous | None, contacts: ContactSet, tolerance: float,
             angle_deg: float = COHERENCE_ANGLE_DEG, joint_names: tuple[str, ...] | None = None) -> bool:
    """True when ``contacts`` is close to the set ``previous`` answered (see the module docstring).

    Always False when ``tolerance`` is 0 (coherence off), there is no previous answer, or (``joint_names``
    given) the previous answer is of a robot with other joints.
    """
    if previous is None or not tolerance > 0:
        return False
    if joint_names is not None and previous.joint_names and tuple(joint_names) != previous.joint_names:
        return False
    return _close_sets(previous.contacts, contacts, tolerance, angle_deg)


def _close_sets(last: ContactSet, contacts: ContactSet, tolerance: float, angle_deg: float = COHERENCE_ANGLE_DEG):
    if (last.frame_id or '') != (contacts.frame_id or '') or last.points.shape != contacts.points.shape:
        return False
    if float(np.max(np.linalg.norm(last.points - contacts.points, axis=1))) > tolerance:
        return False
    a, b = last.normals, contacts.normals
    cos = np.sum(a * b, axis=1) / np.maximum(np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1), 1e-300)
    return bool(np.all(cos >= math.cos(math.radians(angle_deg))))


#: A switch to another choice is made when this many consecutive sets find it cheaper by the margin (UR5 + Allegro:
#: with 2, an answer found on two copies in a row switched the stream and failed the check on the third).
CONFIRM_SETS = 3
#: The margin of the solve that holds the last choice when another was cheaper on one set alone (the largest allowed).
MARGIN_HOLD = 1000.0


def _choice(robot, result) -> tuple:
    return tuple(result.assignment), robot.posture(np.asarray(result.positions, dtype=float))


def _confirms(previous: Previous, robot, result) -> bool:
    """Whether a switch to ``result``'s choice is confirmed: the one seen on the set before, not one the stream left."""
    choice = _choice(robot, result)
    seen = previous.seen
    return (seen is not None and (seen.assignment, seen.posture) == choice and choice not in previous.left
            and seen.sightings + 1 >= CONFIRM_SETS)


class Coherence:
    """The last answer of a stream, and coherent solves with it (see the module docstring).

    Args:
        solver: the :class:`~grasp_ik_ros.core.solver.GraspSolver` (a call may give another: the node's
            solver is replaced when its parameters or robot change).
    """

    def __init__(self, solver=None):
        """No last answer yet."""
        self.solver = solver
        self.last: Previous | None = None

    def reset(self) -> None:
        """Forget the last answer (the next solve is fresh)."""
        self.last = None

    def solve(self, contacts: ContactSet, solver=None, **overrides):
        """Solve ``contacts`` (with ``solver``, default this tracker's), preferring the last answer's choices.

        The last answer is used when the set is close to the one it answered (:func:`close_to`). A failed
        solve forgets it. With ``coherence_tolerance`` 0 this is a plain solve, and nothing is kept.
        """
        solver = solver or self.solver
        params = solver.params.replaced(**overrides) if overrides else solver.params
        near = close_to(self.last, contacts, params.coherence_tolerance, joint_names=solver.robot.joint_names)
        previous = self.last if near else None
        if previous is not None and not (previous.anchor_contacts is not None and previous.database is solver.database
                                         and _close_sets(previous.anchor_contacts, contacts,
                                                         params.coherence_tolerance)):
            previous = replace(previous, anchor=None, anchor_contacts=None, references=(), preferences=None, left=())
        for name in ('before', 'seen'):  # the other choices remembered: only while their sets are near
            other = getattr(previous, name, None)
            if other is not None and not _close_sets(other.anchor_contacts or other.contacts, contacts,
                                                     params.coherence_tolerance):
                previous = replace(previous, **{name: None})
        result = solver.solve(contacts, previous=previous, **overrides)
        if previous is not None and not result.success:
            result = solver.solve(contacts, **overrides)  # fresh: the stream's choice no longer fits
        robot, db = solver.robot, solver.database
        if previous is not None and result.success and result.coherence == 'switched' and not _confirms(
                previous, robot, result):
            # a choice cheaper by the margin, seen once (or one the stream left): the last one held if it is found
            held = solver.solve(contacts, previous=replace(previous, before=None, seen=None),
                                **{**overrides, 'coherence_margin': MARGIN_HOLD})
            if held.success and held.coherence == 'kept':
                choice, before = _choice(robot, result), previous.seen
                seen = None if choice in previous.left else Previous.of(robot, contacts, result, None, db)
                if seen is not None and before is not None and (before.assignment, before.posture) == choice:
                    seen = replace(seen, sightings=before.sightings + 1)
                self.last = replace(Previous.of(robot, contacts, held, previous, db), seen=seen)
                held.stats.setdefault('notes', []).append(
                    'coherence: another choice was cheaper by the margin on this set alone; kept the last one '
                    'until the next set confirms it')
                return held
        self.last = (Previous.of(robot, contacts, result, previous, db)
                     if params.coherence_tolerance > 0 else None)
        return result
