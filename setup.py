"""Setuptools build of the ament_python package grasp_ik_ros (colcon and pip alike)."""

from pathlib import Path

from setuptools import find_packages, setup

PACKAGE_NAME = 'grasp_ik_ros'
HERE = Path(__file__).resolve().parent


def _files(pattern: str) -> list[str]:
    """Files matching a glob relative to the package root, as sorted relative paths."""
    return sorted(path.relative_to(HERE).as_posix() for path in HERE.glob(pattern) if path.is_file())


def _example_bags() -> list[tuple[str, list[str]]]:
    """One data_files entry per bag directory under ``examples/`` (none while it is absent)."""
    examples = HERE / 'examples'
    if not examples.is_dir():
        return []
    entries = []
    for bag in sorted(path for path in examples.iterdir() if path.is_dir()):
        files = _files(f'examples/{bag.name}/*')
        if files:
            entries.append((f'share/{PACKAGE_NAME}/examples/{bag.name}', files))
    return entries


setup(
    name=PACKAGE_NAME,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    package_data={PACKAGE_NAME: ['py.typed']},
    data_files=[
        ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE_NAME}']),
        (f'share/{PACKAGE_NAME}', ['package.xml']),
        (f'share/{PACKAGE_NAME}/config', _files('config/*.yaml')),
        (f'share/{PACKAGE_NAME}/config/hands', _files('config/hands/*.yaml') + _files('config/hands/*.srdf')),
        (f'share/{PACKAGE_NAME}/urdf', _files('urdf/*.urdf')),
        *_example_bags(),
    ],
    install_requires=['numpy', 'rosbags', 'numba', 'python-fcl', 'trimesh', 'tqdm'],
    extras_require={'ray': ['ray>=2.40']},  # grasp-ik solve --ray (cli/workers.py)
    python_requires='>=3.10',
    zip_safe=False,  # py.typed (PEP 561)
    maintainer='grasp_ik_ros maintainers',
    maintainer_email='maintainer@example.com',
    description='Tree-based grasp inverse kinematics with redundancy resolution by imitation.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'grasp-ik = grasp_ik_ros.cli.main:main',
            'grasp_ik_node = grasp_ik_ros.ros.command:main',
        ],
    },
)
