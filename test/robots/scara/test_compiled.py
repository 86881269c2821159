"""The compiled closed-form evaluation (robots/scara/compiled.py) against the numpy one.

Both compute the same formulas in the same order; on the held-out and the shipped examples' contact
sets (contours included, so the collision test runs), at the scan grid and random abductions, for
every assignment, they must agree: the same feasibility, margins, palm angles and joint vectors, and
the same answers of a solve. The values agree bit for bit where numba's and numpy's elementary
functions do (as on this project's machines); on other CPUs they may differ in the last bits (a
difference of 1.8e-12 was seen on a finger slide of ~3e4, near a singular branch), so the values are
compared relative to their size (:func:`_same`).
"""

from __future__ import annotations

import json
import subprocess
import sys
from itertools import permutations
from pathlib import Path

import numpy as np
import pytest

from grasp_ik_ros.core.config import SolverParams
from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.core.solver import GraspSolver
from grasp_ik_ros.robots.scara import compiled
from grasp_ik_ros.robots.scara.model import RobotModel
from grasp_ik_ros.robots.scara.partial_ik import PlanarHandIK

pytestmark = pytest.mark.skipif(compiled.numba is None, reason='numba is not installed')

GOLDEN = json.loads((Path(__file__).parents[2] / 'core' / 'data' / 'golden_answers.json').read_text())
ROBOT = RobotModel.from_urdf()
# examples 26 and 27 have branches that only the collision test rules out
CONTACTS = [ContactSet.from_dict(e['contacts']) for e in GOLDEN['held_out'][:6] + GOLDEN['leave_one_out'][24:30]]


#: The compiled and the numpy values agree to this relative to each value, or to this times the typical
#: (median) size of its branch's or joint's values (a value near 0 got by cancellation keeps the absolute
#: error of its terms). The two paths differ by a few ulps where numba's and numpy's elementary functions
#: differ (6e-17 relative seen); a wrong formula, order or branch by far more (1e-6 and up).
RTOL = 1e-12


def _same(x, y, label):
    """The same NaN and inf entries (infinities of the same sign), the same finite values to RTOL (see there)."""
    assert x.shape == y.shape, label
    assert np.array_equal(np.isnan(x), np.isnan(y)), label
    assert np.array_equal(np.isinf(x), np.isinf(y)), label
    assert np.array_equal(x[np.isinf(x)], y[np.isinf(y)]), label
    # one scale per branch (margins, palm angles) or per joint (joint vectors): the last axis
    for j in range(x.shape[-1]):
        xj, yj = x[..., j], y[..., j]
        fin = np.isfinite(xj)
        if not fin.any():
            continue
        scale = float(np.median(np.abs(yj[fin])))
        np.testing.assert_allclose(xj[fin], yj[fin], rtol=RTOL, atol=RTOL * scale,
                                   err_msg=f'{label}, column {j} (median |value| {scale:.3g})')


def test_compiled_and_numpy_evaluations_agree(monkeypatch):
    ik = PlanarHandIK(ROBOT)
    rng = np.random.default_rng(11)
    lam = np.concatenate([ik.scan_grid, np.linspace(ik.a_lo, ik.a_hi, 400), rng.uniform(ik.a_lo, ik.a_hi, 100)])
    feasible = collided = 0
    for c, contacts in enumerate(CONTACTS):
        ctx = ik.for_contacts(contacts)
        ctx.assignments(list(permutations(range(3))))
        rows = np.repeat(np.arange(6), len(lam))
        x = np.tile(lam, 6)
        for want_q in (False, True):
            monkeypatch.delenv(compiled.NUMPY_SWITCH, raising=False)
            fast = ctx._spread_eval(x, rows, want_q=want_q)
            monkeypatch.setenv(compiled.NUMPY_SWITCH, '1')
            slow = ctx._spread_eval(x, rows, want_q=want_q)
            label = f'contact set {c}, want_q={want_q}'
            assert np.array_equal(fast.ok, slow.ok), label
            _same(fast.margin, slow.margin, label)
            _same(fast.theta, slow.theta, label)
            if want_q:
                _same(fast.q, slow.q, label)
            else:
                assert fast.q is None and slow.q is None
        feasible += int(fast.ok.sum())
        collided += int(((fast.margin >= -1e-12) & ~fast.ok).sum())
    assert feasible > 100, 'the contact sets should have feasible branches'
    assert collided >= 10, 'some branches should be ruled out by the collision test alone'


