"""Fault injection for the node processes of the tests (put this folder on the child's PYTHONPATH).

``GRASP_IK_TEST_SOLVE_SECONDS=<s>``: every ``GraspSolver.solve`` first computes for that long (busy,
holding the GIL as a long solve does), so a test can act while a solve runs.
"""

import os

_SECONDS = float(os.environ.get('GRASP_IK_TEST_SOLVE_SECONDS', '0') or 0)

if _SECONDS > 0:
    import time

    from grasp_ik_ros.core import solver as _solver

    _real_solve = _solver.GraspSolver.solve

    def _slow_solve(self, contacts, **overrides):
        deadline = time.perf_counter() + _SECONDS
        while time.perf_counter() < deadline:
            sum(range(1000))
        return _real_solve(self, contacts, **overrides)

    _solver.GraspSolver.solve = _slow_solve
