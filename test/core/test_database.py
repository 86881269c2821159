"""The example database: normalization (eq. 9), d_F (eq. 8), d_C (eq. 10), T nearest, errors."""

import itertools
import time

import numpy as np
import pytest

from grasp_ik_ros.bench.scaling import benchmark_nearest
from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.core.database import ExampleDatabase, Neighbour, d_C, orderings
from grasp_ik_ros.core.example import Example, ExampleSource
from grasp_ik_ros.core.features import ContourFeatures
from grasp_ik_ros.errors import ExampleError, InvalidContactsError, InvalidParameterError
from grasp_ik_ros.sim.objects import random_object

JOINTS = ('shoulder', 'elbow', 'wrist', 'abduction', 'finger_1_slide', 'finger_2_slide', 'finger_3_slide')


def random_contacts(rng, obj=None, n=3):
    obj = random_object(rng) if obj is None else obj
    s = obj.geometry.perimeter * (rng.uniform() + np.arange(n) / n + rng.uniform(-0.08, 0.08, n))
    return obj.contact_set(obj.geometry.point_at(s))


def make_example(rng, i, contacts=None, joints=JOINTS, n=3):
    cs = random_contacts(rng, n=n) if contacts is None else contacts
    assignment = tuple(int(a) for a in rng.permutation(cs.n))
    values = dict(zip(joints, rng.uniform(-1, 1, len(joints)).tolist(), strict=True))
    return Example(cs, assignment, values, ExampleSource(f'test:{i}', object_class=cs.meta.get('object_class', '')))


@pytest.fixture(scope='module')
def examples():
    rng = np.random.default_rng(2024)
    return [make_example(rng, i) for i in range(80)]


@pytest.fixture(scope='module')
def db(examples):
    return ExampleDatabase(examples, joint_names=JOINTS)


FEATURES = ContourFeatures()


def brute_force(db, contacts, features=FEATURES):
    """Eq. 8-9 written out with loops: the set distance and best ordering to every example."""
    values = features.compute(contacts)
    n = contacts.n
    out = []
    for example in db.examples:
        ex = features.compute(example.contacts_in_finger_order())
        ex_local = ex.local
        best = (np.inf, None)
        for sigma in itertools.permutations(range(n)):
            total = 0.0
            for j in range(db.f_local):
                if not (values.local_mask[j] and ex.local_mask[j] and db.local_scale[j] > 0):
                    continue
                for i in range(n):
                    a = (values.local[sigma[i], j] - db.local_min[j]) * db.local_scale[j]
                    b = (ex_local[i, j] - db.local_min[j]) * db.local_scale[j]
                    total += (a - b) ** 2
            for j in range(db.f_global):
                if not (values.global_mask[j] and ex.global_mask[j] and db.global_scale[j] > 0):
                    continue
                a = (values.global_[j] - db.global_min[j]) * db.global_scale[j]
                b = (ex.global_[j] - db.global_min[j]) * db.global_scale[j]
                total += (a - b) ** 2
            if np.sqrt(total) < best[0] - 1e-15:
                best = (np.sqrt(total), sigma)
        out.append(best)
    return out


# --- construction and normalization -----------------------------------------------------------

def test_shapes_and_finger_order(db, examples):
    n, N = 3, len(examples)
    assert db.size == len(db) == N and db.n_fingers == n
    assert db.local.shape == (N, n, 4) and db.global_.shape == (N, 4)
    assert db.example_local_hat.shape == (N, n, 4) and db.example_global_hat.shape == (N, 4)
    assert db.joints.shape == (N, len(JOINTS)) and db.joint_names == JOINTS
    assert db.assignments.shape == (N, n)
    fs = ContourFeatures()
    for e in (0, 7, 41):
        finger_order = fs.compute(examples[e].contacts_in_finger_order())
        assert db.local[e] == pytest.approx(finger_order.local, abs=1e-12)
        assert db.global_[e] == pytest.approx(finger_order.global_, abs=1e-12)
        assert db.joints[e] == pytest.approx(examples[e].joint_vector(JOINTS))


