"""The SCARA scan's shortcuts change no answer.

The shortcuts: the collision prefilter (and the crossing-number test without NaN slopes), the
batched collision tests of the refinement, the kept kinematics, and the batched leaves below the
first joint level (imitate mode).

Each shortcut is compared with the plain computation it replaces, on the shipped held-out contact sets
(with their contours) and on random segments, including grid-aligned (degenerate) ones.
"""

import json
from pathlib import Path

import numpy as np
import pytest

from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.core.robot import all_assignments
from grasp_ik_ros.core.tree import IKTree
from grasp_ik_ros.robots.scara import feasibility
from grasp_ik_ros.robots.scara.model import RobotModel

GOLDEN = json.loads((Path(__file__).parents[2] / 'core' / 'data' / 'golden_answers.json').read_text())
QUERIES = [ContactSet.from_dict(e['contacts']) for e in GOLDEN['held_out'][:10]]
ROBOT = RobotModel.from_urdf()


def all_pairs_hit(p0, p1, poly):
    """The reference: every segment against every edge (orientation tests), or its start inside."""
    e0, e1 = poly.e0, poly.e1
    e = e1 - e0
    d = p1 - p0
    w0x, w0y = e0[None, :, 0] - p0[:, None, 0], e0[None, :, 1] - p0[:, None, 1]
    w1x, w1y = e1[None, :, 0] - p0[:, None, 0], e1[None, :, 1] - p0[:, None, 1]
    o1 = d[:, None, 0] * w0y - d[:, None, 1] * w0x
    o2 = d[:, None, 0] * w1y - d[:, None, 1] * w1x
    v1x, v1y = p1[:, None, 0] - e0[None, :, 0], p1[:, None, 1] - e0[None, :, 1]
    o3 = -(e[None, :, 0] * w0y - e[None, :, 1] * w0x)
    o4 = e[None, :, 0] * v1y - e[None, :, 1] * v1x
    hit = np.any((o1 * o2 <= 0) & (o3 * o4 <= 0) & ((o1 != 0) | (o2 != 0)), axis=1)
    return hit | plain_points_in_polygon(p0, poly)


def plain_points_in_polygon(p, poly):
    """The reference crossing-number test: each edge's crossing abscissa with NaN / inf slopes kept."""
    x, y = p[:, 0:1], p[:, 1:2]
    cond = (poly.ya > y) != (poly.yb > y)
    with np.errstate(invalid='ignore', divide='ignore'):
        xint = poly.xa + (y - poly.ya) * ((poly.xb - poly.xa) / (poly.yb - poly.ya))
    return (np.sum(cond & (x < xint), axis=1) % 2) == 1


@pytest.mark.parametrize('aligned', [False, True])
def test_point_in_polygon_equals_the_plain_crossing_number(aligned):
    rng = np.random.default_rng(11)
    inside = 0
    for _ in range(60):
        k = int(rng.integers(3, 30))
        ang = np.sort(rng.uniform(0, 2 * np.pi, k))
        poly = np.c_[np.cos(ang), np.sin(ang)] * rng.uniform(0.5, 1.0, (k, 1))
        p = rng.uniform(-1.2, 1.2, (200, 2))
        if aligned:  # horizontal edges, points at vertex heights and on edges
            poly, p = np.round(poly * 4) / 4, np.round(p * 4) / 4
            p[:20] = poly[rng.integers(0, k, 20)]
        edges = feasibility.PolygonEdges(poly)
        got = feasibility.points_in_polygon(p, edges)
        np.testing.assert_array_equal(got, plain_points_in_polygon(p, edges))
        inside += int(got.sum())
    assert 0 < inside < 60 * 200


@pytest.mark.parametrize('aligned', [False, True])
def test_prefiltered_polygon_test_equals_all_pairs(aligned):
    rng = np.random.default_rng(7)
    hits = 0
    for _ in range(60):
        k = int(rng.integers(3, 30))
        ang = np.sort(rng.uniform(0, 2 * np.pi, k))
        poly = np.c_[np.cos(ang), np.sin(ang)] * rng.uniform(0.5, 1.0, (k, 1))
        p0 = rng.uniform(-1.5, 1.5, (150, 2))
        p1 = p0 + rng.normal(0, 0.7, (150, 2))
        if aligned:  # shared coordinates: segments through vertices, collinear with edges
            poly, p0, p1 = (np.round(v * 4) / 4 for v in (poly, p0, p1))
        p0[:15] = poly[rng.integers(0, k, 15)]  # starting on a vertex
        p1[15:30] = poly[rng.integers(0, k, 15)]  # ending on one
        edges = feasibility.PolygonEdges(poly)
        got = feasibility.segments_hit_polygon(p0, p1, edges)
        np.testing.assert_array_equal(got, all_pairs_hit(p0, p1, edges))
        hits += int(got.sum())
    assert 0 < hits < 60 * 150  # both outcomes are exercised


