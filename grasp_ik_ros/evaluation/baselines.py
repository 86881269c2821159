"""Baselines the tree solver is measured against (issue 6; the paper's Sec. III).

* :class:`JacobianBaseline`: the iterative route the paper argues against. Damped least squares
  (DLS, Levenberg-Marquardt style) on the stacked ``dn x m`` Jacobian of all fingertip positions
  with respect to the ``m`` joints, joint limits by clamping, run for every one of the ``n!``
  finger assignments from several seeds: ``k`` random configurations and, optionally, the
  nearest example's joints. A run succeeds when every fingertip is within ``tol`` (1e-6 m) of its
  contact *and* the robot's validity check (:meth:`~grasp_ik_ros.core.robot.Robot.violations`)
  is empty (limits, friction cones, collisions): the iteration itself knows only about positions
  and limits, which is the point the paper makes. Among the valid runs, the answer is the first
  one (``pick='first'``: no redundancy resolution at all) or the one closest in joint space to the nearest example
  (``pick='closest'``: the imitation criterion bolted on).
* :class:`NearestCopyBaseline`: the trivial imitation. Copy the nearest example's assignment
  (its best ordering of the query's contacts) and joints, then take the closest valid solution
  to them: DLS from the example's joints with that assignment; when that does not give a valid
  grasp, the leaf of the full IK tree (resolution R) of that assignment nearest to the example's
  joints; when that assignment is infeasible, the nearest leaf of any assignment.

Both return a :class:`BaselineResult`, which has the fields of
:class:`~grasp_ik_ros.core.solver.SolveResult` the evaluation reads (``success``, ``assignment``,
``positions``, ``max_error``, ``stats['time_ms']``). The Jacobian is the robot's
(:meth:`~grasp_ik_ros.core.robot.Robot.fingertip_jacobian`). No ROS imports.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from grasp_ik_ros.core.config import DEFAULT_FRICTION
from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.core.database import ExampleDatabase
from grasp_ik_ros.core.robot import Robot, all_assignments
from grasp_ik_ros.core.tree import IKTree
from grasp_ik_ros.errors import InvalidParameterError

__all__ = [
    'BaselineResult',
    'DLSRun',
    'JacobianBaseline',
    'NearestCopyBaseline',
    'dls',
    'joint_distance',
]


@dataclass
class DLSRun:
    """Outcome of a batch of DLS runs (one row per run).

    Attributes:
        q: ``(B, m)`` final joints (within the limits).
        error: ``(B,)`` largest fingertip-to-target distance (m).
        converged: ``(B,)`` error <= tol.
        iterations: ``(B,)`` iterations used.
    """

    q: np.ndarray
    error: np.ndarray
    converged: np.ndarray
    iterations: np.ndarray


def _dls_step(jac, e, lam, eye):
    jjt = jac @ np.swapaxes(jac, 1, 2) + (lam * lam)[:, None, None] * eye
    try:
        y = np.linalg.solve(jjt, e[..., None])[..., 0]
    except np.linalg.LinAlgError:  # a singular row (lambda tiny at a singular configuration)
        y = np.einsum('bij,bj->bi', np.linalg.pinv(jjt), e)
    return np.einsum('bji,bj->bi', jac, y)


def dls(robot: Robot, targets, q0, tol: float = 1e-6, max_iters: int = 200, damping: float = 1e-2,
        min_damping: float = 1e-4, max_damping: float = 1e6, active_set: bool = True) -> DLSRun:
    """Damped least squares for all fingertips at once, batched over independent runs.

    Each step is ``dq = J^T (J J^T + lambda^2 I)^-1 e`` with ``e`` the stacked fingertip errors,
    followed by clamping to the joint limits. A step that does not reduce ``|e|`` is rejected and
    lambda grows 4x; an accepted one halves it (Levenberg-Marquardt), so the iteration is robust
    far from a solution and converges fast near one. A run stops when its largest fingertip error
    is within ``tol``, after ``max_iters`` steps, or when lambda exceeds ``max_damping`` (stuck
    against a limit or in a local minimum).

    Args:
        robot: the robot model.
        targets: ``(B, n, d)`` target of every fingertip (finger order).
        q0: ``(B, m)`` seeds (clamped to the limits first).
        tol: convergence threshold on the largest fingertip error (m).
        max_iters: step limit.
        damping: initial lambda.
        min_damping: lambda never falls below this (keeps ``J J^T + lambda^2 I`` well conditioned
            at singular configurations and when ``2n > m``).
        max_damping: lambda above this stops the run.
        active_set: when a joint sits at a limit and the step pushes it further out, drop its
            Jacobian column and re-solve (the other joints then do the work instead of the clamp
            eating the step); False: plain clamping.

    Returns:
        A :class:`DLSRun`.
    """
    lo, hi = robot.lower, robot.upper
    q = np.clip(np.array(q0, dtype=float, copy=True), lo, hi)
    targets = np.asarray(targets, dtype=float)
    b = q.shape[0]
    n2 = targets.shape[1] * targets.shape[2]
    eye = np.eye(n2)
    lam = np.full(b, float(damping))
    iters = np.zeros(b, dtype=int)
    tips, jac = robot.fingertip_jacobian(q)
    e = (targets - tips).reshape(b, n2)
    err2 = np.sum(e * e, axis=1)
    tip_err = np.linalg.norm(targets - tips, axis=-1).max(axis=-1)
    active = tip_err > tol
    for _ in range(max_iters):
        idx = np.flatnonzero(active)
        if idx.size == 0:
            break
        ja, ea, la = jac[idx], e[idx], lam[idx]
        step = _dls_step(ja, ea, la, eye)
        if active_set:  # freeze joints at a limit that the step pushes outwards, and re-solve
            qa = q[idx]
            blocked = ((qa <= lo + 1e-12) & (step < 0)) | ((qa >= hi - 1e-12) & (step > 0))
            if blocked.any():
                rows = blocked.any(axis=1)
                jb = np.where(blocked[rows][:, None, :], 0.0, ja[rows])
                step[rows] = _dls_step(jb, ea[rows], la[rows], eye)
        q_new = np.clip(q[idx] + step, lo, hi)
        tips_new, jac_new = robot.fingertip_jacobian(q_new)
        e_new = (targets[idx] - tips_new).reshape(idx.size, n2)
        err2_new = np.sum(e_new * e_new, axis=1)
        iters[idx] += 1
        better = err2_new < err2[idx]
        acc = idx[better]
        q[acc], jac[acc], e[acc], err2[acc] = q_new[better], jac_new[better], e_new[better], err2_new[better]
        tip_err[acc] = np.linalg.norm(targets[acc] - tips_new[better], axis=-1).max(axis=-1)
        lam[acc] = np.maximum(lam[acc] * 0.5, min_damping)
        rej = idx[~better]
        lam[rej] *= 4.0
        active = (tip_err > tol) & (lam <= max_damping)
    return DLSRun(q, tip_err, tip_err <= tol, iters)


def joint_distance(robot: Robot, q, q_ref) -> np.ndarray:
    """RMS over the joints of the span-normalized difference (0 = same, 1 = a whole range apart).

    Args:
        robot: the robot model (for the joint ranges).
        q: ``(..., m)`` joint vectors.
        q_ref: ``(..., m)`` reference joint vectors (broadcast).

    Returns:
        ``(...)`` distances.
    """
    span = np.maximum(robot.upper - robot.lower, 1e-12)
    d = (np.asarray(q, dtype=float) - np.asarray(q_ref, dtype=float)) / span
    return np.sqrt(np.mean(d * d, axis=-1))


@dataclass
class BaselineResult:
    """A baseline's answer to one contact set (the fields the evaluation reads, as SolveResult).

    Attributes:
        success: a valid grasp was found (verified by forward kinematics and violations).
        reason: why not ('' on success).
        assignment: ``assignment[i]`` = contact held by finger i.
        joint_names: the robot's joints.
        positions: joint values, same order.
        max_error: largest fingertip-to-contact distance (m).
        stats: ``time_ms`` and method-specific counts.
        method: the baseline's name.
    """

    success: bool
    reason: str = ''
    assignment: tuple[int, ...] | None = None
    joint_names: tuple[str, ...] = ()
    positions: tuple[float, ...] = ()
    max_error: float = float('nan')
    stats: dict = field(default_factory=dict)
    method: str = ''

    @property
    def joints(self) -> dict[str, float]:
        """Joint name to value."""
        return dict(zip(self.joint_names, self.positions))


def _tip_error(robot, q, contacts, assignment) -> float:
    pts = contacts.points[list(assignment)]
    return float(np.max(np.linalg.norm(robot.fingertips(q).points - pts, axis=1)))


class JacobianBaseline:
    """Stacked-Jacobian DLS over every assignment and several seeds (see the module docstring).

    Args:
        robot: the robot model.
        database: the examples (for the nearest example's joints); None: random seeds only.
        seeds: k, random seed configurations per assignment.
        use_example: also seed every assignment from the nearest example's joints.
        pick: ``'first'`` (first valid run, assignments in tree order, the example seed first) or
            ``'closest'`` (valid run nearest to the nearest example's joints, :func:`joint_distance`).
        friction: friction coefficient for the validity check.
        tol: fingertip tolerance (m) for convergence and validity.
        max_iters: DLS step limit per run.
        rng_seed: seed of the random seed configurations (drawn afresh for every query, from one
            generator: the same sequence of queries gives the same answers).
    """

    def __init__(self, robot: Robot, database: ExampleDatabase | None = None, seeds: int = 8,
                 use_example: bool = True, pick: str = 'closest', friction: float = DEFAULT_FRICTION,
                 tol: float = 1e-6, max_iters: int = 200, rng_seed: int = 0):
        """Check the parameters."""
        if pick not in ('first', 'closest'):
            raise InvalidParameterError(f"pick must be 'first' or 'closest', got {pick!r}")
        if seeds < 0 or (seeds == 0 and not (use_example and database is not None)):
            raise InvalidParameterError('give at least one seed: seeds >= 1, or use_example with a database')
        if pick == 'closest' and database is None:
            raise InvalidParameterError("pick='closest' needs a database (the nearest example's joints)")
        self.robot = robot
        self.database = database
        self.seeds = int(seeds)
        self.use_example = bool(use_example and database is not None)
        self.pick = pick
        self.friction = float(friction)
        self.tol = float(tol)
        self.max_iters = int(max_iters)
        self.rng = np.random.default_rng(rng_seed)
        self.name = f'dls_{"example+" if self.use_example else ""}{self.seeds}random_{pick}'

    def _random(self, k: int) -> np.ndarray:
        return self.rng.uniform(self.robot.lower, self.robot.upper, (k, len(self.robot.joints)))

    def solve(self, contacts: ContactSet) -> BaselineResult:
        """Solve one contact set (contacts in any order).

        Returns:
            A :class:`BaselineResult`; ``stats`` has ``time_ms``, ``runs``, ``converged``
            (runs within tol), ``valid`` (converged and no violation), ``valid_assignments``,
            ``valid_from_example`` / ``valid_from_random`` (valid runs per seed kind),
            ``iterations_median`` and ``converged_invalid`` (converged runs that a friction cone,
            a limit or a collision rules out).
        """
        t0 = time.perf_counter()
        r = self.robot
        contacts.require_count(r.n_fingers)
        perms = all_assignments(r.n_fingers)
        q_ex = None
        if self.database is not None:
            nb = self.database.nearest(contacts, 1)[0]
            q_ex = self.database.joints[nb.index]
        seeds = []
        kinds = []
        if self.use_example:
            seeds.append(q_ex[None])
            kinds.append('example')
        if self.seeds:
            seeds.append(self._random(self.seeds))
            kinds.extend(['random'] * self.seeds)
        seed_block = np.concatenate(seeds, axis=0)
        s = seed_block.shape[0]
        q0 = np.tile(seed_block, (len(perms), 1))
        rows_perm = np.repeat(np.arange(len(perms)), s)
        rows_kind = np.tile(np.array(kinds), len(perms))
        targets = contacts.points[np.array(perms)][rows_perm]
        run = dls(r, targets, q0, tol=self.tol, max_iters=self.max_iters)
        valid = np.zeros(len(q0), dtype=bool)
        for i in np.flatnonzero(run.converged):
            valid[i] = not r.violations(run.q[i], contacts, perms[rows_perm[i]], self.friction, self.tol)
        stats = {
            'runs': int(len(q0)),
            'converged': int(run.converged.sum()),
            'valid': int(valid.sum()),
            'converged_invalid': int((run.converged & ~valid).sum()),
            'valid_assignments': int(len(set(rows_perm[valid].tolist()))),
            'valid_from_example': int((valid & (rows_kind == 'example')).sum()),
            'valid_from_random': int((valid & (rows_kind == 'random')).sum()),
            'iterations_median': float(np.median(run.iterations)),
        }
        if not valid.any():
            stats['time_ms'] = (time.perf_counter() - t0) * 1e3
            why = 'no run converged' if not run.converged.any() else (
                'every converged run breaks a friction cone, a limit or collides')
            return BaselineResult(False, why, joint_names=r.joint_names, stats=stats, method=self.name)
        cand = np.flatnonzero(valid)
        if self.pick == 'closest':
            best = int(cand[np.argmin(joint_distance(r, run.q[cand], q_ex))])
        else:
            best = int(cand[0])
        assignment = perms[rows_perm[best]]
        q = run.q[best]
        stats['time_ms'] = (time.perf_counter() - t0) * 1e3
        return BaselineResult(True, '', assignment, r.joint_names, tuple(float(v) for v in q),
                              _tip_error(r, q, contacts, assignment), stats, self.name)


def _leaf_solutions(tree: IKTree, assignment: tuple[int, ...]) -> np.ndarray:
    """Joint vectors of every leaf of the full tree below one assignment, ``(L, m)``."""
    node = tree.root
    for c in assignment[: tree.n - 1]:
        node = next((k for k in tree.children(node) if k.value == c), None)
        if node is None:
            return np.zeros((0, len(tree.robot.joints)))
    sols = [tree.solution(leaf) for leaf in tree.leaves(node)]
    return np.array(sols).reshape(-1, len(tree.robot.joints))


class NearestCopyBaseline:
    """Copy the nearest example, then the closest valid solution to it (see the module docstring).

    Args:
        robot: the robot model.
        database: the examples.
        resolution: R of the full IK tree used when DLS from the example's joints fails.
        friction: friction coefficient (validity check and the tree's partial IK).
        tol: fingertip tolerance (m).
        max_iters: DLS step limit.
    """

    name = 'nearest_copy'

    def __init__(self, robot: Robot, database: ExampleDatabase, resolution: int = 20,
                 friction: float = DEFAULT_FRICTION, tol: float = 1e-6, max_iters: int = 200):
        """Set up the partial IK for the fallback."""
        if database is None:
            raise InvalidParameterError('the nearest-copy baseline needs an example database')
        self.robot = robot
        self.database = database
        self.resolution = int(resolution)
        self.friction = float(friction)
        self.tol = float(tol)
        self.max_iters = int(max_iters)
        self.ik = robot.partial_ik(self.friction)

    def solve(self, contacts: ContactSet) -> BaselineResult:
        """Solve one contact set.

        Returns:
            A :class:`BaselineResult`; ``stats['stage']`` says how the answer was found:
            ``'dls'`` (DLS from the example's joints with its assignment), ``'tree_same_assignment'``
            or ``'tree_any_assignment'`` (the nearest leaf of the full tree), and
            ``stats['copied_assignment']`` whether the answer keeps the example's assignment.
        """
        t0 = time.perf_counter()
        r = self.robot
        contacts.require_count(r.n_fingers)
        nb = self.database.nearest(contacts, 1)[0]
        assignment = tuple(int(c) for c in nb.ordering)
        q_ex = self.database.joints[nb.index]
        stats = {'example_index': int(nb.index), 'd_F': float(nb.distance)}
        run = dls(r, contacts.points[list(assignment)][None], q_ex[None], tol=self.tol, max_iters=self.max_iters)
        stats['dls_iterations'] = int(run.iterations[0])
        q = run.q[0]
        if run.converged[0] and not r.violations(q, contacts, assignment, self.friction, self.tol):
            stage = 'dls'
        else:
            tree = IKTree(self.ik, contacts, self.resolution)
            feasible = tree.feasible_assignments
            stage = None
            for name, pool in (('tree_same_assignment', [a for a in feasible if a == assignment]),
                               ('tree_any_assignment', feasible)):
                if not pool:
                    continue
                best = None
                for a in pool:
                    sols = _leaf_solutions(tree, a)
                    if len(sols) == 0:
                        continue
                    d = joint_distance(r, sols, q_ex)
                    i = int(np.argmin(d))
                    if best is None or d[i] < best[0]:
                        best = (float(d[i]), a, sols[i])
                if best is not None:
                    stage, assignment, q = name, best[1], best[2]
                    break
            if stage is None:
                stats['stage'] = 'none'
                stats['time_ms'] = (time.perf_counter() - t0) * 1e3
                return BaselineResult(False, 'no valid solution near the example (no feasible assignment)',
                                      joint_names=r.joint_names, stats=stats, method=self.name)
        stats['stage'] = stage
        stats['copied_assignment'] = bool(assignment == tuple(int(c) for c in nb.ordering))
        ok = not r.violations(q, contacts, assignment, self.friction, self.tol)
        stats['time_ms'] = (time.perf_counter() - t0) * 1e3
        if not ok:  # pragma: no cover - tree leaves are valid by construction
            return BaselineResult(False, 'the closest solution failed the check', joint_names=r.joint_names,
                                  stats=stats, method=self.name)
        return BaselineResult(True, '', assignment, r.joint_names, tuple(float(v) for v in q),
                              _tip_error(r, q, contacts, assignment), stats, self.name)
