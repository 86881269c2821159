"""The imitate mode's descents and votes (what the 3-D imitation numbers rest on, bench.imitation3d)."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from grasp_ik_ros.bags.solver import load_solver
from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.core.database import ExampleDatabase
from grasp_ik_ros.core.domain import DomainKind
from grasp_ik_ros.core.features import SIDE_NAMES, ContourFeatures, SurfaceFeatures
from grasp_ik_ros.core.solver import (
    AFFINITY_FLOOR,
    ASSIGNMENT_VOTE_WIDTH,
    FORM_NEIGHBOURS,
    FORM_SPREAD_FLOOR,
    HABIT_DECISIVE,
    HABIT_VOTE,
    IMITATE_SPREAD,
    PLACE_PRIOR,
    PLACE_WIDTHS,
    SIGN_FLOOR,
    SIGN_SCALE,
    GraspSolver,
    _consensus,
    _Context,
    _References,
    _within_class_spread,
    best_habit_rule,
    grasp_place,
    habit_rule_hits,
    habit_rule_weights,
    sign_habit_scores,
    sign_habit_weights,
)
from grasp_ik_ros.core.tree import IKTree
from grasp_ik_ros.errors import InvalidParameterError
from grasp_ik_ros.evaluation.habits import finger_sides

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


def context(solver, contacts):
    refs = _References.nearest(solver.database, contacts, solver.params.examples_count)
    return _Context(solver, refs, solver.params, IKTree(solver.ik, contacts, solver.params.resolution,
                                                        seeds=refs.joints))


def test_the_descents_also_go_towards_the_nearest_reference_of_the_consensus(solver):
    robot = solver.robot
    two = 0
    for contacts in QUERIES:
        ctx = context(solver, contacts)
        for assignment in ctx.tree.feasible_assignments[:2]:
            d_t = ctx.d_t(assignment[0])
            first = int(np.argmin(d_t))
            assert ctx._descent_targets(assignment)[0] == first
            for posture in robot.postures:  # whichever posture the references agree on
                ctx.posture = posture
                targets = ctx._descent_targets(assignment)
                same = [t for t in np.argsort(d_t, kind='stable') if robot.posture(ctx.ex_q[t]) == posture]
                if robot.posture(ctx.ex_q[first]) == posture or not same:
                    assert targets == [first]
                else:
                    assert targets == [first, int(same[0])]
                    two += 1
    assert two  # the second target was asked for


def test_the_assignment_vote_is_the_references_orderings_weighted_as_the_posture_vote_narrower(solver, panda):
    """Only with features that see the contacts' sides (3-D): the planar ones' orderings are no evidence."""
    assert not ContourFeatures.__dict__.get('sees_sides') and SurfaceFeatures.sees_sides
    for contacts in QUERIES[:2]:  # the SCARA's planar features: no vote
        ctx = context(solver, contacts)
        assert ctx.assignment is None and not ctx._assignment_votes([(0, 1, 2), (1, 0, 2)]).any()
    psolver, examples = panda
    for example in examples[:4]:
        ctx = context(psolver, example.contacts)
        orderings = [nb.ordering for nb in ctx.refs.neighbours]
        agreement = psolver.side_agreement(ctx.refs)
        agreement = agreement if agreement is not None and agreement.any() else None
        decides = all(psolver.habit_decides().get(c) for c in psolver.form_classes(ctx.refs))
        assert ctx.assignment == _consensus(orderings, ctx.d_f, ASSIGNMENT_VOTE_WIDTH, affinity=agreement,
                                            floor=0.0, habit=psolver.habit_orderings(ctx.refs),
                                            habit_vote=HABIT_DECISIVE if decides else HABIT_VOTE)
        votes = ctx._assignment_votes([ctx.assignment, tuple(reversed(ctx.assignment))])
        assert votes.tolist() == [0.0, psolver.params.posture_weight]
    cold = psolver.with_params()
    cold.database = None
    ctx = _Context(cold, _References.cold_start(psolver.robot), psolver.params,
                   IKTree(psolver.ik, examples[0].contacts, 20))
    assert ctx.assignment is None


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


def test_the_form_classes_are_the_classes_of_the_examples_nearest_in_the_objects_form(solver, panda):
    """The shape descriptors (normalized as in d_F) pick the FORM_NEIGHBOURS nearest examples; planar features: none."""
    assert SurfaceFeatures.form_names and not getattr(ContourFeatures, 'form_names', ())
    assert solver.form_classes(_References.nearest(solver.database, QUERIES[0], 5)) is None  # the SCARA's contours
    panda_solver, examples = panda
    for example in examples[:6]:  # its own form is nearest
        assert panda_solver.form_classes(_References.nearest(panda_solver.database, example.contacts, 5)).get(
            example.source.object_class, 0) > 0
    # queries none of the examples is
    robot = panda_solver.robot
    psolver = GraspSolver(robot, ExampleDatabase(examples[12:], joint_names=robot.joint_names), panda_solver.params)
    db = psolver.database
    cols = [db.features.global_names.index(name) for name in SurfaceFeatures.form_names]
    spread = _within_class_spread(db.global_[:, cols], [ex.source.object_class for ex in db.examples])
    differs = 0
    for example in examples[:12]:
        refs = _References.nearest(db, example.contacts, 5)
        shares = psolver.form_classes(refs)
        d = np.linalg.norm((db.global_[:, cols] - refs.query.global_[cols]) / spread, axis=1)
        nearest = [db.examples[i].source.object_class for i in np.argsort(d, kind='stable')[:FORM_NEIGHBOURS]]
        assert shares == {c: nearest.count(c) / FORM_NEIGHBOURS for c in nearest}
        plain = np.linalg.norm(db.example_global_hat[:, cols] - refs.query.global_hat[cols], axis=1)
        differs += sorted(nearest) != sorted(db.examples[i].source.object_class
                                             for i in np.argsort(plain, kind='stable')[:FORM_NEIGHBOURS])
        affinity = psolver.class_affinity(refs)
        assert affinity.tolist() == [shares.get(nb.example.source.object_class, 0.0) for nb in refs.neighbours]
    assert differs  # the spread within the classes decides some (normalized as in d_F they would differ)
    bare = ContactSet.create(examples[0].contacts.points, examples[0].contacts.normals, spatial=True,
                             frame_id=examples[0].contacts.frame_id)  # no shape attached: no form
    assert psolver.form_classes(_References.nearest(db, bare, 5)) is None


def test_the_posture_vote_counts_each_reference_by_its_class_affinity_plus_the_floor(panda):
    """A class the query's form shares outvotes nearer references of another class; without affinity they win."""
    d_f = np.array([0.5, 0.55, 0.6])
    postures = ['capsule habit', 'capsule habit', 'cylinder habit']
    assert _consensus(postures, d_f) == 'capsule habit'
    assert _consensus(postures, d_f, affinity=np.array([0.0, 0.0, 1.0])) == 'cylinder habit'
    # the floor: where the form's classes do not decide (a split habit), the other references do
    split = [{'a': 0.5, 'b': 0.5}, 'b', 'b']
    assert _consensus(split, d_f, affinity=np.array([1.0, 0.0, 0.0])) == 'b'
    assert AFFINITY_FLOOR > 0
    psolver, examples = panda
    for example in examples[:4]:
        ctx = context(psolver, example.contacts)
        assert ctx.posture == _consensus(psolver.posture_votes(ctx.refs), ctx.d_f,
                                                 affinity=psolver.class_affinity(ctx.refs))


