"""The example database (paper Sec. IV-B2): normalization (eq. 9), d_F (eq. 8), d_C (eq. 10), T nearest.

Each example e stores its local features in *finger order* (row i is the contact finger i holds,
``example.contacts_in_finger_order()``), ``L_e`` of shape ``(n, f_L)``, and its global features
``G_e`` of shape ``(f_G,)``.

Normalization (eq. 9), per feature *type*: local feature j is scaled with the minimum and maximum
of that feature over every contact of every example (pooled over the fingers, so a query contact
can be normalized before its finger is known, and d_C compares like with like):
``l_hat = (l - min_j) / (max_j - min_j)``; the same for each global feature over the examples.
A feature whose range is zero (``max - min <= 1e-12 + 1e-9 max(|min|, |max|)``), or that no
example has, is normalized to 0 for every example and every query: it does not blow up and
contributes nothing. Query values are normalized with the database's min and max and are not
clipped (a query outside the database's range is farther from every example).

Missing features (masks, see :mod:`grasp_ik_ros.core.features`): a feature that the query or an example
lacks is left out of the distance between them; the sum runs over the features both have and is
not rescaled.

Distances, with ``w`` the features both sets have:

* d_C (eq. 10), between a query contact a and finger i of example e:
  ``d_C = sqrt(sum_j w_j (l_hat_aj - l_hat_eij)^2)``.
* d_F (eq. 8), between the query taken in an ordering sigma (finger i -> query contact sigma[i])
  and example e: ``d_F(sigma, e) = sqrt(sum_i d_C(sigma[i], e, i)^2 + sum_j w_j (g_hat_j - g_hat_ej)^2)``.
* The query's contacts come in no finger order, so the set distance is the minimum over the n!
  orderings, which are the leaves of the tree's assignment levels, in the order the levels
  enumerate them (lexicographic: finger 1 first): ``d_F(query, e) = min_sigma d_F(sigma, e)``.
  It does not depend on the order of the query's contacts; :class:`Neighbour` keeps the best sigma.

Speed: all examples are compared at once. The squared d_C of every (finger, query contact,
example) triple comes from one batched matrix product, by expanding
``|a - b|^2 = |a|^2 - 2 a.b + |b|^2`` (the ``|b|^2`` terms are precomputed, so the product is
``[-2 a, |a|^2, 1] . [b, 1, |b|^2]``); the n! orderings are sums of n of those rows (one more
product, with a 0/1 selection matrix), plus the global term; ``np.partition`` finds the T-th
smallest set distance, and every example within 1e-9 (squared distance) of it is re-measured
exactly with differences, so the expansion's rounding (about 1e-7 in distance near 0) never
changes the answer and an example's own contacts are at distance exactly 0. Measured on the
project's 2-core machine (n = 3, T = 5, :func:`grasp_ik_ros.bench.scaling.benchmark_nearest`): about 0.2 ms at N = 50,
0.4 ms at N = 1000 and 3-4 ms at N = 100 000 (BLAS on 2 threads), plus about 0.1 ms for the
query's features.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.core.example import Example
from grasp_ik_ros.core.features import FeatureSet, default_features, evaluate
from grasp_ik_ros.errors import ExampleError, InvalidContactsError, InvalidParameterError

__all__ = [
    'ExampleDatabase',
    'Neighbour',
    'QueryFeatures',
    'd_C',
    'orderings',
]

#: Squared-distance slack within which candidates are re-measured exactly.
CANDIDATE_SLACK = 1e-9
#: A database with at most this many (example, ordering) pairs is measured exactly throughout: the
#: expanded form's pre-selection of candidates costs more than it saves there (the same neighbours).
EXACT_PAIRS = 2048
#: Absolute and relative thresholds below which a feature's range counts as zero.
RANGE_ATOL = 1e-12
RANGE_RTOL = 1e-9
#: Examples per block of the stacked product (see ``ExampleDatabase._blocks``).
BLOCK_EXAMPLES = 2048


def orderings(n: int) -> np.ndarray:
    """``(n!, n)`` every assignment of n query contacts to n fingers, lexicographic.

    Row sigma means finger i holds query contact ``sigma[i]``; the order is the order in which the
    tree's assignment levels enumerate their leaves (finger 1's choice varies slowest).
    """
    return np.array(list(itertools.permutations(range(n))), dtype=np.intp).reshape(-1, n)


def d_C(a_hat, b_hat, mask=None) -> np.ndarray:
    """Eq. 10: L2 distance between normalized local feature vectors (last axis), broadcasting.

    Args:
        a_hat: ``(..., f_L)`` normalized local features of one or more contacts.
        b_hat: ``(..., f_L)`` the same for the contacts to compare with.
        mask: optional ``(..., f_L)`` bool, the features to include (both contacts have them).

    Returns:
        The distances, shape of the broadcast without the last axis.
    """
    diff = np.asarray(a_hat, dtype=float) - np.asarray(b_hat, dtype=float)
    sq = diff * diff
    if mask is not None:
        sq = np.where(mask, sq, 0.0)
    return np.sqrt(sq.sum(axis=-1))


@dataclass(frozen=True)
class Neighbour:
    """One of the T nearest examples.

    Attributes:
        index: the example's index in the database.
        example: the example.
        distance: the set distance d_F (minimum over the orderings).
        ordering: the best ordering: finger i -> query contact ``ordering[i]`` (an assignment).
    """

    index: int
    example: Example
    distance: float
    ordering: tuple[int, ...]


@dataclass(frozen=True)
class QueryFeatures:
    """A query contact set's features, normalized with the database.

    Attributes:
        contacts: the query contact set (its own contact order).
        local: ``(n, f_L)`` raw local features, in the query's contact order.
        global_: ``(f_G,)`` raw global features.
        local_hat: ``(n, f_L)`` normalized local features (0 where not used).
        global_hat: ``(f_G,)`` normalized global features (0 where not used).
        local_mask: ``(f_L,)`` the local features used (the query has them and the database does).
        global_mask: ``(f_G,)`` the same for the global features.
        missing: names of the features the query lacks.
    """

    contacts: ContactSet
    local: np.ndarray
    global_: np.ndarray
    local_hat: np.ndarray
    global_hat: np.ndarray
    local_mask: np.ndarray
    global_mask: np.ndarray
    missing: tuple[str, ...]


def _joint_names(joint_names) -> tuple[str, ...] | None:
    if joint_names is None:
        return None
    names = getattr(joint_names, 'joint_names', joint_names)
    if isinstance(names, str):
        raise ExampleError(f'joint_names must be a sequence of joint names, got the string {names!r}')
    try:
        names = tuple(str(name) for name in names)
    except TypeError:
        raise ExampleError(
            f'joint_names must be a sequence of names or a robot model, got {joint_names!r}') from None
    if len(set(names)) != len(names):
        raise ExampleError(f'joint_names has duplicates: {list(names)}')
    return names


def assignment_rows(example: Example) -> list[int]:
    """Row i = the contact finger i holds: local features of ``example.contacts`` put in finger order.

    The same rows as the features of ``example.contacts_in_finger_order()`` (local features are per
    contact and global ones per set), computed without re-evaluating the permuted set, so a query
    made of an example's own contacts matches it exactly.
    """
    return [int(a) for a in example.assignment]


def _min_max_scale(values: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-column min and 1/range over rows where mask holds; scale 0 for zero or no range."""
    big = np.where(mask, values, np.inf)
    lo = big.min(axis=0)
    hi = np.where(mask, values, -np.inf).max(axis=0)
    present = mask.any(axis=0)
    lo = np.where(present, lo, 0.0)
    hi = np.where(present, hi, 0.0)
    span = hi - lo
    usable = present & (span > RANGE_ATOL + RANGE_RTOL * np.maximum(np.abs(lo), np.abs(hi)))
    scale = np.where(usable, 1.0 / np.where(usable, span, 1.0), 0.0)
    return lo, scale


