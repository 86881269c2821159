"""Parameter sections: alpha, T, R and the joint hierarchy (``sweeps``), the number of examples (``examples``).

The sweeps run the default mode; the hierarchy and the examples sweeps also the paper's choice,
and the R sweep every mode (its times feed the scale plot).
"""

from __future__ import annotations

import time

import numpy as np

from grasp_ik_ros.bench.context import BenchContext
from grasp_ik_ros.bench.methods import DEFAULT_MODE, PAPER_CHOICE, TREE_MODES
from grasp_ik_ros.core.robot import Robot
from grasp_ik_ros.core.solver import GraspSolver
from grasp_ik_ros.evaluation.imitation import evaluate, sweep_examples, sweep_params

#: The name of the robot's own hierarchy in the hierarchy sweep.
ROBOT_HIERARCHY = "robot's own"


def posture_joint(robot: Robot, joint_vectors) -> tuple[str | None, float]:
    """The joint whose value alone best separates the postures of some joint vectors.

    A threshold on one joint's value splits the vectors into the most common posture and the
    others; the joint whose best threshold classifies the most vectors rightly is returned, with
    that share (None when the vectors have a single posture).

    Args:
        robot: the robot (its :meth:`~grasp_ik_ros.core.robot.Robot.posture`).
        joint_vectors: (N, m) joint vectors, ``robot.joint_names`` order.
    """
    q = np.asarray(joint_vectors, dtype=float)
    postures = [robot.posture(v) for v in q]
    common = max(set(postures), key=postures.count) if postures else None
    if common is None or postures.count(common) == len(postures):
        return None, 0.0
    is_common = np.array([p == common for p in postures])
    best, share = None, -1.0
    for j, name in enumerate(robot.joint_names):
        order = np.argsort(q[:, j], kind='stable')
        below = np.concatenate([[0], np.cumsum(is_common[order])])  # common ones among the k lowest
        k = np.arange(len(order) + 1)
        right = below + (len(order) - k) - (below[-1] - below)  # common below the cut, others above
        s = float(max(right.max(), (len(order) - right).max()) / len(order))
        if s > share + 1e-12:
            best, share = name, s
    return best, share


def hierarchy_variants(robot: Robot, joint_vectors) -> tuple[dict[str, list[str]], dict]:
    """The robot's hierarchy and the same with the posture-deciding joint one level higher.

    In a hierarchy where the joint above the posture joint is chosen first (by its value nearest
    the kept example's), the posture is decided at that level; swapping the two lets the posture
    joint's own value decide.

    Returns:
        ``({name: hierarchy}, facts)`` with ``facts``: ``posture_joint``, its separation share,
        ``above`` (the joint it is swapped with), the variant's name.
    """
    h = list(robot.hierarchy)
    joint, share = posture_joint(robot, joint_vectors)
    variants = {ROBOT_HIERARCHY: h}
    facts = {'posture_joint': joint, 'separation': share, 'above': None, 'variant': None}
    if joint is not None and h.index(joint) > 0:
        i = h.index(joint)
        alt = list(h)
        alt[i - 1], alt[i] = alt[i], alt[i - 1]
        name = f'{joint}_before_{h[i - 1]}'
        variants[name] = alt
        facts.update(above=h[i - 1], variant=name)
    return variants, facts


def _hierarchy_sweep(bench: BenchContext, queries) -> dict:
    variants, facts = hierarchy_variants(bench.robot, bench.db.joints)
    rows = []
    for name, hierarchy in variants.items():
        robot = bench.robot.with_hierarchy(hierarchy)
        for mode in (DEFAULT_MODE, PAPER_CHOICE, 'full'):
            solver = GraspSolver(robot, bench.db, bench.params.replaced(mode=mode))
            ev = evaluate(robot, solver.solve, queries, f'{name}/{mode}')
            rows.append({'hierarchy': name, 'order': hierarchy, 'mode': mode, **ev.summary})
    return {**facts, 'rows': rows}


def section_sweeps(bench: BenchContext) -> dict:
    """alpha, T and R (the default mode) on the same queries; R for every mode; the hierarchy."""
    queries = bench.queries[: bench.cfg['sweep_queries']]
    solver = bench.solver_with(mode=DEFAULT_MODE)
    out = {'queries': len(queries), 'mode': DEFAULT_MODE}
    out['alpha'] = sweep_params(bench.robot, solver, queries, 'alpha', bench.cfg['alpha'])
    ts = [t for t in bench.cfg['T'] if t <= len(bench.db)]
    out['T'] = sweep_params(bench.robot, solver, queries, 'examples_count', ts)
    out['R'] = sweep_params(bench.robot, solver, queries, 'resolution', bench.cfg['R'])
    half = queries[: max(5, len(queries) // 2)]
    for mode in TREE_MODES[1:]:
        values = [r for r in bench.cfg['R'] if mode != 'full' or r <= 100]
        out[f'R_{mode}'] = sweep_params(bench.robot, solver, half, 'resolution', values, mode=mode)
    out['hierarchy'] = _hierarchy_sweep(bench, queries)
    return out


def section_examples(bench: BenchContext) -> dict:
    """The number of examples: imitation and time (nested random subsets of one recording)."""
    sizes = bench.cfg['examples']
    t0 = time.perf_counter()
    pool = bench.pool(max(sizes))
    rec = time.perf_counter() - t0
    queries = bench.queries[: bench.cfg['sweep_queries']]
    rows = {mode: sweep_examples(bench.robot, pool, sizes, queries, bench.params.replaced(mode=mode))
            for mode in (DEFAULT_MODE, PAPER_CHOICE)}
    return {'queries': len(queries), 'pool': len(pool), 'record_seconds': rec, 'rows': rows[DEFAULT_MODE],
            'mode': DEFAULT_MODE, 'by_mode': rows}