def test_one_pose_and_many_poses_collide_alike():
    rng = np.random.default_rng(3)
    poly = feasibility.PolygonEdges(np.array([[0.4, 0.0], [0.5, 0.0], [0.5, 0.1], [0.4, 0.1]]))
    poses = []
    for _ in range(200):
        th = float(rng.uniform(-np.pi, np.pi))
        poses.append((th, float(rng.uniform(0.3, 0.6)), float(rng.uniform(-0.1, 0.2)), rng.uniform(0, 0.11, 3).tolist(),
                      [0.0, 0.0, 0.0], [1.0, -1.0, -1.0], [0.08, 0.06, 0.1], [-0.06, 0.06, 0.06]))
    many = feasibility.poses_collide(0.07, poly, poses)
    one = [feasibility.pose_collides(0.07, poly, *p) for p in poses]
    assert many == one and 0 < sum(many) < len(poses)
    # the batched test of the model's check of an answer agrees too
    for pose, hit in zip(poses[:40], many):
        th, tx, ty, slides, dxs, dys, bxs, bys = pose
        c, s = np.cos(th), np.sin(th)
        bw = np.array([[c * bx - s * by + tx, s * bx + c * by + ty] for bx, by in zip(bxs, bys)])
        dw = np.array([[c * dx - s * dy, s * dx + c * dy] for dx, dy in zip(dxs, dys)])
        tips = bw + np.asarray(slides)[:, None] * dw
        assert bool(feasibility.collisions(0.07, bw[None], tips[None], dw[None], np.array([[tx, ty, th]]), poly)[0]) \
            == hit


def test_refinement_with_batched_collision_tests_finds_the_same_edges(monkeypatch):
    """The probes' collision tests settled together give every edge the probe-by-probe refinement gives."""
    ik = ROBOT.partial_ik(0.5)

    def scans(contacts):
        ctx = ik.for_contacts(contacts)
        return [(a.assignment, [(f.intervals, f.points) for f in a.families]) for a in ctx.assignments(
            all_assignments(3))]

    batched = [scans(c) for c in QUERIES]
    from grasp_ik_ros.robots.scara.single_point import PointEvaluation

    # probe by probe: every probe tested at once (the deferral switched off)
    monkeypatch.setattr(PointEvaluation, '_root_point_deferred',
                        lambda self, row, x, root, pending: self._root_point(row, x, root))
    assert [scans(c) for c in QUERIES] == batched
    assert any(c.contour is not None for c in QUERIES)


def test_a_settled_pose_that_collides_is_refined_again():
    """A provisional (collision-free) answer that turns out to collide is replaced by the exact one."""
    contacts = next(c for c in QUERIES if c.contour is not None)
    ctx = ROBOT.partial_ik(0.5).for_contacts(contacts)
    aik = ctx.assignments(all_assignments(3))[0]
    pending: dict = {}
    x = 0.25
    ctx._points.pop((aik.pidx, x, 0), None)
    got = ctx._root_point_deferred(aik.pidx, x, 0, pending)
    exact = ctx._point3(aik.pidx, x, (0,))[0]
    if pending:  # the pose needed a collision test: settling gives the exact answer
        wrong = ctx._settle(pending)
        assert ctx._points[(aik.pidx, x, 0)][2] == exact[2]
        assert (got[2] != exact[2]) == bool(wrong)
    else:
        assert got[2] == exact[2]


def test_kept_kinematics_are_those_of_the_configuration_asked():
    rng = np.random.default_rng(0)
    q1 = ROBOT.home() + rng.normal(0, 0.1, len(ROBOT.joints))
    q2 = q1.copy()
    q2[0] += 0.2
    a = ROBOT.fk(q1)
    assert ROBOT.fk(q1.copy()) is a  # the same configuration again: kept
    b = ROBOT.fk(q2)
    assert not np.allclose(a.tips, b.tips)
    np.testing.assert_allclose(ROBOT.fk(q1).tips, a.tips)
    with pytest.raises(ValueError):
        a.tips[0, 0] = 1.0  # shared, so read-only
    batch = ROBOT.fk(np.stack([q1, q2]))
    np.testing.assert_allclose(batch.tips[1], b.tips)


def subtree_is_finite(tree, node):
    stack = [node]
    while stack:
        cur = stack.pop()
        if tree.is_leaf(cur):
            continue
        kids = tree.children(cur)
        if cur.children_domain is not None and cur.children_domain.value == 'range':
            return False
        stack.extend(kids)
    return True


def test_first_level_leaves_are_the_trees_leaves():
    """Below each value of the first joint level: the same leaves as the tree descended (finite levels)."""
    ik = ROBOT.partial_ik(0.5)
    compared = 0
    for contacts in QUERIES:
        tree = IKTree(ik, contacts, 20)
        for assignment in tree.feasible_assignments:
            leaf = tree.assignment_leaf(assignment)
            kids = tree.children(leaf)
            batch = tree.assignment_ik(assignment).first_level_leaves([k.value for k in kids], 20)
            for kid, got in zip(kids, batch):
                assert len(got) and np.all(got[:, ROBOT.index('abduction')] == kid.value)
                for q in got:
                    assert not ROBOT.violations(q, contacts, assignment, 0.5, 1e-6)
                if subtree_is_finite(tree, kid):
                    want = np.array([tree.solution(x) for x in tree.leaves(kid)])
                    assert len(want) == len(got)
                    d = np.abs(want[:, None, :] - got[None, :, :]).max(axis=2)
                    assert d.min(axis=1).max() < 1e-9 and d.min(axis=0).max() < 1e-9
                    compared += 1
    assert compared > 50


def test_first_level_leaves_only_below_the_abduction():
    """Another hierarchy (the abduction not first): the batch is not offered, the tree is descended."""
    other = ROBOT.with_hierarchy(['elbow'] + [n for n in ROBOT.hierarchy if n != 'elbow'])
    aik = other.partial_ik(0.5).for_contacts(QUERIES[0]).assignment((0, 1, 2))
    assert aik.first_level_leaves([0.1]) is None
