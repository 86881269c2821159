"""The imitate mode's search: its descents, rounds and retry, and where it uses the preferences."""

import json
from pathlib import Path

import numpy as np
import pytest

from grasp_ik_ros.bags.solver import load_solver
from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.core.database import ExampleDatabase
from grasp_ik_ros.core.domain import DomainKind
from grasp_ik_ros.core.preferences import Preferences
from grasp_ik_ros.core.search import IMITATE_SPREAD, SearchContext
from grasp_ik_ros.core.solver import GraspSolver, _References
from grasp_ik_ros.core.tree import IKTree

GOLDEN = json.loads((Path(__file__).parent / 'data' / 'golden_answers.json').read_text())
QUERIES = [ContactSet.from_dict(e['contacts']) for e in GOLDEN['held_out'][:6]]


@pytest.fixture(scope='module')
def solver():
    return load_solver()[0]


@pytest.fixture(scope='module')
def panda():
    from grasp_ik_ros.robots.urdf.examples import example_robot

    solver, report = load_solver(robot=example_robot('panda'))
    return solver, report.examples


def context(solver, contacts, preferences=None):
    refs = _References.nearest(solver.database, contacts, solver.params.examples_count)
    prefs = solver.preferences(contacts) if preferences is None else preferences
    return SearchContext(solver, refs, solver.params, IKTree(solver.ik, contacts, solver.params.resolution,
                                                             seeds=refs.joints), prefs)


def test_the_descents_also_go_towards_the_nearest_reference_of_the_preferred_posture(solver):
    robot = solver.robot
    two = 0
    for contacts in QUERIES:
        ctx = context(solver, contacts)
        for assignment in ctx.tree.feasible_assignments[:2]:
            d_t = ctx.d_t(assignment[0])
            first = int(np.argmin(d_t))
            assert ctx._descent_targets(assignment)[0] == first
            for posture in robot.postures:  # whichever posture is the most probable
                ctx.posture = posture
                targets = ctx._descent_targets(assignment)
                same = [t for t in np.argsort(d_t, kind='stable') if robot.posture(ctx.ex_q[t]) == posture]
                if robot.posture(ctx.ex_q[first]) == posture or not same:
                    assert targets == [first]
                else:
                    assert targets == [first, int(same[0])]
                    two += 1
    assert two  # the second target was asked for


def test_the_descents_start_from_spread_values_of_the_first_range(panda):
    """The Panda: below the finger joint's single value, the wrist roll's range; its values spread, the ends kept."""
    solver, examples = panda
    contacts = examples[0].contacts
    ctx = context(solver, contacts)
    leaf = ctx.tree.assignment_leaf(tuple(examples[0].assignment))
    (starts,) = ctx._spread_starts([leaf], 8)
    parent = starts[0].parent
    assert parent.children_domain is DomainKind.RANGE and all(s.parent is parent for s in starts)
    values = [k.value for k in ctx.tree.children(parent)]
    assert len(starts) == min(8, len(values)) and starts[0].value == values[0] and starts[-1].value == values[-1]
    (one,) = ctx._spread_starts([leaf], 1)
    assert one == [parent]  # a spread of one: the range is descended greedily, as before
    assert IMITATE_SPREAD // 2 > 1 >= IMITATE_SPREAD // 6  # a gripper's two assignments spread, a 3-finger hand's not
    res = solver.solve(contacts)
    assert res.success and tuple(res.assignment) == tuple(examples[0].assignment)


def test_the_first_round_alone_gives_the_answers_of_one_round_of_every_assignment(panda, monkeypatch):
    """The imitate mode's first round (the lowest bound's assignment alone) changes what is descended, no answer."""
    import grasp_ik_ros.core.search as solver_module

    panda_solver, examples = panda
    robot = panda_solver.robot
    psolver = GraspSolver(robot, ExampleDatabase(examples[8:], joint_names=robot.joint_names), panda_solver.params)
    assert solver_module.IMITATE_FIRST_ROUND == 1
    alone = [psolver.solve(ex.contacts) for ex in examples[:4]]
    monkeypatch.setattr(solver_module, 'IMITATE_FIRST_ROUND', solver_module.IMITATE_ROUND)
    together = [psolver.solve(ex.contacts) for ex in examples[:4]]
    assert sum(a.success for a in alone) >= 3  # (one may fail the collision check: then both fail alike)
    for a, b in zip(alone, together):
        assert a.success == b.success
        if not a.success:
            assert a.reason == b.reason
            continue
        assert a.assignment == b.assignment and a.cost == b.cost
        assert [a.joints[name] for name in robot.joint_names] == [b.joints[name] for name in robot.joint_names]


def test_the_posture_retry_searches_the_best_assignment_again_only_off_the_preferred_posture(solver, panda):
    """Off the most probable posture the best leaf's assignment is descended again, towards the references in it.

    In it, or on a closed form (every first-level leaf already scored), nothing more is searched.
    """
    ctx = context(solver, QUERIES[0])
    cands = ctx.search()
    ctx.posture = 'elbow_up' if solver.robot.posture(cands[0].q) != 'elbow_up' else 'elbow_down'
    assert ctx._posture_retry(cands) == []  # the SCARA's closed form, even off the preferred posture
    psolver, examples = panda
    robot = psolver.robot
    db = ExampleDatabase(examples[8:], joint_names=robot.joint_names)
    psolver = GraspSolver(robot, db, psolver.params.replaced(mode='imitate'))
    ctx = context(psolver, examples[0].contacts)
    cands = ctx.search()
    best = cands[0]
    if robot.posture(best.q) == ctx.posture:
        assert ctx._posture_retry(cands) == []
    ctx.posture = next(p for p in set(robot.postures_of(db.joints)) if p != robot.posture(best.q))
    again = ctx._posture_retry(cands)
    assert again and {c.assignment for c in again} == {best.assignment}
    assert all(np.isfinite(c.cost) for c in again)


