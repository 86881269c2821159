"""Test-session set-up: DDS kept on loopback in a domain of its own, and child-process helpers.

At import (before any test module can import rclpy) this sets, for this process and every
child it starts:

- ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` (always; no test talks beyond loopback);
- ``ROS_DOMAIN_ID``: kept when given; otherwise a domain in 1..101 that no other test session on
  this machine holds (a lock file per domain, held until the session ends), tried from a value
  derived from the process id;
- ``GRASP_IK_CACHE_DIR``: kept when given; otherwise a fresh temporary folder (the features cache).
"""

from __future__ import annotations

import fcntl
import os
import sys
import tempfile
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parent.parent

#: Variables that the ros-wheels bootstrapper sets for the interpreter of *this* venv; a child that
#: runs another venv's (or the system's) Python must not inherit them.
BOOTSTRAP_VARIABLES = ('_ROS_WHEELS_BOOTSTRAP_COMPLETE', 'LD_LIBRARY_PATH')

DOMAIN_ID_RANGE = range(1, 102)
_domain_lock = None  # the open lock file of the allocated domain, kept for the session


def _allocate_domain_id() -> int:
    """Pick a ROS domain no other test session on this machine holds, and hold it.

    Returns:
        The domain id; its lock stays held until this process exits.
    """
    global _domain_lock
    lock_dir = Path(tempfile.gettempdir()) / 'grasp_ik_ros_test_domains'
    lock_dir.mkdir(exist_ok=True)
    size = len(DOMAIN_ID_RANGE)
    start = os.getpid() % size
    for step in range(size):
        domain = DOMAIN_ID_RANGE[(start + step) % size]
        handle = open(lock_dir / f'{domain}.lock', 'w')  # held open for the session
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        _domain_lock = handle
        return domain
    return DOMAIN_ID_RANGE[start]  # every domain is taken: share one rather than fail


os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.pop('ROS_STATIC_PEERS', None)
os.environ.pop('ROS_LOCALHOST_ONLY', None)  # deprecated in Jazzy; the range above replaces it
if not os.environ.get('ROS_DOMAIN_ID', '').strip():
    os.environ['ROS_DOMAIN_ID'] = str(_allocate_domain_id())
# the examples' feature cache (grasp_ik_ros/bags/feature_cache.py) of this session alone: nothing written to the
# user's cache, every child shares it (the shipped 3-D bags' features computed once a session)
if 'GRASP_IK_CACHE_DIR' not in os.environ:
    os.environ['GRASP_IK_CACHE_DIR'] = tempfile.mkdtemp(prefix='grasp_ik_test_cache_')


def child_env(foreign_python: bool = False, **extra: str) -> dict[str, str]:
    """Environment for a child process of the test session.

    Args:
        foreign_python: the child runs a Python other than this venv's (another venv, the system's);
            then the ros-wheels bootstrap variables are dropped so that its own bootstrap (if any)
            runs and this venv's libraries are not forced on it.
        **extra: variables to set in addition (e.g. ``PYTHONPATH``).

    Returns:
        A copy of this process's environment with the session's ROS isolation variables.
    """
    env = dict(os.environ)
    if foreign_python:
        for name in BOOTSTRAP_VARIABLES:
            env.pop(name, None)
    env.update(extra)
    return env


def pytest_report_header(config: pytest.Config) -> str:
    """Show the session's DDS isolation in pytest's header.

    Args:
        config: the pytest configuration.

    Returns:
        The header line.
    """
    return (
        f'ROS_DOMAIN_ID={os.environ["ROS_DOMAIN_ID"]} '
        f'ROS_AUTOMATIC_DISCOVERY_RANGE={os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"]} '
        f'python={sys.executable}'
    )


@pytest.fixture(scope='session')
def repo_root() -> Path:
    """The root of the source checkout under test (holds ``package.xml`` and ``setup.py``)."""
    return REPO_ROOT


@pytest.fixture
def ros_env() -> dict[str, str]:
    """Environment for a child process that runs this venv's Python (``sys.executable``)."""
    return child_env()


@pytest.fixture
def foreign_python_env() -> dict[str, str]:
    """Environment for a child process that runs another venv's or the system's Python."""
    return child_env(foreign_python=True)


@pytest.fixture(scope='session', autouse=True)
def compiled_completion_ready() -> None:
    """Compile (fresh clone) or load the numeric IK's compiled completion once, before any test.

    Its disk cache is then there for every node process the tests start: they load it (about
    0.4 s) instead of each compiling it (about 10 s) while a test waits for them.
    """
    from grasp_ik_ros.robots.urdf.examples import example_robot

    example_robot('scara').warm_up()


#: The ``seed`` of each example robot's shared 3-D recording: seed 13 gives the UR5 + Allegro all six object
#: classes and two grasps off the preferred posture for 10 s of CPU (seed 3 had five classes, one, 18 s).
RECORDING_3D_SEEDS = {'panda': 3, 'ur5_allegro': 13}


@pytest.fixture(scope='session')
def recordings_3d():
    """``Demonstrator3D(robot, seed=0).record(6, seed=RECORDING_3D_SEEDS[name])`` of an example robot, once a session.

    A UR5 + Allegro recording of 6 objects takes 10-30 s (ungraspable objects are replaced); the
    demonstrator's tests and the 3-D bag tests read the same one (none may change it).

    Returns:
        A function of the robot's name giving ``(robot, demonstrator, examples, record seed)``.
    """
    from grasp_ik_ros.robots.urdf.examples import example_robot
    from grasp_ik_ros.sim.demonstrator3d import Demonstrator3D

    made: dict = {}

    def recording(name: str):
        if name not in made:
            robot = example_robot(name)
            demo = Demonstrator3D(robot, seed=0)
            seed = RECORDING_3D_SEEDS[name]
            made[name] = (robot, demo, tuple(demo.record(6, seed=seed)), seed)
        return made[name]

    return recording
