"""Imitation metrics: how closely a solver answers held-out queries the way the demonstrator did.

A *query* is a contact set the examples never saw (given in shuffled order) together with the
demonstrator's own answer to it (an :class:`~grasp_ik_ros.core.example.Example` on the same
contacts). Any method with ``solve(contacts)`` returning an object with ``success``,
``assignment``, ``positions`` and ``stats['time_ms']`` (the tree solver's
:class:`~grasp_ik_ros.core.solver.SolveResult`, the baselines'
:class:`~grasp_ik_ros.evaluation.baselines.BaselineResult`) is scored per query (:func:`score`) and
summarized (:func:`summarize`); every record names its query (``query_id``, the id of the
demonstrator's example), so comparisons can check that methods answered the same queries:

* ``success``: the method claims a solution *and* it passes the robot's validity check
  (:meth:`~grasp_ik_ros.core.robot.Robot.violations`: FK within 1e-6 m, limits, friction, collisions);
  ``claimed_invalid`` counts claims that fail the check (should be 0).
* ``exists``: the demonstrator's answer itself passes the check, which proves a valid solution
  exists; ``success_when_exists`` is the success rate over those queries (a complete method
  scores 1).
* Among the solved queries: ``assignment_match`` (the same finger-to-contact assignment as the
  demonstrator), ``posture_match`` (the same posture class, :meth:`~grasp_ik_ros.core.robot.Robot.posture`;
  for the SCARA elbow up or down), ``top_joint_error`` (the error of the hierarchy's most relevant
  joint, rad or m; median and mean), ``joint_distance`` (RMS over the joints of the
  span-normalized difference, 0..1; median and mean), ``joint_distance_raw`` (plain L2 norm of the
  difference in rad and m, mixed units), ``fk_error_max`` (largest fingertip error, m).
* ``time_ms``: median and p95 of the method's own time.

Where the queries come from: :func:`data_source` picks the simulated demonstrator
(:mod:`grasp_ik_ros.sim.demonstrator`) when it is installed and falls back to
:class:`SyntheticSource` (examples from random configurations, as in the solver tests) otherwise;
``SOURCE`` below switches it in one line. Sweeps (:func:`sweep_params`, :func:`sweep_examples`)
rerun the same queries with one parameter changed. No ROS imports.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import math
import pickle
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from grasp_ik_ros.core.config import DEFAULT_FRICTION
from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.core.database import ExampleDatabase
from grasp_ik_ros.core.example import Example, ExampleSource
from grasp_ik_ros.core.robot import Robot
from grasp_ik_ros.sim.random_grasps import random_grasp

__all__ = [
    'DemonstratorSource',
    'Query',
    'SOURCE',
    'SyntheticSource',
    'data_source',
    'evaluate',
    'make_query',
    'save_pickle',
    'score',
    'summarize',
    'sweep_examples',
    'sweep_params',
]

#: Which data the evaluation uses: 'auto' (the demonstrator when present, else synthetic),
#: 'demonstrator' or 'synthetic'. The one line to switch.
SOURCE = 'auto'


# ---------------------------------------------------------------------------- queries
@dataclass(frozen=True)
class Query:
    """A held-out contact set and the demonstrator's answer to it.

    Attributes:
        contacts: the contacts as the solver gets them (shuffled order).
        assignment: the demonstrator's assignment in the indices of ``contacts``.
        q: the demonstrator's joints (``robot.joint_names`` order).
        exists: the demonstrator's answer passes the validity check (a valid solution exists).
        truth: the demonstrator's :class:`Example` as given.
        object: the object grasped (None for synthetic queries).
        problems: what the check found wrong with the demonstrator's answer (empty if valid).
    """

    contacts: ContactSet
    assignment: tuple[int, ...]
    q: np.ndarray
    exists: bool
    truth: Example
    object: object = None
    problems: tuple[str, ...] = ()

    @property
    def object_class(self) -> str:
        """The object's class ('' when unknown)."""
        cls = getattr(self.object, 'object_class', '') if self.object is not None else ''
        return cls or self.truth.source.object_class


