"""The preference model: learnt from the examples, chosen on them by leave-one-out, order-free, with fallbacks."""

import copy
import dataclasses
import math

import numpy as np
import pytest

from grasp_ik_ros.bags.solver import load_solver
from grasp_ik_ros.core.database import ExampleDatabase
from grasp_ik_ros.core.example import Example, ExampleSource
from grasp_ik_ros.core.preferences import PreferenceModel, Preferences, describe, side_patterns
from grasp_ik_ros.core.preferences.kernel import (
    LEFT_OUT_ROWS,
    MAX_GROUPS,
    MAX_MEMBERS,
    MIN_SHARE,
    Ensemble,
    Mixture,
    average,
    left_out_rows,
    weights,
)
from grasp_ik_ros.core.solver import GraspSolver
from grasp_ik_ros.sim.random_grasps import random_grasp


@pytest.fixture(scope='module')
def scara():
    return load_solver()[0]


def place_demonstrator(robot, count: int, seed: int, left_posture: str = 'elbow_up') -> list[Example]:
    """Grasps whose posture is ``left_posture`` exactly when the grasp lies left of the base (y > 0)."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < count:
        q, contacts = random_grasp(robot, rng)
        left = contacts.points[:, 1].mean() > 0.0
        if (robot.posture(q) == left_posture) != left:
            continue
        out.append(Example(contacts, tuple(range(robot.n_fingers)), robot.as_dict(q),
                           ExampleSource(f'place:{len(out)}')))
    return out


def test_a_posture_that_follows_the_place_is_learnt_from_the_place(scara):
    robot = scara.robot
    db = ExampleDatabase(place_demonstrator(robot, 60, seed=1), joint_names=robot.joint_names)
    model = PreferenceModel.fit(robot, db)
    assert set(model.report['posture']['groups']) & {'place', 'bearing'}
    held_out = place_demonstrator(robot, 40, seed=2)
    hits = sum(model.predict(db.prepare(ex.contacts)).posture == robot.posture(ex.joint_vector(robot.joint_names))
               for ex in held_out)
    assert hits >= 36  # 90 %: the rule is exact, the boundary is where the examples are sparse
    mirrored = ExampleDatabase(place_demonstrator(robot, 60, seed=1, left_posture='elbow_down'),
                               joint_names=robot.joint_names)
    flipped = PreferenceModel.fit(robot, mirrored)
    agree = sum(flipped.predict(mirrored.prepare(ex.contacts)).posture
                == model.predict(db.prepare(ex.contacts)).posture for ex in held_out)
    assert agree <= 4  # the other demonstrator's habit: the opposite answers


def test_a_posture_that_follows_nothing_is_the_examples_shares(scara):
    """Postures drawn at random: no descriptor predicts them, and the left-out selection adds none."""
    robot = scara.robot
    rng = np.random.default_rng(3)
    examples = []
    for i in range(40):
        q, contacts = random_grasp(robot, rng)
        examples.append(Example(contacts, (0, 1, 2), robot.as_dict(q), ExampleSource(f'random:{i}')))
    db = ExampleDatabase(examples, joint_names=robot.joint_names)
    model = PreferenceModel.fit(robot, db)
    shares = model.predict(db.prepare(examples[0].contacts)).postures
    if not model.report['posture']['groups']:
        counts = {p: robot.postures_of(db.joints).count(p) / len(db) for p in shares}
        assert shares == pytest.approx(counts)
    assert max(shares.values()) < 0.9  # never a confident guess


def test_the_shipped_demonstrators_classes_and_habits_are_found_on_the_examples(scara):
    model = scara.preference_model()
    report = model.report
    assert report['classes'] and report['class']['hits'] > 0.6 * report['examples']
    assert report['posture']['hits'] >= 0.8 * report['examples']
    assert report['assignment'] is not None
    assert report['assignment']['hits'] > report['assignment_paper_hits']


def test_preferences_do_not_depend_on_the_order_the_contacts_are_given_in(scara):
    db = scara.database
    for ex in db.examples[:8]:
        base = scara.preferences(ex.contacts)
        order = [2, 0, 1]
        moved = scara.preferences(ex.contacts.permuted(order))
        assert moved.postures == pytest.approx(base.postures)
        # contact k of the permuted set is contact order[k] of the original
        where = {old: new for new, old in enumerate(order)}
        for a, p in base.assignments.items():
            assert moved.assignments[tuple(where[c] for c in a)] == pytest.approx(p)


def test_an_example_as_a_query_is_predicted_its_own_posture_and_assignment_mostly(scara):
    db = scara.database
    robot = scara.robot
    posture = assignment = 0
    for i, ex in enumerate(db.examples):
        prefs = scara.preferences(ex.contacts)
        posture += prefs.posture == robot.posture(db.joints[i])
        assignment += prefs.assignment == tuple(ex.assignment)
    assert posture >= 0.9 * len(db) and assignment >= 0.9 * len(db)


def test_the_fallbacks_no_examples_one_posture_few_examples(scara):
    robot = scara.robot
    home = PreferenceModel.home(robot)
    assert home.postures == {robot.posture(robot.home()): 1.0} and home.assignment is None
    cold = GraspSolver(robot, None)
    assert cold.preferences(scara.database.examples[0].contacts).postures == home.postures
    examples = list(scara.database.examples)
    up = [ex for ex in examples if robot.posture(ex.joint_vector(robot.joint_names)) == 'elbow_up']
    one = ExampleDatabase(up[:5], joint_names=robot.joint_names)
    assert PreferenceModel.fit(robot, one).predict(one.prepare(examples[0].contacts)).postures == {'elbow_up': 1.0}
    down = [ex for ex in examples if robot.posture(ex.joint_vector(robot.joint_names)) == 'elbow_down']
    two = ExampleDatabase([up[0], down[0]], joint_names=robot.joint_names)
    shares = PreferenceModel.fit(robot, two).predict(two.prepare(examples[5].contacts)).postures
    assert set(shares) == {'elbow_up', 'elbow_down'} and all(0.2 < p < 0.8 for p in shares.values())


def test_examples_without_classes_fit_without_a_class_vote(scara):
    robot = scara.robot
    bare = [dataclasses.replace(ex, source=dataclasses.replace(ex.source, object_class=''))
            for ex in scara.database.examples]
    db = ExampleDatabase(bare, joint_names=robot.joint_names)
    model = PreferenceModel.fit(robot, db)
    assert not model.report['classes'] and 'class' not in model.report['posture']['groups']
    prefs = model.predict(db.prepare(bare[0].contacts))
    assert prefs.classes is None and math.isclose(sum(prefs.postures.values()), 1.0)


def test_the_kernel_weights_count_the_nearest_one_and_leave_the_own_example_out():
    d = np.array([[0.0, 0.2, 0.8], [0.5, 0.1, 0.3]])
    w = weights(d, 0.2, own=np.array([0, 1]))
    assert w[0, 0] == 0.0 and w[1, 1] == 0.0
    assert w[0, 1] == 1.0 and w[1, 2] == 1.0  # the nearest other example counts 1
    assert w[0, 2] == pytest.approx(math.exp(-(0.8 - 0.2) / (2 * 0.04)))
    assert weights(d, math.inf, own=np.array([0, 1])).tolist() == [[0.0, 1.0, 1.0], [1.0, 0.0, 1.0]]
    assert len(left_out_rows(10)) == 10 and len(left_out_rows(10 * LEFT_OUT_ROWS)) == LEFT_OUT_ROWS


def test_side_patterns_are_unit_rms_and_seen_from_the_robot():
    points = np.array([[1.0, 0.1, 0.0], [1.0, -0.1, 0.0]])
    p = side_patterns(points, np.array([[0, 1], [1, 0]]))
    assert np.allclose(p[0], [0, 1, 0, 0, -1, 0]) and np.allclose(p[1], [0, -1, 0, 0, 1, 0])
    turned = points @ np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # the grasp moved round the base
    assert np.allclose(side_patterns(turned, np.array([[0, 1]])), p[:1])
    assert np.allclose(side_patterns(points * 3.0, np.array([[0, 1]])), p[:1])  # and larger


def test_describe_is_order_free(scara):
    ex = scara.database.examples[3]
    a = describe(ex.contacts)
    b = describe(ex.contacts.permuted([1, 2, 0]))
    for g in a.values:
        np.testing.assert_allclose(a.values[g], b.values[g], rtol=1e-12, atol=1e-12)


def test_preference_costs_are_one_minus_the_relative_probability():
    prefs = Preferences({'a': 0.6, 'b': 0.3}, {(0, 1): 0.25, (1, 0): 0.75})
    assert prefs.posture == 'a' and prefs.assignment == (1, 0)
    assert prefs.posture_costs(['a', 'b', 'c']).tolist() == [0.0, 0.5, 1.0]
    assert prefs.assignment_costs([(0, 1), (1, 0)]).tolist() == [pytest.approx(2 / 3), 0.0]
    assert not Preferences({'a': 1.0}).assignment_costs([(0, 1)]).any()


def test_a_large_database_makes_its_choices_on_an_evenly_spread_subset_and_votes_with_every_example(scara):
    from grasp_ik_ros.bench.scaling import tiled_database
    from grasp_ik_ros.core.preferences.model import SELECTION_EXAMPLES

    robot = scara.robot
    db = tiled_database(scara.database, SELECTION_EXAMPLES + 300, np.random.default_rng(3))
    model = PreferenceModel.fit(robot, db)
    assert model.report['left_out'] <= SELECTION_EXAMPLES and model.database is db
    assert len(model._codes) == len(db) == len(model._sides.examples)
    assert all(len(z) == len(db) for z in model._groups.z.values())
    prefs = model.predict(db.prepare(scara.database.examples[4].contacts))
    assert prefs.posture == robot.posture(scara.database.joints[4])


def test_prepare_fits_the_model_and_warms_the_solve_path_up_once(scara, monkeypatch):
    solver = GraspSolver(scara.robot, scara.database, scara.params)
    calls = []
    solve = GraspSolver.solve
    monkeypatch.setattr(GraspSolver, 'solve', lambda self, c, **k: calls.append(c) or solve(self, c, **k))
    solver.prepare()
    solver.prepare()
    assert solver.warm and len(calls) == 1 and solver._model is not None
    cold = GraspSolver(scara.robot, None)
    cold.prepare()
    assert not cold.warm  # nothing to warm up on without examples
    query = scara.database.examples[7].contacts
    fresh = GraspSolver(scara.robot, scara.database, scara.params)
    assert solver.solve(query).positions == fresh.solve(query).positions


def test_the_stacked_query_distances_are_each_groups_own(scara):
    """The prediction's one-pass distances (every needed group side by side) vs _Groups.query_distance per group."""
    model = scara.preference_model()
    db = model.database
    groups = model._plan_groups
    assert groups, model._needed
    for ex in db.examples[:6]:
        q = db.prepare(ex.contacts)
        fast = model._query_distances(q)
        d = describe(q.contacts, (q.local, q.global_, q.local_mask, q.global_mask), db.features, groups)
        for g in groups:
            keep = model._groups.keep[g]
            own = model._groups.query_distance(g, d.values[g][keep], d.masks[g][keep])[0]
            np.testing.assert_allclose(fast[g], own, rtol=1e-12, atol=1e-15 * float(np.abs(own).max()))
    if 'form' in groups:  # a query without a contour lacks the form: each group alone, the form's zero
        bare = dataclasses.replace(db.examples[0].contacts, contour=None)
        dist = model._query_distances(db.prepare(bare))
        assert not dist['form'].any() and set(dist) == set(groups)


