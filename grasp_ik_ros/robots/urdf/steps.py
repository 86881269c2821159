"""Computations that wait for batches of completions, and running several of them in lockstep.

A level of the numeric partial IK (a scan, a multi-start, a continuation) is a sequence of
batched Levenberg-Marquardt completions, each depending on the last. Its cost is mostly the
number of sequential iterations (numpy's per-call overhead at these batch sizes), not the rows.
So the levels are written as generators (:data:`Steps`): each yields a :class:`Need` (the
rows to complete) and is sent back ``(q, converged)``. :func:`run` drives one; :func:`together`
joins several into one computation whose every batch holds the rows all of them wait for (those
with the same free joints and settings): the levels of several assignments of a hybrid search, or
the continuations of several values, cost one sequence of iterations instead of one each. The
rows of a completion are independent, so each computation gets exactly what it would get alone.
"""

from __future__ import annotations

from collections.abc import Callable, Generator, Sequence
from dataclasses import dataclass

import numpy as np

from grasp_ik_ros.robots.urdf.completion import CompletionSettings, CompletionTargets


@dataclass
class Need:
    """A batch of completions a computation waits for.

    Attributes:
        start: (B, m) starting joint vectors.
        free: (m,) bool, the joints the completion may move.
        targets: the targets of the B rows.
        settings: the Levenberg-Marquardt settings.
    """

    start: np.ndarray
    free: np.ndarray
    targets: CompletionTargets
    settings: CompletionSettings


#: A computation: it yields the :class:`Need` s it waits for and is sent ``(q, converged)`` for each.
Steps = Generator[Need, tuple[np.ndarray, np.ndarray], object]
#: ``complete(start, free, targets, settings) -> (q, converged)``.
Completer = Callable[[np.ndarray, np.ndarray, CompletionTargets, CompletionSettings], tuple[np.ndarray, np.ndarray]]


def run(steps: Steps, complete: Completer):
    """Run one computation, completing each batch as it asks; its result."""
    try:
        need = next(steps)
        while True:
            need = steps.send(complete(need.start, need.free, need.targets, need.settings))
    except StopIteration as stop:
        return stop.value


def together(computations: Sequence[Steps]) -> Steps:
    """Several computations in lockstep, as one computation whose result is their results, in order.

    Each round takes the batch every unfinished computation waits for, joins those with the same
    free joints, settings and friction cone into one, and sends each its own rows' answers.
    """
    results: list = [None] * len(computations)
    waiting: dict[int, Need] = {}

    def advance(i: int, answer) -> None:
        try:
            waiting[i] = computations[i].send(answer)
        except StopIteration as stop:
            results[i] = stop.value
            waiting.pop(i, None)

    for i in range(len(computations)):
        advance(i, None)
    while waiting:
        groups: dict[tuple, list[int]] = {}
        for i, need in waiting.items():
            groups.setdefault((need.free.tobytes(), need.settings, need.targets.cos_mu), []).append(i)
        answers = {}
        for members in groups.values():
            needs = [waiting[i] for i in members]
            if len(needs) == 1:
                answers[members[0]] = yield needs[0]
                continue
            sizes = np.cumsum([0] + [len(n.start) for n in needs])
            targets = CompletionTargets(np.concatenate([n.targets.points for n in needs]),
                                        np.concatenate([n.targets.inward for n in needs]), needs[0].targets.cos_mu)
            q, ok = yield Need(np.vstack([n.start for n in needs]), needs[0].free, targets, needs[0].settings)
            for i, a, b in zip(members, sizes[:-1], sizes[1:]):
                answers[i] = (q[a:b], ok[a:b])
        for i, answer in answers.items():
            advance(i, answer)
    return results
