"""``resources`` tries its places in order and says where it looked when it finds nothing."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from grasp_ik_ros import resources
from grasp_ik_ros.errors import GraspIKError

MANIFEST = '<?xml version="1.0"?>\n<package format="3"><name>{name}</name></package>\n'


def _make_share(share: Path, name: str = 'grasp_ik_ros') -> Path:
    (share / 'urdf').mkdir(parents=True)
    (share / 'package.xml').write_text(MANIFEST.format(name=name))
    (share / 'urdf' / 'scara_gripper.urdf').write_text('<robot name="x"/>')
    return share


@pytest.fixture
def nowhere(tmp_path, monkeypatch):
    """Pretend the code lives in an empty tree, with no ament index and no interpreter share."""
    package_dir = tmp_path / 'lib' / 'python3' / 'site-packages' / 'grasp_ik_ros'
    package_dir.mkdir(parents=True)
    monkeypatch.setattr(resources, '_PACKAGE_DIR', package_dir)
    monkeypatch.setattr(resources, '_interpreter_prefixes', lambda: [tmp_path / 'interpreter'])
    monkeypatch.delenv('AMENT_PREFIX_PATH', raising=False)
    return tmp_path


def test_nothing_found_lists_every_place_looked_at(nowhere):
    with pytest.raises(resources.ResourceNotFoundError) as info:
        resources.share_dir()
    assert isinstance(info.value, FileNotFoundError) and isinstance(info.value, GraspIKError)
    message = str(info.value)
    assert str(nowhere / 'lib' / 'python3' / 'site-packages') in message
    assert str(nowhere / 'share' / 'grasp_ik_ros') in message
    assert str(nowhere / 'interpreter' / 'share' / 'grasp_ik_ros') in message


def test_install_prefix_above_the_code(nowhere):
    share = _make_share(nowhere / 'share' / 'grasp_ik_ros')
    assert resources.share_dir() == share
    assert resources.default_robot_description() == share / 'urdf' / 'scara_gripper.urdf'


def test_ament_index_when_the_code_is_elsewhere(nowhere, tmp_path, monkeypatch):
    pytest.importorskip('ament_index_python')
    prefix = tmp_path / 'ament_prefix'
    share = _make_share(prefix / 'share' / 'grasp_ik_ros')
    marker = prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / 'grasp_ik_ros'
    marker.parent.mkdir(parents=True)
    marker.touch()
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(prefix))
    assert resources.share_dir() == share


def test_interpreter_prefix(nowhere):
    share = _make_share(nowhere / 'interpreter' / 'share' / 'grasp_ik_ros')
    assert resources.share_dir() == share


def test_another_packages_manifest_is_not_taken(nowhere):
    _make_share(nowhere / 'share' / 'grasp_ik_ros', name='some_other_package')
    with pytest.raises(resources.ResourceNotFoundError):
        resources.share_dir()


def test_share_file_names_the_missing_file(nowhere):
    _make_share(nowhere / 'share' / 'grasp_ik_ros')
    with pytest.raises(resources.ResourceNotFoundError, match='examples/default_examples'):
        resources.default_examples_bag()


@pytest.mark.parametrize('bad', ['../setup.py', '/etc/passwd', 'config/../../x'])
def test_share_file_stays_inside(bad):
    with pytest.raises(ValueError, match='relative'):
        resources.share_file(bad)


def test_no_ros_import(ros_env, repo_root):
    code = (
        'import sys; import grasp_ik_ros.resources as r; r.share_dir(); '
        'bad = [m for m in sys.modules if m.startswith(("rclpy", "ament_index_python"))]; '
        'assert not bad, bad'
    )
    result = subprocess.run(
        [sys.executable, '-c', code], cwd=repo_root, env=ros_env, capture_output=True, text=True, timeout=60
    )
    assert result.returncode == 0, result.stderr
