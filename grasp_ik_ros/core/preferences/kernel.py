"""A kernel vote over descriptor groups, its groups and width chosen by leave-one-out on the examples.

Example j votes for a query with weight ``w_j = exp(-(D_j - min_k D_k) / (2 h^2))``, where
``D_j = sum_{g in S} D_g(query, j)`` sums the squared distances of the selected descriptor groups
S (each scaled so that its mean over pairs of examples is 1) and h is the width. The nearest
example always counts 1; a small h is the nearest example's vote, h = inf every example's alike
(the examples' overall shares). What a vote is for is the caller's: a posture, a class, or how
well an assignment's side pattern matches the example's (:mod:`~grasp_ik_ros.core.preferences.model`).

:func:`select` chooses S and h on the left-out rows: from no group (every example alike), the
best subset of one group, of two, ... (up to :data:`MAX_GROUPS`, a beam search, at every width,
scored with the prior weight the vote chooses best), each kept only when it beats the best smaller
one by more than one standard error (the one-standard-error rule of cross-validation: a size tries
dozens of candidates, and the best of them gains a little by chance). Each left-out example is a query against all the
others (its own weight 0). The left-out rows are at most :data:`LEFT_OUT_ROWS` examples, evenly
spread, so a selection costs O(rows x examples x candidates) whatever the database's size.

:func:`average` scores every subset of up to two groups at every width the same way (three by the beam)
and keeps the heaviest few sets of groups, each width weighing ``exp(score - GROUP_PENALTY |S|)``, each set
voting at its best width (an :class:`Ensemble`; :class:`Mixture` votes them for one query): the posture
and assignment votes use it, the class vote :func:`select`.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

__all__ = ['FULL_GROUPS', 'GROUP_PENALTY', 'LEFT_OUT_ROWS', 'MAX_GROUPS', 'MAX_MEMBERS', 'MIN_SHARE', 'WIDTHS',
           'Ensemble', 'Mixture', 'Selection', 'average', 'left_out_rows', 'select', 'stacked_kernel', 'weights']

#: The widths h a selection tries (in units of the root of the summed, mean-1 group distances), and inf.
WIDTHS = (0.05, 0.1, 0.2, 0.4, 0.8)
#: A selection combines at most this many descriptor groups.
MAX_GROUPS = 3
#: Each size extends the best this many subsets of the size before (a beam search).
BEAM = 3
#: At most this many examples are left out in a selection (evenly spread): the cost bound of a refit.
LEFT_OUT_ROWS = 100
#: A selection step must improve the left-out score by at least this much a row (and by one standard error).
MIN_GAIN = 1e-3
#: :func:`average`: each group a candidate uses costs it this much of its summed left-out score (a group must
#: predict this many rows' Brier score better to weigh as much; chosen on the design profiles and the shipped
#: SCARA examples' leave-one-out of the model: 2 gave the nested scara_mixed_090 40 of 53 (3: 38) and the shipped
#: 43 of 50 (3: 45), with every width voting; see docs/DESIGN.md).
GROUP_PENALTY = 3.0
#: :func:`average` tries every subset of up to this many groups (larger ones by the beam).
FULL_GROUPS = 2
#: :func:`average`: sets of groups weighing less than this fraction of the heaviest are dropped.
MIN_SHARE = 1e-3
#: :func:`average` keeps at most this many sets of groups, the heaviest (a prediction computes each member's groups
#: and vote: the bound of its cost; on the design profiles 4 predicted as many queries as 32 did, within one).
MAX_MEMBERS = 4


@dataclass(frozen=True)
class Selection:
    """The chosen groups and width, and their left-out score.

    Attributes:
        groups: the selected groups, in the order they were added.
        width: h (inf: every example alike).
        hits: left-out examples predicted right (strictly the most probable).
        scores: ``(R,)`` each left-out example's proper score (higher is better; the caller's, e.g. minus
            the Brier score).
        prior: the weight of the overall shares the caller's vote chose with it.
        pooling: how much each example votes its class's shares (the caller's, 0 for none).
    """

    groups: tuple[str, ...] = ()
    width: float = math.inf
    hits: int = 0
    scores: np.ndarray = field(default_factory=lambda: np.zeros(0))
    prior: float = 1.0
    pooling: float = 0.0

    @property
    def rows(self) -> int:
        """How many examples were left out."""
        return len(self.scores)

    @property
    def score(self) -> float:
        """The summed score."""
        return float(np.sum(self.scores))

    def significantly_better_than(self, other: Selection) -> bool:
        """The one-standard-error rule: the mean gain a row exceeds its standard error (paired over the rows).

        A larger model is taken only when its left-out gain is more than chance among the many candidates
        a step tries; otherwise the simpler one stays (what cross-validation can tell apart, it tells).
        """
        gain = self.scores - other.scores
        if len(gain) < 2:
            return False
        spread = float(np.std(gain, ddof=1)) / math.sqrt(len(gain))
        return float(np.mean(gain)) > max(spread, MIN_GAIN)


@dataclass(frozen=True)
class Ensemble:
    """Candidate votes averaged with weights from their left-out scores (:func:`average`).

    Attributes:
        members: the candidates kept, best first (each with its groups, width, prior and pooling).
        weights: ``(K,)`` their weights, summing to 1.
    """

    members: tuple[Selection, ...] = (Selection(),)
    weights: np.ndarray = field(default_factory=lambda: np.ones(1))

    @property
    def groups(self) -> tuple[str, ...]:
        """Every group a member uses."""
        return tuple(dict.fromkeys(g for m in self.members for g in m.groups))

    @property
    def best(self) -> Selection:
        """The heaviest member."""
        return self.members[0]


def left_out_rows(count: int) -> np.ndarray:
    """The examples left out in a selection: all, or :data:`LEFT_OUT_ROWS` evenly spread."""
    if count <= LEFT_OUT_ROWS:
        return np.arange(count)
    return np.unique(np.linspace(0, count - 1, LEFT_OUT_ROWS).round().astype(int))


def _shifted(distance: np.ndarray, own: np.ndarray | None) -> np.ndarray:
    """Each row's distances less its smallest (its own example's set to inf first)."""
    d = np.array(distance, dtype=float, copy=True)
    if own is not None:
        d[np.arange(d.shape[0]), own] = np.inf
    low = d.min(axis=1, keepdims=True)
    d -= np.where(np.isfinite(low), low, 0.0)
    return d


def weights(distance: np.ndarray, width: float, own: np.ndarray | None = None) -> np.ndarray:
    """``(R, N)`` the kernel weights of each row's examples (module docstring); ``own[r]``: row r's own example.

    ``distance``: ``(R, N)`` the summed squared group distances. An own example weighs 0.
    """
    if width == math.inf:
        w = np.ones(np.shape(distance))
        if own is not None:
            w[np.arange(w.shape[0]), own] = 0.0
        return w
    return np.exp(_shifted(distance, own) * (-0.5 / (width * width)))


def select(distances: dict[str, np.ndarray], own: np.ndarray,
           score: Callable[[np.ndarray], tuple], max_groups: int = MAX_GROUPS) -> Selection:
    """Choose the groups and the width on left-out rows (module docstring).

    Subsets of up to ``max_groups`` groups, each at every width, by a beam search (each size extends the
    :data:`BEAM` best subsets of the size before by one group); the best subset of each size is kept when
    it beats the best smaller one by more than one standard error.

    Args:
        distances: group -> ``(R, N)`` squared distances of the left-out rows to every example.
        own: ``(R,)`` each row's own example (its weight is 0).
        score: ``weights (R, N) -> (hits, scores (R,), prior[, pooling])`` of the caller's vote (its best
            prior weight and pooling).
        max_groups: the largest subset tried.
    """
    if not distances:
        return Selection(scores=np.zeros(len(own)))
    zero = np.zeros((len(own), next(iter(distances.values())).shape[1]))
    best = Selection((), math.inf, *score(weights(zero, math.inf, own)))
    names = list(distances)
    beam: list[tuple[str, ...]] = [()]
    for _size in range(min(max_groups, len(names))):
        tried: dict[tuple[str, ...], Selection] = {}
        for base in beam:
            for g in names:
                groups = tuple(sorted(base + (g,)))
                if g in base or groups in tried:
                    continue
                shifted = _shifted(sum((distances[k] for k in groups), zero), own)
                tried[groups] = max((Selection(groups, h, *score(np.exp(shifted * (-0.5 / (h * h)))))
                                     for h in WIDTHS), key=lambda c: c.score)
        ranked = sorted(tried.values(), key=lambda c: -c.score)
        if not ranked or not ranked[0].significantly_better_than(best):
            break
        best = ranked[0]
        beam = [c.groups for c in ranked[:BEAM]]
    return best


def average(distances: dict[str, np.ndarray], own: np.ndarray, score: Callable[[np.ndarray], tuple],
            max_groups: int = MAX_GROUPS) -> Ensemble:
    """Subsets of up to ``max_groups`` groups at every width, averaged by their left-out scores.

    Every subset of up to :data:`FULL_GROUPS` groups; larger ones extend the :data:`BEAM` best of the size
    before by one group.

    Candidate k (its groups S_k and width h_k, its prior and pooling the caller's best) weighs
    ``exp(score_k - GROUP_PENALTY |S_k|)`` (``score_k`` the summed left-out score, minus the Brier score:
    a pseudo Bayesian model average over the candidates, each group's width priced as one parameter).
    Where one candidate predicts the left-out examples clearly best it decides alone; where several
    predict them about as well (a habit nested in two things, few examples of each case, a little
    inconsistency) their votes are averaged rather than one of them picked by chance (:func:`select`'s
    best of dozens). A set of groups weighs what its widths weigh together (the width marginalized) and
    votes at its best width; the :data:`MAX_MEMBERS` heaviest sets are kept whose groups together are at
    most :data:`MAX_GROUPS` (a prediction computes each of them), none under :data:`MIN_SHARE` of the best.
    """
    if not distances:
        return Ensemble((Selection(scores=np.zeros(len(own))),))
    zero = np.zeros((len(own), next(iter(distances.values())).shape[1]))
    cands = [Selection((), math.inf, *score(weights(zero, math.inf, own)))]
    names = list(distances)

    def scored(groups: tuple[str, ...]) -> list[Selection]:
        shifted = _shifted(sum((distances[k] for k in groups), zero), own)
        return [Selection(groups, h, *score(np.exp(shifted * (-0.5 / (h * h))))) for h in WIDTHS]

    for size in range(1, min(max_groups, len(names)) + 1):
        if size <= FULL_GROUPS:
            sets = list(itertools.combinations(names, size))
        else:  # the BEAM best sets of the size before, each extended by one group
            ranked = sorted((c for c in cands if len(c.groups) == size - 1), key=lambda c: -c.score)
            beam = list(dict.fromkeys(c.groups for c in ranked))[:BEAM]
            sets = list(dict.fromkeys(tuple(sorted(b + (g,), key=names.index)) for b in beam for g in names
                                      if g not in b))
        for groups in sets:
            cands += scored(groups)
    value = np.array([c.score - GROUP_PENALTY * len(c.groups) for c in cands])
    top = float(value.max())
    mass: dict[tuple[str, ...], float] = {}  # each set of groups: what all its widths weigh (the width marginal)
    best: dict[tuple[str, ...], int] = {}  # ... and its best width, which votes for it
    for i, c in enumerate(cands):
        mass[c.groups] = mass.get(c.groups, 0.0) + math.exp(value[i] - top)
        if c.groups not in best or value[i] > value[best[c.groups]]:
            best[c.groups] = i
    kept: list[tuple[str, ...]] = []
    used: set[str] = set()
    heaviest = max(mass.values())
    for groups in sorted(mass, key=lambda u: -mass[u]):
        if len(kept) == MAX_MEMBERS or mass[groups] < MIN_SHARE * heaviest:
            break
        if len(used | set(groups)) <= MAX_GROUPS:
            kept.append(groups)
            used |= set(groups)
    share = np.array([mass[u] for u in kept])
    return Ensemble(tuple(cands[best[u]] for u in kept), share / share.sum())


class Mixture:
    """An :class:`Ensemble` laid out for one query's votes: every member's kernel weights at once.

    ``coef`` ``(K, G)`` holds ``-1 / (2 h_k^2)`` where member k uses group g of ``columns`` (0 elsewhere): the
    members' exponents are one product with the query's ``(G, N)`` distances.
    """

    def __init__(self, ensemble: Ensemble):
        """Lay out ``ensemble``'s members."""
        self.members = tuple(ensemble.members)
        self.weights = np.asarray(ensemble.weights, dtype=float)
        self.priors = np.array([m.prior for m in self.members])[:, None]  # (K, 1)
        self.pooling = np.array([m.pooling for m in self.members])[:, None]  # (K, 1)
        self.columns = ensemble.groups
        self.coef = np.array([[-0.5 / (m.width * m.width) if g in m.groups else 0.0 for g in self.columns]
                              for m in self.members]).reshape(len(self.members), len(self.columns))

    def kernel(self, distances: dict[str, np.ndarray], count: int) -> np.ndarray:
        """``(K, N)`` each member's weights of the ``count`` examples, ``distances`` one query's group -> ``(N,)``."""
        return stacked_kernel(self.columns, self.coef, distances, count)

    @staticmethod
    def stacked(mixtures) -> tuple[tuple[str, ...], np.ndarray]:
        """``(columns, coef)`` of several mixtures' members one after the other (one :func:`stacked_kernel`)."""
        columns = tuple(dict.fromkeys(g for m in mixtures for g in m.columns))
        coef = np.zeros((sum(len(m.members) for m in mixtures), len(columns)))
        row = 0
        for m in mixtures:
            for j, g in enumerate(m.columns):
                coef[row:row + len(m.members), columns.index(g)] = m.coef[:, j]
            row += len(m.members)
        return columns, coef

    def average(self, votes: np.ndarray) -> np.ndarray:
        """``(C,)`` the members' ``(K, C)`` votes, each normalized, averaged by their weights."""
        return (self.weights / np.add.reduce(votes, 1)) @ votes

    def left_out(self, distances: dict[str, np.ndarray], own: np.ndarray, vote: Callable[[Selection, np.ndarray],
                 np.ndarray]) -> np.ndarray:
        """``(R, C)`` the averaged votes of left-out rows: ``vote(member, weights (R, N)) -> (R, C)`` unnormalized."""
        out = 0.0
        for m, wk in zip(self.members, self.weights):
            total = sum((distances[g] for g in m.groups), np.zeros_like(next(iter(distances.values()))))
            v = vote(m, weights(total, m.width, own))
            out = out + wk * v / v.sum(axis=1, keepdims=True)
        return out


def stacked_kernel(columns: tuple[str, ...], coef: np.ndarray, distances: dict[str, np.ndarray],
                   count: int) -> np.ndarray:
    """``(K, N)`` the weights ``exp(t - max t)``, ``t = coef @ D`` (D: a query's ``(G, N)`` ``columns`` distances)."""
    if not columns:  # every example alike
        return np.ones((len(coef), count))
    t = coef @ np.array([distances[g] for g in columns])
    t -= np.maximum.reduce(t, 1)[:, None]  # (each row's nearest example weighs 1)
    return np.exp(t, out=t)
