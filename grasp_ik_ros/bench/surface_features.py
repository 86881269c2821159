"""Benchmark of the features on surfaces (core/features.py, core/surface.py): milliseconds per contact set.

``python -m grasp_ik_ros.bench.surface_features`` prints the median and p95 time of
``ContourFeatures().compute`` per contact set, in one run: planar sets on the shipped SCARA
examples (closed form on the contour), then 3 and 4 contacts on meshes (a 2024-triangle sphere,
a 1856-triangle cylinder, a 12-triangle box), each contact at a random surface point, and the
machine's load. The mesh cost is one graph of a few hundred surface samples per contact and
scale, so it grows with contacts x scales and hardly with the triangle count. A run (load 2.2 on
2 cores): planar 0.06 ms; 3 / 4 contacts: sphere 19 / 24 ms, cylinder 16 / 21 ms, box 10 / 13 ms.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.core.features import ContourFeatures
from grasp_ik_ros.core.shapes import Shape


def _times(compute, sets, repeats: int) -> np.ndarray:
    out = []
    for _ in range(repeats):
        for cs in sets:
            start = time.perf_counter()
            compute(cs)
            out.append(1e3 * (time.perf_counter() - start))
    return np.array(out)


def _mesh_sets(shape: Shape, contacts: int, count: int, seed: int) -> list[ContactSet]:
    rng = np.random.default_rng(seed)
    sets = []
    while len(sets) < count:
        points, normals = shape.sample_surface(contacts, rng)
        try:
            sets.append(ContactSet.create(points, normals, spatial=True, shape=shape))
        except ValueError:
            continue
    return sets


def main(argv=None) -> int:
    """Print the table (see the module docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--sets', type=int, default=10, help='contact sets per row')
    parser.add_argument('--repeats', type=int, default=3, help='times each set is computed')
    args = parser.parse_args(argv)
    features = ContourFeatures()
    print(f'load average at start: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores')
    print(f'{"contact sets":52s} {"median ms":>10s} {"p95 ms":>8s}')
    from grasp_ik_ros.bags import reader as bags
    from grasp_ik_ros.resources import default_examples_bag
    from grasp_ik_ros.robots.scara.model import RobotModel

    planar = [ex.contacts for ex in bags.load_examples(default_examples_bag(), RobotModel.from_urdf()).examples]
    rows = [('planar: 50 shipped SCARA examples, contour', planar)]
    shapes = {'sphere r 3 cm, 2024 triangles': Shape.sphere(0.03, segments=46),
              'cylinder r 2.5 cm x 12 cm, 1856 triangles': Shape.cylinder(0.025, 0.12, segments=32),
              'box 8 x 6 x 4 cm, 12 triangles': Shape.box([0.08, 0.06, 0.04])}
    for name, shape in shapes.items():
        for n in (3, 4):
            rows.append((f'{n} contacts, {name}', _mesh_sets(shape, n, args.sets, seed=n)))
    for name, sets in rows:
        t = _times(features.compute, sets, args.repeats)
        print(f'{name:52s} {np.median(t):10.2f} {np.percentile(t, 95):8.2f}')
    print(f'load average at end: {os.getloadavg()[0]:.2f}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
