"""Databases larger than the recorded examples, for scaling benchmarks (nearest-example search, solve time)."""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np

from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.core.database import ExampleDatabase
from grasp_ik_ros.core.example import Example, ExampleSource
from grasp_ik_ros.core.features import ContourFeatures


def tiled_database(base: ExampleDatabase, size: int, rng: np.random.Generator, jitter: float = 1e-4) -> ExampleDatabase:
    """A database of ``size`` rows: ``base``'s examples repeated, their features with a small random jitter.

    The search cost does not depend on the feature values, so this measures a large database
    without recording one. Masked (missing) features stay missing.
    """
    reps = -(-size // len(base))
    local = np.tile(base.local, (reps, 1, 1))[:size]
    glob = np.tile(base.global_, (reps, 1))[:size]
    lm = np.tile(base.local_mask, (reps, 1))[:size]
    gm = np.tile(base.global_mask, (reps, 1))[:size]
    local = local + rng.normal(0.0, jitter, local.shape) * lm[:, None, :]
    glob = glob + rng.normal(0.0, jitter, glob.shape) * gm
    return ExampleDatabase.from_features((list(base.examples) * reps)[:size], local, glob, lm, gm,
                                         features=base.features, joint_names=base.joint_names)


def benchmark_nearest(sizes: Sequence[int] = (50, 1000, 100_000), T: int = 5, queries: int = 50,
                      seed: int = 0, distinct: int = 2000) -> list[dict]:
    """Time feature computation and :meth:`ExampleDatabase.nearest` (a helper, not a test).

    Examples are random 3-contact sets on random objects of :mod:`grasp_ik_ros.sim.objects`; above
    ``distinct`` examples the features of ``distinct`` real ones are tiled with a small random
    jitter (the search cost does not depend on the values).

    Args:
        sizes: database sizes N.
        T: neighbours per query.
        queries: queries timed per size.
        seed: random seed.
        distinct: largest number of examples whose features are computed for real.

    Returns:
        One dict per size: ``size``, ``build_s``, ``features_us`` (median per query),
        ``nearest_ms_median``, ``nearest_ms_p95``.
    """
    from grasp_ik_ros.sim.objects import random_object

    rng = np.random.default_rng(seed)
    names = ('a', 'b', 'c')

    def random_contacts() -> ContactSet:
        obj = random_object(rng)
        s = obj.geometry.perimeter * (rng.uniform() + np.arange(3) / 3.0 + rng.uniform(-0.1, 0.1, 3))
        return obj.contact_set(obj.geometry.point_at(s))

    pool = []
    for i in range(min(max(sizes), distinct)):
        cs = random_contacts()
        pool.append(Example(cs, tuple(int(v) for v in rng.permutation(3)),
                            dict(zip(names, rng.uniform(-1, 1, 3).tolist(), strict=True)),
                            ExampleSource(f'bench:{i}')))
    query_sets = [random_contacts() for _ in range(queries)]
    feature_set = ContourFeatures()
    feature_times = []
    for cs in query_sets:
        t0 = time.perf_counter()
        feature_set.compute(cs)
        feature_times.append(time.perf_counter() - t0)
    out = []
    base = None
    for size in sizes:
        t0 = time.perf_counter()
        if size <= len(pool):
            db = ExampleDatabase(pool[:size], feature_set)
        else:
            if base is None:
                base = ExampleDatabase(pool, feature_set)
            db = tiled_database(base, size, rng)
        build = time.perf_counter() - t0
        times = []
        for cs in query_sets:
            t0 = time.perf_counter()
            db.nearest(cs, min(T, size))
            times.append(time.perf_counter() - t0)
        out.append({'size': size, 'build_s': build, 'features_us': 1e6 * float(np.median(feature_times)),
                    'nearest_ms_median': 1e3 * float(np.median(times)),
                    'nearest_ms_p95': 1e3 * float(np.percentile(times, 95))})
    return out
