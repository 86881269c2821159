"""Grasps clear of the object, the table and the robot itself (issue 23's target), measured independently.

``python -m grasp_ik_ros.bench.collisions [--robots panda ur5_allegro] [--queries N] [--no-check]``
solves the 3-D demonstrator's held-out objects (each on its table, :attr:`GraspObject3D.table`)
against the shipped examples (after :data:`WARM_UP` solves of other objects) and prints per robot:
the sets solved (of those the demonstrator grasped), the answers with a link more than 1 mm inside
the object (a pad at its contact aside), the table or another link by an **independent** check, the
median and p95 solve time, and the same with the collision check off
(``UrdfRobot.without_collision``: what the answers were before it). The independent check
(:class:`MeshReference`) reads the URDF's ``<collision>`` elements again (meshes as they are, not
their hulls; primitives as trimesh makes them), places them by yourdfpy's forward kinematics,
samples their surfaces and measures depths against the table box analytically, the object with
``Shape.contains`` / ``Shape.closest`` (a pad's geometry sampled densely there:
:data:`PAD_SAMPLES`), and other links with trimesh's ``contains`` (links on one rigid body, adjacent
bodies and SRDF pairs skipped as the check does). It uses neither python-fcl nor
:mod:`grasp_ik_ros.robots.urdf.collision`.
"""

from __future__ import annotations

import argparse
import io
import os
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from grasp_ik_ros.bench.machine import speed_probe

#: Surface samples per collision geometry of the reference.
SAMPLES = 300
#: Further samples of a pad's geometry (``dense`` links): the part of its touch just beyond PAD_REACH can be a
#: strip a few mm wide along an edge (a distal box tilted, deep near its contact), which 300 samples miss.
PAD_SAMPLES = 4000
#: Depth (m) beyond which a link counts as inside (the target's 1 mm).
DEPTH = 1e-3
#: Distance (m) from its contact within which a pad's points are its contact (not counted).
PAD_REACH = 0.02
#: Solves of other objects (query seed + WARM_SEED) before the timed ones: the target's times are warm.
WARM_UP, WARM_SEED = 3, 1000


class MeshReference:
    """The URDF's collision geometry, sampled, placed by yourdfpy (see the module docstring)."""

    def __init__(self, urdf_text: str, share: Path, base: str, base_dir: Path | None = None, dense=()):
        import trimesh
        import yourdfpy

        from grasp_ik_ros.robots.urdf.description import transform

        self.base = base
        self.urdf = yourdfpy.URDF.load(io.StringIO(urdf_text), build_scene_graph=True, load_meshes=False)
        rng = np.random.default_rng(0)
        self.parts: list[tuple[str, np.ndarray, np.ndarray, object]] = []  # (link, T_link_geom, points, mesh)
        self.dense: list[np.ndarray | None] = []  # a pad geometry's further samples (its frame): for the object
        for link in ET.fromstring(urdf_text).findall('link'):
            for col in link.findall('collision'):
                origin = col.find('origin')
                xyz = [float(v) for v in (origin.get('xyz', '0 0 0') if origin is not None else '0 0 0').split()]
                rpy = [float(v) for v in (origin.get('rpy', '0 0 0') if origin is not None else '0 0 0').split()]
                g = col.find('geometry')
                if g.find('mesh') is not None:
                    uri = g.find('mesh').get('filename')
                    path = share / uri[len('package://'):] if uri.startswith('package://') else (base_dir / uri)
                    mesh = trimesh.load(str(path), force='mesh')
                    if g.find('mesh').get('scale'):
                        mesh.apply_scale([float(v) for v in g.find('mesh').get('scale').split()])
                elif g.find('box') is not None:
                    mesh = trimesh.creation.box([float(v) for v in g.find('box').get('size').split()])
                elif g.find('sphere') is not None:
                    mesh = trimesh.creation.icosphere(3, float(g.find('sphere').get('radius')))
                else:
                    c = g.find('cylinder')
                    mesh = trimesh.creation.cylinder(float(c.get('radius')), float(c.get('length')), sections=48)
                pts, _ = trimesh.sample.sample_surface(mesh, SAMPLES, seed=int(rng.integers(1 << 30)))
                more = None
                if link.get('name') in dense:  # (its own seed: the other links' samples stay as they were)
                    more, _ = trimesh.sample.sample_surface(mesh, PAD_SAMPLES, seed=len(self.parts) + 1)
                self.dense.append(more)
                self.parts.append((link.get('name'), transform(xyz, rpy), np.vstack([mesh.vertices, pts]), mesh))

    def placed(self, joints: dict) -> list[tuple[str, np.ndarray, np.ndarray, object]]:
        """Each geometry: (link, base-frame pose, base-frame points, mesh in its own frame)."""
        self.urdf.update_cfg(joints)
        out = []
        for link, local, pts, mesh in self.parts:
            t = self.urdf.get_transform(link, self.base) @ local
            out.append((link, t, pts @ t[:3, :3].T + t[:3, 3], mesh))
        return out


