"""Helpers of the node tests: example bags and held-out queries, the node process, independent checks.

The examples and queries come from :mod:`grasp_ik_ros.ros.demo` (the shipped bag and the demonstrator's
held-out objects when they exist, else synthetic random reachable grasps), so the tests follow the
data the demo uses.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from grasp_ik_ros import messages as ros_messages
from grasp_ik_ros.bags.solver import load_solver
from grasp_ik_ros.bags.writer import write_examples
from grasp_ik_ros.robots.scara.model import RobotModel
from grasp_ik_ros.ros import demo
from grasp_ik_ros.ros.client import GraspIKClient, NodeProcess, as_received, joint_state_vector

ROBOT = RobotModel.from_urdf()
SERVER = '/grasp_ik_node'
#: Joint values of the node and of the in-process solver agree to this (rad, m): the same code on the
#: same input gives the same answer (bit for bit when both processes run the same source files).
EQUAL_TOL = 1e-9


def write_synthetic_bag(path: Path, count: int = 40, seed: int = 0) -> Path:
    """A bag of synthetic examples (random reachable grasps)."""
    return write_examples(path, demo.synthetic_examples(ROBOT, count, seed))


def examples_and_queries(workdir: Path, queries: int = 8, seed: int = 7):
    """The examples bag the node is started on and held-out contact sets.

    Returns:
        ``(bag path, [(label, ContactSet)], description)``.
    """
    bag, bag_text = demo.examples_bag(workdir, ROBOT)
    qs, q_text = demo.held_out_queries(ROBOT, queries, seed)
    return bag, qs, f'{bag_text}; queries: {q_text}'


def through_ros(contacts, stamp, contour=None):
    """The contact set exactly as the node sees it (PoseArray round trip, contour paired)."""
    return as_received(contacts, stamp, ROBOT, contour)


def in_process_solver(bag, **params):
    """A GraspSolver on the same bag as the node (same defaults as the node's parameters)."""
    from grasp_ik_ros.core.config import SolverParams

    solver, _ = load_solver(bag, ROBOT, SolverParams(**params))
    return solver


def corrupt_bag(path: Path) -> Path:
    """A bag directory whose storage file is garbage (metadata kept): unreadable."""
    path = write_synthetic_bag(path, count=3, seed=5)
    for f in path.iterdir():
        if f.suffix in ('.mcap', '.db3'):
            f.write_bytes(b'\x00garbage' * 64)
    return path


@contextlib.contextmanager
def running_node(workdir: Path, params: dict, name: str = 'node', env: dict | None = None,
                 extra_ros_args=(), ready_timeout: float = 40.0):
    """A started node process and a connected client; stops both afterwards (SIGINT).

    Yields:
        ``(NodeProcess, GraspIKClient)``.
    """
    proc = NodeProcess(params, workdir, env=env, name=name, extra_ros_args=extra_ros_args).start()
    client = None
    try:
        client = GraspIKClient(client_name=f'test_client_{os.getpid()}_{name}')
        assert client.wait_ready(ready_timeout, process=proc), f'node not ready:\n{proc.log()[-4000:]}'
        yield proc, client
    finally:
        if client is not None:
            client.close()
        proc.stop(signal.SIGINT)


def wait_exit(proc, timeout: float = 15.0) -> int | None:
    """Wait for a process to exit; its status or None."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        code = proc.process.poll()
        if code is not None:
            return code
        time.sleep(0.02)
    return None


def send_contacts(node, contacts, sec: float = 100, nanosec: int = 0, contour=None):
    """Hand a contact set (and a contour of the same stamp) to an in-process node, as its subscriptions do.

    Returns:
        The stamp used.
    """
    stamp = ros_messages.seconds_to_stamp(sec + nanosec * 1e-9)
    if contour is not None:
        node.handle_contour(ros_messages.contour_to_polygon(contour, ROBOT.base_frame, stamp))
    node.handle_contacts(ros_messages.contacts_to_pose_array(contacts, stamp))
    return stamp


#: The folder of the test-only fault injection (``sitecustomize.py``) for node processes.
FAULT_INJECTION = Path(__file__).parent / 'fault_injection'


@contextlib.contextmanager
def read_only(folder: Path):
    """The folder and everything in it made read-only (``chattr +i`` for root, whom permissions do not stop)."""
    if os.geteuid() == 0:
        if subprocess.run(['chattr', '-R', '+i', str(folder)], capture_output=True).returncode != 0:
            pytest.skip('chattr +i does not work here (needed to make a folder read-only for root)')
        undo = ['chattr', '-R', '-i', str(folder)]
    else:
        subprocess.run(['chmod', '-R', 'a-w', str(folder)], check=True)
        undo = ['chmod', '-R', 'u+w', str(folder)]
    try:
        yield folder
    finally:
        subprocess.run(undo, check=True)


def positions(msg) -> np.ndarray:
    """The positions of a JointState in the robot's joint order."""
    return joint_state_vector(ROBOT, msg)
