#!/usr/bin/env python3
"""The preference model against off-the-shelf learners: scikit-learn's decision tree and random forest.

For each habit profile of ``bench.preferences`` (the same recordings, cached in ``--cache``), the
posture class of every held-out query is predicted without IK by: the preference model
(``GraspSolver.preferences``, the examples as a bag gives them: no ``extra``), a decision tree on
the same descriptor groups (its depth chosen by leave-one-out on the examples), a random forest
(200 trees) and the examples' majority. The learners get every descriptor group but the paper's
features (``core/preferences/descriptors.py``); neither they nor the model see the query's object
class. Printed: matches over all held-out queries (not only those with two feasible postures, as
in bench.preferences), per profile, then the means of the design and the held-out profiles.

scikit-learn is not a dependency of the package: ``pip install scikit-learn==1.9.1`` to run this::

    .venv/bin/python scripts/generic_learners.py --robots scara panda
"""

from __future__ import annotations

import argparse
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np

from grasp_ik_ros.bench import preferences as bench
from grasp_ik_ros.core.config import SolverParams
from grasp_ik_ros.core.database import ExampleDatabase
from grasp_ik_ros.core.preferences import GROUPS, describe
from grasp_ik_ros.core.solver import GraspSolver
from grasp_ik_ros.sim.profiles import PROFILES

#: The descriptor groups the learners get (the paper's features are the model's own distance).
LEARNER_GROUPS = tuple(g for g in GROUPS if g != 'features')
#: Tree depths leave-one-out chooses from.
DEPTHS = (1, 2, 3, 4, 6, None)


def columns(contacts) -> np.ndarray:
    """A contact set's descriptors as one row (missing values 0)."""
    d = describe(contacts, groups=LEARNER_GROUPS)
    return np.concatenate([np.where(d.masks[g], d.values[g], 0.0) for g in LEARNER_GROUPS])


def compare(robot, profile, cache: Path) -> dict:
    """One profile's matches: ``{'queries', 'model', 'tree', 'forest', 'majority', 'depth'}``."""
    from sklearn.ensemble import RandomForestClassifier
    from sklearn.model_selection import LeaveOneOut, cross_val_score
    from sklearn.tree import DecisionTreeClassifier

    data = bench.recorded(robot, profile, bench.COUNTS[profile.robot], cache)
    plain = [type(e)(e.contacts, e.assignment, dict(e.joints), e.source, {}) for e in data['examples']]
    solver = GraspSolver(robot, ExampleDatabase(plain, joint_names=robot.joint_names),
                         SolverParams().replaced(mode='imitate'))

    def posture(joints: dict) -> str:
        return robot.posture(np.array([joints[j] for j in robot.joint_names]))

    x_ex = np.array([columns(e.contacts) for e in plain])
    y_ex = np.array([posture(e.joints) for e in plain])
    queries = [replace(h.contacts, meta={}) for h in data['held']]
    x_q = np.array([columns(c) for c in queries])
    y_q = np.array([posture(h.example.joints) for h in data['held']])
    model = np.array([str(solver.preferences(c).posture) for c in queries])
    scores = {d: cross_val_score(DecisionTreeClassifier(max_depth=d, random_state=0), x_ex, y_ex,
                                 cv=LeaveOneOut()).mean() for d in DEPTHS}
    depth = max(DEPTHS, key=lambda d: (scores[d], -DEPTHS.index(d)))  # the shallowest of the best
    tree = DecisionTreeClassifier(max_depth=depth, random_state=0).fit(x_ex, y_ex)
    forest = RandomForestClassifier(n_estimators=200, random_state=0).fit(x_ex, y_ex)
    values, counts = np.unique(y_ex, return_counts=True)
    return {'queries': len(y_q), 'model': int(np.sum(model == y_q)), 'tree': int(np.sum(tree.predict(x_q) == y_q)),
            'forest': int(np.sum(forest.predict(x_q) == y_q)),
            'majority': int(np.sum(y_q == values[np.argmax(counts)])), 'depth': depth}


def main(argv=None) -> int:
    """Command line (module docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--robots', nargs='+', default=['scara', 'panda', 'ur5_allegro'])
    parser.add_argument('--cache', default='bench_results/cache/preferences', help="bench.preferences' recordings")
    args = parser.parse_args(argv)
    warnings.filterwarnings('ignore')
    names = ('model', 'tree', 'forest', 'majority')
    print(f'{"profile":<30}{"set":<10}{"queries":>8}' + ''.join(f'{n:>10}' for n in names) + '  tree depth')
    means: dict = {}
    for name in args.robots:
        robot = bench.make_robot(name)
        for profile in (p for p in PROFILES if p.robot == name):
            r = compare(robot, profile, Path(args.cache))
            kind = 'held-out' if profile.held_out else 'design'
            print(f'{profile.name:<30}{kind:<10}{r["queries"]:>8}' + ''.join(f'{r[n]:>10}' for n in names)
                  + f'  {r["depth"]}', flush=True)
            for n in names:
                means.setdefault((name, kind), {}).setdefault(n, []).append(r[n] / r['queries'])
    for (name, kind), row in means.items():
        print(f'{name + " " + kind + " mean":<48}' + ''.join(f'{100 * np.mean(row[n]):>9.1f}%' for n in names))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
