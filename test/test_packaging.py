"""The package installs and finds its files the same way in every install mode.

- colcon (colcon-core + colcon-ros from PyPI) builds a copy of the source in a temporary
  workspace: the share directory holds what a ROS user needs, the entry points start, and
  ``resources`` resolves to the install's share directory;
- a non-editable ``pip install`` into a fresh venv: ``data_files`` land in
  ``<venv>/share/grasp_ik_ros`` and ``resources`` finds them, the scripts are on ``<venv>/bin``;
- the source checkout (and ``pip install -e``): ``resources`` finds the files in the repository.

The builds work on a copy, so no ``build/``, ``install/``, ``log/`` or ``*.egg-info`` lands in the
repository.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from importlib import metadata
from pathlib import Path

import pytest

from grasp_ik_ros import resources

PACKAGE = 'grasp_ik_ros'
TOP_LEVEL_SKIP = {'.venv', '.git', 'build', 'install', 'log', '.pytest_cache', '.ruff_cache', 'bench_results'}
NESTED_SKIP = {'__pycache__'}

# Prints, as JSON, where resources was imported from and what it resolves.
PROBE = """
import json
from grasp_ik_ros import resources
print(json.dumps({
    'module': resources.__file__,
    'share': str(resources.share_dir()),
    'urdf': str(resources.default_robot_description()),
    'params': str(resources.default_params_file()),
}))
"""


def _copy_source(repo_root: Path, destination: Path) -> Path:
    """Copy the source tree (without venv, VCS and build outputs) to ``destination/grasp_ik_ros``."""
    target = destination / PACKAGE
    shutil.copytree(
        repo_root,
        target,
        ignore=lambda directory, names: (
            {n for n in names if n in TOP_LEVEL_SKIP} if Path(directory) == repo_root else set()
        )
        | {n for n in names if n in NESTED_SKIP or n.endswith('.egg-info')},
        symlinks=True,
    )
    return target


def _run(command: list[str], *, env: dict[str, str], cwd: Path, timeout: float = 120) -> str:
    result = subprocess.run(command, env=env, cwd=cwd, capture_output=True, text=True, timeout=timeout)
    assert result.returncode == 0, (
        f'{" ".join(map(str, command))} exited {result.returncode}\n'
        f'--- stdout\n{result.stdout}\n--- stderr\n{result.stderr}'
    )
    return result.stdout


def _shipped_files(repo_root: Path) -> list[str]:
    """Every file the package must install to its share directory, relative to it."""
    files = ['package.xml']
    files += [p.relative_to(repo_root).as_posix() for p in sorted((repo_root / 'config').glob('*.yaml'))]
    files += [p.relative_to(repo_root).as_posix() for p in sorted((repo_root / 'urdf').glob('*.urdf'))]
    examples = repo_root / 'examples'
    if examples.is_dir():
        for bag in sorted(p for p in examples.iterdir() if p.is_dir()):
            files += [p.relative_to(repo_root).as_posix() for p in sorted(bag.iterdir()) if p.is_file()]
    return files


def _assert_share_complete(share: Path, repo_root: Path) -> None:
    assert (share / 'config' / 'grasp_ik.yaml').is_file()
    assert (share / 'urdf' / 'scara_gripper.urdf').is_file()
    missing = [rel for rel in _shipped_files(repo_root) if not (share / rel).is_file()]
    assert not missing, f'not installed to {share}: {missing}'
    for rel in _shipped_files(repo_root):
        assert (share / rel).read_bytes() == (repo_root / rel).read_bytes(), f'{rel} differs from the source'
    marker = share.parent / 'ament_index' / 'resource_index' / 'packages' / PACKAGE
    assert marker.is_file(), f'ament resource marker missing: {marker}'


def _probe(python: str, *, env: dict[str, str], cwd: Path) -> dict[str, str]:
    return json.loads(_run([python, '-c', PROBE], env=env, cwd=cwd).strip().splitlines()[-1])


@pytest.fixture(scope='module')
def colcon_workspace(tmp_path_factory, repo_root) -> Path:
    """A colcon workspace with the package built (isolated install) from a copy of the source."""
    workspace = tmp_path_factory.mktemp('colcon_ws')
    _copy_source(repo_root, workspace / 'src')
    env = dict(os.environ)  # conftest has set the session's ROS isolation variables
    for name in ('AMENT_PREFIX_PATH', 'COLCON_PREFIX_PATH', 'CMAKE_PREFIX_PATH', 'PYTHONPATH'):
        env.pop(name, None)
    env['COLCON_HOME'] = str(workspace / 'colcon_home')  # no user defaults or mixins
    _run(
        [
            sys.executable, '-m', 'colcon', '--log-base', str(workspace / 'log'), 'build',
            '--base-paths', str(workspace / 'src'),
            '--build-base', str(workspace / 'build'),
            '--install-base', str(workspace / 'install'),
            '--event-handlers', 'console_direct+',  # the build's output, shown on failure
        ],
        env=env,
        cwd=workspace,
        timeout=300,
    )
    return workspace


def _colcon_paths(workspace: Path) -> tuple[Path, Path, Path]:
    prefix = workspace / 'install' / PACKAGE
    inits = list(prefix.glob('lib/python*/*-packages/grasp_ik_ros/__init__.py'))
    assert len(inits) == 1, f'expected one installed package under {prefix}/lib, found {inits}'
    return prefix, prefix / 'share' / PACKAGE, inits[0].parent.parent


@pytest.mark.slow
def test_colcon_installs_the_share_directory(colcon_workspace, repo_root):
    _prefix, share, _site = _colcon_paths(colcon_workspace)
    _assert_share_complete(share, repo_root)


@pytest.mark.slow
@pytest.mark.parametrize('script', ['grasp_ik_node', 'grasp-ik'])
def test_colcon_entry_points_start(colcon_workspace, ros_env, script):
    prefix, _share, site_packages = _colcon_paths(colcon_workspace)
    path = prefix / 'lib' / PACKAGE / script  # where `ros2 run grasp_ik_ros <script>` looks
    assert path.is_file(), f'{script} not installed to {path.parent} (setup.cfg install_scripts)'
    env = dict(ros_env, PYTHONPATH=str(site_packages), AMENT_PREFIX_PATH=str(prefix))
    out = _run([sys.executable, str(path), '--help'], env=env, cwd=colcon_workspace)
    assert out.startswith('usage:'), out


@pytest.mark.slow
@pytest.mark.parametrize('with_ament_prefix_path', [True, False], ids=['ament_index', 'walk_up'])
def test_resources_from_colcon_install(colcon_workspace, ros_env, with_ament_prefix_path):
    prefix, share, site_packages = _colcon_paths(colcon_workspace)
    env = dict(ros_env, PYTHONPATH=str(site_packages))
    env.pop('AMENT_PREFIX_PATH', None)
    if with_ament_prefix_path:
        env['AMENT_PREFIX_PATH'] = str(prefix)
    found = _probe(sys.executable, env=env, cwd=colcon_workspace)
    assert Path(found['module']).is_relative_to(site_packages), found  # not the source checkout
    assert Path(found['share']) == share.resolve()
    assert Path(found['urdf']) == share.resolve() / 'urdf' / 'scara_gripper.urdf'
    assert Path(found['params']) == share.resolve() / 'config' / 'grasp_ik.yaml'


@pytest.mark.slow
def test_ament_index_knows_the_colcon_install(colcon_workspace, ros_env):
    prefix, share, _site = _colcon_paths(colcon_workspace)
    code = 'from ament_index_python.packages import get_package_share_directory; '
    code += 'print(get_package_share_directory("grasp_ik_ros"))'
    out = _run([sys.executable, '-c', code], env=dict(ros_env, AMENT_PREFIX_PATH=str(prefix)), cwd=prefix)
    assert Path(out.strip()) == share


@pytest.mark.slow
def test_pip_install_into_a_fresh_venv(tmp_path, repo_root, foreign_python_env):
    source = _copy_source(repo_root, tmp_path / 'src')
    venv = tmp_path / 'venv'
    # no pip of its own (ensurepip costs seconds): this venv's pip installs into it (pip --python)
    _run([sys.executable, '-m', 'venv', '--without-pip', str(venv)], env=foreign_python_env, cwd=tmp_path)
    python = str(venv / 'bin' / 'python')
    _run(
        [sys.executable, '-m', 'pip', '--python', python, 'install', '--quiet', '--disable-pip-version-check',
         '--no-deps', str(source)],
        env=foreign_python_env,
        cwd=tmp_path,
        timeout=300,
    )
    share = venv / 'share' / PACKAGE
    _assert_share_complete(share, repo_root)
    found = _probe(python, env=foreign_python_env, cwd=tmp_path)
    assert Path(found['module']).is_relative_to(venv), found
    assert Path(found['share']) == share.resolve()
    assert Path(found['urdf']).is_file() and Path(found['params']).is_file()
    # pip ignores setup.cfg's install_scripts (meant for colcon): the scripts are on the venv's bin.
    assert not (venv / 'lib' / PACKAGE).exists()
    for script in ('grasp-ik', 'grasp_ik_node'):
        out = _run([str(venv / 'bin' / script), '--help'], env=foreign_python_env, cwd=tmp_path)
        assert out.startswith('usage:'), out


def test_resources_from_the_source_checkout(repo_root):
    assert Path(resources.__file__).resolve().is_relative_to(repo_root)
    assert resources.share_dir() == repo_root
    assert resources.default_robot_description() == repo_root / 'urdf' / 'scara_gripper.urdf'
    assert resources.default_params_file() == repo_root / 'config' / 'grasp_ik.yaml'
    assert resources.share_file('package.xml') == repo_root / 'package.xml'
    if (repo_root / 'examples' / 'default_examples').is_dir():
        assert resources.default_examples_bag() == repo_root / 'examples' / 'default_examples'


def _editable_install_of_this_checkout(repo_root: Path) -> bool:
    # Every distribution of that name: the repository's own *.egg-info (from pip -e) may come first.
    for distribution in metadata.distributions(name=PACKAGE):
        info = json.loads(distribution.read_text('direct_url.json') or '{}')
        if info.get('dir_info', {}).get('editable') and info.get('url') == repo_root.as_uri():
            return True
    return False


def test_resources_from_the_editable_install(repo_root, ros_env, tmp_path):
    if not _editable_install_of_this_checkout(repo_root):
        pytest.skip('this venv has no `pip install -e` of this checkout (make test makes one)')
    env = dict(ros_env)
    env.pop('PYTHONPATH', None)
    found = _probe(sys.executable, env=env, cwd=tmp_path)  # away from the repo: imported via pip -e
    assert Path(found['module']).resolve().is_relative_to(repo_root), found
    assert Path(found['share']) == repo_root