def test_the_side_habits_are_each_classs_mean_finger_sides_seen_from_the_robot(solver, panda):
    """Row i of an example is the contact finger i holds; planar features name no sides: no habits."""
    assert SurfaceFeatures.side_names == SIDE_NAMES and not getattr(ContourFeatures, 'side_names', ())
    assert solver.side_habits() == {} and solver.side_agreement(_References.nearest(solver.database, QUERIES[0],
                                                                                     5)) is None
    psolver, examples = panda
    habits = psolver.side_habits()
    classes = {ex.source.object_class for ex in examples}
    assert set(habits) == classes and psolver.side_habits() is habits  # once per database
    for cls in classes:
        rows = [finger_sides(ex) for ex in examples if ex.source.object_class == cls]
        assert np.allclose(habits[cls], np.mean(rows, axis=0).ravel())  # evaluation.habits' finger directions


def test_the_side_agreement_is_the_form_classes_shares_by_the_cosine_of_their_habits(panda, monkeypatch):
    """A class agrees with itself fully, with a class of the same habit as much, with a mirrored one not at all."""
    psolver, examples = panda
    refs = _References.nearest(psolver.database, examples[0].contacts, 5)
    habits = psolver.side_habits()
    got = psolver.side_agreement(refs)
    shares = psolver.form_classes(refs)
    for value, nb in zip(got, refs.neighbours):
        c = nb.example.source.object_class
        want = 0.0
        for f, share in shares.items():
            cos = habits[c] @ habits[f] / np.linalg.norm(habits[c]) / np.linalg.norm(habits[f])
            want += share * (1.0 if c == f else max(0.0, cos))
        assert value == pytest.approx(want)
    classes = [nb.example.source.object_class for nb in refs.neighbours]
    left, right = np.array([0.0, 1.0, 0.0, 0.0, -1.0, 0.0]), np.array([0.0, -1.0, 0.0, 0.0, 1.0, 0.0])
    fake = {c: left for c in classes}
    fake[classes[0]] = right  # the nearest reference's class puts the thumb on the other side
    monkeypatch.setattr(psolver, 'side_habits', lambda: fake)
    shares = {classes[-1]: 1.0} if classes[-1] != classes[0] else {'a class of the left habit': 1.0}
    fake.setdefault('a class of the left habit', left)
    agreement = psolver.side_agreement(refs, shares)
    assert agreement[0] == 0.0 and all(a == pytest.approx(1.0) for a, c in zip(agreement, classes) if c != classes[0])


