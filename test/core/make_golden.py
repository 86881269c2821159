"""Write test/core/data/golden_answers.json: the solver's answers before a refactor (see test_golden.py).

Run from the project root: ``.venv/bin/python test/core/make_golden.py``. Inputs (the bench's 30 held-out
queries and the 50 shipped examples for leave-one-out) are stored as contact dictionaries, and the
answers are computed from the stored form, so the test replays exactly the same inputs.
"""

import json
import sys
from pathlib import Path

from grasp_ik_ros.bags import reader as bags
from grasp_ik_ros.core.config import SolverParams
from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.core.database import ExampleDatabase
from grasp_ik_ros.core.solver import GraspSolver
from grasp_ik_ros.evaluation.imitation import data_source
from grasp_ik_ros.resources import default_examples_bag
from grasp_ik_ros.robots.scara.model import RobotModel

MODES = ('heuristic', 'hybrid', 'full')


def answer(res) -> dict:
    return {'success': bool(res.success), 'reason': res.reason,
            'assignment': list(res.assignment) if res.assignment is not None else None,
            'positions': [float(v) for v in res.positions], 'cost': float(res.cost)}


def main() -> int:
    robot = RobotModel.from_urdf()
    examples = list(bags.load_examples(default_examples_bag(), robot).examples)
    db = ExampleDatabase(examples, joint_names=robot.joint_names)
    queries = data_source(robot, cache_dir='bench_results').queries(30, seed=1000)
    out = {'held_out': [], 'leave_one_out': []}
    for q in queries:
        contacts = ContactSet.from_dict(q.contacts.to_dict())
        entry = {'contacts': contacts.to_dict(), 'answers': {}}
        for mode in MODES:
            entry['answers'][mode] = answer(GraspSolver(robot, db, SolverParams(mode=mode)).solve(contacts))
        out['held_out'].append(entry)
    for i, ex in enumerate(examples):
        rest = examples[:i] + examples[i + 1:]
        contacts = ContactSet.from_dict(ex.contacts.to_dict())
        solver = GraspSolver(robot, ExampleDatabase(rest, joint_names=robot.joint_names), SolverParams(mode='hybrid'))
        res = solver.solve(contacts)
        out['leave_one_out'].append({'index': i, 'contacts': contacts.to_dict(), 'answers': {'hybrid': answer(res)}})
    path = Path(__file__).parent / 'data' / 'golden_answers.json'
    path.write_text(json.dumps(out, indent=1) + '\n')
    print(f'wrote {path}: {len(out["held_out"])} held-out queries, {len(out["leave_one_out"])} leave-one-out')
    return 0


if __name__ == '__main__':
    sys.exit(main())
