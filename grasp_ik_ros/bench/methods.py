"""The methods the benchmark compares: the tree's search modes (the default first) and the baselines.

One place for their names, their order in every table and plot (:func:`ordered`), and how each is
made; :mod:`grasp_ik_ros.bench.labels` says what a reader sees for each.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable

from grasp_ik_ros.core.config import SearchMode, SolverParams
from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.core.database import ExampleDatabase
from grasp_ik_ros.core.robot import Robot
from grasp_ik_ros.core.solver import GraspSolver
from grasp_ik_ros.evaluation.baselines import JacobianBaseline, NearestCopyBaseline

#: The solver's default search mode (from :class:`SolverParams`).
DEFAULT_MODE: str = SolverParams().mode.value
#: The paper's own search modes (every mode but the default), in their enum order.
PAPER_MODES: tuple[str, ...] = tuple(m.value for m in SearchMode if m.value != DEFAULT_MODE)
#: The paper's choice among its modes.
PAPER_CHOICE: str = SearchMode.HYBRID.value
#: Every tree mode, the default first.
TREE_MODES: tuple[str, ...] = (DEFAULT_MODE, *PAPER_MODES)
#: The baseline of the nearest-example copy.
NEAREST_COPY = 'nearest_copy'
#: The DLS baseline seeded from the nearest example only.
DLS_EXAMPLE_ONLY = 'dls_example_only'


def dls_random(seeds: int) -> str:
    """Name of the DLS baseline from ``seeds`` random seeds, first valid run taken."""
    return f'dls_random{seeds}_first'


def dls_from_example(seeds: int) -> str:
    """Name of the DLS baseline seeded from the nearest example and ``seeds`` random seeds."""
    return f'dls_example+random{seeds}_closest'


def ordered(names: Iterable[str]) -> list[str]:
    """The tree modes first (the default, then the paper's), then the others in the given order."""
    names = list(names)
    return [m for m in TREE_MODES if m in names] + [n for n in names if n not in TREE_MODES]


def baselines(robot: Robot, database: ExampleDatabase, dls_seeds: int) -> dict[str, object]:
    """Every baseline on a database, by name (each has ``solve(contacts)``)."""
    return {name: make(database) for name, make in baseline_factories(robot, dls_seeds).items()}


def baseline_factories(robot: Robot, dls_seeds: int) -> dict[str, Callable[[ExampleDatabase], object]]:
    """``database -> baseline`` for every baseline, by name."""
    return {
        dls_random(dls_seeds): lambda db: JacobianBaseline(robot, None, seeds=dls_seeds, use_example=False,
                                                           pick='first'),
        dls_from_example(dls_seeds): lambda db: JacobianBaseline(robot, db, seeds=dls_seeds, use_example=True,
                                                                 pick='closest'),
        DLS_EXAMPLE_ONLY: lambda db: JacobianBaseline(robot, db, seeds=0, use_example=True, pick='closest'),
        NEAREST_COPY: lambda db: NearestCopyBaseline(robot, db),
    }


def solve_factories(robot: Robot, params: SolverParams, dls_seeds: int,
                    names: Iterable[str]) -> dict[str, Callable[[ExampleDatabase], Callable[[ContactSet], object]]]:
    """``database -> solve`` for the named methods (tree modes and baselines), in table order.

    A tree mode's solver learns what its votes use from the database when it is made
    (:meth:`GraspSolver.prepare`, as the node does when it loads examples): making a method is not timed.
    """
    base = baseline_factories(robot, dls_seeds)
    out = {}
    for name in ordered(names):
        if name in TREE_MODES:
            out[name] = (lambda mode: lambda db: _prepared(robot, db, params.replaced(mode=mode)).solve)(name)
        else:
            out[name] = (lambda make: lambda db: make(db).solve)(base[name])
    return out


def _prepared(robot: Robot, db: ExampleDatabase, params: SolverParams) -> GraspSolver:
    """A solver of these examples, its votes' tables learnt (:meth:`GraspSolver.prepare`)."""
    solver = GraspSolver(robot, db, params)
    solver.prepare()
    return solver
