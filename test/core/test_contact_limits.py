"""Contact sets refuse what cannot be right, cheaply, and keep the solve bounded (issue 12, findings 3, 4, 9)."""

import time

import numpy as np
import pytest

from grasp_ik_ros.core.contacts import CONTOUR_CONTACT_TOLERANCE, MAX_CONTACTS, MAX_CONTOUR_VERTICES, ContactSet
from grasp_ik_ros.errors import InvalidContactsError

SQUARE = [[0.5, -0.02], [0.54, -0.02], [0.54, 0.02], [0.5, 0.02]]
ON_SQUARE = ([[0.5, 0.0], [0.54, 0.0], [0.52, 0.02]], [[-1, 0], [1, 0], [0, 1]])


def circle(k, centre=(0.52, 0.0), radius=0.03):
    a = np.linspace(0, 2 * np.pi, k, endpoint=False)
    return np.stack([centre[0] + radius * np.cos(a), centre[1] + radius * np.sin(a)], axis=1)


def test_a_contour_far_from_the_contacts_is_refused():
    far = (np.array(SQUARE) + [1.5, 0.0]).tolist()
    with pytest.raises(InvalidContactsError, match='from the contour'):
        ContactSet.create(*ON_SQUARE, contour=far, contour_tolerance=CONTOUR_CONTACT_TOLERANCE)
    assert ContactSet.create(*ON_SQUARE, contour=SQUARE, contour_tolerance=CONTOUR_CONTACT_TOLERANCE).contour.shape \
        == (4, 2)


def test_a_self_intersecting_contour_is_refused():
    bow_tie = [[0.5, -0.02], [0.54, 0.02], [0.54, -0.02], [0.5, 0.02]]
    with pytest.raises(InvalidContactsError, match='cross'):
        ContactSet.create(*ON_SQUARE, contour=bow_tie)


def test_a_huge_contour_is_resampled_to_the_maximum_and_says_so():
    contour = circle(100_000)
    angles = np.array([0.0, 2.0, 4.0])
    points = np.stack([0.52 + 0.03 * np.cos(angles), 0.03 * np.sin(angles)], axis=1)
    t0 = time.perf_counter()
    cs = ContactSet.create(points, points - [0.52, 0.0], contour=contour)
    elapsed = time.perf_counter() - t0
    assert cs.contour.shape == (MAX_CONTOUR_VERTICES, 2)
    assert 'resampled from 100000' in cs.meta['contour_note']
    assert elapsed < 30.0  # bounded work (generous for a loaded machine: quadratic in 100 000 would take minutes)


@pytest.mark.parametrize('count', [MAX_CONTACTS + 1, 20_000, 1_000_000])
def test_too_many_contacts_are_refused_before_any_pairwise_work(count):
    points = np.zeros((count, 3))
    t0 = time.perf_counter()
    with pytest.raises(InvalidContactsError, match=f'at most {MAX_CONTACTS}'):
        ContactSet.create(points, points)
    assert time.perf_counter() - t0 < 10.0  # generous: pairwise work on 10^6 points would be 10^12 distances
