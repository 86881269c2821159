"""A solver ready to answer: the robot, the examples of a bag, the parameters."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from pathlib import Path

from grasp_ik_ros.bags import feature_cache
from grasp_ik_ros.bags.reader import LoadReport, load_examples
from grasp_ik_ros.core.config import SolverParams
from grasp_ik_ros.core.robot import Robot
from grasp_ik_ros.core.solver import GraspSolver
from grasp_ik_ros.errors import ExampleError

#: The shipped example bags (paths in the share directory): the planar SCARA's, then one per 3-D example robot.
SHIPPED_BAGS = ('examples/default_examples', 'examples/panda_examples', 'examples/ur5_allegro_examples')


@dataclass(frozen=True)
class BagRobot:
    """What robot a bag is for: its joint-state names, whether its examples are 3-D (a shape topic), their frame."""

    joint_names: frozenset
    spatial: bool
    frame: str = ''  # the first contact set's header.frame_id ('' when it has none)


@cache
def bag_robot(path: str) -> BagRobot | None:
    """A bag's first joint state's names, whether it carries shapes, its contacts' frame; None: unreadable."""
    from grasp_ik_ros.bags import bag_cache

    found = bag_cache.joint_names_and_shapes(Path(path), _read_bag_robot)
    return None if found is None else BagRobot(frozenset(found[0]), found[1], found[2])


def _read_bag_robot(path: Path) -> tuple[tuple[str, ...], bool, str] | None:
    from rosbags.rosbag2 import Reader

    from grasp_ik_ros.bags.topics import TYPESTORE, BagTopics
    from grasp_ik_ros.messages import JOINT_STATE, POSE_ARRAY

    topics = BagTopics()

    def first(reader, topic: str, msgtype: str):  # the topic's first message, or None
        conns = [c for c in reader.connections if c.topic == topic and c.msgtype == msgtype]
        for _conn, _log, raw in reader.messages(connections=conns):
            return TYPESTORE.deserialize_cdr(bytes(raw), msgtype)
        return None

    try:
        with Reader(path) as reader:
            joints = first(reader, topics.joint_states, JOINT_STATE)
            if joints is None:
                return None
            contacts = first(reader, topics.contacts, POSE_ARRAY)
            frame = str(contacts.header.frame_id).removeprefix('/') if contacts is not None else ''
            return tuple(str(n) for n in joints.name), any(c.topic == topics.shape for c in reader.connections), frame
    except Exception:  # a missing or unreadable shipped bag fits no robot
        return None


def shipped_bag_for(robot: Robot) -> Path | None:
    """The shipped examples bag of this robot, or None.

    A bag fits when its examples are 3-D exactly when the robot is spatial, its joint states
    name every actuated joint of the robot (the planar SCARA's bag also names the mimic joint) and
    its contact sets are in the robot's base frame (an Allegro hand alone is not the UR5 + Allegro:
    the hand's joints are the same, the frame is not).
    """
    from grasp_ik_ros.resources import share_file

    wanted = set(robot.joint_names)
    for relative in SHIPPED_BAGS:
        try:
            path = share_file(relative)
        except Exception:  # not installed
            continue
        info = bag_robot(str(path))
        if (info is not None and info.spatial == bool(robot.spatial) and wanted <= info.joint_names
                and info.frame in ('', robot.base_frame)):
            return path
    return None


def shipped_examples_fit(robot: Robot) -> bool:
    """True when one of the shipped example bags is for this robot (:func:`shipped_bag_for`)."""
    return shipped_bag_for(robot) is not None


def load_solver(examples: str | Path | None = None, robot: Robot | None = None, params: SolverParams | None = None,
                warm: bool = True, **load_kwargs) -> tuple[GraspSolver, LoadReport]:
    """Build a solver from an examples bag (or folder of bags) and the robot.

    With no bag given, the shipped examples bag of this robot is used (:func:`shipped_bag_for`:
    the SCARA's, the Panda's or the UR5 + Allegro's); for any other robot the solver starts cold
    (no examples: it imitates the robot's home posture) and the report says so.

    Args:
        examples: bag, bag file or folder of bags; None for the shipped default examples.
        robot: the robot; None for the shipped SCARA gripper.
        params: search parameters; None for the defaults.
        warm: fit the preference model and warm the solve path up now (:meth:`GraspSolver.prepare`), so the
            first solve costs what the others do (about 0.1 s here on the SCARA; False: at the first solve).
        **load_kwargs: passed to :func:`~grasp_ik_ros.bags.reader.load_examples`.

    Returns:
        (solver, load report).

    Raises:
        ExampleError: when the bag given holds no usable example for this robot.
    """
    from grasp_ik_ros.robots.scara.model import RobotModel

    robot = robot or RobotModel.from_urdf()
    if examples is None:
        path = shipped_bag_for(robot)
        if path is None:
            report = LoadReport(notes=[f'cold start: none of the shipped example bags ({", ".join(SHIPPED_BAGS)}) '
                                       f'is for {robot.name}; the solver imitates the home posture '
                                       'until examples of this robot are given (--examples BAG)'])
            return GraspSolver(robot, None, params), report
    else:
        path = examples
    report = load_examples(path, robot, **load_kwargs)
    if not report.examples:
        raise ExampleError(f'no usable examples in {path}')
    db = feature_cache.database(report.examples, robot.joint_names)  # the features cached on disk
    solver = GraspSolver(robot, db, params)
    if warm:
        solver.prepare()
    return solver, report