def test_the_comparison_allows_last_bits_and_catches_a_disagreement():
    ik = PlanarHandIK(ROBOT)
    ctx = ik.for_contacts(CONTACTS[0])
    ctx.assignments(list(permutations(range(3))))
    lam = ik.scan_grid
    q = ctx._spread_eval(np.tile(lam, 6), np.repeat(np.arange(6), len(lam)), want_q=True).q
    fin = np.isfinite(q)
    assert np.abs(q[fin]).max() > 1e4  # huge slides near singular branches, next to slides of some cm
    ulps = q.copy()
    ulps[fin] = np.nextafter(np.nextafter(q[fin], np.inf), np.inf)  # two ulps up, everywhere
    _same(ulps, q, 'two ulps')
    typical = tuple(np.argwhere(fin & (np.abs(q) > 0.01) & (np.abs(q) < 1.0))[0])
    for relative in (1e-9, -1e-10):
        wrong = q.copy()
        wrong[typical] *= 1 + relative
        with pytest.raises(AssertionError):
            _same(wrong, q, f'{relative:g} at {typical}')
    wrong = q.copy()
    wrong[fin & (np.abs(q) > 1e4)] *= 1 + 1e-10
    with pytest.raises(AssertionError):
        _same(wrong, q, 'the huge slides 1e-10 off')


def test_solves_agree_on_both_paths(monkeypatch):
    for mode in ('imitate', 'hybrid'):
        solver = GraspSolver(ROBOT, None, SolverParams(mode=mode))
        for contacts in CONTACTS[:4]:
            monkeypatch.delenv(compiled.NUMPY_SWITCH, raising=False)
            fast = solver.solve(contacts)
            monkeypatch.setenv(compiled.NUMPY_SWITCH, '1')
            slow = solver.solve(contacts)
            assert fast.success and slow.success
            assert fast.assignment == slow.assignment
            np.testing.assert_allclose(fast.positions, slow.positions, rtol=0, atol=1e-12)


def test_the_numpy_switch(monkeypatch):
    monkeypatch.delenv(compiled.NUMPY_SWITCH, raising=False)
    assert compiled.enabled()
    for off in ('1', 'yes'):
        monkeypatch.setenv(compiled.NUMPY_SWITCH, off)
        assert not compiled.enabled()
    monkeypatch.setenv(compiled.NUMPY_SWITCH, '0')
    assert compiled.enabled()


def test_numba_comes_with_the_partial_ik_and_the_first_solve_compiles_nothing():
    code = ('import sys\n'
            'from grasp_ik_ros.core.solver import GraspSolver\n'
            'from grasp_ik_ros.core.contacts import ContactSet\n'
            'from grasp_ik_ros.robots.scara import model\n'
            'robot = model.RobotModel.from_urdf()\n'
            'before = "numba" in sys.modules\n'
            'solver = GraspSolver(robot, None)  # makes the partial IK: numba and its functions are loaded\n'
            'from grasp_ik_ros.robots.scara import compiled, compiled_refine\n'
            'def sigs():\n'
            '    return {(m.__name__, k): len(f.signatures) for m in (compiled, compiled_refine)\n'
            '            for k, f in vars(m).items() if hasattr(f, "signatures")}\n'
            'warm = sigs()\n'
            f'for c in {[e["contacts"] for e in GOLDEN["held_out"][:6]]!r}:\n'
            '    assert solver.solve(ContactSet.from_dict(c)).success\n'
            'entries = ("_poses3", "_refine3", "_transitions_kernel", "_friction_kernel", "_jump_cells",\n'
            '           "_pose_hits")\n'
            'least = min(v for (_m, k), v in warm.items() if k in entries)\n'
            'print(before, "numba" in sys.modules, sigs() == warm, least)\n')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ['False', 'True', 'True', '1']


