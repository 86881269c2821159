"""A solver ready to answer: the robot, the examples of a bag, the parameters."""

from __future__ import annotations

from functools import cache
from pathlib import Path

from grasp_ik_ros.bags.reader import LoadReport, load_examples
from grasp_ik_ros.core.config import SolverParams
from grasp_ik_ros.core.database import ExampleDatabase
from grasp_ik_ros.core.robot import Robot
from grasp_ik_ros.core.solver import GraspSolver
from grasp_ik_ros.errors import ExampleError


@cache
def _shipped_joint_names() -> tuple[str, ...]:
    from grasp_ik_ros.robots.scara.model import RobotModel

    return tuple(RobotModel.from_urdf().joint_names)


def shipped_examples_fit(robot: Robot) -> bool:
    """True when the shipped examples bag is for this robot (a planar robot with the shipped SCARA's joints)."""
    return not robot.spatial and tuple(robot.joint_names) == _shipped_joint_names()


def load_solver(examples: str | Path | None = None, robot: Robot | None = None, params: SolverParams | None = None,
                **load_kwargs) -> tuple[GraspSolver, LoadReport]:
    """Build a solver from an examples bag (or folder of bags) and the robot.

    With no bag given, the shipped examples are used when they are this robot's (the shipped
    SCARA's joints); for any other robot the solver starts cold (no examples: it imitates the
    robot's home posture) and the report says so.

    Args:
        examples: bag, bag file or folder of bags; None for the shipped default examples.
        robot: the robot; None for the shipped SCARA gripper.
        params: search parameters; None for the defaults.
        **load_kwargs: passed to :func:`~grasp_ik_ros.bags.reader.load_examples`.

    Returns:
        (solver, load report).

    Raises:
        ExampleError: when the bag given holds no usable example for this robot.
    """
    from grasp_ik_ros.resources import default_examples_bag
    from grasp_ik_ros.robots.scara.model import RobotModel

    robot = robot or RobotModel.from_urdf()
    if examples is None:
        path = default_examples_bag()
        if not shipped_examples_fit(robot):
            report = LoadReport(notes=[f'cold start: the shipped examples ({path}) are for the shipped SCARA '
                                       f'gripper, not for {robot.name}; the solver imitates the home posture '
                                       'until examples of this robot are given (--examples BAG)'])
            return GraspSolver(robot, None, params), report
    else:
        path = examples
    report = load_examples(path, robot, **load_kwargs)
    if not report.examples:
        raise ExampleError(f'no usable examples in {path}')
    db = ExampleDatabase(report.examples, joint_names=robot.joint_names)
    return GraspSolver(robot, db, params), report