def box_depth(points: np.ndarray, size, pose: np.ndarray) -> float:
    """How deep (m) the deepest point is inside a box at ``pose`` (negative: all outside)."""
    local = (points - pose[:3, 3]) @ pose[:3, :3]
    inside = 0.5 * np.asarray(size) - np.abs(local)
    return float(np.max(np.min(inside, axis=1)))


def shape_depth(points: np.ndarray, shape) -> float:
    """How deep (m) the deepest point is inside a closed Shape (0 when none is inside)."""
    inside = shape.contains(points)
    if not np.any(inside):
        return 0.0
    _closest, _normals, dist = shape.closest(points[inside])
    return float(np.max(dist))


def _table_box(obj) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = obj.table.bounds
    pose = np.eye(4)
    pose[:3, 3] = 0.5 * (lo + hi)
    return hi - lo, pose


def inside(robot, ref: MeshReference, q, contacts, assignment, obj, skip: set) -> list[str]:
    """The independent verdict on one answer: ``'link inside what by how much'`` for each depth > 1 mm."""
    import trimesh

    placed = ref.placed(robot.as_dict(q))
    size, pose = _table_box(obj)
    pads = {robot.fingers[i].tip_link: contacts.points[assignment[i]] for i in range(robot.n_fingers)}
    bodies = robot.collision.pad_bodies() if robot.collision is not None else {}
    out = []
    for (link, t, pts, _mesh), more in zip(placed, ref.dense):
        d = box_depth(pts, size, pose)
        if d > DEPTH:
            out.append(f'{link} {d * 1e3:.1f} mm inside the table')
        tip = bodies.get(link)
        keep = pts if more is None else np.vstack([pts, more @ t[:3, :3].T + t[:3, 3]])
        if tip is not None and tip in pads:  # a pad at its contact: its points near the contact are the touch
            keep = keep[np.linalg.norm(keep - pads[tip], axis=1) > PAD_REACH]
        d = shape_depth(keep, contacts.shape) if len(keep) else 0.0
        if d > DEPTH:
            out.append(f'{link} {d * 1e3:.1f} mm inside the object')
    for i, (a, _ta, pa, _ma) in enumerate(placed):
        for b, tb, pb, mb in placed[i + 1:]:
            if a == b or frozenset((a, b)) in skip:
                continue
            if np.any(pa.min(axis=0) > pb.max(axis=0) + DEPTH) or np.any(pb.min(axis=0) > pa.max(axis=0) + DEPTH):
                continue  # their boxes do not even overlap
            local = (pa - tb[:3, 3]) @ tb[:3, :3]
            hit = trimesh.proximity.signed_distance(mb, local) if mb.is_watertight else None
            if hit is not None and np.max(hit) > DEPTH:
                out.append(f'{a} {np.max(hit) * 1e3:.1f} mm inside {b}')
    return out


def skipped_pairs(robot) -> set:
    """The link pairs the check does not test (one body, adjacent bodies, SRDF): the reference skips them too."""
    model = robot.collision
    checked = {frozenset((model.geometries[i].link, model.geometries[j].link)) for i, j in model.self_pairs}
    links = [g.link for g in model.geometries]
    return {frozenset((a, b)) for a in links for b in links if a != b} - checked