class ExampleDatabase:
    """The demonstrated grasps, their normalized features and the nearest-example search.

    Attributes:
        examples: the examples, in the order given (indices refer to it).
        features: the feature set.
        joint_names: joint names of the joint vectors (``joints`` columns).
        n_fingers: contacts per example.
        local: ``(N, n, f_L)`` raw local features in finger order (0 where missing).
        global_: ``(N, f_G)`` raw global features.
        local_mask: ``(N, f_L)`` which local features each example has.
        global_mask: ``(N, f_G)`` which global features each example has.
        example_local_hat: ``(N, n, f_L)`` normalized local features (0 where missing).
        example_global_hat: ``(N, f_G)`` normalized global features (0 where missing).
        local_min, local_scale: ``(f_L,)`` eq. 9 offset and 1 / range (0 for a zero range).
        global_min, global_scale: ``(f_G,)`` the same for the global features.
        joints: ``(N, m)`` joint values, columns in ``joint_names`` order.
        assignments: ``(N, n)`` finger assignments (contact index per finger).
        orderings: ``(n!, n)`` the query orderings (see :func:`orderings`).
    """

    def __init__(self, examples: Sequence[Example], features: FeatureSet | None = None,
                 joint_names=None) -> None:
        """Compute and normalize the features of every example.

        Args:
            examples: the examples (at least one).
            features: the feature set; default :func:`~grasp_ik_ros.core.features.default_features` of the
                examples (:class:`~grasp_ik_ros.core.features.SurfaceFeatures` for 3-D ones).
            joint_names: the robot's joint names (a sequence, or a robot model with a
                ``joint_names`` attribute); every example must give exactly these joints. None:
                the first example's joints, which every other example must then match.

        Raises:
            ExampleError: empty database, an entry that is not an :class:`Example`, a bad
                assignment, inconsistent finger counts, joint names that do not match, or
                non-finite joint values; the message names the example.
        """
        examples = self._check_examples(examples)
        feature_set = default_features(examples[0].contacts.spatial) if features is None else features
        f_l, f_g = len(feature_set.local_names), len(feature_set.global_names)
        n = examples[0].contacts.n
        count = len(examples)
        local = np.zeros((count, n, f_l))
        glob = np.zeros((count, f_g))
        local_mask = np.zeros((count, f_l), dtype=bool)
        global_mask = np.zeros((count, f_g), dtype=bool)
        for e, example in enumerate(examples):
            values = evaluate(feature_set, example.contacts)
            local[e] = values.local[assignment_rows(example)]
            glob[e] = values.global_
            local_mask[e] = values.local_mask
            global_mask[e] = values.global_mask
        self._setup(examples, feature_set, joint_names, local, glob, local_mask, global_mask)

    @classmethod
    def from_features(cls, examples: Sequence[Example], local, global_, local_mask=None, global_mask=None,
                      features: FeatureSet | None = None, joint_names=None) -> ExampleDatabase:
        """Build from features computed beforehand (e.g. a cache, or a benchmark's tiled data).

        Args:
            examples: the examples.
            local: ``(N, n, f_L)`` local features in finger order.
            global_: ``(N, f_G)`` global features.
            local_mask: ``(N, f_L)`` bool; default all True.
            global_mask: ``(N, f_G)`` bool; default all True.
            features: the feature set the values come from (for names and for queries).
            joint_names: as in the constructor.

        Raises:
            ExampleError: as in the constructor, or when the arrays do not fit the examples.
        """
        examples = cls._check_examples(examples)
        feature_set = default_features(examples[0].contacts.spatial) if features is None else features
        f_l, f_g = len(feature_set.local_names), len(feature_set.global_names)
        count, n = len(examples), examples[0].contacts.n
        local = np.asarray(local, dtype=float)
        glob = np.asarray(global_, dtype=float)
        lm = np.ones((count, f_l), bool) if local_mask is None else np.asarray(local_mask, dtype=bool)
        gm = np.ones((count, f_g), bool) if global_mask is None else np.asarray(global_mask, dtype=bool)
        expected = ((count, n, f_l), (count, f_g), (count, f_l), (count, f_g))
        got = (local.shape, glob.shape, lm.shape, gm.shape)
        if got != expected:
            raise ExampleError(f'feature arrays have shapes {got}, expected {expected} for {count} examples')
        if not (np.all(np.isfinite(local)) and np.all(np.isfinite(glob))):
            raise ExampleError('feature arrays contain NaN or infinite values')
        db = cls.__new__(cls)
        db._setup(examples, feature_set, joint_names, np.where(lm[:, None, :], local, 0.0),
                  np.where(gm, glob, 0.0), lm, gm)
        return db

    @staticmethod
    def _check_examples(examples) -> tuple[Example, ...]:
        if examples is None:
            raise ExampleError('no examples given: load an examples bag with at least one grasp example')
        examples = tuple(examples)
        if not examples:
            raise ExampleError('the example database is empty: load an examples bag with at least one '
                               'grasp example (e.g. `grasp-ik record` makes one)')
        for i, example in enumerate(examples):
            if not isinstance(example, Example):
                raise ExampleError(f'entry {i} of the examples is a {type(example).__name__}, not an Example')
        n = examples[0].contacts.n
        for example in examples:
            name = example.source.id
            if example.contacts.n != n:
                raise ExampleError(
                    f'example {name!r} has {example.contacts.n} contacts but example '
                    f'{examples[0].source.id!r} has {n}: every example needs one contact per finger')
            if len(example.assignment) != n or sorted(int(a) for a in example.assignment) != list(range(n)):
                raise ExampleError(
                    f'example {name!r} has assignment {list(example.assignment)}: it must give each of '
                    f'the {n} fingers a different contact index in 0..{n - 1}')
        return examples

    def _setup(self, examples, feature_set, joint_names, local, glob, local_mask, global_mask) -> None:
        self.examples = examples
        self.features = feature_set
        self._feature_names = tuple(feature_set.local_names) + tuple(feature_set.global_names)
        self.n_fingers = int(local.shape[1])
        self.local = local
        self.global_ = glob
        self.local_mask = local_mask
        self.global_mask = global_mask
        self.joint_names, self.joints = self._joint_matrix(examples, _joint_names(joint_names))
        self.assignments = np.array([list(e.assignment) for e in examples], dtype=np.intp)
        self.orderings = orderings(self.n_fingers)
        count, n, f_l = local.shape
        pooled_mask = np.repeat(local_mask, n, axis=0)
        self.local_min, self.local_scale = _min_max_scale(local.reshape(count * n, f_l), pooled_mask)
        self.global_min, self.global_scale = _min_max_scale(glob, global_mask)
        self._local_used = self.local_scale > 0.0
        self._global_used = self.global_scale > 0.0
        self._local_weight = local_mask & self._local_used
        self._global_weight = global_mask & self._global_used
        self.example_local_hat = np.where(self._local_weight[:, None, :],
                                          (local - self.local_min) * self.local_scale, 0.0)
        self.example_global_hat = np.where(self._global_weight,
                                           (glob - self.global_min) * self.global_scale, 0.0)
        self._all_local = bool(self._local_weight.all())
        self._uniform = bool(np.all(self._local_weight == self._local_used)
                             and np.all(self._global_weight == self._global_used))
        self._fast_blocks = self._blocks(self._fast_columns()) if self._uniform else None
        self._used_bytes = (self._local_used.tobytes(), self._global_used.tobytes())
        self._general_blocks = None

    def _fast_columns(self) -> np.ndarray:
        """``(n (f_L + 2) + f_G + 2, N)``: per finger [l_hat, 1, |l_hat|^2], then [g_hat, |g_hat|^2, 1]."""
        count, n, f_l = self.example_local_hat.shape
        parts = []
        for i in range(n):
            e = self.example_local_hat[:, i, :].T
            parts += [e, np.ones((1, count)), (e * e).sum(axis=0, keepdims=True)]
        g = self.example_global_hat.T
        parts += [g, (g * g).sum(axis=0, keepdims=True), np.ones((1, count))]
        return np.concatenate(parts, axis=0)

    def _general_columns(self) -> np.ndarray:
        """``(3 (n f_L + f_G), N)``: per finger [l_hat, l_hat^2, has], then [g_hat, g_hat^2, has]."""
        n = self.n_fingers
        parts = []
        for i in range(n):
            e = self.example_local_hat[:, i, :].T
            parts += [e, e * e, self._local_weight.T.astype(float)]
        g = self.example_global_hat.T
        parts += [g, g * g, self._global_weight.T.astype(float)]
        return np.concatenate(parts, axis=0)

    @staticmethod
    def _blocks(columns: np.ndarray) -> np.ndarray:
        """Split ``(K, N)`` columns into zero-padded ``(blocks, K, B)`` for a stacked product.

        A stacked product over blocks of B examples makes one small BLAS call per block; on this
        project's 2-core machine, with the other core busy, that measured 1.2-1.5 ms at N = 100 000
        against 10-40 ms for one large product that OpenBLAS splits over both cores.
        """
        k, count = columns.shape
        width = min(BLOCK_EXAMPLES, count)
        nb = -(-count // width)
        padded = np.zeros((k, nb * width))
        padded[:, :count] = columns
        return np.ascontiguousarray(padded.reshape(k, nb, width).transpose(1, 0, 2))

    @staticmethod
    def _joint_matrix(examples, names: tuple[str, ...] | None) -> tuple[tuple[str, ...], np.ndarray]:
        if names is None:
            names = tuple(examples[0].joints)
            if not names:
                raise ExampleError(f'example {examples[0].source.id!r} has no joint values')
        wanted = set(names)
        rows = np.empty((len(examples), len(names)))
        for e, example in enumerate(examples):
            given = set(example.joints)
            if given != wanted:
                missing = sorted(wanted - given)
                extra = sorted(given - wanted)
                parts = [f'missing {missing}'] if missing else []
                parts += [f'unexpected {extra}'] if extra else []
                raise ExampleError(
                    f'example {example.source.id!r}: joint names do not match the robot '
                    f'({"; ".join(parts)}); expected exactly {list(names)}')
            try:
                rows[e] = [float(example.joints[name]) for name in names]
            except (TypeError, ValueError):
                raise ExampleError(
                    f'example {example.source.id!r} has a joint value that is not a number') from None
            if not np.all(np.isfinite(rows[e])):
                bad = [name for name, v in zip(names, rows[e], strict=True) if not np.isfinite(v)]
                raise ExampleError(
                    f'example {example.source.id!r} has NaN or infinite values for joints {bad}')
        return names, rows

    def __len__(self) -> int:
        return len(self.examples)

    @property
    def size(self) -> int:
        """Number of examples N."""
        return len(self.examples)

    @property
    def f_local(self) -> int:
        """Number of local features f_L."""
        return int(self.local.shape[2])

    @property
    def f_global(self) -> int:
        """Number of global features f_G."""
        return int(self.global_.shape[1])

    def normalize_local(self, local) -> np.ndarray:
        """Eq. 9 for local features ``(..., f_L)`` with the database's min and range (not clipped).

        Features with a zero range or that no example has come out as 0.
        """
        return (np.asarray(local, dtype=float) - self.local_min) * self.local_scale

    def normalize_global(self, global_) -> np.ndarray:
        """Eq. 9 for global features ``(..., f_G)`` with the database's min and range (not clipped)."""
        return (np.asarray(global_, dtype=float) - self.global_min) * self.global_scale

    def prepare(self, contacts: ContactSet | QueryFeatures) -> QueryFeatures:
        """Compute and normalize a query's features (pass the result on to avoid recomputing).

        Args:
            contacts: the query contact set (n contacts, n = the finger count), or a prepared query.

        Raises:
            InvalidContactsError: when the number of contacts differs from the finger count.
        """
        if isinstance(contacts, QueryFeatures):
            return contacts
        if not isinstance(contacts, ContactSet):
            raise InvalidContactsError(f'a query must be a ContactSet, got {type(contacts).__name__}')
        contacts.require_count(self.n_fingers)
        values = evaluate(self.features, contacts)
        local_mask = values.local_mask & self._local_used
        global_mask = values.global_mask & self._global_used
        local_hat = np.where(local_mask, self.normalize_local(values.local), 0.0)
        global_hat = np.where(global_mask, self.normalize_global(values.global_), 0.0)
        have = np.concatenate((values.local_mask, values.global_mask))
        missing = () if have.all() else tuple(name for name, ok in zip(self._feature_names, have.tolist(), strict=True)
                                              if not ok)
        return QueryFeatures(contacts, values.local, values.global_, local_hat, global_hat, local_mask,
                             global_mask, missing)

    def example_query(self, index: int) -> QueryFeatures:
        """Example ``index`` as a query: its stored features, its contacts in finger order (assignment: identity).

        The same features as ``prepare(example.contacts_in_finger_order())`` without evaluating them again (a
        leave-one-out test of the examples).
        """
        i = int(self._check_indices([index])[0])
        local_mask = self.local_mask[i] & self._local_used
        global_mask = self.global_mask[i] & self._global_used
        have = np.concatenate((self.local_mask[i], self.global_mask[i]))
        missing = tuple(name for name, ok in zip(self._feature_names, have.tolist(), strict=True) if not ok)
        return QueryFeatures(self.examples[i].contacts_in_finger_order(), self.local[i], self.global_[i],
                             np.where(local_mask, self.example_local_hat[i], 0.0),
                             np.where(global_mask, self.example_global_hat[i], 0.0), local_mask, global_mask, missing)

    def _global_sq(self, q: QueryFeatures, index: np.ndarray) -> np.ndarray:
        """``(len(index),)`` squared global part of d_F, from differences."""
        diff = self.example_global_hat[index] - q.global_hat
        return (diff * diff * (self._global_weight[index] & q.global_mask)).sum(axis=1)

    def _query_rows(self, q: QueryFeatures) -> tuple[np.ndarray, np.ndarray]:
        """``(Q (n!, K), blocks)``: ``Q @ column`` is the squared d_F of each ordering (expanded)."""
        lq, g = q.local_hat, q.global_hat
        ordered = lq[self.orderings]
        if self._uniform and q.local_mask.tobytes() == self._used_bytes[0] and q.global_mask.tobytes() == \
                self._used_bytes[1]:  # (the masks as bytes: np.array_equal costs ~7 us a call)
            p, n, d = ordered.shape
            per = np.empty((p, n, d + 2))  # (filled in place: these arrays are tiny, numpy's calls are the cost)
            np.multiply(ordered, -2.0, out=per[:, :, :d])
            np.sum(ordered * ordered, axis=2, out=per[:, :, d])
            per[:, :, d + 1] = 1.0
            rows = np.empty((p, n * (d + 2) + len(g) + 2))
            rows[:, :n * (d + 2)] = per.reshape(p, -1)
            rows[:, n * (d + 2):-2] = -2.0 * g
            rows[:, -2] = 1.0
            rows[:, -1] = g @ g
            return rows, self._fast_blocks
        if self._general_blocks is None:
            self._general_blocks = self._blocks(self._general_columns())
        lm, gm = q.local_mask.astype(float), q.global_mask.astype(float)
        per = np.concatenate((-2.0 * ordered, np.broadcast_to(lm, ordered.shape), lm * ordered * ordered), axis=2)
        tail = np.concatenate((-2.0 * g, gm, gm * g * g))
        blocks = self._general_blocks
        rows = np.concatenate((per.reshape(per.shape[0], -1),
                               np.broadcast_to(tail, (per.shape[0], tail.shape[0]))), axis=1)
        return rows, blocks

    def _squared_all(self, q: QueryFeatures) -> np.ndarray:
        """``(n!, N)`` squared d_F (expanded form) for every ordering and example."""
        rows, blocks = self._query_rows(q)
        out = np.matmul(rows, blocks)
        return out.transpose(1, 0, 2).reshape(rows.shape[0], -1)[:, :self.size]

    def _best_squared(self, q: QueryFeatures) -> np.ndarray:
        """``(N,)`` squared set distance (expanded form): the minimum over the orderings."""
        rows, blocks = self._query_rows(q)
        return np.matmul(rows, blocks).min(axis=1).reshape(-1)[:self.size]

    def squared_set_distances(self, contacts: ContactSet | QueryFeatures) -> np.ndarray:
        """``(N,)`` the squared set distance d_F (eq. 8, the minimum over the orderings) to every example.

        The expanded form (absolute error about 1e-7 near 0), clipped at 0: what the preference model
        compares a query with every example by.
        """
        return np.maximum(self._best_squared(self.prepare(contacts)), 0.0)

    def _squared_exact(self, q: QueryFeatures, index: np.ndarray) -> np.ndarray:
        """``(n!, len(index))`` squared d_F computed from differences (exact) for some examples."""
        e_hat = self.example_local_hat[index]
        q_ordered = q.local_hat[self.orderings]
        diff = q_ordered[:, None, :, :] - e_hat[None, :, :, :]
        if self._all_local and q.local_mask.all():  # every weight 1: the same sums
            local_sq = (diff * diff).sum(axis=(2, 3))
        else:
            weight = self._local_weight[index] & q.local_mask
            local_sq = np.where(weight[None, :, None, :], diff * diff, 0.0).sum(axis=(2, 3))
        return local_sq + self._global_sq(q, index)[None, :]

    def feature_distances(self, contacts: ContactSet | QueryFeatures,
                          indices=None) -> tuple[np.ndarray, np.ndarray]:
        """d_F (eq. 8) for every ordering of the query and every (or some) example.

        Args:
            contacts: the query (a contact set or a :class:`QueryFeatures`).
            indices: optional example indices; then the distances are exact (from differences).
                Without them all N examples are measured with the expanded form (absolute error
                about 1e-7 near 0, far smaller elsewhere).

        Returns:
            ``(orderings (n!, n), D (n!, N or len(indices)))``; ``D[s, e]`` is d_F between the
            query with finger i -> query contact ``orderings[s, i]`` and example e.
        """
        q = self.prepare(contacts)
        if indices is None:
            return self.orderings, np.sqrt(np.maximum(self._squared_all(q), 0.0))
        index = self._check_indices(indices)
        return self.orderings, np.sqrt(self._squared_exact(q, index))

    def contact_distances(self, contacts: ContactSet | QueryFeatures, indices=None) -> np.ndarray:
        """d_C (eq. 10) between each query contact and each finger's contact of the examples.

        Args:
            contacts: the query (a contact set or a :class:`QueryFeatures`).
            indices: optional example indices (default: all).

        Returns:
            ``(n_q, K, n)``: ``[a, k, i]`` is d_C between query contact a and the contact held by
            finger i in example ``indices[k]`` (exact, from differences).
        """
        q = self.prepare(contacts)
        index = np.arange(self.size) if indices is None else self._check_indices(indices)
        weight = self._local_weight[index][None, :, None, :] & q.local_mask
        return d_C(q.local_hat[:, None, None, :], self.example_local_hat[index][None, :, :, :], weight)

    def _check_indices(self, indices) -> np.ndarray:
        index = np.asarray(indices)
        if index.ndim != 1 or not (index.size == 0 or np.issubdtype(index.dtype, np.integer)):
            raise InvalidParameterError(f'indices must be a 1-D sequence of example indices, got {indices!r}')
        index = index.astype(np.intp)
        if index.size and (index.min() < 0 or index.max() >= self.size):
            raise InvalidParameterError(
                f'example indices must be in 0..{self.size - 1}, got {index.tolist()}')
        return index

    def check_count(self, count) -> int:
        """Validate T, the number of nearest examples (an integer in 1..N).

        Raises:
            InvalidParameterError: when T is not an integer, < 1, or larger than the database.
        """
        if isinstance(count, bool) or not isinstance(count, (int, np.integer)):
            raise InvalidParameterError(f'T (examples_count) must be an integer >= 1, got {count!r}')
        count = int(count)
        if count < 1:
            raise InvalidParameterError(f'T (examples_count) must be >= 1, got {count}')
        if count > self.size:
            raise InvalidParameterError(
                f'T (examples_count) = {count} is larger than the database, which has {self.size} '
                f'example{"s" if self.size != 1 else ""}: use T <= {self.size} or load more examples')
        return count

    def nearest(self, contacts: ContactSet | QueryFeatures, T: int = 1) -> list[Neighbour]:
        """The T examples nearest to the query by the order-free set distance (module docstring).

        Args:
            contacts: the query (a contact set with one contact per finger, in any order, or a
                :class:`QueryFeatures`).
            T: how many examples (1 <= T <= N).

        Returns:
            T neighbours, nearest first; ties are broken by example index, and between orderings
            by the enumeration order.

        Raises:
            InvalidParameterError: for a bad T.
            InvalidContactsError: for a wrong number of contacts.
        """
        count = self.check_count(T)
        q = self.prepare(contacts)
        if count < self.size and self.size * len(self.orderings) > EXACT_PAIRS:
            best = self._best_squared(q)
            kth = np.partition(best, count - 1)[count - 1]
            candidates = np.flatnonzero(best <= kth + CANDIDATE_SLACK)
        else:
            candidates = np.arange(self.size)
        exact = self._squared_exact(q, candidates)
        which = exact.argmin(axis=0)
        dist2 = exact[which, np.arange(candidates.size)]
        order = np.lexsort((candidates, dist2))[:count].tolist()
        index, d2, orderings = candidates.tolist(), dist2.tolist(), self.orderings[which].tolist()
        return [Neighbour(index[k], self.examples[index[k]], math.sqrt(d2[k]), tuple(orderings[k])) for k in order]