def make_query(robot: Robot, contacts: ContactSet, truth: Example, obj=None,
               friction: float = DEFAULT_FRICTION) -> Query:
    """Build a :class:`Query`, expressing the demonstrator's assignment in the query's contact order.

    The demonstrator's example may list its contacts in another order than ``contacts``; each of
    its fingers is matched to the query contact at the same point (nearest point).

    Args:
        robot: the robot model.
        contacts: the query contact set (shuffled).
        truth: the demonstrator's example on the same contacts.
        obj: the object (optional).
        friction: friction coefficient of the validity check.
    """
    held = truth.contacts.points[list(truth.assignment)]  # (n, 2) point finger i holds
    d = np.linalg.norm(held[:, None, :] - contacts.points[None, :, :], axis=2)
    assignment = tuple(int(j) for j in np.argmin(d, axis=1))
    if sorted(assignment) != list(range(contacts.n)) or float(np.max(np.min(d, axis=1))) > 1e-9:
        raise ValueError('the demonstrator answer does not hold the query contacts: '
                         f'point mismatch {float(np.max(np.min(d, axis=1))):.3g} m')
    q = truth.joint_vector(robot.joint_names)
    problems = tuple(robot.violations(q, contacts, assignment, friction, 1e-6))
    return Query(contacts, assignment, q, not problems, truth, obj, problems)


# ---------------------------------------------------------------------------- data sources
class SyntheticSource:
    """Examples and queries from random configurations (:func:`~grasp_ik_ros.sim.random_grasps.random_grasp`).

    The "demonstrator" here is the random configuration itself: its contacts are the fingertips
    (normals against the pressing directions, no contour, centre of mass at the contacts' mean).
    Good for checking the machinery and the speed; its imitation numbers only say how well the
    tree finds a *known* configuration.

    Args:
        robot: the robot (any finger count).
    """

    name = 'synthetic'

    def __init__(self, robot: Robot):
        """Store the robot."""
        self.robot = robot

    def _make(self, count: int, seed: int, prefix: str) -> list[tuple[ContactSet, Example]]:
        rng = np.random.default_rng(seed)
        n = self.robot.n_fingers
        out = []
        for i in range(count):
            q, in_finger_order = random_grasp(self.robot, rng)
            order = rng.permutation(n)  # contact j is the tip of finger order[j]
            cs = in_finger_order.permuted(order)
            assignment = tuple(int(np.flatnonzero(order == f)[0]) for f in range(n))
            src = ExampleSource(f'{prefix}:{seed}:{i}', object_class=self.robot.posture(q))
            out.append((cs, Example(cs, assignment, self.robot.as_dict(q), src)))
        return out

    def examples(self, count: int, seed: int = 0) -> list[Example]:
        """``count`` examples."""
        return [ex for _, ex in self._make(count, seed, 'synthetic')]

    def queries(self, count: int, seed: int = 1000) -> list[Query]:
        """``count`` held-out queries (contacts shuffled again, apart from the truth's order)."""
        rng = np.random.default_rng(seed + 7)
        out = []
        for cs, ex in self._make(count, seed, 'heldout'):
            shuffled = cs.permuted(rng.permutation(cs.n))
            out.append(make_query(self.robot, shuffled, ex))
        return out


def demonstrator_available() -> bool:
    """True when :mod:`grasp_ik_ros.sim.demonstrator` is installed."""
    return importlib.util.find_spec('grasp_ik_ros.sim.demonstrator') is not None


