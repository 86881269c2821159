"""Shared pieces of the URDF-robot tests: small synthetic URDFs and reachable contact sets."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from grasp_ik_ros.bench.spatial import random_contact_sets
from grasp_ik_ros.robots.urdf.examples import example_robot

__all__ = ['ALL_KINDS', 'example_robot', 'random_contact_sets', 'urdf', 'write']


def urdf(body: str, name: str = 'test_robot') -> str:
    """A URDF document around ``body`` (links and joints)."""
    return f'<?xml version="1.0"?>\n<robot name="{name}">\n{body}\n</robot>\n'


def write(tmp_path: Path, body: str, name: str = 'robot.urdf') -> Path:
    """``body`` as a URDF file in ``tmp_path``."""
    path = tmp_path / name
    path.write_text(urdf(body))
    return path


def link(name: str) -> str:
    """A link with a mesh nobody can resolve (meshes are never loaded)."""
    return (f'<link name="{name}"><visual><geometry><mesh filename="package://nowhere/{name}.stl"/>'
            '</geometry></visual></link>')


def joint(name: str, kind: str, parent: str, child: str, xyz='0 0 0', rpy='0 0 0', axis='0 0 1',
          limit: tuple[float, float] | None = (-1.5, 1.5), mimic: str = '') -> str:
    """A joint element."""
    lim = f'<limit lower="{limit[0]}" upper="{limit[1]}" effort="1" velocity="1"/>' if limit else ''
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="{xyz}" rpy="{rpy}"/><axis xyz="{axis}"/>{lim}{mimic}</joint>')


#: Every supported joint kind: revolute, continuous, prismatic, fixed, a mimic with multiplier and offset
#: (on another branch than its leader), two tips, odd origins and axes.
ALL_KINDS = '\n'.join([
    link('base'), link('l1'), link('l2'), link('l3'), link('palm'), link('f1'), link('tip1'), link('f2'),
    link('tip2'), link('floating_thing'),
    joint('j1', 'revolute', 'base', 'l1', xyz='0 0 0.1', rpy='0.1 -0.2 0.3', axis='0 0 1', limit=(-2.5, 2.5)),
    joint('j2', 'continuous', 'l1', 'l2', xyz='0.2 0.05 0', rpy='1.5707963 0 0', axis='0 1 1', limit=None),
    joint('j3', 'prismatic', 'l2', 'l3', xyz='0 0 0.3', axis='1 0 0', limit=(0.0, 0.2)),
    joint('mount', 'fixed', 'l3', 'palm', xyz='0.05 0 0', rpy='0 0.4 0', limit=None),
    joint('f1_joint', 'revolute', 'palm', 'f1', xyz='0 0.03 0.02', axis='1 0 0', limit=(-1.0, 1.2)),
    joint('tip1_fixed', 'fixed', 'f1', 'tip1', xyz='0 0 0.05', limit=None),
    joint('f2_joint', 'revolute', 'palm', 'f2', xyz='0 -0.03 0.02', axis='1 0 0', limit=(-2.0, 2.0),
          mimic='<mimic joint="f1_joint" multiplier="-0.5" offset="0.1"/>'),
    joint('tip2_fixed', 'fixed', 'f2', 'tip2', xyz='0 0 0.04', rpy='0 0 0.7', limit=None),
    joint('float_joint', 'floating', 'base', 'floating_thing', limit=None),
])


def in_limits(robot, count: int, seed: int) -> np.ndarray:
    """(count + 2, m) uniform joint vectors within the limits, plus the all-lower and all-upper corners."""
    rng = np.random.default_rng(seed)
    q = robot.lower + rng.random((count, len(robot.lower))) * (robot.upper - robot.lower)
    return np.vstack([q, robot.lower, robot.upper])