def test_normalization_fits_every_feature_to_0_1(db):
    lh = db.example_local_hat.reshape(-1, db.f_local)
    gh = db.example_global_hat
    assert lh.min() >= 0.0 and lh.max() <= 1.0 + 1e-12
    assert gh.min() >= 0.0 and gh.max() <= 1.0 + 1e-12
    assert lh.min(axis=0) == pytest.approx(np.zeros(db.f_local), abs=1e-12)
    assert lh.max(axis=0) == pytest.approx(np.ones(db.f_local))
    assert gh.min(axis=0) == pytest.approx(np.zeros(db.f_global), abs=1e-12)
    assert gh.max(axis=0) == pytest.approx(np.ones(db.f_global))
    raw = db.local.reshape(-1, db.f_local)
    assert db.normalize_local(raw) == pytest.approx(lh)
    assert db.normalize_global(db.global_) == pytest.approx(gh)


class WithConstant:
    """ContourFeatures plus a local and a global feature that are the same for every contact set."""

    def __init__(self):
        self.inner = ContourFeatures()
        self.local_names = self.inner.local_names + ('constant',)
        self.global_names = self.inner.global_names + ('constant',)

    def local(self, contacts):
        return np.hstack((self.inner.local(contacts), np.full((contacts.n, 1), 0.25)))

    def global_(self, contacts):
        return np.append(self.inner.global_(contacts), 7.0)

    def masks(self, contacts):
        lm, gm = self.inner.masks(contacts)
        return np.append(lm, True), np.append(gm, True)

    def missing(self, contacts):
        return self.inner.missing(contacts)


def test_zero_range_feature_is_normalized_to_zero_and_ignored(examples):
    db = ExampleDatabase(examples[:30], WithConstant(), joint_names=JOINTS)
    assert db.local_scale[-1] == 0.0 and db.global_scale[-1] == 0.0
    assert np.all(db.example_local_hat[..., -1] == 0.0) and np.all(db.example_global_hat[:, -1] == 0.0)
    assert np.all(np.isfinite(db.example_local_hat)) and np.all(np.isfinite(db.example_global_hat))
    plain = ExampleDatabase(examples[:30], joint_names=JOINTS)
    query = random_contacts(np.random.default_rng(1))
    a, b = db.nearest(query, 5), plain.nearest(query, 5)
    assert [x.index for x in a] == [x.index for x in b]
    assert [x.distance for x in a] == pytest.approx([x.distance for x in b], abs=1e-12)


def test_database_of_identical_examples_has_all_ranges_zero():
    rng = np.random.default_rng(3)
    disc = random_object(rng, classes=('circle',))
    cs = disc.contact_set(disc.contour[[0, 40, 80]])  # identical local geometry at every vertex
    exs = [make_example(rng, i, contacts=cs) for i in range(4)]
    db = ExampleDatabase(exs)
    assert np.all(db.local_scale == 0.0) and np.all(db.global_scale == 0.0)
    nb = db.nearest(random_contacts(rng), 4)
    assert [x.distance for x in nb] == [0.0] * 4
    assert [x.index for x in nb] == [0, 1, 2, 3]  # ties broken by index


# --- distances ---------------------------------------------------------------------------------

def test_orderings_are_the_tree_enumeration_order():
    assert orderings(3).tolist() == [[0, 1, 2], [0, 2, 1], [1, 0, 2], [1, 2, 0], [2, 0, 1], [2, 1, 0]]
    assert orderings(1).tolist() == [[0]]
    assert orderings(4).shape == (24, 4)


def test_each_example_is_its_own_nearest_at_distance_zero(db, examples):
    for i, example in enumerate(examples):
        nb = db.nearest(example.contacts, 3)
        assert nb[0].index == i
        assert nb[0].example is example
        assert nb[0].distance == 0.0
        assert nb[0].ordering == example.assignment
        assert nb[1].distance > 0.0


def test_nearest_matches_brute_force(db):
    rng = np.random.default_rng(77)
    for _ in range(5):
        query = random_contacts(rng)
        ref = brute_force(db, query)
        nb = db.nearest(query, 6)
        ref_sorted = sorted(range(len(ref)), key=lambda e: (ref[e][0], e))[:6]
        assert [x.index for x in nb] == ref_sorted
        for x in nb:
            assert x.distance == pytest.approx(ref[x.index][0], abs=1e-12)
            assert x.ordering == ref[x.index][1]
        assert all(isinstance(x, Neighbour) for x in nb)
        assert [x.distance for x in nb] == sorted(x.distance for x in nb)


