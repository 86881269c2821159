"""A bag's examples from the disk cache: the same examples and lines, read again when the bag changes, never failing."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from bag_helpers import assert_examples_equal, make_examples

from grasp_ik_ros import cache as disk_cache
from grasp_ik_ros.bags import reader as reader_module
from grasp_ik_ros.bags.reader import load_examples
from grasp_ik_ros.bags.solver import shipped_bag_for
from grasp_ik_ros.bags.topics import BagTopics
from grasp_ik_ros.bags.writer import write_examples
from grasp_ik_ros.robots.scara.model import RobotModel

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope='module')
def robot():
    return RobotModel.from_urdf()


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv(disk_cache.ENV, str(tmp_path / 'cache'))
    return tmp_path / 'cache'


@pytest.fixture
def bag(robot, tmp_path):
    """A copy of the shipped SCARA bag (its files can be changed)."""
    out = tmp_path / 'scara_bag'
    shutil.copytree(shipped_bag_for(robot), out)
    return out


def _reads(monkeypatch) -> list:
    """Counts the bags actually read (``_BagLoader.load``)."""
    calls: list = []
    real = reader_module._BagLoader.load
    monkeypatch.setattr(reader_module._BagLoader, 'load', lambda self: calls.append(self.bag) or real(self))
    return calls


def _same_report(a, b) -> None:
    assert len(a.examples) == len(b.examples) > 0
    for x, y in zip(a.examples, b.examples, strict=True):
        assert_examples_equal(x, y)
        assert x.source == y.source and x.extra == y.extra
    assert (a.skipped, a.warnings, a.notes, a.bags) == (b.skipped, b.warnings, b.notes, b.bags)


def test_a_second_load_reads_no_bag_and_gives_the_same_examples_and_lines(robot, bag, cache, monkeypatch):
    reads = _reads(monkeypatch)
    first = load_examples(bag, robot)
    assert reads == [bag] and len(list(cache.glob('bag_*.npz'))) == 1
    second = load_examples(bag, robot)
    assert reads == [bag]  # not read again
    _same_report(first, second)
    monkeypatch.setenv(disk_cache.ENV, '')  # the cache off: read, and the same
    _same_report(first, load_examples(bag, robot))
    assert len(reads) == 2


def test_a_changed_bag_or_another_reading_of_it_is_read_again(robot, bag, cache, monkeypatch):
    reads = _reads(monkeypatch)
    load_examples(bag, robot)
    load_examples(bag, robot, tolerance=0.5)  # another pairing tolerance: another entry
    assert len(reads) == 2
    with open(bag / 'metadata.yaml', 'a', encoding='utf-8') as handle:
        handle.write('\n')  # the same examples, other bytes
    load_examples(bag, robot)
    assert len(reads) == 3
    load_examples(bag, robot)
    assert len(reads) == 3


def test_a_corrupt_entry_is_read_again_and_replaced(robot, bag, cache, monkeypatch):
    first = load_examples(bag, robot)
    (entry,) = cache.glob('bag_*.npz')
    entry.write_bytes(b'not an npz file')
    reads = _reads(monkeypatch)
    _same_report(first, load_examples(bag, robot))
    assert len(reads) == 1
    _same_report(first, load_examples(bag, robot))
    assert len(reads) == 1


def test_a_bag_whose_assignments_are_derived_by_the_robot_is_not_cached(robot, tmp_path, cache, monkeypatch):
    """A bag without assignment messages is read every time.

    The loader derives its assignments by forward kinematics: they depend on the robot's kinematics,
    which the key does not name.
    """
    out = write_examples(tmp_path / 'no_assignments', make_examples(robot, count=4, seed=3),
                         topics=BagTopics(assignment=''))
    reads = _reads(monkeypatch)
    for _ in range(2):
        report = load_examples(out, robot)
        assert any('derived by forward kinematics' in n for n in report.notes)
    assert len(reads) == 2
    assert not list(cache.glob('bag_[0-9a-f]*.npz'))


def test_a_process_whose_examples_are_cached_imports_no_rosbags(tmp_path, ros_env):
    """The Panda's start: the second process loads its shipped examples without importing rosbags at all."""
    code = ('import sys\nfrom grasp_ik_ros.bags.solver import load_solver\n'
            'from grasp_ik_ros.robots.urdf.examples import example_robot\n'
            'solver, report = load_solver(None, example_robot("panda"))\n'
            'print(len(report.examples), any(m.split(".")[0] == "rosbags" for m in sys.modules))\n')
    env = {**ros_env, disk_cache.ENV: str(tmp_path / 'cache')}
    runs = [subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, env=env, cwd=REPO,
                           timeout=300) for _ in range(2)]
    for run in runs:
        assert run.returncode == 0, run.stderr[-2000:]
    assert runs[0].stdout.split() == ['50', 'True']
    assert runs[1].stdout.split() == ['50', 'False']
