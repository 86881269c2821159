"""The assignment vote: how alike an assignment of the query's contacts is to each example's, seen from the robot.

An assignment's *side pattern* is each finger's contact direction from the contacts' centroid in the
robot's egocentric frame (:func:`~grasp_ik_ros.core.preferences.descriptors.side_patterns`: radial,
left, up; unit RMS length). Example j votes for assignment a of the query with
``exp(-|f(Q_a) - f(S_j)|^2 / (2 s^2))``, where f keeps some of the three axes and passes each
component through ``tanh(x / c)`` (c small: only which side counts, as in "the thumb on the left";
c = inf: the direction itself). Which axes, c and s are chosen on the examples by leave-one-out
(:class:`SideMatch.choose`), with the rest of the model.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

__all__ = ['AXES', 'SIDE_SCALES', 'SIDE_WIDTHS', 'SideMatch']

#: The axis subsets f may keep (radial, left, up), every non-empty one.
AXES = tuple(m for m in itertools.product((0.0, 1.0), repeat=3) if any(m))
#: The scales c of ``tanh(x / c)`` f may use (inf: the component itself).
SIDE_SCALES = (0.1, 0.3, math.inf)
#: The widths s of the match.
SIDE_WIDTHS = (0.25, 0.5, 1.0)


@dataclass(frozen=True)
class SideOption:
    """One way to compare side patterns: the axes kept, the tanh scale, the width."""

    axes: tuple[float, float, float] = (1.0, 1.0, 1.0)
    scale: float = math.inf
    width: float = 1.0

    def transform(self, directions: np.ndarray) -> np.ndarray:
        """``(..., n * 3)`` f of ``(..., n, 3)`` side directions."""
        d = directions if self.scale == math.inf else np.tanh(directions / self.scale)
        d = d * np.asarray(self.axes)
        return d.reshape(d.shape[:-2] + (-1,))

    def describe(self) -> dict:
        """For the model's report."""
        names = [a for a, keep in zip(('radial', 'left', 'up'), self.axes) if keep]
        return {'axes': names, 'scale': None if self.scale == math.inf else self.scale, 'side_width': self.width}


class SideMatch:
    """The examples' side patterns and the chosen way of comparing them with a query's assignments."""

    def __init__(self, examples: np.ndarray):
        """``examples``: ``(N, n, 3)`` each example's side directions in finger order."""
        self.examples = np.asarray(examples, dtype=float)
        self.option = SideOption()
        self._cache()

    def extended(self, examples) -> SideMatch:
        """A match with more examples' side directions (``(k, n, 3)`` each), the same option."""
        more = np.asarray(examples, dtype=float).reshape(-1, *self.examples.shape[1:])
        out = SideMatch(np.concatenate([self.examples, more]))
        out.option = self.option
        out._cache()
        return out

    def replaced(self, examples) -> SideMatch:
        """A match of other examples' side directions, the same option."""
        out = SideMatch(np.asarray(examples, dtype=float).reshape(-1, *self.examples.shape[1:]))
        out.option = self.option
        out._cache()
        return out

    def _cache(self) -> None:
        self._ex = self.option.transform(self.examples)  # (N, D)
        self._ex_sq = np.einsum('nd,nd->n', self._ex, self._ex)[:, None]
        self._ex2 = 2.0 * self._ex  # (match's product, made once)
        self._axes = np.asarray(self.option.axes)
        self._scale = -0.5 / (self.option.width * self.option.width)  # (match's exponent a squared distance)

    def matches(self, queries: np.ndarray, option: SideOption | None = None) -> np.ndarray:
        """``(R, N, P)`` the match of each row's P assignments (``queries`` ``(R, P, n, 3)``) with each example."""
        opt = self.option if option is None else option
        ex = opt.transform(self.examples)
        q = opt.transform(queries)  # (R, P, D)
        sq = (np.einsum('rpd,rpd->rp', q, q)[:, None, :] + np.einsum('nd,nd->n', ex, ex)[None, :, None]
              - 2.0 * np.einsum('rpd,nd->rnp', q, ex))
        return np.exp(-np.maximum(sq, 0.0) / (2.0 * opt.width * opt.width))

    def match(self, query: np.ndarray) -> np.ndarray:
        """``(N, P)`` the chosen option's match of one query's P assignments (``(P, n, 3)``) with each example."""
        opt = self.option
        q = query if opt.scale == math.inf else np.tanh(query / opt.scale)  # opt.transform, its arrays made once
        q = (q * self._axes).reshape(len(q), -1)
        sq = self._ex2 @ q.T  # (N, P); then |q|^2 + |e|^2 - 2 e.q, clipped at 0, in place
        np.subtract(self._ex_sq, sq, out=sq)
        sq += np.add.reduce(q * q, 1)
        np.maximum(sq, 0.0, out=sq)
        sq *= self._scale
        return np.exp(sq, out=sq)

    def choose(self, queries: np.ndarray, w: np.ndarray, score, widths_only: bool = False) -> tuple[SideOption, tuple]:
        """The option whose vote with kernel weights ``w`` (R, N) scores best, and its score's result (kept).

        ``score(votes (R, P)) -> (hits, scores (R,), ...)``; ``queries``: ``(R, P, n, 3)``. With
        ``widths_only`` only the width of the current option's axes and scale is chosen again.
        """
        best = None
        if widths_only:
            pairs = [(self.option.axes, self.option.scale)]
        else:
            pairs = [(axes, scale) for axes in AXES for scale in SIDE_SCALES]
        for axes, scale in pairs:
            base = SideOption(axes, scale, 1.0)
            ex = base.transform(self.examples)
            q = base.transform(queries)
            sq = np.maximum(np.einsum('rpd,rpd->rp', q, q)[:, None, :] + np.einsum('nd,nd->n', ex, ex)[None, :, None]
                            - 2.0 * np.einsum('rpd,nd->rnp', q, ex), 0.0)
            for width in SIDE_WIDTHS:
                result = score(np.einsum('rj,rjk->rk', w, np.exp(sq * (-0.5 / (width * width)))))
                if best is None or result[1].sum() > best[1][1].sum():
                    best = (SideOption(axes, scale, width), result)
        self.option = best[0]
        self._cache()
        return best