class DemonstratorSource:
    """Examples and held-out queries from the simulated demonstrator, cached on disk.

    ``Demonstrator(robot, seed).record(count, seed)`` gives the examples and
    ``held_out_queries(count, seed)`` the queries as ``(object, contacts, example)``. Both are
    cached as pickles in ``cache_dir`` under a key made of the count, the seed, the robot's URDF
    source and the demonstrator module's code, so a changed demonstrator is re-run.

    Args:
        robot: the robot model.
        cache_dir: folder of the cache (None: no cache).
        demonstrator_seed: seed of the demonstrator itself.
    """

    name = 'demonstrator'

    def __init__(self, robot: Robot, cache_dir: str | Path | None = None, demonstrator_seed: int = 0):
        """Import the demonstrator (ImportError when it is not installed)."""
        demonstrator = importlib.import_module('grasp_ik_ros.sim.demonstrator')

        self.module = demonstrator
        self.robot = robot
        self.cache_dir = Path(cache_dir) if cache_dir is not None else None
        self.demonstrator_seed = int(demonstrator_seed)
        self._demo = None
        code = Path(demonstrator.__file__).read_bytes()
        robot_src = Path(robot.source).read_bytes() if robot.source and Path(robot.source).is_file() else b''
        self._version = hashlib.sha1(code + robot_src).hexdigest()[:10]
        self.record_seconds: dict[str, float] = {}

    @property
    def demonstrator(self):
        """The demonstrator (made on first use)."""
        if self._demo is None:
            self._demo = self.module.Demonstrator(self.robot, self.demonstrator_seed)
        return self._demo

    def _cached(self, kind: str, count: int, seed: int, make: Callable[[], object]):
        key = f'{kind}_{self.robot.name}_{count}_{seed}_{self._version}'
        path = self.cache_dir / 'cache' / f'{key}.pkl' if self.cache_dir is not None else None
        if path is not None and path.is_file():
            try:
                with path.open('rb') as fh:
                    return pickle.load(fh)
            except Exception:  # noqa: BLE001 - a stale or broken cache is rebuilt
                path.unlink(missing_ok=True)
        t0 = time.perf_counter()
        value = make()
        self.record_seconds[key] = time.perf_counter() - t0
        if path is not None:
            save_pickle(path, value)
        return value

    def examples(self, count: int, seed: int = 0) -> list[Example]:
        """``count`` demonstrated examples (cached)."""
        return list(self._cached('examples', count, seed, lambda: list(self.demonstrator.record(count, seed))))

    def queries(self, count: int, seed: int = 1000) -> list[Query]:
        """``count`` held-out queries with the demonstrator's answers (cached)."""
        raw = self._cached('queries', count, seed, lambda: list(self.demonstrator.held_out_queries(count, seed)))
        return [make_query(self.robot, cs, ex, obj) for obj, cs, ex in raw]


