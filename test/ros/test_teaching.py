"""The teaching session on its own (no ROS): records on the disk one by one, merged at the end or at the next start."""

from __future__ import annotations

import os
import subprocess

import pytest
from node_helpers import ROBOT

from grasp_ik_ros.bags.files import find_bags
from grasp_ik_ros.bags.reader import load_examples
from grasp_ik_ros.errors import BagError
from grasp_ik_ros.ros import demo, teaching
from grasp_ik_ros.ros.teaching import RECORDS_SUFFIX, TeachingSession


def _dead_pid() -> int:
    """The pid of a process that has ended."""
    process = subprocess.Popen(['true'])
    process.wait()
    return process.pid


def _killed(session: TeachingSession) -> None:
    """As if the session's process were killed now: nothing more is written, it is not open any more."""
    session._closed = True
    teaching._OPEN.discard(session.name)


def _taught(session, examples):
    for i, example in enumerate(examples):
        made, _, _ = session.example(ROBOT, example.joints, example.contacts, 0.005, 0.5)
        assert session.record(made, seq=i).startswith('saved to ')


def test_each_record_is_a_bag_on_the_disk_at_once_and_the_end_merges_them(tmp_path):
    session = TeachingSession(tmp_path)
    _taught(session, demo.synthetic_examples(ROBOT, 3, seed=81))
    assert len(find_bags(session.records)) == 3  # before any close: a kill now loses nothing
    assert session.close() == (True, f'saved 3 recorded example(s) to {tmp_path / session.name}')
    assert not session.records.exists() and [b.name for b in find_bags(tmp_path)] == [session.name]
    with pytest.raises(BagError, match='closed'):
        session.record(load_examples(tmp_path, ROBOT).examples[0], seq=9)


def test_the_next_start_merges_the_records_of_a_session_that_died(tmp_path):
    pid = _dead_pid()
    dead = TeachingSession(tmp_path, name=f'teach_20250101-000000_{pid}')
    _taught(dead, demo.synthetic_examples(ROBOT, 3, seed=82))
    leftover = dead.records / f'.{dead.name}_00003.partial-0123abcd'  # a record cut short: never confirmed
    leftover.mkdir()
    _killed(dead)
    lines = TeachingSession(tmp_path).recover(ROBOT)
    assert lines == [f'recovered 3 recorded example(s) of the teaching session {dead.name}, which ended without '
                     f'closing its bag, into {tmp_path / dead.name}']
    assert [e.source.id for e in load_examples(tmp_path / dead.name, ROBOT).examples] == [
        f'{dead.name}:{k}' for k in range(3)]
    assert not (tmp_path / f'{dead.name}{RECORDS_SUFFIX}').exists() and not leftover.exists()


def test_a_record_after_the_merge_is_merged_too_and_open_sessions_are_left_alone(tmp_path):
    pid = _dead_pid()
    dead = TeachingSession(tmp_path, name=f'teach_20250101-000001_{pid}')
    examples = demo.synthetic_examples(ROBOT, 3, seed=83)
    _taught(dead, examples[:2])
    write_session_bag = TeachingSession(tmp_path, name=dead.name)  # the bag of the first two, written at the end
    write_session_bag._examples = dead.examples
    assert write_session_bag.close()[0]
    dead.records.mkdir()
    _taught(dead, examples[2:])  # a third record raced the end
    _killed(dead)
    alive = TeachingSession(tmp_path, name=f'teach_20250101-000002_{os.getppid()}')
    _taught(alive, examples[:1])
    TeachingSession(tmp_path).recover(ROBOT)
    assert len(load_examples(tmp_path / dead.name, ROBOT).examples) == 3
    assert alive.records.is_dir()  # its process (this one's parent) runs: not touched


def test_a_taught_example_carries_no_object_class_and_keeps_none_in_its_bag(tmp_path):
    """The node does not know what the object is: its examples are class-less, as the preference model expects."""
    session = TeachingSession(tmp_path)
    _taught(session, demo.synthetic_examples(ROBOT, 2, seed=83))
    session.close()
    loaded = load_examples(tmp_path, ROBOT).examples
    assert len(loaded) == 2 and all(e.source.object_class == '' for e in loaded)