def _label_vote(labels: np.ndarray, rows: np.ndarray):
    """A plain left-out score of a kernel vote for ``labels`` (minus the Brier score, a prior of 0.5 examples)."""
    onehot = np.eye(int(labels.max()) + 1)[labels]

    def score(w):
        p = w @ onehot + 0.5 * onehot.mean(axis=0)
        p = p / p.sum(axis=1, keepdims=True)
        brier = ((p - onehot[rows]) ** 2).sum(axis=1)
        return int((p.argmax(axis=1) == labels[rows]).sum()), -brier, 0.5, 0.0

    return score


def test_average_weighs_the_candidates_by_their_left_out_scores_and_bounds_what_it_keeps():
    rng = np.random.default_rng(4)
    n = 60
    x = rng.uniform(-1, 1, (n, 4))  # four 1-D "groups"; the labels follow the first
    labels = (x[:, 0] > 0).astype(int)
    rows = np.arange(n)
    dist = {f'g{k}': (x[:, k][:, None] - x[:, k][None, :]) ** 2 / (2.0 / 3.0) for k in range(4)}
    mix = average(dist, rows, _label_vote(labels, rows))
    assert mix.best.groups == ('g0',)
    assert math.isclose(float(mix.weights.sum()), 1.0) and np.all(np.diff(mix.weights) <= 1e-12)
    sets = {m.groups for m in mix.members}
    assert len(sets) <= MAX_MEMBERS and len(mix.groups) <= MAX_GROUPS
    assert all('g0' in u for u in sets)  # none without the group that predicts
    assert mix.weights.min() >= MIN_SHARE * mix.weights.max()
    tied = dict(dist, g1=dist['g0'].copy())  # two groups that predict exactly alike: both weigh alike
    both = average(tied, rows, _label_vote(labels, rows))
    mass = {u: sum(w for m, w in zip(both.members, both.weights) if m.groups == u) for u in (('g0',), ('g1',))}
    assert mass[('g0',)] == pytest.approx(mass[('g1',)]) and mass[('g0',)] > 0.25


