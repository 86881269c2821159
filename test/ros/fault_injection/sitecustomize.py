"""Fault injection for the node processes of the tests (put this folder on the child's PYTHONPATH).

``GRASP_IK_TEST_SOLVE_SECONDS=<s>``: every ``GraspSolver.solve`` a request asks for first computes for
that long (busy, holding the GIL as a long solve does), so a test can act while a solve runs. The
warm-up solve of ``GraspSolver.prepare`` (before the node says it is ready) is not slowed: it would
only delay the start by that long.
"""

import os

_SECONDS = float(os.environ.get('GRASP_IK_TEST_SOLVE_SECONDS', '0') or 0)

if _SECONDS > 0:
    import threading
    import time

    from grasp_ik_ros.core import solver as _solver

    _real_solve = _solver.GraspSolver.solve
    _real_prepare = _solver.GraspSolver.prepare
    _warming = threading.local()

    def _slow_solve(self, contacts, *args, **overrides):
        if not getattr(_warming, 'active', False):
            deadline = time.perf_counter() + _SECONDS
            while time.perf_counter() < deadline:
                sum(range(1000))
        return _real_solve(self, contacts, *args, **overrides)

    def _prepare(self):
        _warming.active = True
        try:
            return _real_prepare(self)
        finally:
            _warming.active = False

    _solver.GraspSolver.solve = _slow_solve
    _solver.GraspSolver.prepare = _prepare
