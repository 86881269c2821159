"""Comparing methods: query selections beyond the held-out set, and per-query head-to-head counts.

* :func:`leave_one_out`: each example becomes a query (its contacts shuffled, its own answer
  the truth) against a database of all the *other* examples (:class:`Fold`);
  :func:`evaluate_folds` runs a method on every fold, the method made afresh from each fold's
  database.
* :func:`multi_assignment`: the queries on which a tree solver finds at least two feasible
  finger assignments (``stats['feasible_assignments']``), where the assignment levels of the
  tree have a real choice to make.
* :func:`answered_the_same` checks that several methods' records are of the same queries;
  :func:`head_to_head` counts, query by query, where one method does better than another.

No ROS imports.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from grasp_ik_ros.core.config import DEFAULT_FRICTION
from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.core.database import ExampleDatabase
from grasp_ik_ros.core.example import Example
from grasp_ik_ros.core.robot import Robot
from grasp_ik_ros.evaluation.imitation import Evaluation, Query, make_query, score, summarize

__all__ = [
    'Fold',
    'MultiAssignment',
    'answered_the_same',
    'evaluate_folds',
    'head_to_head',
    'leave_one_out',
    'multi_assignment',
]

#: A method made from a database: ``database -> (contacts -> result)``.
MethodFactory = Callable[[ExampleDatabase], Callable[[ContactSet], object]]


@dataclass(frozen=True)
class Fold:
    """One leave-one-out query and the examples it is solved from.

    Attributes:
        index: the left-out example's place in the examples given.
        query: the left-out example as a query (contacts shuffled).
        database: every example but the left-out one.
    """

    index: int
    query: Query
    database: ExampleDatabase


def leave_one_out(robot: Robot, examples: Sequence[Example], seed: int = 0,
                  friction: float = DEFAULT_FRICTION, count: int | None = None) -> list[Fold]:
    """One :class:`Fold` per example: the example as the query, all the others as the database.

    Args:
        robot: the robot model.
        examples: the examples (at least two).
        seed: seed of the contact shuffles (the query's contact order says nothing of the answer).
        friction: friction coefficient of the validity check of the example's answer.
        count: folds for the first ``count`` examples only (None: every example); each
            database still holds every other example.

    Returns:
        The folds, in the examples' order.
    """
    examples = list(examples)
    if len(examples) < 2:
        raise ValueError(f'leave-one-out needs at least two examples, got {len(examples)}')
    rng = np.random.default_rng(seed)
    folds = []
    for i, example in enumerate(examples[:count]):
        rest = examples[:i] + examples[i + 1:]
        shuffled = example.contacts.permuted(rng.permutation(example.contacts.n))
        query = make_query(robot, shuffled, example, friction=friction)
        database = ExampleDatabase(rest, joint_names=robot.joint_names)
        folds.append(Fold(i, query, database))
    return folds


def evaluate_folds(robot: Robot, factory: MethodFactory, folds: Sequence[Fold], name: str = '',
                   friction: float = DEFAULT_FRICTION, warm_up: bool = True) -> Evaluation:
    """Run a method on every fold, made afresh from the fold's database, and score it.

    Args:
        robot: the robot model.
        factory: ``database -> solve`` (e.g. ``lambda db: GraspSolver(robot, db).solve``).
        folds: the folds.
        name: the method's name.
        friction: friction coefficient of the validity check.
        warm_up: solve the first fold once before timing (imports and caches), not scored.

    Returns:
        An :class:`~grasp_ik_ros.evaluation.imitation.Evaluation`, one record per fold in order
        (time: the result's ``stats['time_ms']``, else the wall time of the call; making the
        method is not timed).
    """
    ev = Evaluation(name)
    if warm_up and folds:
        factory(folds[0].database)(folds[0].query.contacts)
    for fold in folds:
        solve = factory(fold.database)
        t0 = time.perf_counter()
        res = solve(fold.query.contacts)
        wall = (time.perf_counter() - t0) * 1e3
        ev.records.append(score(robot, fold.query, res, getattr(res, 'stats', {}).get('time_ms', wall), friction))
    ev.summary = summarize(ev.records)
    return ev


@dataclass(frozen=True)
class MultiAssignment:
    """The queries with a choice of finger assignment.

    Attributes:
        queries: the queries with at least ``minimum`` feasible assignments, in the given order.
        feasible: the number of feasible assignments of each selected query.
        considered: how many queries were looked at.
        minimum: the threshold used.
    """

    queries: tuple[Query, ...]
    feasible: tuple[int, ...]
    considered: int
    minimum: int


def multi_assignment(queries: Sequence[Query], solve: Callable[[ContactSet], object],
                     minimum: int = 2) -> MultiAssignment:
    """The queries on which a tree solver finds at least ``minimum`` feasible assignments.

    Args:
        queries: the candidates.
        solve: a tree solver's ``solve`` that decides every assignment's feasibility (its results'
            ``stats['feasible_assignments']`` count the assignments with a solution; the paper's
            modes decide all n!, the imitate mode prunes and is refused).
        minimum: the least number of feasible assignments kept (>= 2 for a real choice).

    Returns:
        A :class:`MultiAssignment`.

    Raises:
        ValueError: when a result says that not every assignment was decided
            (``stats['assignments_checked']`` below n!).
    """
    kept, counts = [], []
    for query in queries:
        stats = solve(query.contacts).stats
        checked, total = stats.get('assignments_checked'), math.factorial(query.contacts.n)
        if checked is not None and checked < total:
            raise ValueError(f'the solver decided {checked} of the {total} assignments of a query: '
                             'select with a search that decides them all (heuristic, hybrid, full)')
        feasible = int(stats.get('feasible_assignments') or 0)
        if feasible >= minimum:
            kept.append(query)
            counts.append(feasible)
    return MultiAssignment(tuple(kept), tuple(counts), len(queries), int(minimum))


def answered_the_same(evaluations: Mapping[str, Evaluation] | Sequence[Evaluation]) -> list[str]:
    """The query ids every evaluation answered, in order; ValueError when they differ.

    Args:
        evaluations: evaluations (or a mapping name -> evaluation) whose records carry
            ``query_id`` (:func:`~grasp_ik_ros.evaluation.imitation.score` adds it).
    """
    evs = list(evaluations.values()) if isinstance(evaluations, Mapping) else list(evaluations)
    if not evs:
        return []
    ids = [r['query_id'] for r in evs[0].records]
    for ev in evs[1:]:
        other = [r['query_id'] for r in ev.records]
        if other != ids:
            first = next((i for i, (a, b) in enumerate(zip(ids, other)) if a != b), min(len(ids), len(other)))
            raise ValueError(f'{ev.name!r} answered other queries than {evs[0].name!r} '
                             f'({len(other)} against {len(ids)}, first difference at {first})')
    return ids


def head_to_head(reference: Evaluation, other: Evaluation) -> dict:
    """Query by query, where ``other`` does better or worse than ``reference`` (same queries).

    Returns:
        Counts: ``both_solved``, ``only_reference_solved`` / ``only_other_solved``;
        ``posture_only_other`` / ``posture_only_reference`` (queries where only that method
        matched the demonstrator's posture), the same for ``assignment_*``; among the queries
        both solved, ``closer`` / ``farther`` (other's joint distance lower / higher),
        ``closer_same_outcome`` (closer with the same posture and assignment outcome as the
        reference: the same kind of grasp, nearer), ``top_closer`` (lower top-joint error) and
        ``faster`` (lower time).
    """
    answered_the_same([reference, other])
    pairs = list(zip(reference.records, other.records))
    both = [(a, b) for a, b in pairs if a['success'] and b['success']]

    def only(key: str, first: int) -> int:
        return sum(bool(p[first][key]) and not p[1 - first][key] for p in both)

    def same_outcome(a: dict, b: dict) -> bool:
        return a['posture_match'] == b['posture_match'] and a['assignment_match'] == b['assignment_match']

    closer = [(a, b) for a, b in both if b['joint_distance'] < a['joint_distance'] - 1e-9]
    return {
        'queries': len(pairs), 'both_solved': len(both),
        'only_reference_solved': sum(a['success'] and not b['success'] for a, b in pairs),
        'only_other_solved': sum(b['success'] and not a['success'] for a, b in pairs),
        'posture_only_other': only('posture_match', 1), 'posture_only_reference': only('posture_match', 0),
        'assignment_only_other': only('assignment_match', 1),
        'assignment_only_reference': only('assignment_match', 0),
        'closer': len(closer), 'closer_same_outcome': sum(same_outcome(a, b) for a, b in closer),
        'farther': sum(b['joint_distance'] > a['joint_distance'] + 1e-9 for a, b in both),
        'top_closer': sum(b['top_joint_error'] < a['top_joint_error'] - 1e-9 for a, b in both),
        'faster': sum(b['time_ms'] < a['time_ms'] for a, b in pairs),
    }
