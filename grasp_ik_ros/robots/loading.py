"""One entry point from robot files to a :class:`~grasp_ik_ros.core.robot.Robot`: the CLI's and the node's.

* no hand description: the URDF must be a planar SCARA of the paper's family
  (:class:`~grasp_ik_ros.robots.scara.model.RobotModel`, closed-form partial IK); with no URDF
  either, the shipped one;
* a hand description (YAML, :mod:`grasp_ik_ros.robots.urdf.hand`): its ``partial_ik`` key picks the
  SCARA's closed form (``closed_form``) or the numeric partial IK that serves any URDF
  (``numeric``, the default: :class:`~grasp_ik_ros.robots.urdf.robot.UrdfRobot`).

Every description is held to the stated limits before it is read whole or parsed
(:data:`~grasp_ik_ros.robots.urdf.description.MAX_URDF_BYTES`, ``MAX_URDF_JOINTS``, ``MAX_URDF_LINKS``;
:data:`~grasp_ik_ros.robots.urdf.hand.MAX_HAND_BYTES`, ``MAX_FINGERS``): a larger one is refused in one
line naming the limit, whichever reader serves it.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from grasp_ik_ros.core.robot import Robot
from grasp_ik_ros.errors import RobotDescriptionError
from grasp_ik_ros.robots.urdf.description import check_urdf_bytes, check_urdf_limits


def _is_xml(description) -> bool:
    return isinstance(description, str) and description.lstrip().startswith('<')


def load_robot(description: str | Path | None = None, hand: str | Path | None = None,
               hierarchy: Sequence[str] | None = None, package_dirs: Sequence[str | Path] = (),
               srdf: str | Path | None = None) -> Robot:
    """The robot of a URDF (a path or the XML itself; None or '' for the shipped SCARA) and a hand description.

    Args:
        description: the URDF file, or its XML text (``robot_description``).
        hand: the hand description (YAML file); None or '' for none.
        hierarchy: joint names, most relevant first, replacing the robot's default order.
        package_dirs: folders of the packages the meshes' ``package://`` URIs name (URDF robots).
        srdf: an SRDF (path or XML) whose ``<disable_collisions>`` pairs are not checked (URDF robots).

    Raises:
        RobotDescriptionError: naming the file and the element or field that is wrong, and what
            would be valid (for a URDF that is not a planar SCARA: that a hand description is needed).
    """
    description = description if description not in ('', None) else None
    hand = hand if hand not in ('', None) else None
    if hand is None:
        _check_limits(description)  # the SCARA family's reader has no limits of its own
        try:
            robot = _scara(description, None)
        except RobotDescriptionError as exc:
            if description is None or not (_is_xml(description) or Path(description).expanduser().is_file()):
                raise
            where = 'the robot_description XML' if _is_xml(description) else str(description)
            raise RobotDescriptionError(
                f'{where} is not a planar SCARA gripper ({exc}); for any other robot give a hand description '
                '(grasp-ik solve --hand HAND.yaml, or the node parameter hand_description) naming the links '
                'that touch the object (see the README, "Your robot")') from None
    else:
        from grasp_ik_ros.robots.urdf.hand import PartialIKKind, load_hand

        spec = load_hand(hand)
        if spec.partial_ik is PartialIKKind.CLOSED_FORM:
            _check_limits(description)
            robot = _scara(description, spec.hierarchy or None)
        else:
            from grasp_ik_ros.robots.urdf.robot import UrdfRobot

            if description is None:
                from grasp_ik_ros.resources import default_robot_description

                description = default_robot_description()
            robot = UrdfRobot.from_files(description, spec, package_dirs, srdf or None)
    return robot.with_hierarchy(tuple(hierarchy)) if hierarchy else robot


def _scara(description, hierarchy):
    from grasp_ik_ros.robots.scara.model import RobotModel

    if description is None:
        return _few_fingers(RobotModel.from_urdf(hierarchy=hierarchy))
    if _is_xml(description):
        return _few_fingers(RobotModel.from_urdf(path='robot_description', text=str(description),
                                                 hierarchy=hierarchy))
    return _few_fingers(RobotModel.from_urdf(Path(description).expanduser(), hierarchy=hierarchy))


def _check_limits(description) -> None:
    """Refuse a URDF (XML text or file) over the limits, before the SCARA family's reader reads it."""
    if description is None:
        return
    if _is_xml(description):
        check_urdf_limits(str(description), 'the robot_description XML')
        return
    path = Path(description).expanduser()
    if path.is_file():
        try:
            check_urdf_bytes(path.stat().st_size, str(path))  # before it is read
            text = path.read_text(errors='replace')
        except OSError:
            return  # the reader says why it cannot be read
        check_urdf_limits(text, str(path))


def _few_fingers(robot: Robot) -> Robot:
    """The robot, unless it has more than :data:`~grasp_ik_ros.robots.urdf.hand.MAX_FINGERS` fingers."""
    from grasp_ik_ros.robots.urdf.hand import MAX_FINGERS

    if robot.n_fingers > MAX_FINGERS:
        raise RobotDescriptionError(
            f'{robot.source}: {robot.n_fingers} fingers, more than the {MAX_FINGERS} accepted (MAX_FINGERS: the '
            'search enumerates the n! finger assignments)')
    return robot
