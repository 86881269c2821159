"""The test robots: real URDFs from PyPI's ``example-robot-data`` with the shipped hand descriptions.

* ``panda``: the Franka Panda with its hand (``panda.urdf``; two finger pads, the second finger
  joint a mimic of the first), ``config/hands/panda.yaml``.
* ``ur5_allegro``: an Allegro right hand mounted on a UR5 (``ur5_joint_limited_robot.urdf`` and
  ``allegro_right_hand.urdf`` joined at ``tool0`` by :func:`~grasp_ik_ros.robots.urdf.mount.mount_hand`;
  22 joints, 4 fingertips), ``config/hands/ur5_allegro.yaml``.
* ``scara``: the package's own planar SCARA (``urdf/scara_gripper.urdf``) through the numeric
  partial IK, ``config/hands/scara_gripper.yaml``.

``example-robot-data`` is a test and benchmark dependency (pinned in ``requirements.txt``); its
URDFs are found through the installed distribution's file list, wherever pip put it. Their meshes'
``package://example-robot-data/...`` URIs resolve in the distribution's ``share/`` folder
(:func:`example_collision`); the Panda's SRDF is example-robot-data's, the UR5 + Allegro's
``config/hands/ur5_allegro.srdf`` (the UR5's pairs and the Allegro thumb's overlapping boxes).
"""

from __future__ import annotations

from functools import cache, lru_cache
from importlib import metadata
from pathlib import Path

from grasp_ik_ros.errors import RobotDescriptionError
from grasp_ik_ros.resources import default_robot_description, share_file
from grasp_ik_ros.robots.urdf.mount import mount_hand

#: Where the Allegro hand's palm sits in the UR5's tool0 frame (its collision box reaches 0.095 m below
#: the finger bases).
ALLEGRO_ON_UR5_XYZ = (0.0, 0.0, 0.095)
#: The example robots by name.
EXAMPLE_ROBOTS = ('panda', 'ur5_allegro', 'scara')


@lru_cache(maxsize=1)
def example_robot_data_dir() -> Path:
    """The ``robots/`` directory of the installed ``example-robot-data`` distribution.

    Raises:
        RobotDescriptionError: when the distribution is not installed.
    """
    try:
        dist = metadata.distribution('example-robot-data')
    except metadata.PackageNotFoundError:
        raise RobotDescriptionError(
            'example-robot-data is not installed: pip install -r requirements.txt (it holds the test robots)'
        ) from None
    for entry in dist.files or []:
        if entry.name == 'panda.urdf':
            return Path(dist.locate_file(entry)).parents[2]
    raise RobotDescriptionError('example-robot-data is installed but holds no panda_description/urdf/panda.urdf')


def example_urdf(relative: str) -> Path:
    """A URDF of ``example-robot-data`` by its path below ``robots/`` (e.g. ``panda_description/urdf/panda.urdf``)."""
    path = example_robot_data_dir() / relative
    if not path.is_file():
        raise RobotDescriptionError(f'example-robot-data has no {relative}')
    return path


@lru_cache(maxsize=1)
def ur5_allegro_urdf() -> str:
    """The URDF text of the Allegro right hand mounted on the UR5's tool0."""
    return mount_hand(example_urdf('ur_description/urdf/ur5_joint_limited_robot.urdf'),
                      example_urdf('allegro_hand_description/urdf/allegro_right_hand.urdf'),
                      flange='tool0', xyz=ALLEGRO_ON_UR5_XYZ, name='ur5_allegro')


def example_files(name: str) -> tuple[str | Path, Path]:
    """(URDF path or text, hand description path) of an example robot.

    Raises:
        RobotDescriptionError: for an unknown name.
    """
    if name == 'panda':
        return example_urdf('panda_description/urdf/panda.urdf'), share_file('config/hands/panda.yaml')
    if name == 'ur5_allegro':
        return ur5_allegro_urdf(), share_file('config/hands/ur5_allegro.yaml')
    if name == 'scara':
        return default_robot_description(), share_file('config/hands/scara_gripper.yaml')
    raise RobotDescriptionError(f'unknown example robot {name!r}; valid: {", ".join(EXAMPLE_ROBOTS)}')


def example_collision(name: str) -> dict:
    """``{'package_dirs': [...], 'srdf': path or None}`` of an example robot's collision geometry."""
    if name == 'panda':
        srdf = example_urdf('panda_description/srdf/panda.srdf')
    elif name == 'ur5_allegro':
        srdf = share_file('config/hands/ur5_allegro.srdf')
    else:
        return {'package_dirs': [], 'srdf': None}
    return {'package_dirs': [example_robot_data_dir().parents[1]], 'srdf': srdf}


def example_robot(name: str):
    """The :class:`~grasp_ik_ros.robots.urdf.robot.UrdfRobot` of an example robot (made once per name)."""
    return _example_robot(name)


@cache
def _example_robot(name: str):
    from grasp_ik_ros.robots.urdf.robot import UrdfRobot

    urdf, hand = example_files(name)
    return UrdfRobot.from_files(urdf, hand, **example_collision(name))
