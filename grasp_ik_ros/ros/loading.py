"""What the node loads: its robot, and its examples (the examples bags, the teaching folder, the session's)."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

from grasp_ik_ros.bags.files import find_bags
from grasp_ik_ros.bags.reader import load_examples
from grasp_ik_ros.bags.solver import shipped_bag_for
from grasp_ik_ros.core.example import Example
from grasp_ik_ros.core.robot import Robot
from grasp_ik_ros.errors import GraspIKError
from grasp_ik_ros.resources import default_examples_bag
from grasp_ik_ros.robots import loading as robots_loading
from grasp_ik_ros.ros.errors import StartupError


def load_robot(description: str, hand: str = '', semantic: str = '', package_dirs: str = '') -> Robot:
    """The robot of the ``robot_description``, ``hand_description``, ``semantic_description`` and ``package_dirs``.

    ``description``: a URDF path, the URDF XML, or '' for the shipped one; ``hand``: a YAML path,
    or '' for none (the SCARA family); ``semantic``: an SRDF path or XML, or ''; ``package_dirs``:
    folders separated by ``:``.

    Raises:
        StartupError: the description cannot be read or does not describe a robot (the reason says why).
    """
    try:
        text = str(description or '').strip()
        hand_path = str(hand or '').strip()
        if text and not text.startswith('<'):
            text = os.path.expanduser(text)
        srdf = str(semantic or '').strip()
        if srdf and not srdf.startswith('<'):
            srdf = os.path.expanduser(srdf)
        dirs = [os.path.expanduser(d) for d in str(package_dirs or '').split(os.pathsep) if d.strip()]
        return robots_loading.load_robot(text or None, os.path.expanduser(hand_path) if hand_path else None,
                                         package_dirs=dirs, srdf=srdf or None)
    except (GraspIKError, OSError) as exc:
        raise StartupError(f'cannot read the robot description: {exc}') from None


def examples_path(value: str, robot: Robot | None = None) -> Path | None:
    """The bag or folder of the ``examples`` parameter ('' = the shipped examples).

    With the parameter empty: the shipped bag of ``robot`` (:func:`~grasp_ik_ros.bags.solver.shipped_bag_for`:
    the SCARA's, the Panda's, the UR5 + Allegro's), or None when none is: the node then starts cold,
    imitating the robot's home posture.

    Raises:
        GraspIKError: the parameter is empty and the shipped bag is not installed.
    """
    value = str(value or '').strip()
    if value:
        return Path(os.path.expanduser(value))
    if robot is not None:
        return shipped_bag_for(robot)
    try:
        return default_examples_bag()
    except GraspIKError as exc:
        raise GraspIKError(f'examples is empty and the shipped example bag is missing ({exc}); set the '
                           'examples parameter to a bag or folder of bags') from None


def teach_folder(value: str) -> Path | None:
    """The folder of the ``teach_folder`` parameter, or None when it is empty."""
    value = str(value or '').strip()
    return Path(os.path.expanduser(value)) if value else None


def load_all(robot: Robot, path: Path | None, folder: Path | None,
             session: Sequence[Example]) -> tuple[list[Example], str, list[str]]:
    """Every example of the node: the bag(s) at ``path``, the teaching folder's bags, the session's recordings.

    An example id seen before is not loaded again (a teaching bag under ``path`` is read once).

    Args:
        robot: the robot.
        path: the examples bag or folder; None for none (a cold start, unless the teaching folder has some).
        folder: the teaching folder (None: none); a bad teaching bag is skipped with a warning.
        session: the examples recorded since the node started (not saved yet).

    Returns:
        (examples, one-line summary, warnings).

    Raises:
        GraspIKError: the examples bag(s) at ``path`` cannot be used.
    """
    if path is None:
        examples, seen, loaded_bags, warnings = [], set(), set(), []
        parts = [f"cold start: no examples of {robot.name} (the shipped ones are the SCARA's, the Panda's and the "
                 "UR5 + Allegro's); the solver imitates the home posture until examples are recorded or the examples "
                 'parameter names a bag']
    else:
        report = load_examples(path, robot, base_frame=robot.base_frame)
        examples = list(report.examples)
        seen = {e.source.id for e in examples}
        loaded_bags = {Path(b).resolve() for b in report.bags}
        warnings = list(report.warnings)
        parts = [f'{len(examples)} from {path} ({len(report.bags)} bag(s), {len(report.skipped)} skipped)']

    def add(more: Sequence[Example]) -> int:
        count = 0
        for example in more:
            if example.source.id not in seen:
                seen.add(example.source.id)
                examples.append(example)
                count += 1
        return count

    if folder is not None and folder.is_dir():
        try:
            teach_bags = find_bags(folder)
        except GraspIKError:
            teach_bags = []  # an empty teaching folder
        taught = 0
        for bag in teach_bags:
            if Path(bag).resolve() in loaded_bags:
                continue
            try:
                taught_report = load_examples(bag, robot, base_frame=robot.base_frame)
            except GraspIKError as exc:
                warnings.append(f'teaching bag skipped: {exc}')
                continue
            taught += add(taught_report.examples)
            warnings.extend(taught_report.warnings)
        parts.append(f'{taught} from the teaching folder {folder} ({len(teach_bags)} bag(s))')
    mine = [e for e in session if set(robot.joint_names) <= set(e.joints)]  # another robot's are left out
    add(mine)
    if mine:
        parts.append(f'{len(mine)} recorded in this session')
    return examples, '; '.join(parts), warnings