def test_the_assignment_vote_counts_each_reference_by_its_side_agreement_without_a_floor(panda, monkeypatch):
    """An agreeing reference outvotes a nearer one of the mirrored habit; when none agrees, the plain vote."""
    panda_solver, examples = panda
    # a query none of the examples is (at d_F = 0 a narrow kernel leaves the others no weight)
    psolver = GraspSolver(panda_solver.robot, ExampleDatabase(examples[6:], joint_names=panda_solver.robot.joint_names),
                          panda_solver.params)
    for example in examples[:6]:
        refs = _References.nearest(psolver.database, example.contacts, 5)
        orderings = [nb.ordering for nb in refs.neighbours]
        if len(set(orderings)) < 2:
            continue
        far = max(range(len(orderings)), key=lambda t: (orderings[t] != orderings[0], t))
        only = np.zeros(len(orderings))
        only[far] = 1.0
        plain = _consensus(orderings, refs.d_f, ASSIGNMENT_VOTE_WIDTH)
        if plain == orderings[far]:
            continue
        monkeypatch.setattr(psolver, 'habit_orderings', lambda refs, shares=None: None)  # the references alone
        monkeypatch.setattr(psolver, 'side_agreement', lambda refs, shares=None, v=only: v)
        assert context(psolver, example.contacts).assignment == orderings[far]
        none = np.zeros(len(orderings))
        monkeypatch.setattr(psolver, 'side_agreement', lambda refs, shares=None, v=none: v)
        assert context(psolver, example.contacts).assignment == plain
        break
    else:
        pytest.fail('no example whose references disagree on the ordering')
    assert _consensus(['near', 'far'], np.array([0.5, 0.6]), affinity=np.array([0.0, 1.0]), floor=0.0) == 'far'


def test_references_all_of_the_mirrored_habit_leave_the_assignment_to_the_query_classes_habit(panda, monkeypatch):
    """No reference agrees and each is of a class with a known habit: the form classes' habit decides alone.

    With a reference of no known class among them, the plain vote of the references, as before.
    """
    psolver, examples = panda
    for example in examples:
        refs = _References.nearest(psolver.database, example.contacts, psolver.params.examples_count)
        orderings = {nb.ordering for nb in refs.neighbours}
        if len(orderings) == 1:
            break
    else:
        pytest.fail('no example whose references agree on one ordering')
    plain = refs.neighbours[0].ordering
    other = next(tuple(int(c) for c in o) for o in psolver.database.orderings if tuple(o) != plain)
    zeros = np.zeros(len(refs.neighbours))
    monkeypatch.setattr(psolver, 'habit_decides', lambda: {})  # the habit votes beside the references
    monkeypatch.setattr(psolver, 'side_agreement', lambda refs, shares=None: zeros)
    monkeypatch.setattr(psolver, 'habit_orderings', lambda refs, shares=None: {other: HABIT_VOTE})
    assert context(psolver, example.contacts).assignment == other  # unanimous references, but all mirrored
    full = psolver.side_habits()
    known = dict(full)
    del known[refs.neighbours[-1].example.source.object_class]  # a reference whose class has no known habit
    monkeypatch.setattr(psolver, 'side_habits', lambda: known)
    assert context(psolver, example.contacts).assignment == plain
    monkeypatch.setattr(psolver, 'side_habits', lambda: full)
    monkeypatch.setattr(psolver, 'habit_orderings', lambda refs, shares=None: None)  # no habit votes
    assert context(psolver, example.contacts).assignment == plain


def test_the_first_round_alone_gives_the_answers_of_one_round_of_every_assignment(panda, monkeypatch):
    """The imitate mode's first round (the lowest bound's assignment alone) changes what is descended, no answer."""
    import grasp_ik_ros.core.solver as solver_module

    panda_solver, examples = panda
    robot = panda_solver.robot
    psolver = GraspSolver(robot, ExampleDatabase(examples[8:], joint_names=robot.joint_names), panda_solver.params)
    assert solver_module.IMITATE_FIRST_ROUND == 1
    alone = [psolver.solve(ex.contacts) for ex in examples[:4]]
    monkeypatch.setattr(solver_module, 'IMITATE_FIRST_ROUND', solver_module.IMITATE_ROUND)
    together = [psolver.solve(ex.contacts) for ex in examples[:4]]
    for a, b in zip(alone, together):
        assert a.success and b.success
        assert a.assignment == b.assignment and a.cost == b.cost
        assert [a.joints[name] for name in robot.joint_names] == [b.joints[name] for name in robot.joint_names]


