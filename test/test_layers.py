"""The folders' names tell what needs ROS: only ``ros/`` (and the benchmarks that drive the node) import rclpy.

``bags/``, ``cli/``, ``core/``, ``robots/``, ``sim/``, ``evaluation/`` and the top-level modules
(``messages``, ``errors``, ``resources``) import neither rclpy, a message package nor ``grasp_ik_ros.ros``.
"""

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / 'grasp_ik_ros'
#: Folders allowed to import ROS: the node and the benchmarks that start it.
ROS_FOLDERS = {'ros', 'bench'}
ROS_TOPS = ('rclpy', 'std_srvs', 'rcl_interfaces', 'builtin_interfaces', 'rosidl_runtime_py')


def _ros_imports(path: Path) -> list[str]:
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        names = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module]
        for name in names:
            top = name.split('.')[0]
            if top in ROS_TOPS or top.endswith('_msgs') or name.startswith('grasp_ik_ros.ros'):
                found.append(f'{path.relative_to(PACKAGE.parent)}:{node.lineno}: {name}')
    return found


def test_only_the_ros_folder_imports_ros():
    modules = [p for p in PACKAGE.rglob('*.py') if p.relative_to(PACKAGE).parts[0] not in ROS_FOLDERS]
    assert len(modules) > 40
    found = [line for p in sorted(modules) for line in _ros_imports(p)]
    assert not found, '\n'.join(found)


def test_the_check_finds_a_ros_import():
    probe = PACKAGE / 'bags' / 'reader.py'
    assert not _ros_imports(probe)
    assert _ros_imports(PACKAGE / 'ros' / 'node.py')
