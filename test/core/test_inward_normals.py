"""A contact set given the inward normals fails with a reason that says the convention (outward normals)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from grasp_ik_ros.bags.solver import load_solver
from grasp_ik_ros.cli.inputs import read_contacts
from grasp_ik_ros.core.contacts import INWARD_HINT, ContactSet, normals_face_inward
from grasp_ik_ros.robots.urdf.examples import example_robot

REPO = Path(__file__).resolve().parents[2]


def test_normals_facing_the_centre_are_told_apart():
    pinch = ContactSet.create(np.array([[0.0, 0.0], [0.1, 0.0]]), np.array([[-1.0, 0.0], [1.0, 0.0]]))
    assert not normals_face_inward(pinch)
    assert normals_face_inward(ContactSet.create(pinch.points, -pinch.normals))
    one_off = ContactSet.create(pinch.points, np.array([[1.0, 0.0], [1.0, 0.0]]))  # one towards, one away
    assert not normals_face_inward(one_off)


@pytest.mark.parametrize('robot, query', [('scara', 'scara_triangle'), ('panda', 'panda_box')])
def test_inward_normals_fail_with_the_convention_in_the_reason(robot, query):
    model = None if robot == 'scara' else example_robot(robot)
    solver, _report = load_solver(robot=model)
    contacts = read_contacts(str(REPO / 'examples' / 'queries' / f'{query}.json'), robot=solver.robot)
    assert solver.solve(contacts).success and not normals_face_inward(contacts)
    flipped = replace(contacts, normals=-contacts.normals)
    res = solver.solve(flipped)
    assert not res.success and res.reason.endswith(INWARD_HINT), res.reason