def test_no_reference_of_the_query_form_classes_leaves_the_posture_to_their_habits(panda, monkeypatch):
    """The form classes' posture habits (shares summed by form share) decide when no reference is of those classes."""
    psolver, examples = panda
    habits = psolver.posture_habits()
    classes = sorted(habits)
    mixed = {classes[0]: 0.25, classes[1]: 0.75}
    want: dict = {}
    for f, share in mixed.items():
        for p, x in habits[f].items():
            want[p] = want.get(p, 0.0) + share * x
    assert psolver.form_posture(mixed) == max(want, key=want.get)
    assert psolver.form_posture(None) is None and psolver.form_posture({'no such class': 1.0}) is None
    example = examples[0]
    refs = _References.nearest(psolver.database, example.contacts, psolver.params.examples_count)
    consensus = _consensus(psolver.posture_votes(refs), refs.d_f, affinity=psolver.class_affinity(refs))
    # a form class whose habit is the other posture than the references' consensus
    other = next((c for c in classes if max(habits[c], key=habits[c].get) != consensus), None)
    assert other is not None
    monkeypatch.setattr(psolver, 'form_classes', lambda refs: {other: 1.0})
    monkeypatch.setattr(psolver, 'class_affinity', lambda refs, shares=None: np.zeros(len(refs.neighbours)))
    assert context(psolver, example.contacts).posture == max(habits[other], key=habits[other].get)
    some = np.zeros(len(refs.neighbours))
    some[0] = 1.0  # one reference of the form's class: the references' consensus as before
    monkeypatch.setattr(psolver, 'class_affinity', lambda refs, shares=None: some)
    assert context(psolver, example.contacts).posture == _consensus(psolver.posture_votes(refs), refs.d_f,
                                                                    affinity=some)


def test_the_posture_retry_searches_the_best_assignment_again_only_off_the_consensus_posture(solver, panda):
    """Off the consensus posture the best leaf's assignment is descended again, towards the references in it.

    In it, or on a closed form (every first-level leaf already scored), nothing more is searched.
    """
    ctx = context(solver, QUERIES[0])
    cands = ctx.search()
    ctx.posture = 'elbow_up' if solver.robot.posture(cands[0].q) != 'elbow_up' else 'elbow_down'
    assert ctx._posture_retry(cands) == []  # the SCARA's closed form, even off the consensus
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


def test_the_form_features_are_scaled_by_their_spread_within_the_classes():
    """Pooled within-class standard deviation; a feature each class holds exactly: the floor; no class of two: range."""
    values = np.array([[0.0, 0.0], [0.0, 2.0], [1.0, 0.0], [1.0, 2.0]])
    spread = _within_class_spread(values, ['a', 'a', 'b', 'b'])
    assert spread[0] == FORM_SPREAD_FLOOR * 1.0 and spread[1] == pytest.approx(np.sqrt(2.0))
    assert _within_class_spread(values, ['a', 'b', 'c', 'd']).tolist() == [1.0, 2.0]
    # the query's class is told by the feature its class shares, not by the one that varies within the classes
    query = np.array([0.9, 0.1])
    d = np.linalg.norm((values - query) / spread, axis=1)
    assert np.argsort(d)[:2].tolist() == [2, 3]  # both of class b (unscaled, [0, 0] is nearer than [1, 2])


def test_the_habit_orderings_are_the_orderings_each_form_classs_side_habit_scores_best(solver, panda, monkeypatch):
    """Per form class, the ordering its rule scores best (soft signs or nearest mean sides); shares summed."""
    assert solver.habit_orderings(_References.nearest(solver.database, QUERIES[0], 5)) is None  # planar
    panda_solver, examples = panda
    robot = panda_solver.robot
    psolver = GraspSolver(robot, ExampleDatabase(examples[12:], joint_names=robot.joint_names), panda_solver.params)
    db = psolver.database
    cols = [db.features.local_names.index(name) for name in SIDE_NAMES]
    habits, learnt = psolver.side_habits(), psolver.side_sign_habits()
    assert any(w is not None for w in learnt.values())
    for signs in (learnt, dict.fromkeys(learnt)):  # as learnt; the mean habits everywhere
        monkeypatch.setattr(psolver, 'side_sign_habits', lambda signs=signs: signs)
        for example in examples[:12]:
            refs = _References.nearest(db, example.contacts, 5)
            got = psolver.habit_orderings(refs)
            want: dict = {}
            for f, share in psolver.form_classes(refs).items():
                mean = habits[f].reshape(robot.n_fingers, len(cols))
                side = {tuple(o): refs.query.local[list(o)][:, cols] for o in db.orderings}
                if signs[f] is None:
                    cost = {o: float(((s - mean) ** 2).sum()) for o, s in side.items()}
                else:
                    cost = {o: -float((np.tanh(s / SIGN_SCALE) * signs[f]).sum()) for o, s in side.items()}
                best = min(cost, key=cost.get)
                want[best] = want.get(best, 0.0) + share
            assert got == pytest.approx(want)
    bare = ContactSet.create(examples[0].contacts.points, examples[0].contacts.normals, spatial=True,
                             frame_id=examples[0].contacts.frame_id)  # no shape: no form classes
    assert psolver.habit_orderings(_References.nearest(db, bare, 5)) is None


