"""The paper's own observations (Sec. V, Fig. 9) as assertions on the shape of the IK tree.

* A box-like contact set (a parallel grasp) gives abduction ``j_1 = 0`` and a range for the next
  joint, the first finger slide (``finger_2_slide``). With friction (mu = 0.5) the box also admits
  spread grasps for abductions up to the cones' slack (``a <= atan(mu)``): ``j_1 = 0`` is then an
  isolated value next to that range; frictionless (mu = 0) it is the only value (up to the checks'
  numerical tolerance), as in the paper.
* A round one gives a range of abduction values ``j_1 > 0`` and single values for the slides
  below it.
* Below the hand, the SCARA arm adds elbow up and elbow down: the wrist level has two values,
  whose completions have elbows of opposite sign, and everything else is a single value.

Contact sets are made from forward kinematics: a box whose two parallel faces touch the
fingertips at abduction 0, and the circle through the fingertips at abduction 0.3 (radial
normals, the circle as contour); also the fingertips at abduction 0.3 with normals along the
closing directions and no contour (the kinematic situation alone).
"""

import math

import numpy as np
import pytest

from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.core.tree import IKTree
from grasp_ik_ros.robots.scara.model import RobotModel
from grasp_ik_ros.robots.scara.partial_ik import PlanarHandIK

ROBOT = RobotModel.from_urdf()
IK = PlanarHandIK(ROBOT)
ARM = (0.3, -1.2, 0.5)
IDENTITY = (0, 1, 2)
HIER = ROBOT.hierarchy


def _to_world(q, pts_palm, vec_palm):
    palm = ROBOT.fk(q).palm
    c, s = math.cos(palm[2]), math.sin(palm[2])
    rot = np.array([[c, -s], [s, c]])
    return pts_palm @ rot.T + palm[:2], vec_palm @ rot.T


def box_contacts(s1=0.045, s23=0.05):
    """A box held across two parallel faces at abduction 0: thumb on one face, fingers 2 and 3 on the other."""
    q = np.array([*ARM, 0.0, s1, s23, s23])
    tips = ROBOT.fk(q).tips
    y_lo, y_hi = -0.06 + s1, 0.06 - s23
    box = np.array([[0.03, y_lo], [0.13, y_lo], [0.13, y_hi], [0.03, y_hi]])
    contour, _ = _to_world(q, box, np.zeros((0, 2)))
    _, normals = _to_world(q, np.zeros((0, 2)), np.array([[0.0, -1.0], [0.0, 1.0], [0.0, 1.0]]))
    return q, ContactSet.create(tips, normals, contour=contour)


def _circumcentre(p):
    (ax, ay), (bx, by), (cx, cy) = p
    d = 2 * (ax * (by - cy) + bx * (cy - ay) + cx * (ay - by))
    ux = ((ax * ax + ay * ay) * (by - cy) + (bx * bx + by * by) * (cy - ay) + (cx * cx + cy * cy) * (ay - by)) / d
    uy = ((ax * ax + ay * ay) * (cx - bx) + (bx * bx + by * by) * (ax - cx) + (cx * cx + cy * cy) * (bx - ax)) / d
    return np.array([ux, uy])


def round_contacts(abduction=0.3, slides=(0.016, 0.0258, 0.0262)):
    """Three fingertips at a spread abduction on the circle through them (radial normals, contour; r = 4 cm)."""
    q = np.array([*ARM, abduction, *slides])
    tips = ROBOT.fk(q).tips
    centre = _circumcentre(tips)
    radius = float(np.linalg.norm(tips[0] - centre))
    th = np.linspace(0.0, 2 * math.pi, 128, endpoint=False)
    contour = centre + radius * np.stack([np.cos(th), np.sin(th)], axis=1)
    return q, ContactSet.create(tips, (tips - centre) / radius, contour=contour)


def spread_contacts(abduction=0.3, slides=(0.05, 0.04, 0.06)):
    """Fingertips at abduction 0.3 with normals along the closing directions, no contour."""
    q = np.array([*ARM, abduction, *slides])
    k = ROBOT.fk(q)
    return q, ContactSet.create(k.tips, -k.directions)


def _pick(dom):
    """A representative value of a domain: the middle of its first range, else its first value."""
    if dom.kind == 'range':
        return float(dom.intervals[0].mean())
    return float(dom.values[0])


def _check_arm(aik, prefix):
    """The wrist level has two values whose completions differ in elbow sign; the rest is single."""
    wrist = aik.domain(prefix)
    assert wrist.joint == 'wrist'
    assert wrist.kind == 'finite' and len(wrist.values) == 2, (wrist.kind, wrist.values)
    elbows = []
    for w in wrist.values:
        p = prefix + (float(w),)
        elbow = aik.domain(p)
        assert elbow.joint == 'elbow' and elbow.kind == 'single'
        shoulder = aik.domain(p + (float(elbow.values[0]),))
        assert shoulder.joint == 'shoulder' and shoulder.kind == 'single'
        elbows.append(float(elbow.values[0]))
        q = aik.solution(p + (float(elbow.values[0]), float(shoulder.values[0])))
        assert not ROBOT.violations(q, aik.contacts, aik.assignment, tol=1e-9)
    assert elbows[0] * elbows[1] < 0, elbows  # one elbow up (< 0), one elbow down (> 0)


def test_hierarchy_is_the_papers():
    assert HIER[:4] == ('abduction', 'finger_2_slide', 'finger_3_slide', 'finger_1_slide')
    assert HIER[4:] == ('wrist', 'elbow', 'shoulder')


