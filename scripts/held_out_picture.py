"""docs/images/held_out.png: the demonstrator's grasps of held-out objects (top) and the solver's (bottom).

Run from the project root: ``.venv/bin/python scripts/held_out_picture.py [--mode imitate]``.
"""

import argparse
import sys

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402

from grasp_ik_ros.bags.solver import load_solver  # noqa: E402
from grasp_ik_ros.core.config import SearchMode, SolverParams  # noqa: E402
from grasp_ik_ros.evaluation.imitation import data_source  # noqa: E402
from grasp_ik_ros.sim.plotting import draw_grasp  # noqa: E402


def main(argv=None) -> int:
    """Draw and save the picture; exit status 0."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--mode', default=SearchMode.IMITATE.value, choices=[m.value for m in SearchMode])
    parser.add_argument('--count', type=int, default=5)
    parser.add_argument('--out', default='docs/images/held_out.png')
    args = parser.parse_args(argv)
    solver, _ = load_solver(params=SolverParams(mode=args.mode))
    robot = solver.robot
    queries = data_source(robot, cache_dir='bench_results').queries(30, seed=1000)
    picked, classes = [], set()
    for q in queries:  # one query per object class, in order
        if q.object_class not in classes:
            classes.add(q.object_class)
            picked.append(q)
        if len(picked) == args.count:
            break
    fig, axes = plt.subplots(2, len(picked), figsize=(3.4 * len(picked), 6.8), squeeze=False)
    for col, q in enumerate(picked):
        res = solver.solve(q.contacts)
        draw_grasp(axes[0, col], robot, q.q, q.contacts, f'demonstrator: {q.object_class}\n{robot.posture(q.q)}',
                   assignment=q.assignment)
        title = f'{args.mode}: {robot.posture(res.positions)}' if res.success else f'{args.mode}: failed'
        draw_grasp(axes[1, col], robot, res.positions, q.contacts, title, assignment=res.assignment)
    fig.tight_layout()
    fig.savefig(args.out, dpi=90)
    print(f'wrote {args.out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