def test_each_class_keeps_the_side_habit_rule_that_predicts_most_of_its_examples(panda):
    """Laplace log-odds of the signs (every axis, or one), or the mean: per class the rule predicting most, left out.

    Rules in the order ties go: the soft signs of every axis, the mean, the soft signs of one axis; a side
    within SIGN_FLOOR of 0 counts on neither side; a rule scoring another ordering as well predicts nothing.
    Written out here apart from the solver's vectorized version.
    """
    solver_, examples = panda
    psolver = GraspSolver(solver_.robot, solver_.database, solver_.params)
    signs = psolver.side_sign_habits()
    assert psolver.side_sign_habits() is signs  # once per database
    orderings = [tuple(o) for o in psolver.database.orderings]
    identity = tuple(range(solver_.robot.n_fingers))

    def log_odds(rows, axes):
        plus, minus = (rows > SIGN_FLOOR).sum(axis=0), (rows < -SIGN_FLOOR).sum(axis=0)
        p = (plus + 1.0) / (plus + minus + 2.0)
        w = np.log(p / (1 - p))
        w[:, [a for a in range(3) if a not in axes]] = 0.0
        return w

    def soft(x):
        return np.where(np.abs(x) > SIGN_FLOOR, np.tanh(x / SIGN_SCALE), 0.0)

    rules = {'signs': (0, 1, 2), 'mean': None, 'signs:0': (0,), 'signs:1': (1,), 'signs:2': (2,)}
    chosen = set()
    for cls, w in signs.items():
        rows = np.array([finger_sides(ex) for ex in examples if ex.source.object_class == cls])
        hits = dict.fromkeys(rules, 0)
        for i in range(len(rows)):
            rest = np.delete(rows, i, axis=0)
            side = {o: rows[i][list(o)] for o in orderings}
            for name, axes in rules.items():
                if axes is None:
                    score = {o: -((side[o] - rest.mean(axis=0)) ** 2).sum() for o in orderings}
                else:
                    score = {o: (soft(side[o]) * log_odds(rest, axes)).sum() for o in orderings}
                hits[name] += all(score[identity] > score[o] + 1e-9 for o in orderings if o != identity)
        best = max(rules, key=lambda name: (hits[name], -list(rules).index(name)))
        chosen.add(best)
        if best == 'mean':
            assert w is None
        else:
            assert w == pytest.approx(log_odds(rows, rules[best]))
    assert 'signs:1' in chosen  # a class whose left axis alone predicts more than every axis together


def test_one_axis_the_class_always_keeps_outpredicts_every_axis_that_it_keeps_mostly():
    """Summed over the axes, two the thumb keeps mostly outvote the one it always keeps; that axis alone does not."""
    rng = np.random.default_rng(1)
    k = 10
    left = -rng.uniform(0.2, 0.7, k)  # the thumb always right of the hull centre
    mostly = np.where(np.arange(k) < 9, 1.0, -1.0)  # 9 of 10 grasps: the thumb nearer the object and above
    thumb = np.stack([rng.uniform(0.3, 0.6, k) * mostly, left, rng.uniform(0.3, 0.6, k) * mostly], axis=1)
    block = np.stack([thumb, -thumb], axis=1)
    orderings = np.array([[0, 1], [1, 0]])
    hits = habit_rule_hits(block, orderings)
    assert hits['signs:1'] == k and hits['signs'] == 9 and best_habit_rule(hits) == 'signs:1'
    query = np.array([[-0.5, -0.4, -0.6], [0.5, 0.4, 0.6]])  # the thumb's contact first: right, but far and low
    every, one = habit_rule_weights(block, 'signs'), habit_rule_weights(block, 'signs:1')
    assert int(np.argmax(sign_habit_scores(query[orderings], every))) == 1  # the mostly-kept axes win together
    assert int(np.argmax(sign_habit_scores(query[orderings], one))) == 0
    assert one[:, [0, 2]].tolist() == [[0, 0], [0, 0]] and habit_rule_weights(block, 'mean') is None
    # a side at rounding distance from 0 is on neither side: learnt as no habit, scored as nothing
    flat = block.copy()
    flat[:, :, 2] = 1e-17 * np.where(np.arange(k) % 2, 1.0, -1.0)[:, None] * np.array([1.0, -1.0])
    assert habit_rule_weights(flat, 'signs:2').tolist() == [[0, 0, 0], [0, 0, 0]]
    assert habit_rule_hits(flat, orderings)['signs:2'] == 0  # every ordering scores 0: no prediction


