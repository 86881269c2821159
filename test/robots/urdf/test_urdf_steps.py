"""Computations that wait for completion batches: run alone, or joined in lockstep into shared batches."""

import numpy as np

from grasp_ik_ros.robots.urdf.completion import CompletionSettings, CompletionTargets
from grasp_ik_ros.robots.urdf.steps import Need, run, together

SHORT, LONG = CompletionSettings(iterations=5), CompletionSettings(iterations=50)


def _need(rows, free=(True, False), settings=SHORT):
    start = np.asarray(rows, dtype=float)
    targets = CompletionTargets(np.zeros((len(start), 1, 3)), np.zeros((len(start), 1, 3)), 0.9)
    return Need(start, np.array(free), targets, settings)


def _computation(first, second, settings=SHORT):
    """Two batches, the second depending on the first's answer; the result is both answers."""
    q1, ok1 = yield _need(first, settings=settings)
    q2, ok2 = yield _need(np.asarray(second) + q1[:1], settings=settings)
    return q1.tolist(), ok1.tolist(), q2.tolist(), ok2.tolist()


class Recorder:
    """A completer that doubles each row and calls a row converged when its first value is positive."""

    def __init__(self):
        self.calls = []

    def __call__(self, start, free, targets, settings):
        self.calls.append((len(start), settings))
        return 2.0 * start, start[:, 0] > 0


def test_together_joins_the_batches_and_gives_each_computation_its_own_rows():
    parts = [([[1.0, 0.0], [-1.0, 0.0]], [[0.5, 1.0]]), ([[3.0, 3.0]], [[-9.0, 0.0], [1.0, 1.0]])]
    alone = []
    for first, second in parts:
        rec = Recorder()
        alone.append(run(_computation(first, second), rec))
        assert len(rec.calls) == 2
    rec = Recorder()
    joined = run(together([_computation(f, s) for f, s in parts]), rec)
    assert joined == alone
    assert [size for size, _s in rec.calls] == [3, 3]  # two batches holding both computations' rows


def test_batches_with_other_settings_are_not_joined():
    rec = Recorder()
    out = run(together([_computation([[1.0, 0.0]], [[1.0, 0.0]], SHORT),
                        _computation([[2.0, 0.0]], [[1.0, 0.0]], LONG)]), rec)
    assert [size for size, _s in rec.calls] == [1, 1, 1, 1]
    assert {s for _n, s in rec.calls} == {SHORT, LONG}
    assert out[1][0] == [[4.0, 0.0]]