def test_compiled_refinement_finds_the_same_edges(monkeypatch):
    from grasp_ik_ros.robots.scara import branch_scan
    from grasp_ik_ros.sim.random_grasps import random_grasp

    rng = np.random.default_rng(4)
    sets = CONTACTS + [random_grasp(ROBOT, rng)[1] for _ in range(40)]

    def scans():
        ik = PlanarHandIK(ROBOT)
        every = list(permutations(range(3)))
        return [[(a.spread.intervals, a.spread.points) for a in ik.for_contacts(c).assignments(every)] for c in sets]

    fast = scans()
    kernel = branch_scan.compiled_kernel
    monkeypatch.setattr(branch_scan, 'compiled_kernel', lambda ik, name='spread3': None if name == 'refine3'
                        else kernel(ik, name))
    slow = scans()
    assert sum(len(iv) for s in fast for a in s for iv in a[0]) > 50, 'the scans should find many intervals'
    assert fast == slow


def test_compiled_peak_search_finds_the_same_brackets():
    """peaks3 = _find_peaks with the batch evaluation: windows across edges, inside ranges, where nothing is valid."""
    from grasp_ik_ros.robots.scara import branch_scan
    from grasp_ik_ros.robots.scara.compiled_refine import peaks3
    from grasp_ik_ros.sim.random_grasps import random_grasp

    rng = np.random.default_rng(6)
    ik = PlanarHandIK(ROBOT)
    brackets = second_passes = 0
    for contacts in CONTACTS + [random_grasp(ROBOT, rng)[1] for _ in range(20)]:
        ctx = ik.for_contacts(contacts)
        aiks = ctx.assignments(list(permutations(range(3))))
        rows = np.array([a.pidx for a in aiks])
        windows = []
        for owner, aik in enumerate(aiks):
            for b in range(4):
                for lo, hi in aik.spread.intervals[b]:
                    for edge in (lo, hi):
                        w = rng.uniform(1e-4, 0.05)
                        windows.append((owner, b, edge - w, edge + rng.uniform(1e-4, 0.05)))
            lo = rng.uniform(ik.a_lo, ik.a_hi)
            windows.append((owner, int(rng.integers(4)), lo, lo + rng.uniform(1e-3, 0.1)))

        def probe_batch(x, owners, ctx=ctx, rows=rows):
            e = ctx._spread_eval(x, rows[owners], want_q=False)
            return e.ok, e.margin

        expect = branch_scan._find_peaks(probe_batch, windows)
        got, passes = peaks3(windows, rows, ctx._CX, ctx._CY, ctx._NX, ctx._NY, ik._packed_hand, ctx._ox, ctx._oy,
                             ik.hand.lower, ik.hand.upper, ctx._poly)
        assert got == expect
        brackets += len(got)
        second_passes += passes == 2
    assert brackets > 50 and second_passes > 5, (brackets, second_passes)


def test_python_hypot_is_cpythons():
    import math

    rng = np.random.default_rng(2)
    for scale in (1e-300, 1e-8, 1.0, 1e8, 1e300):
        xs, ys = rng.normal(size=(2, 3000)) * scale
        assert all(compiled.py_hypot(x, y) == math.hypot(x, y) for x, y in zip(xs.tolist(), ys.tolist()))
    for x, y in ((0.0, -0.0), (math.inf, math.nan), (math.nan, 1.0), (3.0, 4.0)):
        a, b = compiled.py_hypot(x, y), math.hypot(x, y)
        assert a == b or (math.isnan(a) and math.isnan(b))


def test_compiled_transitions_and_friction_check_agree(monkeypatch):
    from grasp_ik_ros.robots.scara import branch_scan, feasibility

    rng = np.random.default_rng(8)
    for case in range(300):
        g, nb = int(rng.integers(1, 40)), int(rng.integers(1, 5))
        lam = np.sort(rng.uniform(-1.0, 1.0, g))
        margin = rng.normal(size=(g, nb)) * rng.choice([1e-6, 1.0])
        margin[rng.random((g, nb)) < 0.1] = -np.inf
        margin[rng.random((g, nb)) < 0.05] = np.nan
        ok = (margin >= 0) & (rng.random((g, nb)) < 0.9)
        with np.errstate(all='ignore'):
            monkeypatch.delenv(compiled.NUMPY_SWITCH, raising=False)
            fast = branch_scan._transitions(lam, ok, margin)
            monkeypatch.setenv(compiled.NUMPY_SWITCH, '1')
            slow = branch_scan._transitions(lam, ok, margin)
        assert repr(fast) == repr(slow), case  # repr: NaN margins compare equal
    ik = PlanarHandIK(ROBOT, 0.4)
    ang = rng.uniform(-np.pi, np.pi, (4000, 3))
    fast = compiled.friction_possible(ik, np.cos(ang), np.sin(ang))
    assert 0 < fast.sum() < len(fast)
    assert np.array_equal(fast, feasibility.friction_possible(ik.friction_pairs, np.cos(ang), np.sin(ang)))