def test_a_contact_just_on_its_side_outweighs_a_large_offset_that_changes_sides():
    """The soft signs follow a class's rule where the mean habit follows the larger offset.

    The rule 'the thumb on the left' (small left components) against radial offsets of either sign.
    """
    rng = np.random.default_rng(0)
    k = 12
    left = rng.uniform(0.05, 0.3, k)
    radial = rng.uniform(0.5, 0.9, k)
    radial[8:] *= -1.0  # the thumb is more often on the far side (8 of 12), but not always
    thumb = np.stack([radial, left, np.zeros(k)], axis=1)
    block = np.stack([thumb, -thumb], axis=1)  # (k, 2 fingers, 3): a gripper's two contacts mirror
    query = np.array([[-0.8, 0.05, 0.0], [0.8, -0.05, 0.0]])  # the thumb's contact first: left, near side
    orderings = np.array([[0, 1], [1, 0]])
    scores = sign_habit_scores(query[orderings], sign_habit_weights(block))
    assert int(np.argmax(scores)) == 0
    mean_cost = ((query[orderings] - block.mean(axis=0)) ** 2).sum(axis=(1, 2))
    assert int(np.argmin(mean_cost)) == 1  # the mean habit takes the radial offset's usual side


def test_the_habit_decides_where_the_references_disagree_not_against_them_all():
    """The references' weights sum to 1 and the habit adds HABIT_VOTE (< 1) of its shares."""
    assert 0 < HABIT_VOTE < 1
    d_f = np.array([0.5, 0.5, 0.5])
    assert _consensus(['x', 'x', 'x'], d_f, habit={'h': 1.0}) == 'x'  # unanimous references win
    assert _consensus(['x', 'x', 'h'], d_f, habit={'h': 1.0}) == 'h'  # 2/3 against 1/3 + HABIT_VOTE
    assert _consensus(['x', 'x', 'h'], d_f) == 'x'
    # without a habit the scaling changes nothing; a habit split between two orderings counts by share
    assert _consensus(['x', 'h', 'g'], d_f, habit={'h': 0.5, 'g': 0.5}) in ('h', 'g')
    votes = {'x': 2 / 3, 'g': 1 / 3 + HABIT_VOTE * 0.3, 'h': HABIT_VOTE * 0.7}
    assert _consensus(['x', 'x', 'g'], d_f, habit={'h': 0.7, 'g': 0.3}) == max(votes, key=votes.get) == 'x'


def test_an_example_as_a_query_has_the_features_of_its_contacts_in_finger_order(panda):
    psolver, examples = panda
    db = psolver.database
    for i in (0, 7, len(db) - 1):
        got, want = db.example_query(i), db.prepare(db.examples[i].contacts_in_finger_order())
        np.testing.assert_allclose(got.local_hat, want.local_hat, atol=1e-12)
        np.testing.assert_allclose(got.global_hat, want.global_hat, atol=1e-12)
        assert got.local_mask.tolist() == want.local_mask.tolist() and got.missing == want.missing
        assert db.nearest(got, 1)[0].index == i and db.nearest(got, 1)[0].ordering == tuple(range(2))
    with pytest.raises(InvalidParameterError):
        db.example_query(len(db))


def test_the_habit_decides_alone_where_it_predicts_its_class_better_than_the_references(panda, monkeypatch):
    """Per class: the habit rule's left-out hits against the references' vote's, each example left out."""
    solver_, examples = panda
    psolver = GraspSolver(solver_.robot, solver_.database, solver_.params)
    db, count = psolver.database, psolver.params.examples_count
    refs_hits, habit_hits = psolver.reference_hits(), psolver._habit_rules()[1]
    classes = {ex.source.object_class for ex in examples}
    assert set(refs_hits) == classes
    assert {c: n for c, (_h, n) in refs_hits.items()} == {c: sum(e.source.object_class == c for e in examples)
                                                          for c in classes}
    decides = psolver.habit_decides()
    assert decides == {c: habit_hits[c] > refs_hits[c][0] for c in classes}
    assert any(decides.values()) and not all(decides.values())  # the shipped gripper examples have both
    assert psolver.habit_decides() is decides  # once per database and T
    # the left-out references: T others, nearest first
    refs = _References.nearest(db, db.example_query(3), count, exclude=3)
    assert 3 not in [nb.index for nb in refs.neighbours] and len(refs.neighbours) == count
    assert [nb.index for nb in refs.neighbours] == [nb.index for nb in db.nearest(db.example_query(3), count + 1)
                                                    if nb.index != 3][:count]
    # a query of a class whose habit decides: the habit's ordering even against unanimous references
    for example in examples:
        r = _References.nearest(db, example.contacts, count)
        orderings = {nb.ordering for nb in r.neighbours}
        shares = psolver.form_classes(r)
        if len(orderings) == 1 and shares and all(decides.get(c) for c in shares):
            break
    else:
        pytest.fail('no example of a deciding class whose references agree on one ordering')
    plain = orderings.pop()
    other = next(tuple(int(c) for c in o) for o in db.orderings if tuple(o) != plain)
    monkeypatch.setattr(psolver, 'habit_orderings', lambda refs, shares=None: {other: 1.0})
    assert context(psolver, example.contacts).assignment == other
    monkeypatch.setattr(psolver, 'habit_decides', lambda: {})
    assert context(psolver, example.contacts).assignment == plain  # beside them, it cannot outvote them all