def test_set_distance_does_not_depend_on_the_query_order(db):
    rng = np.random.default_rng(5)
    query = random_contacts(rng)
    base = db.nearest(query, 5)
    for perm in itertools.permutations(range(3)):
        shuffled = query.permuted(perm)  # shuffled[i] = query[perm[i]]
        nb = db.nearest(shuffled, 5)
        assert [x.index for x in nb] == [x.index for x in base]
        assert [x.distance for x in nb] == pytest.approx([x.distance for x in base], abs=1e-12)
        for x, y in zip(nb, base, strict=True):
            # The same physical contact goes to each finger.
            assert [perm[c] for c in x.ordering] == list(y.ordering)


def test_feature_distances_and_contact_distances_agree(db):
    query = random_contacts(np.random.default_rng(8))
    order, D = db.feature_distances(query)
    assert order.tolist() == orderings(3).tolist()
    assert D.shape == (6, db.size)
    idx = [0, 5, 17, 79]
    order_e, D_exact = db.feature_distances(query, idx)
    assert D_exact.shape == (6, 4)
    assert D[:, idx] == pytest.approx(D_exact, abs=1e-6)
    C = db.contact_distances(query, idx)
    assert C.shape == (3, 4, 3)
    q = db.prepare(query)
    gsq = ((q.global_hat - db.example_global_hat[idx]) ** 2).sum(axis=1)
    for s, sigma in enumerate(order_e):
        local_sq = sum(C[sigma[i], :, i] ** 2 for i in range(3))
        assert np.sqrt(local_sq + gsq) == pytest.approx(D_exact[s], abs=1e-12)
    # d_C (eq. 10) from the public helpers.
    expected = d_C(q.local_hat[2], db.example_local_hat[17, 1])
    assert C[2, 2, 1] == pytest.approx(expected)
    nearest = db.nearest(q, 1)[0]
    assert nearest.distance == pytest.approx(D.min(), abs=1e-6)


def test_d_c_helper_with_mask():
    a = np.array([1.0, 2.0, 3.0])
    b = np.array([1.0, 0.0, 0.0])
    assert d_C(a, b) == pytest.approx(np.sqrt(13.0))
    assert d_C(a, b, np.array([True, True, False])) == pytest.approx(2.0)
    assert d_C(np.zeros((4, 3)), np.ones(3)).shape == (4,)


def test_query_without_contour_uses_the_features_both_have(db, examples):
    rng = np.random.default_rng(12)
    full = random_contacts(rng)
    bare = ContactSet.create(full.points, full.normals)  # no contour, no COM
    q = db.prepare(bare)
    assert q.missing == ('com_distance', 'convexity_r0.01', 'convexity_r0.02', 'convexity_r0.04',
                         'hull_com_distance')
    assert not q.local_mask.any() and q.global_mask.tolist() == [False, True, True, True]
    nb = db.nearest(bare, 4)
    ref = brute_force(db, bare)
    assert [x.index for x in nb] == sorted(range(len(ref)), key=lambda e: (ref[e][0], e))[:4]
    assert [x.distance for x in nb] == pytest.approx([ref[x.index][0] for x in nb], abs=1e-12)
    _, D = db.feature_distances(bare)
    _, D_exact = db.feature_distances(bare, np.arange(db.size))
    assert D == pytest.approx(D_exact, abs=1e-6)
    with_com = ContactSet.create(full.points, full.normals, com=full.com)
    assert db.prepare(with_com).local_mask.tolist() == [True, False, False, False]