def test_compiled_segment_test_is_the_numpy_one():
    from grasp_ik_ros.robots.scara.feasibility import PolygonEdges, segments_hit_polygon

    rng = np.random.default_rng(6)
    for contacts in sorted(CONTACTS, key=lambda c: -len(c.contour))[:4]:
        poly = PolygonEdges(contacts.contour)
        cols, box = compiled.pack_polygon(poly)
        assert int(box[4]) > 1  # the edges are listed by bands
        lo, hi = contacts.contour.min(axis=0), contacts.contour.max(axis=0)
        p0 = rng.uniform(lo - 0.02, hi + 0.02, (3000, 2))
        p1 = p0 + rng.normal(scale=0.02, size=p0.shape)
        p1[:300] = p0[:300] + [0.01, 0.0]  # horizontal segments
        p0[300:600] = contacts.contour[rng.integers(0, len(contacts.contour), 300)]  # from a vertex
        slow = segments_hit_polygon(p0, p1, poly)
        fast = [compiled._segment_hits(a[0], a[1], b[0], b[1], cols, box) for a, b in zip(p0.tolist(), p1.tolist())]
        assert 100 < slow.sum() < len(slow) - 100
        assert np.array_equal(np.array(fast), slow)


def test_compiled_pose_check_is_the_numpy_one():
    from grasp_ik_ros.robots.scara.feasibility import PolygonEdges, collisions

    rng = np.random.default_rng(9)
    hits = 0
    for contacts in sorted(CONTACTS, key=lambda c: -len(c.contour))[:3] + CONTACTS[:3]:
        poly = PolygonEdges(contacts.contour)
        centre = contacts.contour.mean(axis=0)
        for _ in range(300):
            q = ROBOT.home() + rng.normal(scale=0.4, size=len(ROBOT.joints))
            k = ROBOT.fk(q)
            shift = centre - k.palm[:2] + rng.normal(scale=0.03, size=2)  # the hand moved onto the object
            bases, tips, palm = k.bases + shift, k.tips + shift, k.palm + np.r_[shift, 0.0]
            slow = bool(collisions(ROBOT.palm_half_width, bases[None], tips[None], k.directions[None], palm[None],
                                   poly)[0])
            assert compiled.pose_collides(ROBOT.palm_half_width, bases, tips, k.directions, palm, poly) == slow
            hits += slow
    assert 100 < hits < 1700


def test_compiled_palm_angle_jumps_agree():
    from grasp_ik_ros.robots.scara.branch_scan import palm_angle_jumps

    rng = np.random.default_rng(10)
    for case in range(200):
        g, npa = int(rng.integers(2, 60)), int(rng.integers(1, 4))
        grid = np.sort(rng.uniform(-1.0, 1.0, g))
        grid[1:][rng.random(g - 1) < 0.05] = grid[0]  # degenerate cells
        grid.sort()
        par = rng.choice(grid, size=int(rng.integers(0, 3)))
        ths = [rng.uniform(-10.0, 10.0, (g, 4)) * (rng.random((g, 4)) < 0.9) for _ in range(npa)]
        for th in ths:
            th[rng.random((g, 4)) < 0.05] = np.nan
        slow = palm_angle_jumps(np.stack(ths), 0.1)
        bad = np.diff(grid) < 1e-9
        if len(par):
            near = np.min(np.abs(grid[:, None] - par[None, :]), axis=1) < 1e-12
            bad |= near[:-1] | near[1:]
        slow[:, bad] = 0.0
        assert np.array_equal(compiled.jump_cells(grid, ths, list(par), 0.1), slow), case