def test_a_deciding_habit_outvotes_unanimous_references_which_break_its_ties():
    d_f = np.array([0.5, 0.5, 0.5])
    assert _consensus(['x', 'x', 'x'], d_f, habit={'h': 1.0}, habit_vote=HABIT_DECISIVE) == 'h'
    assert _consensus(['x', 'g', 'g'], d_f, habit={'h': 0.5, 'g': 0.5}, habit_vote=HABIT_DECISIVE) == 'g'
    assert _consensus(['x', 'x', 'g'], d_f, habit={'h': 0.6, 'g': 0.4}, habit_vote=HABIT_DECISIVE) == 'h'


def test_a_class_habit_at_a_place_weighs_its_examples_by_how_near_they_were_grasped(solver):
    """place_shares from its formula: Gaussian weights of the grasp places' distances plus one example of the habit."""
    db = solver.database
    habits = solver.posture_habits()
    cls = next(c for c, shares in habits.items() if len(shares) > 1)  # the circles: one elbow_down among elbow_up
    rows = [i for i, ex in enumerate(db.examples) if ex.source.object_class == cls]
    postures = solver.robot.postures_of(db.joints)
    where = grasp_place(db.examples[rows[0]].contacts) + np.array([0.01, -0.02])
    for width in (0.05, 0.3):
        expect: dict = {}
        for i in rows:
            d2 = float(np.sum((grasp_place(db.examples[i].contacts) - where) ** 2))
            weight = np.exp(-d2 / (2 * width ** 2)) + PLACE_PRIOR / len(rows)
            expect[postures[i]] = expect.get(postures[i], 0.0) + weight
        total = sum(expect.values())
        got = solver.place_shares(cls, where, width=width)
        assert got.keys() == expect.keys()
        assert all(abs(got[p] - expect[p] / total) < 1e-12 for p in got)
    # no width: the habit itself; an example left out is not counted
    flat = solver.place_shares(cls, where, width=math.inf)
    assert all(abs(flat[p] - habits[cls][p]) < 1e-12 for p in habits[cls])
    odd = next(i for i in rows if habits[cls][postures[i]] < 0.5)
    without = solver.place_shares(cls, grasp_place(db.examples[odd].contacts), exclude=odd, width=0.05)
    assert postures[odd] not in without or sum(postures[i] == postures[odd] for i in rows) > 1
    near = solver.place_shares(cls, grasp_place(db.examples[odd].contacts), width=0.05)
    assert near[postures[odd]] > habits[cls][postures[odd]]  # at its own place the forced posture is likely
    assert solver.place_shares('no such class', where) == {}
    assert grasp_place(db.examples[0].contacts).tolist() == np.mean(db.examples[0].contacts.points, axis=0).tolist()


def _left_out_hits(solver, width):
    db = solver.database
    postures = solver.robot.postures_of(db.joints)
    classes = [ex.source.object_class for ex in db.examples]
    split = {c for c in set(classes) if c and len({p for p, k in zip(postures, classes) if k == c}) > 1}
    hits = 0
    for i, c in enumerate(classes):
        if c in split:
            shares = solver.place_shares(c, grasp_place(db.examples[i].contacts), exclude=i, width=width)
            hits += max(shares, key=shares.get) == postures[i]
    return hits


