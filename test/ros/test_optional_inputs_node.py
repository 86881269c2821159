"""One rule for optional inputs, in the node (issue 24, item 2): an unusable contour is ignored, not the grasp.

A contour sent with a contact set (same stamp) that has no area, a NaN, crossing edges, a vertex
off the plane, another frame, or that passes far from the contacts is ignored: the answer is the
one of the contacts alone, and its message says which contour was ignored and why (as for an
unusable shape, test/ros/test_shape_messages.py). The contact set itself is refused only for its
own faults.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
from node_helpers import ROBOT, send_contacts

from grasp_ik_ros import messages
from grasp_ik_ros.core.contacts import ContactSet

pytestmark = pytest.mark.ros


def _untimed(message: str) -> str:
    """The answer of a solve message: its assignment (or failure) and posture, not the times or the notes."""
    posture = re.search(r'posture (\S+) \[', message)
    return f'{message.split(";")[0]}; posture {posture.group(1) if posture else None}'


def _polygon(contour, sec: int, frame: str = ROBOT.base_frame, z: float = 0.0, nan: bool = False):
    msg = messages.contour_to_polygon(contour, frame, messages.seconds_to_stamp(sec))
    msg.polygon.points[1].z = z
    if nan:
        msg.polygon.points[2].x = float('nan')
    return msg


def _around(points, scale: float = 0.1):
    return points.mean(axis=0) + scale * np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])


CASES = {
    'no area': (lambda p: np.array([[0.0, 0.0], [0.1, 0.1], [0.2, 0.2]]), {}, 'encloses no area'),
    'a NaN': (_around, {'nan': True}, 'NaN'),
    'crossing edges': (lambda p: _around(p)[[0, 2, 1, 3]], {}, 'cross'),
    'off the plane': (_around, {'z': 0.2}, 'off the plane'),
    'another frame': (_around, {'frame': 'world'}, 'world'),
}


@pytest.fixture
def node_and_contacts(make_node, data):
    node = make_node(examples=str(data['bag']))
    query = data['queries'][0][1]
    contacts = ContactSet.create(query.points, query.normals)  # no contour, no com
    send_contacts(node, contacts, sec=5)
    ok, message = node.solve_latest()
    assert 'contour: none' in message
    return node, contacts, ok, _untimed(message)


@pytest.mark.parametrize('case', list(CASES))
def test_an_unusable_contour_is_ignored_with_its_reason_and_the_contacts_solved_alone(node_and_contacts, case):
    node, contacts, alone_ok, alone = node_and_contacts
    make, kwargs, reason = CASES[case]
    node.handle_contour(_polygon(make(contacts.points), 40, **kwargs))
    send_contacts(node, contacts, sec=40)
    ok, message = node.solve_latest()
    assert 'contour: same stamp, ignored (it was refused: ' in message and reason in message, message
    assert ok == alone_ok and _untimed(message) == alone, (message, alone)


def test_a_contour_far_from_the_contacts_is_ignored_and_a_fitting_one_used(node_and_contacts, data):
    node, contacts, alone_ok, alone = node_and_contacts
    far = _around(contacts.points, 0.05) + np.array([1.5, 0.0])
    node.handle_contour(_polygon(far, 41))
    send_contacts(node, contacts, sec=41)
    ok, message = node.solve_latest()
    assert 'contour: same stamp, ignored (it does not fit the contacts: contact' in message, message
    assert 'from the contour (at most 0.005 m)' in message
    assert ok == alone_ok and _untimed(message) == alone
    own = data['queries'][0][1].contour
    if own is not None:  # the query's own outline fits: used
        node.handle_contour(_polygon(own, 43))
        send_contacts(node, contacts, sec=43)
        assert node.solve_latest()[1].endswith('contour: same stamp]')


def test_a_contact_set_is_still_refused_for_its_own_faults(node_and_contacts):
    node, contacts, _, _ = node_and_contacts
    node.handle_contour(_polygon(_around(contacts.points), 42))
    pts = contacts.points.copy()
    pts[1] = pts[0]  # two contacts at one place
    send_contacts(node, ContactSet(pts, contacts.normals, None, None, contacts.frame_id, None, {}), sec=42)
    ok, message = node.solve_latest()
    assert not ok and 'was refused' in message and 'coincide' in message, message