def test_examples_with_mixed_masks(examples):
    rng = np.random.default_rng(13)
    mixed = list(examples[:20])
    for i in range(5):
        cs = random_contacts(rng)
        bare = ContactSet.create(cs.points, cs.normals, com=cs.com)  # no contour: no convexity
        mixed.append(make_example(rng, 100 + i, contacts=bare))
    db = ExampleDatabase(mixed, joint_names=JOINTS)
    assert db.local_mask[:20].all() and not db.local_mask[20:, 1:].any()
    for _ in range(3):
        query = random_contacts(rng)
        ref = brute_force(db, query)
        nb = db.nearest(query, 5)
        assert [x.index for x in nb] == sorted(range(len(ref)), key=lambda e: (ref[e][0], e))[:5]
        assert [x.distance for x in nb] == pytest.approx([ref[x.index][0] for x in nb], abs=1e-12)
        _, D = db.feature_distances(query)
        _, D_exact = db.feature_distances(query, np.arange(db.size))
        assert D == pytest.approx(D_exact, abs=1e-6)
    assert db.nearest(mixed[22].contacts, 1)[0].index == 22


def test_t_equal_to_the_database_size_returns_everything(db):
    nb = db.nearest(random_contacts(np.random.default_rng(4)), db.size)
    assert sorted(x.index for x in nb) == list(range(db.size))


def test_other_finger_counts():
    rng = np.random.default_rng(21)
    exs = [make_example(rng, i, n=4) for i in range(15)]
    db = ExampleDatabase(exs)
    assert db.orderings.shape == (24, 4)
    nb = db.nearest(exs[3].contacts, 2)
    assert nb[0].index == 3 and nb[0].distance == 0.0 and nb[0].ordering == exs[3].assignment


# --- errors -------------------------------------------------------------------------------------

def test_empty_database_is_a_clear_error():
    with pytest.raises(ExampleError, match='empty'):
        ExampleDatabase([])
    with pytest.raises(ExampleError, match='no examples'):
        ExampleDatabase(None)


def test_joint_names_that_do_not_match_name_the_example_and_the_joints(examples):
    bad = Example(examples[1].contacts, examples[1].assignment,
                  {**{k: v for k, v in examples[1].joints.items() if k != 'wrist'}, 'gripper': 0.0},
                  ExampleSource('bag.mcap:17'))
    with pytest.raises(ExampleError) as info:
        ExampleDatabase([examples[0], bad], joint_names=JOINTS)
    message = str(info.value)
    assert "'bag.mcap:17'" in message and "missing ['wrist']" in message and "unexpected ['gripper']" in message
    with pytest.raises(ExampleError, match='bag.mcap:17'):
        ExampleDatabase([examples[0], bad])  # without joint_names the first example sets them


def test_joint_names_from_a_robot_model_like_object(examples):
    class Robot:
        joint_names = JOINTS[::-1]

    db = ExampleDatabase(examples[:5], joint_names=Robot())
    assert db.joint_names == JOINTS[::-1]
    assert db.joints[2] == pytest.approx(examples[2].joint_vector(JOINTS[::-1]))


def test_bad_examples_are_rejected(examples):
    rng = np.random.default_rng(0)
    four = make_example(rng, 'four', n=4)
    with pytest.raises(ExampleError, match='4 contacts'):
        ExampleDatabase([examples[0], four])
    wrong_assignment = Example(examples[0].contacts, (0, 0, 1), examples[0].joints, ExampleSource('dup'))
    with pytest.raises(ExampleError, match="'dup'.*assignment"):
        ExampleDatabase([wrong_assignment])
    short = Example(examples[0].contacts, (0, 1), examples[0].joints, ExampleSource('short'))
    with pytest.raises(ExampleError, match='short'):
        ExampleDatabase([short])
    nan_joint = Example(examples[0].contacts, examples[0].assignment, {**examples[0].joints, 'elbow': np.nan},
                        ExampleSource('nan'))
    with pytest.raises(ExampleError, match="'nan'.*elbow"):
        ExampleDatabase([nan_joint], joint_names=JOINTS)
    with pytest.raises(ExampleError, match='not an Example'):
        ExampleDatabase([examples[0], 'x'])


@pytest.mark.parametrize('T', [0, -1, 1.5, True, '3', None])
def test_bad_t_is_a_clear_error(db, T):
    with pytest.raises(InvalidParameterError, match='T'):
        db.nearest(random_contacts(np.random.default_rng(0)), T)