def run(name: str, count: int, seed: int, check: bool) -> dict:
    """One robot's row: solved, answers inside something (independent check), times; with and without the check."""
    from grasp_ik_ros.bags.solver import load_solver
    from grasp_ik_ros.robots.urdf.examples import example_files, example_robot, example_robot_data_dir
    from grasp_ik_ros.sim.demonstrator3d import Demonstrator3D

    robot = example_robot(name)
    urdf, _hand = example_files(name)
    text = urdf if isinstance(urdf, str) else Path(urdf).read_text()
    ref = MeshReference(text, example_robot_data_dir().parents[1], robot.base_frame,
                        dense=robot.collision.pad_bodies())
    skip = skipped_pairs(robot)
    demo = Demonstrator3D(robot, seed=0)
    held = demo.held_out_queries(count, seed=seed)
    warm = demo.held_out_queries(WARM_UP, seed=seed + WARM_SEED)  # other objects: the timed ones are new to it
    out = {'robot': name, 'queries': len(held), 'speed_probe_ms': [speed_probe()]}
    for label, r in (('with the check', robot), ('without', robot.without_collision())):
        solver, _report = load_solver(robot=r)
        solver.prepare()
        for h in warm:  # "warm": the target's times are a running solver's, not its first answers'
            solver.solve(h.contacts)
        times, cpu, solved, bad, reasons = [], [], 0, [], []
        for h in held:
            t0, c0 = time.perf_counter(), time.process_time()
            res = solver.solve(h.contacts)
            times.append(1e3 * (time.perf_counter() - t0))
            cpu.append(1e3 * (time.process_time() - c0))
            if not res.success:
                reasons.append(res.reason)
                continue
            solved += 1
            if check:
                found = inside(robot, ref, np.array(res.positions), h.contacts, res.assignment, h.object, skip)
                if found:
                    bad.append(found)
        out[label] = {'solved': solved, 'inside': len(bad), 'examples_inside': bad[:3], 'reasons': reasons[:3],
                      'median_ms': float(np.median(times)), 'p95_ms': float(np.percentile(times, 95)),
                      'cpu_ms': float(np.median(cpu))}
    out['speed_probe_ms'].append(speed_probe())
    return out


def print_table(rows: list[dict]) -> None:
    """The table, then the first few answers found inside and the first few failures."""
    print('held-out objects of the 3-D demonstrator on their tables, the shipped examples, imitate; "inside": answers '
          f'with a link > {DEPTH * 1e3:g} mm inside the object (a pad at its contact aside), the table or another '
          'link, by the independent mesh check')
    print(f'{"robot":<12}{"check":<16}{"sets":>6}{"solved":>9}{"inside":>8}{"median ms":>11}{"p95 ms":>9}'
          f'{"cpu ms":>8}')
    for row in rows:
        for label in ('with the check', 'without'):
            r = row[label]
            print(f'{row["robot"]:<12}{label:<16}{row["queries"]:>6}{r["solved"] / max(row["queries"], 1):>9.1%}'
                  f'{r["inside"]:>8}{r["median_ms"]:>11.1f}{r["p95_ms"]:>9.1f}{r["cpu_ms"]:>8.1f}')
    for row in rows:
        for label in ('with the check', 'without'):
            for found in row[label]['examples_inside']:
                print(f'  {row["robot"]} {label}: {"; ".join(found[:3])}')
            for reason in row[label]['reasons']:
                print(f'  {row["robot"]} {label} failed: {reason[:160]}')


def main(argv=None) -> int:
    """Command line (module docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--robots', nargs='+', default=['panda', 'ur5_allegro'], choices=['panda', 'ur5_allegro'])
    parser.add_argument('--queries', type=int, default=40, help='held-out objects per robot')
    parser.add_argument('--seed', type=int, default=1)
    parser.add_argument('--no-check', action='store_true', help='skip the independent mesh check (times only)')
    args = parser.parse_args(argv)
    rows = [run(name, args.queries, args.seed, not args.no_check) for name in args.robots]
    print_table(rows)
    probes = ', '.join(f'{r["robot"]} {r["speed_probe_ms"][0]:.2f} / {r["speed_probe_ms"][1]:.2f}' for r in rows)
    print(f'load average (1 min, {os.cpu_count()} cores): {os.getloadavg()[0]:.2f} at the end; cpu ms: this '
          "process's CPU time of a solve (what a loaded machine inflates less); "
          f'each robot after {WARM_UP} solves of other objects; machine speed before / after '
          f"(bench.machine.speed_probe, ms, about 1.8 at this VM's usual speed): {probes}")
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