def test_the_place_width_is_the_one_whose_habits_predict_most_left_out_examples(solver, panda):
    from grasp_ik_ros.robots.urdf.examples import example_robot

    hand, _report = load_solver(robot=example_robot('ur5_allegro'))
    for s, expect in ((solver, 'some'), (panda[0], None), (hand, 'some')):
        scores = {w: _left_out_hits(s, w) for w in (math.inf,) + PLACE_WIDTHS}
        width = s.place_width()
        if expect is None:  # the gripper's splits do not follow where its objects lay: the habit
            assert width is None and max(scores.values()) == scores[math.inf]
        else:
            assert width in PLACE_WIDTHS and scores[width] == max(scores.values()) > scores[math.inf]
            assert all(scores[w] < scores[width] for w in PLACE_WIDTHS if w > width)  # ties go to the wider
        assert s.place_width() is width  # once per database
    # the four-finger hand's cylinders: their habit split 8 against 9, predicted at their places
    postures = hand.robot.postures_of(hand.database.joints)
    rows = [i for i, ex in enumerate(hand.database.examples) if ex.source.object_class == 'cylinder']
    assert max(hand.posture_habits()['cylinder'].values()) < 0.55
    placed = sum(max(sh := hand.place_shares('cylinder', grasp_place(hand.database.examples[i].contacts), exclude=i),
                     key=sh.get) == postures[i] for i in rows)
    assert placed >= len(rows) // 2


def test_references_vote_their_class_habit_at_the_query_place_or_their_own_postures(panda, monkeypatch):
    """A split class votes its habit at the query's place; a class the own-posture test names, each its own."""
    from grasp_ik_ros.robots.urdf.examples import example_robot

    psolver, _examples = panda
    assert psolver.own_posture_classes() == frozenset()
    hand, _report = load_solver(robot=example_robot('ur5_allegro'))
    habits = hand.posture_habits()
    mixed = hand.own_posture_classes()
    assert mixed == frozenset()  # the habits at their places predict the split classes better
    assert hand.own_posture_classes() is mixed  # once per database and T
    db = hand.database
    cylinder = next(i for i, ex in enumerate(db.examples) if ex.source.object_class == 'cylinder')
    refs = _References.nearest(db, db.examples[cylinder].contacts, 5)
    where = grasp_place(db.examples[cylinder].contacts)
    votes = hand.posture_votes(refs)
    for nb, vote in zip(refs.neighbours, votes):
        cls = nb.example.source.object_class
        assert vote == (habits[cls] if len(habits[cls]) == 1 else hand.place_shares(cls, where))
    assert any(len(habits[nb.example.source.object_class]) > 1 for nb in refs.neighbours)
    monkeypatch.setattr(hand, 'own_posture_classes', lambda: frozenset({'cylinder'}))
    for nb, vote, q in zip(refs.neighbours, hand.posture_votes(refs), refs.joints):
        if nb.example.source.object_class == 'cylinder':
            assert vote == hand.robot.posture(q)
    monkeypatch.setattr(hand, 'place_width', lambda: None)  # no width: every class votes its habit
    for nb, vote in zip(refs.neighbours, hand.posture_votes(refs)):
        if nb.example.source.object_class != 'cylinder':
            assert vote == habits[nb.example.source.object_class]


def test_prepare_learns_the_votes_tables_and_a_copy_with_other_params_shares_them(panda, monkeypatch):
    solver_, _examples = panda
    psolver = GraspSolver(solver_.robot, solver_.database, solver_.params)
    psolver.prepare()
    decides, mixed, rules = psolver._decides, psolver._own_postures, psolver._sign_habits
    assert decides is not None and mixed is not None and rules is not None and psolver._place_width is not None
    calls = []
    monkeypatch.setattr(GraspSolver, '_left_out', lambda self, classes: calls.append(self) or [])
    other = psolver.with_params(alpha=0.4)
    other.prepare()
    assert not calls and other.habit_decides() is psolver.habit_decides()  # shared: nothing learnt again
    assert other.side_sign_habits() is psolver.side_sign_habits()
    fewer = psolver.with_params(examples_count=4)
    fewer.prepare()
    assert calls  # the left-out tests depend on T: learnt again (here from nothing, the loop stubbed)
    assert fewer.habit_decides() == {}


def test_the_left_out_tests_leave_out_a_bounded_spread_of_each_class(solver):
    from grasp_ik_ros.core.solver import LEFT_OUT_PER_CLASS
    from grasp_ik_ros.ros import demo

    examples = demo.synthetic_examples(solver.robot, LEFT_OUT_PER_CLASS + 25, seed=3)  # one class
    big = GraspSolver(solver.robot, ExampleDatabase(examples, joint_names=solver.robot.joint_names), solver.params)
    left = [(i, c, refs) for i, c, refs, _shares in big._left_out({'random'})]
    indices = [i for i, _c, _r in left]
    assert len(indices) == LEFT_OUT_PER_CLASS and indices[0] == 0 and indices[-1] == len(examples) - 1
    assert all(i not in [nb.index for nb in refs.neighbours] for i, _c, refs in left)
    classes = {ex.source.object_class for ex in solver.database.examples} - {''}
    small = [(i, c) for i, c, _r, _s in solver._left_out(classes)]  # the shipped 50: every example with a class
    assert [i for i, _c in small] == [i for i, ex in enumerate(solver.database.examples) if ex.source.object_class]