def save_pickle(path: Path, value) -> None:
    """Write ``value`` to ``path`` as a pickle, atomically (a temporary file renamed): no torn file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix('.tmp')
    with tmp.open('wb') as fh:
        pickle.dump(value, fh)
    tmp.replace(path)


def data_source(robot: Robot, cache_dir: str | Path | None = None, source: str | None = None):
    """The data source the evaluation uses (see :data:`SOURCE`).

    Args:
        robot: the robot model.
        cache_dir: cache folder for the demonstrator's recordings.
        source: 'auto', 'demonstrator' or 'synthetic'; None: :data:`SOURCE`.
    """
    choice = source or SOURCE
    if choice == 'synthetic' or (choice == 'auto' and not demonstrator_available()):
        return SyntheticSource(robot)
    return DemonstratorSource(robot, cache_dir)


# ---------------------------------------------------------------------------- scoring
def score(robot: Robot, query: Query, answer, time_ms: float | None = None,
          friction: float = DEFAULT_FRICTION, tol: float = 1e-6) -> dict:
    """Score one answer against the demonstrator's.

    Args:
        robot: the robot model.
        query: the query.
        answer: the method's result (``success``, ``assignment``, ``positions``, ``stats``).
        time_ms: the time to report; default ``answer.stats['time_ms']``.
        friction: friction coefficient of the validity check.
        tol: fingertip tolerance of the validity check (m).

    Returns:
        A flat dict (see the module docstring); metric fields are None when the answer failed.
    """
    if time_ms is None:
        time_ms = float(getattr(answer, 'stats', {}).get('time_ms', float('nan')))
    rec = {'exists': bool(query.exists), 'claimed': bool(answer.success), 'success': False,
           'time_ms': float(time_ms), 'assignment_match': None, 'posture_match': None, 'top_joint_error': None,
           'joint_distance': None, 'joint_distance_raw': None, 'fk_error': None,
           'object_class': query.object_class, 'query_id': query.truth.source.id}
    if not answer.success:
        return rec
    q = np.asarray(answer.positions, dtype=float)
    assignment = tuple(int(a) for a in answer.assignment)
    problems = robot.violations(q, query.contacts, assignment, friction, tol)
    rec['claimed_invalid'] = bool(problems)
    if problems:
        return rec
    span = np.maximum(robot.upper - robot.lower, 1e-12)
    diff = q - query.q
    tips = robot.fingertips(q).points
    top = robot.index(robot.hierarchy[0])
    rec.update(
        success=True,
        assignment_match=assignment == tuple(query.assignment),
        posture_match=robot.posture(q) == robot.posture(query.q),
        top_joint_error=float(abs(diff[top])),
        joint_distance=float(np.sqrt(np.mean((diff / span) ** 2))),
        joint_distance_raw=float(np.linalg.norm(diff)),
        fk_error=float(np.max(np.linalg.norm(tips - query.contacts.points[list(assignment)], axis=1))),
    )
    return rec


def _rate(values) -> float | None:
    vals = [bool(v) for v in values if v is not None]
    return float(np.mean(vals)) if vals else None


def _stat(values, fn) -> float | None:
    vals = [float(v) for v in values if v is not None]
    return float(fn(vals)) if vals else None


def summarize(records: Sequence[dict]) -> dict:
    """Aggregate :func:`score` records (rates in [0, 1], None when undefined).

    Returns:
        ``queries``, ``exists``, ``success_rate``, ``success_when_exists``, ``claimed_invalid``,
        ``assignment_match``, ``posture_match``, ``top_joint_error_median`` / ``_mean``,
        ``joint_distance_median`` / ``_mean``, ``joint_distance_raw_median``, ``fk_error_max``,
        ``time_ms_median``, ``time_ms_p95``.
    """
    recs = list(records)
    ok = [r for r in recs if r['success']]
    exist = [r for r in recs if r['exists']]
    times = [r['time_ms'] for r in recs if r['time_ms'] is not None and math.isfinite(r['time_ms'])]
    return {
        'queries': len(recs),
        'exists': int(sum(r['exists'] for r in recs)),
        'solved': len(ok),
        'success_rate': _rate([r['success'] for r in recs]),
        'success_when_exists': _rate([r['success'] for r in exist]),
        'claimed_invalid': int(sum(bool(r.get('claimed_invalid')) for r in recs)),
        'assignment_match': _rate([r['assignment_match'] for r in ok]),
        'posture_match': _rate([r['posture_match'] for r in ok]),
        'top_joint_error_median': _stat([r['top_joint_error'] for r in ok], np.median),
        'top_joint_error_mean': _stat([r['top_joint_error'] for r in ok], np.mean),
        'joint_distance_median': _stat([r['joint_distance'] for r in ok], np.median),
        'joint_distance_mean': _stat([r['joint_distance'] for r in ok], np.mean),
        'joint_distance_raw_median': _stat([r['joint_distance_raw'] for r in ok], np.median),
        'fk_error_max': _stat([r['fk_error'] for r in ok], np.max),
        'time_ms_median': _stat(times, np.median),
        'time_ms_p95': _stat(times, lambda v: np.percentile(v, 95)),
    }


@dataclass
class Evaluation:
    """Scored answers of one method on a list of queries.

    Attributes:
        name: the method's name.
        records: one :func:`score` dict per query (same order as the queries).
        results: the raw answers.
        summary: :func:`summarize` of the records.
    """

    name: str
    records: list[dict] = field(default_factory=list)
    results: list = field(default_factory=list)
    summary: dict = field(default_factory=dict)


def evaluate(robot: Robot, solve: Callable[[ContactSet], object], queries: Iterable[Query], name: str = '',
             friction: float = DEFAULT_FRICTION, keep_results: bool = False) -> Evaluation:
    """Run a method on every query and score it.

    Args:
        robot: the robot model.
        solve: ``contacts -> result`` (e.g. ``solver.solve`` or ``baseline.solve``).
        queries: the queries.
        name: the method's name.
        friction: friction coefficient of the validity check.
        keep_results: keep the raw results in :attr:`Evaluation.results`.

    Returns:
        An :class:`Evaluation` (time: the result's ``stats['time_ms']`` if it has one, else the
        wall time of the call).
    """
    ev = Evaluation(name)
    for query in queries:
        t0 = time.perf_counter()
        res = solve(query.contacts)
        wall = (time.perf_counter() - t0) * 1e3
        t = getattr(res, 'stats', {}).get('time_ms', wall)
        ev.records.append(score(robot, query, res, t, friction))
        if keep_results:
            ev.results.append(res)
    ev.summary = summarize(ev.records)
    return ev


def sweep_params(robot: Robot, solver, queries: Sequence[Query], param: str, values: Sequence,
                 **fixed) -> list[dict]:
    """Rerun the solver on the same queries with one parameter changed.

    Args:
        robot: the robot model.
        solver: a :class:`~grasp_ik_ros.core.solver.GraspSolver`.
        queries: the queries.
        param: a :class:`~grasp_ik_ros.core.solver.SolverParams` field (e.g. ``'alpha'``).
        values: the values to try.
        **fixed: further parameters held fixed for the whole sweep (e.g. ``mode='hybrid'``).

    Returns:
        One dict per value: ``{param: value, **summary, 'nodes_median': ...}``.
    """
    out = []
    for v in values:
        s = solver.with_params(**{param: v}, **fixed)
        ev = evaluate(robot, s.solve, queries, f'{param}={v}', keep_results=True)
        nodes = [r.stats.get('nodes') for r in ev.results if r.stats.get('nodes') is not None]
        row = {param: v, **ev.summary, 'nodes_median': float(np.median(nodes)) if nodes else None}
        out.append(row)
    return out


def sweep_examples(robot: Robot, pool: Sequence[Example], sizes: Sequence[int], queries: Sequence[Query],
                   params=None, seed: int = 0) -> list[dict]:
    """Rerun the solver with databases of different sizes (random subsets of ``pool``).

    Args:
        robot: the robot model.
        pool: the examples to draw from (at least ``max(sizes)``).
        sizes: database sizes.
        queries: the queries.
        params: :class:`~grasp_ik_ros.core.solver.SolverParams` (default ones); T is capped at the size.
        seed: seed of the subsets (nested: each subset contains the smaller ones).

    Returns:
        One dict per size: ``{'examples': size, **summary}``.
    """
    from dataclasses import replace

    from grasp_ik_ros.core.config import SolverParams
    from grasp_ik_ros.core.solver import GraspSolver

    params = params or SolverParams()
    order = np.random.default_rng(seed).permutation(len(pool))
    out = []
    for size in sizes:
        if size > len(pool):
            continue
        db = ExampleDatabase([pool[i] for i in order[:size]], joint_names=robot.joint_names)
        p = replace(params, examples_count=min(params.examples_count, size))
        solver = GraspSolver(robot, db, p)
        ev = evaluate(robot, solver.solve, queries, f'examples={size}')
        out.append({'examples': int(size), **ev.summary})
    return out
