"""The numeric partial IK against the SCARA's closed form: edges within one scan step, the same finite sets.

The SCARA's answer is known in closed form (:mod:`grasp_ik_ros.robots.scara.kinematics`); the numeric
path (:mod:`grasp_ik_ros.robots.urdf.partial_ik`) serves the same URDF through ``config/hands/scara_gripper.yaml``
with the same hierarchy. For random reachable contact sets (the planar set for the closed form, the
same points at z = 0 as a spatial set for the numeric one), every assignment must be feasible for
both or neither; the root level (abduction: ranges) must have the same intervals within one scan
step (windows narrower than two steps may come as values verified in them); and below values inside both
intervals, every level must give the same finite set (the slides,
then the wrist of both elbow postures, ...) down to the leaves.
"""

import math

import numpy as np
import pytest
from urdf_helpers import example_robot

from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.core.robot import all_assignments
from grasp_ik_ros.errors import InvalidContactsError
from grasp_ik_ros.robots.scara.model import RobotModel

MU = 0.5
CONE = math.atan(MU)
CASES = 30
VALUE_TOL = 1e-5  # near parallel fingers (abduction ~ 0) the problem is ill-conditioned


def planar_cases(model: RobotModel, count: int, seed: int):
    """Planar and spatial copies of contact sets from random configurations (normals tilted in the plane)."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < count:
        q = model.lower + rng.random(len(model.joints)) * (model.upper - model.lower)
        k = model.fk(q)
        angle = rng.uniform(-0.9 * CONE, 0.9 * CONE, model.n_fingers)
        c, s = np.cos(angle), np.sin(angle)
        n = -k.directions
        normals = np.stack([c * n[:, 0] - s * n[:, 1], s * n[:, 0] + c * n[:, 1]], axis=1)
        try:
            planar = ContactSet.create(k.tips, normals)
        except InvalidContactsError:
            continue
        out.append((planar, ContactSet.create(k.tips, normals, spatial=True)))
    return out


def same_finite_sets(a, b) -> bool:
    return (a.kind == b.kind and len(a.intervals) == len(b.intervals) == 0 and len(a.values) == len(b.values)
            and (not len(a.values) or float(np.max(np.abs(a.values - b.values))) <= VALUE_TOL))


@pytest.fixture(scope='module')
def robots():
    closed, numeric = RobotModel.from_urdf(), example_robot('scara')
    assert closed.hierarchy == numeric.hierarchy
    return closed, numeric


# seeds 23-25 each held a set on which the numeric path of an earlier version (half the root's random
# starts, one continuation round, 15-iteration scan completions) missed a feasible assignment or part of a range
@pytest.mark.parametrize('seed', [21, 23, 24, 25])
def test_numeric_domains_agree_with_the_closed_form(robots, seed):
    closed, numeric = robots
    cik, nik = closed.partial_ik(MU), numeric.partial_ik(MU)
    step = (numeric.upper[numeric.index('abduction')] - numeric.lower[numeric.index('abduction')]) / (
        nik.settings.scan_samples - 1)
    perms = all_assignments(3)
    compared = {'feasible': 0, 'intervals': 0, 'finite levels': 0, 'two postures': 0}
    for planar, spatial in planar_cases(closed, CASES, seed=seed):
        exact = dict(zip(perms, cik.for_contacts(planar).assignments(perms)))
        numer = dict(zip(perms, nik.for_contacts(spatial).assignments(perms)))
        for p in perms:
            assert exact[p].feasible() == numer[p].feasible(), f'assignment {p}: feasibility differs'
            if not exact[p].feasible():
                continue
            compared['feasible'] += 1
            a, b = exact[p].domain(()), numer[p].domain(())
            # every numeric range is a closed-form one, edges within a step; every closed-form range wider than two
            # steps is a numeric one; a narrower window may come as values verified in it, or be missed
            def match(lo, hi, others):
                return [k for k, (o_lo, o_hi) in enumerate(others) if abs(o_lo - lo) <= step and abs(o_hi - hi) <= step]

            pairs = []
            for lo, hi in b.intervals:
                found = match(lo, hi, a.intervals)
                assert len(found) == 1, f'{p}: numeric range [{lo}, {hi}] not in {a}'
                pairs.append((max(lo, a.intervals[found[0]][0]), min(hi, a.intervals[found[0]][1])))
            for lo, hi in a.intervals:
                assert hi - lo < 2 * step or match(lo, hi, b.intervals), f'{p}: range [{lo}, {hi}] missing in {b}'
            assert all(any(lo - step <= v <= hi + step for lo, hi in a.intervals) for v in b.values), f'{p}: {a} {b}'
            compared['intervals'] += len(pairs)
            for lo, hi in pairs:
                for f in (0.1, 0.5, 0.9):  # values inside both (the edges may differ by up to a step)
                    pa = pb = (float(lo + f * (hi - lo)),)
                    while len(pa) < len(closed.joints):
                        da, db = exact[p].domain(pa), numer[p].domain(pb)
                        assert same_finite_sets(da, db), f'{p} below {pa}: {da} against {db}'
                        compared['finite levels'] += 1
                        compared['two postures'] += da.joint == 'wrist' and len(da.values) == 2
                        pa, pb = pa + (float(da.values[0]),), pb + (float(db.values[0]),)
    # the comparison covered what it claims: ranges, finite sets, and the two elbow postures
    assert compared['feasible'] >= CASES and compared['intervals'] >= CASES // 2, compared
    assert compared['finite levels'] >= 6 * 3 * CASES // 2 and compared['two postures'] >= 10, compared