def test_t_larger_than_the_database_is_a_clear_error(db):
    with pytest.raises(InvalidParameterError, match=f'larger than the database, which has {db.size}'):
        db.nearest(random_contacts(np.random.default_rng(0)), db.size + 1)
    assert db.check_count(np.int64(3)) == 3


def test_query_with_the_wrong_number_of_contacts(db):
    rng = np.random.default_rng(1)
    with pytest.raises(InvalidContactsError, match='3 fingers'):
        db.nearest(random_contacts(rng, n=2), 1)
    with pytest.raises(InvalidContactsError, match='ContactSet'):
        db.nearest([[0.0, 0.0]], 1)


def test_bad_indices(db):
    query = random_contacts(np.random.default_rng(1))
    with pytest.raises(InvalidParameterError, match='indices'):
        db.feature_distances(query, [db.size])
    with pytest.raises(InvalidParameterError, match='indices'):
        db.contact_distances(query, [[0, 1]])


def test_from_features_validates_shapes(examples, db):
    with pytest.raises(ExampleError, match='shapes'):
        ExampleDatabase.from_features(examples[:3], db.local[:2], db.global_[:3])
    with pytest.raises(ExampleError, match='NaN'):
        bad = db.local[:3].copy()
        bad[0, 0, 0] = np.nan
        ExampleDatabase.from_features(examples[:3], bad, db.global_[:3])
    again = ExampleDatabase.from_features(examples, db.local, db.global_, db.local_mask, db.global_mask)
    assert again.example_local_hat == pytest.approx(db.example_local_hat)


def test_exact_search_and_expanded_pre_selection_find_the_same_neighbours(examples, db, monkeypatch):
    """Small databases are measured exactly throughout; larger ones pre-select by the expanded form: same answers."""
    from grasp_ik_ros.core import database

    rng = np.random.default_rng(5)
    queries = [e.contacts for e in examples[:10]] + [make_example(rng, 100 + i).contacts for i in range(20)]
    assert db.size * len(db.orderings) <= database.EXACT_PAIRS  # the exact path by default
    exact = [db.nearest(q, T) for q in queries for T in (1, 5, 17)]
    monkeypatch.setattr(database, 'EXACT_PAIRS', 0)  # every query pre-selected
    pre = [db.nearest(q, T) for q in queries for T in (1, 5, 17)]
    assert [[(n.index, n.ordering) for n in a] for a in pre] == [[(n.index, n.ordering) for n in a] for a in exact]
    assert max(abs(x.distance - y.distance) for a, b in zip(pre, exact) for x, y in zip(a, b)) == 0.0


# --- scale ----------------------------------------------------------------------------------------

@pytest.mark.slow
def test_hundred_thousand_examples(examples, db):
    N = 100_000
    reps = N // len(examples)
    rng = np.random.default_rng(0)
    local = np.tile(db.local, (reps, 1, 1))
    glob = np.tile(db.global_, (reps, 1))
    local[len(examples):] += rng.normal(0.0, 1e-4, local[len(examples):].shape)
    glob[len(examples):] += rng.normal(0.0, 1e-4, glob[len(examples):].shape)
    big = ExampleDatabase.from_features(examples * reps, local, glob, joint_names=JOINTS)
    assert big.size == N
    query = examples[3].contacts
    start = time.perf_counter()
    nb = big.nearest(query, 5)
    elapsed = time.perf_counter() - start
    print(f'nearest at N = {N}: {1e3 * elapsed:.1f} ms')
    assert len(nb) == 5
    assert nb[0].index == 3 and nb[0].distance == 0.0
    assert [x.distance for x in nb] == sorted(x.distance for x in nb)
    assert all(x.index % len(examples) == 3 for x in nb)  # the jittered copies of the same grasp
    order, D = big.feature_distances(query)
    assert D.shape == (6, N) and np.all(np.isfinite(D))


def test_benchmark_helper_runs():
    rows = benchmark_nearest(sizes=(10, 40), T=3, queries=3, distinct=25)
    assert [r['size'] for r in rows] == [10, 40]
    assert all(r['nearest_ms_median'] > 0 and r['features_us'] > 0 for r in rows)