def test_the_discrete_choice_terms_are_the_posture_weight_times_one_minus_the_relative_probability(panda):
    """A leaf pays ``posture_weight (1 - P / max P)`` for its posture and for its assignment, nothing else."""
    psolver, examples = panda
    w = psolver.params.posture_weight
    postures = sorted(set(psolver.robot.postures_of(psolver.database.joints)))
    prefs = Preferences({postures[0]: 0.75, postures[1]: 0.25}, {(0, 1): 0.2, (1, 0): 0.8})
    ctx = context(psolver, examples[0].contacts, prefs)
    assert ctx.posture == postures[0]
    np.testing.assert_allclose(ctx._assignment_votes([(0, 1), (1, 0)]), [w * 0.75, 0.0])
    assert prefs.posture_costs([postures[1], postures[0], 'unseen']).tolist() == [1 - 0.25 / 0.75, 0.0, 1.0]
    res = psolver.solve(examples[0].contacts)
    assert res.success and {'posture', 'assignment_vote'} <= set(res.cost_terms)
    silent = Preferences({postures[0]: 1.0})  # no assignment preference: no assignment term
    assert not context(psolver, examples[0].contacts, silent)._assignment_votes([(0, 1), (1, 0)]).any()


def test_the_assignment_term_orders_the_assignments_search(panda):
    """The term is in every assignment's fixed terms: the preferred assignment is bounded, and searched, first."""
    psolver, examples = panda
    contacts = examples[0].contacts
    for preferred in ((0, 1), (1, 0)):
        other = tuple(reversed(preferred))
        prefs = Preferences(psolver.preferences(contacts).postures, {preferred: 0.9, other: 0.1})
        ctx = context(psolver, contacts, prefs)
        fixed = ctx.every_fixed_terms([preferred, other]) + ctx._assignment_votes([preferred, other])[:, None]
        assert fixed[0].min() < fixed[1].min()



def test_the_unchecked_bar_gives_the_checked_bars_answers(solver, monkeypatch):
    # the SCARA's batched leaves are searched with the unchecked bar first (one check fewer); with the checked one
    # (the flag off) the same answers. Also when the answer's assignment passes the check only above the best leaf of
    # another assignment, which the unchecked bar left out: the solver then searches again with the checked bar.
    from grasp_ik_ros.robots.scara.partial_ik import ContactIK

    sets = [ContactSet.from_dict(e['contacts']) for e in GOLDEN['held_out']]
    sets = [c for c in sets if {tuple(a['assignment']) for a in solver.solve(c, k_best=4).alternatives}
            - {solver.solve(c).assignment}][:3]
    assert sets, 'the sets need a second feasible assignment'
    robot = type(solver.robot)
    check = robot.violations
    floor = {}
    for c in sets:
        res = solver.solve(c, k_best=4)
        other = min(a['cost'] for a in res.alternatives if tuple(a['assignment']) != res.assignment)
        floor[id(c)] = (res.assignment, other + 0.05)

    def picky(self, q, contacts, assignment, *args, **kwargs):  # the answer's assignment below that floor fails
        found = check(self, q, contacts, assignment, *args, **kwargs)
        a, cost = floor.get(id(contacts), (None, 0.0))
        if a == tuple(assignment) and solver.leaf_cost(contacts, assignment, q) < cost:
            return found + ['refused']
        return found

    def answers():
        return [(r.success, r.assignment, r.positions, r.cost) for r in (solver.solve(c) for c in sets)]

    for refuse in (False, True):
        if refuse:
            monkeypatch.setattr(robot, 'violations', picky)
        unchecked = answers()
        with monkeypatch.context() as m:
            m.setattr(ContactIK, 'batched_leaves', False)
            checked = answers()
        assert unchecked == checked
    assert all(ok and a != floor[id(c)][0] for c, (ok, a, _q, _cost) in zip(sets, unchecked))


def test_when_every_candidate_fails_the_reason_is_the_cheapest_ones_violations(solver, panda, monkeypatch):
    # the answer's check skips the candidates the search's bar saw fail; when none passes, the reason still names the
    # cheapest candidate's violations (each candidate refused with a sentence of its own joints). Without the winner's
    # refinement (a candidate the bar has not seen) the cheapest candidate is one the bar refused.
    psolver, examples = panda
    monkeypatch.setattr(SearchContext, '_refined', lambda self, cands: [])
    sets = [(solver, c) for c in QUERIES[:2]] + [(psolver, e.contacts) for e in examples[:2]]
    last = []
    search = SearchContext.search

    def kept(self):
        cands = search(self)
        last.append(cands)
        return cands

    def refused(self, q, contacts, assignment, *args, **kwargs):
        return [f'refused {np.asarray(q, dtype=float).tobytes().hex()}']

    monkeypatch.setattr(SearchContext, 'search', kept)
    for s, contacts in sets:
        monkeypatch.setattr(type(s.robot), 'violations', refused)
        last.clear()
        res = s.solve(contacts, examples_count=s.params.examples_count)  # (no wider retry: the last search is it)
        assert not res.success and last[-1]
        assert res.reason.endswith(f'(the best: refused {last[-1][0].q.tobytes().hex()})')