def test_a_mixture_votes_each_member_as_its_own_kernel_weights():
    rng = np.random.default_rng(6)
    n = 30
    x = rng.uniform(-1, 1, (n, 3))
    labels = (x[:, 0] * x[:, 1] > 0).astype(int)
    rows = np.arange(n)
    dist = {f'g{k}': (x[:, k][:, None] - x[:, k][None, :]) ** 2 for k in range(3)}
    mix = Mixture(average(dist, rows, _label_vote(labels, rows)))
    query = {g: d[0] for g, d in dist.items()}  # example 0's distances, as one query's
    got = mix.kernel(query, n)
    for k, m in enumerate(mix.members):
        total = sum((query[g][None, :] for g in m.groups), np.zeros((1, n)))
        np.testing.assert_allclose(got[k], weights(total, m.width)[0], rtol=1e-12)
    votes = rng.uniform(0.1, 1.0, (len(mix.members), 2))
    expected = sum(w * v / v.sum() for w, v in zip(mix.weights, votes))
    np.testing.assert_allclose(mix.average(votes), expected, rtol=1e-12)


def test_a_nested_habit_is_predicted_better_by_the_average_than_by_its_best_candidate_alone():
    """The SCARA's design profile scara_mixed_090: by class, and for most classes by the side of the base.

    50 examples of 10 classes, 10 % of them off the habit: the left-out scores of many candidates are
    close, the best of them is best by chance (the paper's features at a narrow width), and alone it
    predicted 15 of 30 new objects' postures; the average 22 (the examples' majority 11).
    """
    from grasp_ik_ros.robots.scara.model import RobotModel
    from grasp_ik_ros.sim.demonstrator import Demonstrator
    from grasp_ik_ros.sim.profiles import profile

    robot = RobotModel.from_urdf()
    demo = Demonstrator(robot, 0, profile=profile('scara_mixed_090'))
    db = ExampleDatabase(demo.record(50, seed=0), joint_names=robot.joint_names)
    held = demo.held_out_queries(30, seed=31)
    truth = [robot.posture(h.example.joint_vector(robot.joint_names)) for h in held]
    queries = [db.prepare(h.contacts) for h in held]
    model = PreferenceModel.fit(robot, db)
    alone = copy.copy(model)
    alone._posture_sel = Ensemble((model._posture_sel.best,), np.ones(1))
    alone._finish()
    averaged = sum(model.predict(q).posture == t for q, t in zip(queries, truth))
    single = sum(alone.predict(q).posture == t for q, t in zip(queries, truth))
    postures = robot.postures_of(db.joints)
    majority = truth.count(max(set(postures), key=postures.count))  # the examples' majority posture's hits
    assert len(model._posture_sel.members) > 1
    assert averaged >= single + 4 and averaged >= majority + 8


@pytest.mark.parametrize('name', ['scara', 'panda'])
def test_the_one_product_prediction_is_each_groups_distances_voted(name, scara, monkeypatch):
    """The prediction's column-weighed exponents (one product, the class vote a row) vs each group's distances."""
    from grasp_ik_ros.robots.urdf.examples import example_robot

    solver = scara if name == 'scara' else load_solver(robot=example_robot('panda'))[0]
    model = solver.preference_model()
    db = model.database
    queries = [db.prepare(random_grasp(solver.robot, np.random.default_rng(s))[1]) for s in range(3)]
    queries += [db.prepare(ex.contacts) for ex in db.examples[:5]]
    fast = [model.predict(q) for q in queries]
    monkeypatch.setattr(model, '_exponents', lambda *a: (None, None))  # the path of a query that lacks a value
    for q, got in zip(queries, fast):
        want = model.predict(q)
        for a, b in ((got.postures, want.postures), (got.assignments, want.assignments), (got.classes, want.classes)):
            assert (a is None) == (b is None)
            if a is not None:
                assert a.keys() == b.keys()
                np.testing.assert_allclose(list(a.values()), list(b.values()), rtol=1e-12, atol=1e-15)
