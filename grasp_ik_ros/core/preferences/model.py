"""The preference model: how likely the demonstrator is to make each discrete choice of the IK tree.

The tree's discrete choices are the finger assignment and the robot's posture class
(:meth:`~grasp_ik_ros.core.robot.Robot.posture`). Given a query, :meth:`PreferenceModel.predict`
returns a probability for every posture class the examples hold and for every finger assignment
of the query's contacts. Both are kernel votes of the examples
(:mod:`~grasp_ik_ros.core.preferences.kernel`) over the descriptors of
:mod:`~grasp_ik_ros.core.preferences.descriptors`, plus the object class when the examples carry
one (a query carries none: the model predicts its class shares by a kernel vote of its own and
compares them with each example's class). Everything the votes use is chosen on the examples by
leave-one-out when the model is fitted:

* **class**: which groups and width predict the examples' classes best (when at least two classes).
* **posture**: every subset of up to two groups (three by a beam; the class among them) at every width is scored on
  the left-out examples and the candidates are averaged by their scores
  (:func:`~grasp_ik_ros.core.preferences.kernel.average`: one that predicts clearly best decides alone;
  close ones, as a habit nested in two things with few examples of each case leaves them, share).
  An example votes for its own posture; a few examples' worth of the examples' overall shares is
  added (how many: chosen too, :data:`PRIORS`), so with few examples (or none near) the shares decide.
* **assignment**: an example votes for each assignment of the query's contacts by how alike its side
  pattern is to the example's own (:mod:`~grasp_ik_ros.core.preferences.assignment`: which axes, how
  sharp, how wide: chosen), then the groups and widths averaged as the posture's; the side comparison's
  width is chosen again with the heaviest of them.
  When the paper's own evidence (the nearest example by d_F and its best ordering of the contacts,
  eq. 8) predicts at least as many left-out examples, the model says nothing about assignments
  (``assignments`` None) and the search's costs decide, as in the paper.

With no examples the home posture is the preferred one (:meth:`PreferenceModel.home`).
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field

import numpy as np

from grasp_ik_ros.core.database import ExampleDatabase
from grasp_ik_ros.core.preferences.assignment import SideMatch
from grasp_ik_ros.core.preferences.descriptors import (
    GROUPS,
    Descriptors,
    _describe,
    _points3,
    _side_directions,
    describe,
    egocentric,
    side_directions,
)
from grasp_ik_ros.core.preferences.kernel import (
    Ensemble,
    Mixture,
    Selection,
    average,
    left_out_rows,
    select,
    stacked_kernel,
    weights,
)

__all__ = ['POOLING', 'PRIORS', 'PreferenceModel', 'Preferences']

#: The weights the examples' overall shares may have in a vote, in examples (the smoothing, chosen with the rest).
PRIORS = (0.1, 0.5, 2.0)
#: A model extended by recorded examples makes its choices again once they have grown by this fraction.
REFIT_GROWTH = 0.25
#: A database of more examples makes its choices on this many of them, evenly spread (the cost of a fit is
#: bounded; the votes then use every example).
SELECTION_EXAMPLES = 500
#: How much an example's vote is its class's shares rather than its own choice (chosen with the rest).
POOLING = (0.0, 1.0)
#: A hit is a truth more probable than every other choice by this much (ties are misses).
TIE = 1e-12
#: ``x.sum()`` and ``x.min()`` of a prediction's small arrays without ndarray's wrappers (the same reductions).
_SUM, _MIN = np.add.reduce, np.minimum.reduce


@dataclass(frozen=True)
class Preferences:
    """One query's probabilities of the discrete choices.

    Attributes:
        postures: posture class -> probability (the examples' classes; others have 0).
        assignments: assignment (finger i on contact ``a[i]``) -> probability; None when the model
            leaves the assignment to the search's costs.
        classes: the query's predicted object class shares (None when the examples carry no classes).
    """

    postures: dict[str, float]
    assignments: dict[tuple[int, ...], float] | None = None
    classes: dict[str, float] | None = None

    @property
    def posture(self) -> str | None:
        """The most probable posture class (ties: the first listed); None without postures (the paper's modes)."""
        if not self.postures:
            return None
        return max(self.postures, key=self.postures.get)

    @property
    def assignment(self) -> tuple[int, ...] | None:
        """The most probable assignment, or None."""
        if not self.assignments:
            return None
        return max(self.assignments, key=self.assignments.get)

    def posture_costs(self, postures) -> np.ndarray:
        """``(N,)`` ``1 - P(p) / max P`` of each posture (1 for a posture no example holds; 0 without postures)."""
        if not self.postures:
            return np.zeros(len(postures))
        top = max(self.postures.values())
        per = {p: 1.0 - self.postures.get(p, 0.0) / top for p in set(postures)}  # (a robot has few postures)
        return np.array([per[p] for p in postures])

    def assignment_costs(self, assignments) -> np.ndarray:
        """``(N,)`` ``1 - P(a) / max P`` of each assignment (0 for all when the model says nothing)."""
        if not self.assignments:
            return np.zeros(len(assignments))
        top = max(self.assignments.values())
        return np.array([1.0 - self.assignments.get(tuple(a), 0.0) / top for a in assignments])


@dataclass
class _Groups:
    """The examples' standardized descriptor groups."""

    z: dict[str, np.ndarray]  # group -> (N, d) standardized values, 0 where missing
    known: dict[str, np.ndarray]  # group -> (N, d)
    mean: dict[str, np.ndarray]
    scale: dict[str, np.ndarray]
    keep: dict[str, np.ndarray]  # group -> which raw columns are used
    norm: dict[str, float] = field(default_factory=dict)  # group -> mean pairwise distance (the unit)

    def extended(self, db, start: int) -> _Groups:
        """The groups with the examples of ``db`` from index ``start`` on added (the same scalers and units).

        ``start`` 0: the groups of ``db``'s examples alone (those of this one dropped).
        """
        if start == 0:
            z = {g: np.zeros((0, v.shape[1])) for g, v in self.z.items()}
            known = {g: np.zeros((0, v.shape[1]), dtype=bool) for g, v in self.known.items()}
        else:
            z, known = dict(self.z), dict(self.known)
        values, masks = _raw_descriptors(db, start, tuple(self.z))
        for g in self.z:
            k = masks[g][:, self.keep[g]]
            v = values[g][:, self.keep[g]]
            z[g] = np.vstack([z[g], np.where(k, (v - self.mean[g]) / self.scale[g], 0.0)])
            known[g] = np.vstack([known[g], k])
        return _Groups(z, known, self.mean, self.scale, self.keep, dict(self.norm))

    def query_distance(self, g: str, values: np.ndarray, known: np.ndarray) -> np.ndarray:
        """``(1, N)`` :meth:`distances` of one query's raw group values (``known``: which it has)."""
        if not known.all():
            if not known.any():
                return np.zeros((1, len(self.z[g])))
            z = (values[known] - self.mean[g][known]) / self.scale[g][known]
            diff = self.z[g][:, known] - z
        else:
            diff = self.z[g] - (values - self.mean[g]) / self.scale[g]
        return (np.einsum('ij,ij->i', diff, diff) / (diff.shape[1] * self.norm.get(g, 1.0)))[None, :]

    def distances(self, z_rows: np.ndarray, known_rows: np.ndarray, g: str) -> np.ndarray:
        """``(R, N)`` mean squared standardized difference over the columns each row knows, in the group's unit."""
        zs = self.z[g]
        used = known_rows.astype(float)
        d2 = (((z_rows * used)[:, None, :] - zs[None, :, :] * used[:, None, :]) ** 2).sum(axis=2)
        count = np.maximum(used.sum(axis=1, keepdims=True), 1.0)
        d2 = d2 / count
        return d2 / self.norm.get(g, 1.0)


def _raw_descriptors(db, start: int, groups) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """``(values, masks)``: group -> ``(k, d_g)`` the raw descriptors of ``db``'s examples from ``start`` on."""
    values: dict[str, list] = {g: [] for g in groups}
    masks: dict[str, list] = {g: [] for g in groups}
    for i in range(start, len(db)):
        d = describe(db.examples[i].contacts, (db.local[i], db.global_[i], db.local_mask[i], db.global_mask[i]),
                     db.features, groups)
        for g in groups:
            values[g].append(d.values[g])
            masks[g].append(d.masks[g])
    width = {g: len(values[g][0]) if values[g] else 0 for g in groups}
    return ({g: np.array(v, dtype=float).reshape(len(v), width[g]) for g, v in values.items()},
            {g: np.array(m, dtype=bool).reshape(len(m), width[g]) for g, m in masks.items()})


def _standardize(rows: list, masks: list) -> tuple[np.ndarray, ...]:
    """z-scores of the known values, 0 where missing; columns that do not vary are dropped (``keep``)."""
    x = np.array(rows, dtype=float)
    k = np.array(masks, dtype=bool)
    cnt = np.maximum(k.sum(axis=0), 1)
    mean = np.where(k, x, 0.0).sum(axis=0) / cnt
    var = (np.where(k, x - mean, 0.0) ** 2).sum(axis=0) / cnt
    keep = (var > 1e-18) & (k.sum(axis=0) >= 2)
    scale = np.sqrt(np.where(keep, var, 1.0))
    z = np.where(k[:, keep], (x[:, keep] - mean[keep]) / scale[keep], 0.0)
    return z, k[:, keep], mean[keep], scale[keep], keep


def _label_score(codes: np.ndarray, n_labels: int, rows: np.ndarray, classes: np.ndarray | None = None):
    """The left-out score of a vote for the examples' labels (``codes`` (N,), rows' truth = their codes).

    With ``classes`` (each example's class code, every example classed) the vote may also pool: an example
    then votes its class's shares of the labels (its class's other examples', for the left-out row's own
    class), as a demonstrator's habit for a class of objects; :data:`POOLING` says how much, chosen too.
    """
    onehot = np.eye(n_labels)[codes]
    counts = onehot.sum(axis=0)
    prior = (counts[None, :] - onehot[rows]) / max(len(codes) - 1, 1)
    truth = codes[rows]
    if classes is None:
        poolings = (0.0,)
    else:
        poolings = POOLING
        member = np.eye(int(classes.max()) + 1)[classes]  # (N, K)
        per_class = member.T @ onehot  # (K, C) label counts per class
        size = per_class.sum(axis=1, keepdims=True)
        shares = per_class / np.maximum(size, 1.0)
        own = classes[rows]
        left = per_class[own] - onehot[rows]  # the row's class without the row
        left_n = left.sum(axis=1, keepdims=True)
        own_shares = np.where(left_n > 0, left / np.maximum(left_n, 1.0), prior)

    priors = np.asarray(PRIORS)[:, None, None] * prior[None]  # (A, R, C)

    def score(w: np.ndarray) -> tuple[int, np.ndarray, float, float]:
        own_votes = w @ onehot
        stack = [own_votes]
        if len(poolings) > 1:
            by_class = w @ member  # (R, K)
            same = by_class[np.arange(len(rows)), own][:, None]
            pooled = by_class @ shares - same * shares[own] + same * own_shares
            stack += [(1.0 - beta) * own_votes + beta * pooled for beta in poolings[1:]]
        votes = np.stack(stack)[:, None] + priors[None]  # (B, A, R, C)
        hits, scores = _hits(votes.reshape(-1, votes.shape[-2], votes.shape[-1]), truth)
        k = int(np.argmax(scores.sum(axis=1)))
        return int(hits[k]), scores[k], float(PRIORS[k % len(PRIORS)]), float(poolings[k // len(PRIORS)])

    return score


def _normalized(s: np.ndarray) -> np.ndarray:
    return s / s.sum(axis=-1, keepdims=True)


def _hits(votes: np.ndarray, truth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per candidate ``votes`` (K, R, C): hits and minus each row's Brier score of the normalized votes.

    ``(K,)`` rows whose truth is the most probable by more than :data:`TIE`; ``(K, R)`` the scores.

    The Brier score ``sum_k (p_k - [k = truth])^2`` is a proper score (calibrated probabilities score best)
    that one unforeseeable example (a posture no other example holds) cannot dominate, as it does the
    log-likelihood.
    """
    p = _normalized(votes)
    idx = np.arange(len(truth))
    t = p[:, idx, truth]  # (K, R)
    brier = np.einsum('krc,krc->kr', p, p) - 2.0 * t + 1.0
    p[:, idx, truth] = -np.inf  # (p is scratch)
    best_other = p.max(axis=2) if p.shape[2] > 1 else np.full(t.shape, -np.inf)
    return (t > best_other + TIE).sum(axis=1), -brier


class PreferenceModel:
    """Probabilities of the tree's discrete choices, learnt from an example database (module docstring).

    Build with :meth:`fit`; :meth:`predict` answers a query. ``report`` holds what was chosen and its
    left-out hits (for the docs and the benchmarks).
    """

    def __init__(self) -> None:
        self.database = None
        self.report: dict = {}
        self._labels: list[str] = []
        self._codes = np.zeros(0, dtype=int)
        self._groups: _Groups | None = None
        self._classes: list[str] = []
        self._class_codes = np.zeros(0, dtype=int)
        self._class_sel = Selection()
        self._posture_sel = Ensemble()  # the posture votes averaged (kernel.average)
        self._assign_sel: Ensemble | None = None  # the assignment votes averaged; None: the search's costs decide
        self._sides: SideMatch | None = None
        self._home: str | None = None
        self._paper_hits = 0
        self._assign_hits = 0
        self._needed: tuple[str, ...] = ()
        self._plan_groups: tuple[str, ...] = ()
        self._paper_norm = 1.0
        self._selected_on = 0

    # ------------------------------------------------------------------ fitting
    @classmethod
    def home(cls, robot) -> Preferences:
        """The preferences with no examples: the home posture."""
        return Preferences({robot.posture(robot.home()): 1.0})

    @classmethod
    def fit(cls, robot, database, previous: PreferenceModel | None = None) -> PreferenceModel:
        """Learn the model from ``database`` (an :class:`~grasp_ik_ros.core.database.ExampleDatabase` or None).

        With ``previous`` (the model of a database this one extends by a few examples, as a node that records
        examples makes them) the choices made on the previous examples are kept and only the new examples'
        data added (:meth:`_extended`); they are made again once the examples have grown by
        :data:`REFIT_GROWTH` since they were made, or when a new object class appears.
        """
        if previous is not None and previous._extends_to(database):
            return previous._extended(robot, database)
        if database is not None and len(database) > SELECTION_EXAMPLES:
            pick = np.unique(np.linspace(0, len(database) - 1, SELECTION_EXAMPLES).round().astype(int))
            sub = ExampleDatabase.from_features(
                [database.examples[i] for i in pick], database.local[pick], database.global_[pick],
                database.local_mask[pick], database.global_mask[pick], features=database.features,
                joint_names=database.joint_names)
            return cls.fit(robot, sub)._extended(robot, database, start=0)
        model = cls()
        model.database = database
        model._home = robot.posture(robot.home())
        if database is None or len(database) == 0:
            return model
        labels = robot.postures_of(database.joints)
        model._labels = list(dict.fromkeys(labels))
        model._codes = np.array([model._labels.index(p) for p in labels], dtype=int)
        model._fit_groups(database)
        count = len(database)
        rows = left_out_rows(count)
        dist = {g: model._groups.distances(model._groups.z[g][rows], model._groups.known[g][rows], g)
                for g in model._groups.z}
        paper = np.array([_paper_distance(database, database.example_query(int(r))) for r in rows])
        model._paper_norm = float(np.mean(paper[np.arange(len(database))[None, :] != rows[:, None]]))
        model._paper_norm = model._paper_norm if model._paper_norm > 0 else 1.0
        dist['paper'] = paper / model._paper_norm
        model._fit_classes(database, rows, dist)
        if len(model._labels) > 1 and count > 1:
            pooled = model._class_codes if model._classes and '' not in model._classes else None
            model._posture_sel = average(dist, rows, _label_score(model._codes, len(model._labels), rows, pooled))
        model._fit_assignments(database, rows, dist)
        sels = [model._posture_sel] + ([model._assign_sel] if model._assign_sel is not None else [])
        used = {g for sel in sels for g in sel.groups}
        if 'class' in used:
            used |= set(model._class_sel.groups)
        model._needed = tuple(g for g in GROUPS + ('paper', 'class') if g in used)
        model._selected_on = count
        model.report = {
            'examples': count, 'selected_on': count, 'left_out': len(rows),
            'classes': model._classes, 'class': _describe_selection(model._class_sel),
            'postures': model._labels, 'posture': _describe_ensemble(model._posture_sel),
            'assignment': (None if model._assign_sel is None
                           else dict(_describe_ensemble(model._assign_sel), hits=model._assign_hits,
                                     **model._sides.option.describe())),
            'assignment_paper_hits': model._paper_hits,
        }
        model._finish()
        return model

    def _finish(self) -> None:
        """The votes' targets and priors from the examples' labels (after a fit or an extension)."""
        onehot = np.eye(len(self._labels))[self._codes]
        mix = self._posture_mix = Mixture(self._posture_sel)
        self._posture_prior = mix.priors * onehot.mean(axis=0)  # (K, L)
        self._posture_targets = onehot
        self._posture_pooled = None
        if mix.pooling.any():
            member = np.eye(len(self._classes))[self._class_codes]
            per_class = member.T @ onehot
            shares = per_class / np.maximum(per_class.sum(axis=1, keepdims=True), 1.0)
            self._posture_pooled = shares[self._class_codes]  # (N, L) each example's class's shares
        if self._classes:
            self._class_onehot = np.eye(len(self._classes))[self._class_codes]
            self._class_prior = self._class_sel.prior * self._class_onehot.mean(axis=0)
        self._assign_mix = None if self._assign_sel is None else Mixture(self._assign_sel)
        if self._assign_mix is not None:
            self._assign_prior = self._assign_mix.priors / len(self.database.orderings)
        mixes = [mix] + ([self._assign_mix] if self._assign_mix is not None else [])
        self._kernel_columns, self._kernel_coef = Mixture.stacked(mixes)  # both votes' kernels in one product
        self._plan()

    def _extends_to(self, database) -> bool:
        old = self.database
        if old is None or database is None or len(old) == 0 or len(database) <= len(old):
            return False
        if len(database) > self._selected_on * (1.0 + REFIT_GROWTH) or database.features is not old.features:
            return False
        if not all(a is b for a, b in zip(old.examples, database.examples)):
            return False
        new = {ex.source.object_class or '' for ex in database.examples[len(old):]}
        return not self._classes or new <= set(self._classes)

    def _extended(self, robot, database, start: int | None = None) -> PreferenceModel:
        """This model with the examples ``database`` adds (:meth:`fit`'s ``previous``): the choices kept.

        ``start`` 0: the model of ``database``'s examples alone with this one's choices (made on a subset).
        """
        model = copy.copy(self)
        start = len(self.database) if start is None else start
        old = self._codes[:start]
        model.database = database
        added = robot.postures_of(database.joints[start:])
        model._labels = self._labels + [p for p in dict.fromkeys(added) if p not in self._labels]
        model._codes = np.concatenate([old, [model._labels.index(p) for p in added]]).astype(int)
        model._groups = self._groups.extended(database, start)
        if self._classes:
            names = [ex.source.object_class or '' for ex in database.examples[start:]]
            model._classes = self._classes + [c for c in dict.fromkeys(names) if c not in self._classes]
            model._class_codes = np.concatenate([self._class_codes[:start],
                                                 [model._classes.index(c) for c in names]]).astype(int)
        if self._sides is not None:
            sides = [_finger_sides(ex, database.orderings) for ex in database.examples[start:]]
            model._sides = self._sides.extended(sides) if start else self._sides.replaced(sides)
        model.report = dict(self.report, examples=len(database), postures=model._labels)
        if not start:
            model._selected_on = len(database)
        model._finish()
        return model

    def _fit_groups(self, db) -> None:
        values, masks = _raw_descriptors(db, 0, GROUPS)
        z, known, mean, scale, keep = {}, {}, {}, {}, {}
        for g in GROUPS:
            if not values[g].shape[1]:
                continue
            zg, kg, mg, sg, keep_g = _standardize(values[g], masks[g])
            if zg.shape[1]:
                z[g], known[g], mean[g], scale[g], keep[g] = zg, kg, mg, sg, keep_g
        groups = _Groups(z, known, mean, scale, keep)
        for g in z:
            d = groups.distances(z[g], known[g], g)
            off = d[~np.eye(len(d), dtype=bool)] if len(d) > 1 else np.ones(1)
            groups.norm[g] = float(off.mean()) if off.size and off.mean() > 0 else 1.0
        self._groups = groups

    def _fit_classes(self, db, rows: np.ndarray, dist: dict) -> None:
        names = [ex.source.object_class or '' for ex in db.examples]
        known = sorted({c for c in names if c})
        if len(known) < 2:
            return
        self._classes = [''] + known if '' in names else known
        self._class_codes = np.array([self._classes.index(c) for c in names], dtype=int)
        self._class_sel = select(dist, rows, _label_score(self._class_codes, len(self._classes), rows), max_groups=2)
        p = self._class_shares(self._class_weights(dist, rows), rows)  # (R, C) each row's, itself left out
        dist['class'] = self._class_distance(p)

    def _class_weights(self, dist: dict, own: np.ndarray | None) -> np.ndarray:
        sel = self._class_sel
        total = sum((dist[g] for g in sel.groups), np.zeros_like(next(iter(dist.values()))))
        return weights(total, sel.width, own)

    def _class_shares(self, w: np.ndarray, own: np.ndarray | None) -> np.ndarray:
        onehot = np.eye(len(self._classes))[self._class_codes]
        counts = onehot.sum(axis=0)[None, :]
        prior = counts - (onehot[own] if own is not None else 0.0)
        prior = prior / np.maximum(prior.sum(axis=1, keepdims=True), 1.0)
        s = w @ onehot + self._class_sel.prior * prior
        return s / s.sum(axis=1, keepdims=True)

    def _class_distance(self, shares: np.ndarray) -> np.ndarray:
        """``(R, N)`` 1 - the row's predicted share of example j's class, in the group's unit."""
        d = 1.0 - shares[:, self._class_codes]
        if 'class' not in self._groups.norm:
            self._groups.norm['class'] = float(d.mean()) if d.mean() > 0 else 1.0
        return d / self._groups.norm['class']

    def _fit_assignments(self, db, rows: np.ndarray, dist: dict) -> None:
        n = db.n_fingers
        orders = db.orderings
        if n < 2 or len(db) < 2:
            return
        identity = int(np.nonzero((orders == np.arange(n)).all(axis=1))[0][0])
        self._order_keys = [tuple(int(c) for c in o) for o in orders]
        self._sides = SideMatch(np.array([_finger_sides(ex, orders) for ex in db.examples]))
        queries = np.array([side_directions(db.examples[r].contacts.points[list(db.examples[r].assignment)], orders)
                            for r in rows])  # (R, P, n, 3)
        truth = np.full(len(rows), identity)
        count = len(orders)

        def vote_score(votes: np.ndarray) -> tuple[int, np.ndarray, float]:
            hits, scores = _hits(votes[None] + np.asarray(PRIORS)[:, None, None] / count, truth)
            k = int(np.argmax(scores.sum(axis=1)))
            return int(hits[k]), scores[k], float(PRIORS[k])

        flat = weights(np.zeros((len(rows), len(db))), math.inf, rows)
        self._sides.choose(queries, flat, vote_score)
        match = self._sides.matches(queries)
        mix = average(dist, rows, lambda w: vote_score(np.einsum('rj,rjk->rk', w, match)), max_groups=2)
        total = sum((dist[g] for g in mix.best.groups), np.zeros((len(rows), len(db))))
        option = self._sides.option
        self._sides.choose(queries, weights(total, mix.best.width, rows), vote_score, widths_only=True)
        if self._sides.option != option:  # the members scored again with the side width chosen with the best
            match = self._sides.matches(queries)
            mix = average(dist, rows, lambda w: vote_score(np.einsum('rj,rjk->rk', w, match)), max_groups=2)
        votes = Mixture(mix).left_out(dist, rows, lambda m, w: np.einsum('rj,rjk->rk', w, match) + m.prior / count)
        self._assign_hits = int(_hits(votes[None], truth)[0][0])
        self._paper_hits = _paper_hits(db, rows, identity)
        self._assign_sel = mix if self._assign_hits > self._paper_hits else None

    # ------------------------------------------------------------------ predicting
    def predict(self, query) -> Preferences:
        """The preferences of one query (a :class:`~grasp_ik_ros.core.database.QueryFeatures` of this database).

        Without examples: the home posture; with one posture among the examples: that posture.
        """
        db = self.database
        if db is None or len(db) == 0:
            return Preferences({self._home: 1.0})
        points = _points3(query.contacts.points)  # the contacts' geometry, once for the descriptors and the sides
        centre = _SUM(points, 0) / len(points)
        frame = egocentric(centre) if self._assign_sel is not None or 'normals' in self._plan_groups else None
        classes = None
        t, described = self._exponents(query, points, centre, frame)
        if t is None:  # a descriptor the query lacks: each group's distances over the columns it has
            dist = self._query_distances(query, points, centre, frame, described)
            if 'paper' in self._needed:
                dist['paper'] = _paper_distance(db, query) / self._paper_norm
            if self._class_row:
                shares = self._class_vote(self._vote(self._class_sel, dist))
                dist['class'] = (1.0 - shares[self._class_codes]) / self._groups.norm['class']
                classes = {c: float(p) for c, p in zip(self._classes, shares.tolist()) if c}
            w = stacked_kernel(self._kernel_columns, self._kernel_coef, dist, len(db))  # (K, N) every member's
        else:
            if self._class_row:  # the last row: the class vote's exponents
                row = t[-1]
                row -= np.maximum.reduce(row)
                shares = self._class_vote(np.exp(row, out=row))
                classes = {c: float(p) for c, p in zip(self._classes, shares.tolist()) if c}
                t = t[:-1]
                t -= self._class_coef * shares[self._class_codes]  # (the class distance's 1 - share: each row's
                # constant, gone with its max)
            t -= np.maximum.reduce(t, 1)[:, None]  # (each row's nearest example weighs 1)
            w = np.exp(t, out=t)
        k = len(self._posture_mix.members)
        postures = self._posture(w[:k])
        assignments = self._assignments(points, centre, frame, w[k:])
        return Preferences(postures, assignments, classes)

    def _class_vote(self, w: np.ndarray) -> np.ndarray:
        """``(C,)`` the query's class shares from the class vote's ``(N,)`` kernel weights."""
        s = w @ self._class_onehot + self._class_prior
        return s / _SUM(s)

    def _exponents(self, query, points, centre, frame) -> tuple[np.ndarray | None, Descriptors | None]:
        """``(R, N)`` every member's kernel exponent ``coef @ D`` (and last the class vote's), but the class group's.

        The needed groups' squared differences weighed column by column (:meth:`_plan`'s ``coef / unit``): one
        product for every member, whichever groups it uses. None when the query lacks a value (then
        :meth:`_query_distances` compares each group over the columns it has); and the query's descriptors.
        """
        n = len(self.database)
        groups = self._plan_groups
        d = None
        if groups:
            feats = (query.local, query.global_, query.local_mask, query.global_mask)
            d = _describe(query.contacts, points, centre, frame, feats, self.database.features, self._needed)
            v, k = self._plan_values(d)
            if not np.logical_and.reduce(k):
                return None, d
            diff = self._plan_z - (v - self._plan_mean) / self._plan_scale
            diff *= diff
            t = self._plan_coef @ diff.T  # (R, N)
        else:
            t = np.zeros((len(self._plan_coef), n))
        if self._paper_coef is not None:
            t += self._paper_coef * _paper_distance(self.database, query)
        return t, d

    def _plan_values(self, d: Descriptors) -> tuple[np.ndarray, np.ndarray]:
        """The query's values and masks of :meth:`_plan`'s columns (the needed groups' kept ones, side by side)."""
        groups = self._plan_groups
        if len(groups) > 1:
            return (np.concatenate([d.values[g] for g in groups])[self._plan_keep],
                    np.concatenate([d.masks[g] for g in groups])[self._plan_keep])
        return d.values[groups[0]][self._plan_keep], d.masks[groups[0]][self._plan_keep]

    def _query_distances(self, query, points=None, centre=None, frame=None,
                         described: Descriptors | None = None) -> dict[str, np.ndarray]:
        """The query's distance to every example in each needed descriptor group: group -> ``(N,)``.

        :meth:`_Groups.query_distance` of each group; when the query knows every value (as a query
        usually does), all the groups at once (:meth:`_plan`'s stacked examples). ``described``: the
        query's descriptors when made already.
        """
        groups = self._plan_groups
        if not groups:
            return {}
        feats = (query.local, query.global_, query.local_mask, query.global_mask)
        if described is not None:
            d = described
        elif points is None:
            d = describe(query.contacts, feats, self.database.features, self._needed)
        else:  # (the contacts' points as (n, 3), their mean and its egocentric frame or None: predict's)
            d = _describe(query.contacts, points, centre, frame, feats, self.database.features, self._needed)
        v, k = self._plan_values(d)
        if not k.all():
            keep = self._groups.keep
            return {g: self._groups.query_distance(g, d.values[g][keep[g]], d.masks[g][keep[g]])[0] for g in groups}
        diff = self._plan_z - (v - self._plan_mean) / self._plan_scale
        per = self._plan_sum @ (diff * diff).T  # (G, N) each group's sum of squares
        per /= self._plan_unit
        return dict(zip(groups, per))

    def _plan(self) -> None:
        """The needed groups' standardized examples side by side, for :meth:`_query_distances`."""
        gr = self._groups
        groups = tuple(g for g in self._needed if gr is not None and g in gr.z)
        self._plan_groups = groups
        self._class_row = bool(self._classes) and 'class' in self._needed
        # every kernel's coefficient of each group (:meth:`_exponents`' rows): the members', then the class vote's
        rows = {g: self._kernel_coef[:, j] for j, g in enumerate(self._kernel_columns)}
        if self._class_row:
            sel = self._class_sel
            cls = -0.5 / (sel.width * sel.width) if sel.groups else 0.0
            rows = {g: np.append(rows.get(g, np.zeros(len(self._kernel_coef))), cls if g in sel.groups else 0.0)
                    for g in dict.fromkeys(tuple(rows) + sel.groups)}
            self._class_coef = rows.pop('class')[:-1, None] / gr.norm['class']  # (K, 1), per the class group's unit
        count = len(self._kernel_coef) + self._class_row
        paper = rows.get('paper')
        self._paper_coef = None if paper is None or not paper.any() else paper[:, None] / self._paper_norm
        if not groups:
            self._plan_coef = np.zeros((count, 0))
            return
        widths = [gr.z[g].shape[1] for g in groups]
        raw = np.cumsum([0] + [len(gr.keep[g]) for g in groups])  # where each group starts among describe's columns
        self._plan_keep = np.concatenate([start + np.flatnonzero(gr.keep[g]) for start, g in zip(raw, groups)])
        self._plan_z = np.hstack([gr.z[g] for g in groups])
        self._plan_mean = np.concatenate([gr.mean[g] for g in groups])
        self._plan_scale = np.concatenate([gr.scale[g] for g in groups])
        self._plan_sum = np.repeat(np.eye(len(groups)), widths, axis=1)  # (G, D) which columns are the group's
        self._plan_unit = np.array([w * gr.norm.get(g, 1.0) for g, w in zip(groups, widths)])[:, None]
        self._plan_coef = np.hstack([np.repeat((rows[g] / u)[:, None] if g in rows else np.zeros((count, 1)), w, axis=1)
                                     for g, w, u in zip(groups, widths, self._plan_unit[:, 0])])  # (R, D)

    def _vote(self, sel: Selection, dist: dict) -> np.ndarray:
        """``(N,)`` one query's kernel weights (:func:`~grasp_ik_ros.core.preferences.kernel.weights`, one row)."""
        if sel.width == math.inf or not sel.groups:
            return np.ones(len(self.database))
        total = dist[sel.groups[0]]
        for g in sel.groups[1:]:
            total = total + dist[g]
        t = _MIN(total) - total
        t *= 0.5 / (sel.width * sel.width)
        return np.exp(t, out=t)  # (exp((min - total) / (2 w^2)), in place)

    def _posture(self, w: np.ndarray) -> dict[str, float]:
        """The posture shares: the members' votes averaged by their weights.

        ``w`` ``(K, N)``: member k's kernel weights ``exp(-(D_k - min D_k) / (2 h_k^2))`` (D_k its groups' summed
        distances); each member votes with its prior and pooling.
        """
        labels = self._labels
        if len(labels) == 1:
            return {labels[0]: 1.0}
        mix = self._posture_mix
        s = w @ self._posture_targets  # (w: (K, N) the members' kernel weights)
        if self._posture_pooled is not None:
            s += mix.pooling * (w @ self._posture_pooled - s)
        s += self._posture_prior
        return dict(zip(labels, mix.average(s).tolist()))

    def _assignments(self, points, centre, frame, w: np.ndarray) -> dict[tuple[int, ...], float] | None:
        if self._assign_sel is None:
            return None
        orders = self.database.orderings
        match = self._sides.match(_side_directions(points, centre, frame, orders))  # (N, P)
        mix = self._assign_mix
        t = w @ match  # (K, P)
        t += self._assign_prior
        return dict(zip(self._order_keys, mix.average(t).tolist()))


def _describe_ensemble(mix: Ensemble) -> dict:
    """The heaviest member's description, and every member's groups, width and weight."""
    members = [{'groups': list(m.groups), 'width': None if m.width == math.inf else m.width,
                'weight': round(float(w), 4)} for m, w in zip(mix.members, mix.weights)]
    return dict(_describe_selection(mix.best), weight=members[0]['weight'], members=members)


def _describe_selection(sel: Selection) -> dict:
    return {'groups': list(sel.groups), 'width': None if sel.width == math.inf else sel.width,
            'prior': sel.prior, 'pooling': sel.pooling, 'hits': sel.hits, 'rows': sel.rows}


def _finger_sides(example, orders: np.ndarray) -> np.ndarray:
    """``(n, 3)`` an example's side directions in finger order."""
    n = orders.shape[1]
    return side_directions(example.contacts.points[list(example.assignment)], np.arange(n)[None])[0]


def _paper_distance(db, query) -> np.ndarray:
    """``(N,)`` the squared set distance d_F (eq. 8, the minimum over the orderings) of a query to every example."""
    return db.squared_set_distances(query)


def _paper_hits(db, rows: np.ndarray, identity: int) -> int:
    """Left-out examples whose assignment the nearest other example's best ordering (d_F, eq. 8) predicts."""
    order = tuple(int(c) for c in db.orderings[identity])
    hits = 0
    for r in rows:
        nbs = [nb for nb in db.nearest(db.example_query(int(r)), 2) if nb.index != int(r)]
        hits += bool(nbs) and tuple(nbs[0].ordering) == order
    return hits
