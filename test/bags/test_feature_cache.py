"""The examples' features cached on disk: the same database, a second load from the file, never a failure."""

import dataclasses

import numpy as np
import pytest

from grasp_ik_ros import cache as disk_cache
from grasp_ik_ros.bags import feature_cache
from grasp_ik_ros.bags.reader import load_examples
from grasp_ik_ros.bags.solver import load_solver, shipped_bag_for
from grasp_ik_ros.core.database import ExampleDatabase
from grasp_ik_ros.robots.urdf.examples import example_robot


@pytest.fixture(scope='module')
def panda_examples():
    robot = example_robot('panda')
    return robot, load_examples(shipped_bag_for(robot), robot).examples[:6]  # a few: their features cost 13 ms each


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv(disk_cache.ENV, str(tmp_path / 'cache'))
    return tmp_path / 'cache'


def _same(a: ExampleDatabase, b: ExampleDatabase) -> None:
    for name, value in vars(a).items():
        other = vars(b)[name]
        if isinstance(value, np.ndarray):
            assert np.array_equal(value, other), name
        elif name != 'examples':
            assert repr(value) == repr(other), name


def test_a_second_load_reads_the_features_and_gives_the_same_database(panda_examples, cache, monkeypatch):
    robot, examples = panda_examples
    fresh = ExampleDatabase(examples, joint_names=robot.joint_names)
    first = feature_cache.database(examples, robot.joint_names)
    files = list(cache.glob('features_*.npz'))
    assert len(files) == 1
    calls = []
    monkeypatch.setattr(feature_cache.ExampleDatabase, '__init__',
                        lambda *a, **k: calls.append(1) or pytest.fail('computed again'))
    second = feature_cache.database(examples, robot.joint_names)
    assert not calls
    _same(fresh, first)
    _same(fresh, second)


def test_another_example_set_is_another_file(panda_examples, cache):
    robot, examples = panda_examples
    feature_cache.database(examples, robot.joint_names)
    moved = dataclasses.replace(examples[0].contacts, points=examples[0].contacts.points + 1e-4)
    changed = [dataclasses.replace(examples[0], contacts=moved)] + list(examples[1:])
    db = feature_cache.database(changed, robot.joint_names)
    assert len(list(cache.glob('features_*.npz'))) == 2
    _same(ExampleDatabase(changed, joint_names=robot.joint_names), db)


def test_a_corrupt_file_is_computed_again_and_replaced(panda_examples, cache):
    robot, examples = panda_examples
    feature_cache.database(examples, robot.joint_names)
    (path,) = cache.glob('features_*.npz')
    path.write_bytes(b'not an npz file')
    db = feature_cache.database(examples, robot.joint_names)
    _same(ExampleDatabase(examples, joint_names=robot.joint_names), db)
    with np.load(path) as data:
        assert data['local'].shape == db.local.shape


def test_an_unwritable_folder_or_an_empty_setting_leaves_the_features_computed(panda_examples, tmp_path, monkeypatch):
    robot, examples = panda_examples
    blocker = tmp_path / 'a file'
    blocker.write_text('')
    monkeypatch.setenv(disk_cache.ENV, str(blocker / 'cache'))  # a folder inside a file cannot be made
    _same(ExampleDatabase(examples, joint_names=robot.joint_names), feature_cache.database(examples, robot.joint_names))
    monkeypatch.setenv(disk_cache.ENV, '')
    assert disk_cache.cache_dir() is None
    _same(ExampleDatabase(examples, joint_names=robot.joint_names), feature_cache.database(examples, robot.joint_names))


def test_the_solver_loader_uses_it(cache, monkeypatch):
    used = []
    real = feature_cache.database
    monkeypatch.setattr(feature_cache, 'database', lambda *a, **k: used.append(1) or real(*a, **k))
    solver, _report = load_solver(None, example_robot('panda'))
    assert used == [1] and len(solver.database) == 50
    assert len(list(cache.glob('features_*.npz'))) == 1


def test_the_folder_keeps_the_newest_files_only(panda_examples, cache, monkeypatch):
    robot, examples = panda_examples
    monkeypatch.setattr(feature_cache, 'MAX_FILES', 2)
    for k in range(3):
        feature_cache.database(examples[k:k + 3], robot.joint_names)
    assert len(list(cache.glob('features_*.npz'))) == 2