def test_box_gives_abduction_zero_and_a_slide_range():
    q, cs = box_contacts()
    assert not ROBOT.violations(q, cs, IDENTITY, tol=1e-9)
    aik = IK.for_assignment(cs, IDENTITY)
    abd = aik.domain(())
    assert abd.joint == 'abduction'
    # j_1 = 0 is an isolated value (the parallel family) ...
    assert 0.0 in abd.values, (abd.kind, abd.values, abd.intervals)
    # ... and the only other values are the friction cones' slack: fingers 2 and 3 turn by +-a and
    # both must stay within atan(mu) of the box face's normal
    assert np.all(abd.intervals[:, 1] <= math.atan(IK.friction) + 1e-6)
    slide2 = aik.domain((0.0,))
    assert slide2.joint == 'finger_2_slide' and slide2.kind == 'range'
    assert slide2.contains(q[ROBOT.index('finger_2_slide')])
    # below the range, each slide value fixes the other slides (the hand slides along the fingers)
    for v in np.linspace(*slide2.intervals[0], 5):
        p = (0.0, float(v))
        s3 = aik.domain(p)
        assert s3.joint == 'finger_3_slide' and s3.kind == 'single'
        s1 = aik.domain(p + (float(s3.values[0]),))
        assert s1.joint == 'finger_1_slide' and s1.kind == 'single'
    p = (0.0, float(q[ROBOT.index('finger_2_slide')]))
    p = p + (_pick(aik.domain(p)),)
    p = p + (_pick(aik.domain(p)),)
    _check_arm(aik, p)


def test_box_without_friction_gives_only_abduction_zero():
    """Frictionless contacts (mu = 0): the box admits the parallel grasp only, the paper's j_1 = 0.

    Up to the feasibility checks' numerical tolerance: a sliver of spread abductions within 1e-5 rad
    of 0 may remain.
    """
    _, cs = box_contacts()
    aik = PlanarHandIK(ROBOT, friction=0.0).for_assignment(cs, IDENTITY)
    abd = aik.domain(())
    assert 0.0 in abd.values, (abd.kind, abd.values, abd.intervals)
    assert np.all(np.abs(abd.values) <= 1e-5) and np.all(np.abs(abd.intervals) <= 1e-5)
    assert aik.domain((0.0,)).kind == 'range'


@pytest.mark.parametrize('make', [round_contacts, spread_contacts], ids=['circle', 'spread_0.3'])
def test_round_gives_an_abduction_range_and_single_slides(make):
    q, cs = make()
    assert not ROBOT.violations(q, cs, IDENTITY, tol=1e-9)
    aik = IK.for_assignment(cs, IDENTITY)
    abd = aik.domain(())
    assert abd.kind == 'range', (abd.kind, abd.values)
    assert np.all(abd.intervals[:, 0] > 0.0)  # j_1 > 0: no parallel grasp of a round set
    assert abd.contains(q[3])
    for a in np.linspace(*abd.intervals[0], 5):
        prefix = (float(a),)
        for joint in ('finger_2_slide', 'finger_3_slide', 'finger_1_slide'):
            dom = aik.domain(prefix)
            assert dom.joint == joint and dom.kind == 'single', (a, joint, dom.kind, dom.values)
            prefix = prefix + (float(dom.values[0]),)
        _check_arm(aik, prefix)


def test_round_slides_follow_the_abduction():
    """At the demonstrated abduction, the single slide values are the demonstrated ones."""
    q, cs = spread_contacts()
    aik = IK.for_assignment(cs, IDENTITY)
    prefix = (float(q[3]),)
    for joint in ('finger_2_slide', 'finger_3_slide', 'finger_1_slide'):
        dom = aik.domain(prefix)
        assert dom.values[0] == pytest.approx(q[ROBOT.index(joint)], abs=1e-9)
        prefix = prefix + (float(dom.values[0]),)


@pytest.mark.parametrize('make', [box_contacts, round_contacts], ids=['box', 'circle'])
def test_tree_node_counts_match_fig9(make):
    """The full joint subtree of the demonstrated assignment has the Fig. 9 shape at R = 20.

    For the box it is the subtree below the abduction node 0 (the parallel grasp).
    """
    r = 20
    _, cs = make()
    tree = IKTree(IK, cs, r)
    assert IDENTITY in tree.feasible_assignments
    node = tree.root
    for c in IDENTITY[:2]:
        node = next(k for k in tree.children(node) if k.value == c)
    abductions = tree.children(node)
    if make is box_contacts:
        top = [k for k in abductions if k.value == 0.0]
        assert len(top) == 1
    else:
        top = abductions
        assert len(top) >= r and all(k.value > 0.0 for k in top)  # a discretized range of j_1 > 0
    level = {}
    for sub in top:
        for leaf in tree.leaves(sub):
            cur = leaf
            while cur is not node:
                level.setdefault(cur.level, set()).add(id(cur))
                cur = cur.parent
    counts = [len(level[k]) for k in sorted(level)]
    names = [tree.level_joint(k) for k in sorted(level)]
    assert names == list(HIER)
    abd, s2, s3, s1, wrist, elbow, shoulder = counts
    if make is box_contacts:
        assert abd == 1 and s2 >= r  # j_1 = 0, then a discretized range of finger_2_slide
    else:
        assert s2 == abd  # single slide values below each abduction
    assert s3 == s1 == s2
    assert wrist == 2 * s1 and elbow == shoulder == wrist  # elbow up and down
