"""Imitating demonstrators whose habits are not ours: posture and assignment match per profile.

``python -m grasp_ik_ros.bench.preferences [--robots scara panda ur5_allegro] [--profiles NAME ...]
[--quick]`` runs, per robot and habit profile (:data:`~grasp_ik_ros.sim.profiles.PROFILES`):

1. **Examples**: the profile's demonstrator (:class:`~grasp_ik_ros.sim.demonstrator.Demonstrator`
   or :class:`~grasp_ik_ros.sim.demonstrator3d.Demonstrator3D` with ``profile=``, seed 0) records
   :data:`COUNTS` examples (objects of seed :data:`RECORD_SEED`); they are written to a rosbag2 bag
   in the standard format (:func:`~grasp_ik_ros.bags.writer.write_examples`, MCAP, without the
   demonstrator's ``extra`` bookkeeping, which a user's bag does not have) and read back with
   :func:`~grasp_ik_ros.bags.reader.load_examples`: the solver is built from what the bag gives,
   the path a user's bag takes. A profile without classes gives examples without classes.
2. **Queries**: the same demonstrator's grasps of new objects
   (:meth:`~grasp_ik_ros.sim.demonstrator.Demonstrator.held_out_queries`, seed
   :data:`QUERY_SEED`), contacts shuffled and stripped of their meta (no class), its own answer the
   truth; only those whose answer passes the robot's check.
3. **Which queries count**: a query counts in the posture column when the robot has at least two
   feasible posture classes (:meth:`Robot.posture`) on its contacts, in the assignment column when
   it has at least two feasible assignments. Feasible means proven by a verified IK solution on the
   query's contacts: the demonstrator's answer; every IK method's own verified answer in the table
   (so a method's miss always counts, whichever method it is); and, where these prove fewer than
   two postures or two assignments, the answer and the alternatives (distinct assignment and
   posture pairs, each FK-verified) of an exhaustive search: the SCARA's ``full`` tree with
   ``k_best`` = 2 n! + 1 (every pair of the tree), on the 3-D robots ``imitate`` with ``k_best`` =
   :data:`ORACLE_K_BEST` (with k_best > 1 it searches every assignment and keeps the cheapest of
   each posture; ``full`` takes about a second a Panda query and cannot finish on the UR5 +
   Allegro's 22 joints).
4. **Columns**, each the matches over the counted queries (``count/total`` and %; an unsolved query
   is a miss): ``imitate`` (the default mode); ``majority`` (no IK: the examples' most common
   posture; for the assignment the examples' most common *side pattern* -- per finger the signs,
   with a dead zone of :data:`SIDE_DEAD_ZONE`, of its contact's direction from the contacts'
   centroid in the frame seen from the robot: towards the object, left, up -- and the assignment of
   the query's contacts whose directions agree with it best); ``nearest_copy``
   (:class:`~grasp_ik_ros.evaluation.baselines.NearestCopyBaseline`; on the UR5 + Allegro, whose
   full tree is far too deep for its fallback, the nearest example's choice
   copied without IK: its posture and its best ordering of the query's contacts); ``heuristic`` and
   ``hybrid`` (the paper's modes); ``model`` (the preference model's own prediction, no IK:
   ``solver.preferences(contacts).posture`` / ``.assignment``; ``n/a`` where the solver has none);
   ``ceiling`` (the profile's consistency measured on these queries: the share of the answers in
   which the demonstrator took its profile's preferred choice, ``extra['habit']``). The ceiling is
   no strict bound: where the demonstrator fell back from its preference (its own arm IK did not
   reach the preferred posture; a face grasp found no face on the preferred side) its fallback can
   be predictable from the examples too.

Profiles marked ``held-out`` are used for nothing but the final report. Per robot a summary line:
the mean over the held-out profiles of each column's share, and the mean over the held-out profiles
whose consistency is 1.0. The recorded examples and queries are cached under ``--cache`` (default
``bench_results/cache/preferences``) keyed by the profile, the counts, the seeds, the code and the
robot files the recordings come from; results go to ``bench_results/preferences.json`` and a section
of docs/benchmarks.md (:mod:`grasp_ik_ros.bench.preferences_report`). ``--quick``: one SCARA
profile, few examples and queries (a smoke run). No ROS processes.
"""

from __future__ import annotations

import argparse
import hashlib
import itertools
import pickle
import tempfile
import time
from collections import Counter
from dataclasses import replace
from pathlib import Path

import numpy as np

from grasp_ik_ros.bags.reader import load_examples
from grasp_ik_ros.bags.writer import write_examples
from grasp_ik_ros.core.config import DEFAULT_FRICTION, SolverParams
from grasp_ik_ros.core.database import ExampleDatabase
from grasp_ik_ros.core.example import Example
from grasp_ik_ros.core.solver import GraspSolver
from grasp_ik_ros.evaluation.baselines import NearestCopyBaseline
from grasp_ik_ros.evaluation.imitation import make_query, save_pickle
from grasp_ik_ros.resources import ResourceNotFoundError, share_file
from grasp_ik_ros.sim import demonstrator as planar_demo
from grasp_ik_ros.sim import demonstrator3d as spatial_demo
from grasp_ik_ros.sim.profiles import PROFILES, HabitProfile

__all__ = ['COLUMNS', 'COUNTS', 'ROBOTS', 'main', 'run', 'run_profile']

ROBOTS = ('scara', 'panda', 'ur5_allegro')
#: (examples, held-out queries drawn) per profile.
COUNTS = {'scara': (50, 60), 'panda': (50, 40), 'ur5_allegro': (40, 24)}
#: ``--quick``: one SCARA profile with these counts.
QUICK_COUNTS = (20, 10)
QUICK_PROFILE = 'scara_reach'
#: Seeds: of the demonstrator's variation, of the examples' objects, of the queries' objects.
DEMO_SEED, RECORD_SEED, QUERY_SEED = 0, 0, 31
#: k_best of the 3-D robots' feasibility search.
ORACLE_K_BEST = 8
#: Direction components smaller than this count as neither side in a side pattern.
SIDE_DEAD_ZONE = 0.3
#: The columns, in order.
COLUMNS = ('imitate', 'majority', 'nearest_copy', 'heuristic', 'hybrid', 'model', 'ceiling')
#: The IK methods among them (their verified answers prove their choices feasible).
IK_METHODS = ('imitate', 'heuristic', 'hybrid', 'nearest_copy')
#: Robots whose IK tree is too deep for the nearest copy's tree fallback: its choice is copied.
CHOICE_COPY_ROBOTS = ('ur5_allegro',)


# ---------------------------------------------------------------------------- robots and data
def make_robot(name: str):
    """The robot of a profile family name."""
    if name == 'scara':
        from grasp_ik_ros.robots.scara.model import RobotModel

        return RobotModel.from_urdf()
    from grasp_ik_ros.robots.urdf.examples import example_robot

    return example_robot(name)


#: Objects of the same class a 3-D profile's demonstrator draws for one it cannot grasp (its budget per slot is four
#: times this, plus four): since the pad-reach rule (b59c969) the UR5 + Allegro grasps about one object in five, and
#: the default 6 (28 tries) ran out on a slot of a UR5 + Allegro profile. (Part of the cache's key: a slot that
#: needed more than 6 draws another object than with the default.)
SPATIAL_REPLACEMENTS = 12


def demonstrator(robot, profile: HabitProfile):
    """The profile's demonstrator."""
    if profile.kind == 'planar':
        return planar_demo.Demonstrator(robot, DEMO_SEED, profile=profile)
    return spatial_demo.Demonstrator3D(robot, DEMO_SEED, profile=profile, replacements=SPATIAL_REPLACEMENTS)


def _code_version(spatial: bool = False) -> str:
    """A hash of the code and the robot files a recording depends on (the cache's key).

    Every module of ``sim/`` and ``core/``, the shared ``robots/*.py`` and the robot family's own (``robots/urdf/``
    for a 3-D robot, ``robots/scara/``), and the shipped descriptions (``urdf/``, ``config/hands/``): a change
    anywhere a demonstrator's grasps may come from records them again (a hand-picked list of modules missed some).
    """
    package = Path(__file__).resolve().parents[1]
    robots = package / 'robots'
    files = [*sorted((package / 'sim').rglob('*.py')), *sorted((package / 'core').rglob('*.py')),
             *sorted(robots.glob('*.py')), *sorted((robots / ('urdf' if spatial else 'scara')).rglob('*.py'))]
    h = hashlib.sha1()
    for path in files:
        h.update(path.relative_to(package).as_posix().encode())
        h.update(path.read_bytes())
    for folder in ('urdf', 'config/hands'):
        try:
            root = share_file(folder)
        except ResourceNotFoundError:  # (an installed package without them: the modules alone)
            continue
        for path in sorted(p for p in root.rglob('*') if p.is_file()):
            h.update(path.relative_to(root).as_posix().encode())
            h.update(path.read_bytes())
    return h.hexdigest()[:10]


def recorded(robot, profile: HabitProfile, counts: tuple[int, int], cache: Path | None) -> dict:
    """The profile's examples and held-out queries as the demonstrator gives them (cached).

    Returns:
        ``{'examples': [...], 'held': [HeldOutQuery, ...], 'seconds': recording time (0 cached),
        'cached': bool}``.
    """
    key = hashlib.sha1(
        repr((profile, counts, DEMO_SEED, RECORD_SEED, QUERY_SEED)
             + ((SPATIAL_REPLACEMENTS,) if profile.kind != 'planar' else ())).encode()
    ).hexdigest()
    path = None if cache is None else cache / f'{profile.name}_{key[:10]}_{_code_version(robot.spatial)}.pkl'
    if path is not None and path.is_file():
        try:
            with path.open('rb') as fh:
                return {**pickle.load(fh), 'seconds': 0.0, 'cached': True}
        except Exception:  # noqa: BLE001 - a broken cache entry is recorded again
            path.unlink(missing_ok=True)
    t0 = time.perf_counter()
    demo = demonstrator(robot, profile)
    examples = demo.record(counts[0], seed=RECORD_SEED, id_prefix=profile.name)
    held = demo.held_out_queries(counts[1], seed=QUERY_SEED)
    data = {'examples': examples, 'held': held}
    if path is not None:
        save_pickle(path, data)
    return {**data, 'seconds': time.perf_counter() - t0, 'cached': False}


def through_bag(examples: list[Example], robot, folder: Path, name: str) -> list[Example]:
    """Write the examples to a rosbag2 bag (no ``extra``) and read them back, as a user's bag."""
    plain = [
        Example(ex.contacts, ex.assignment, dict(ex.joints), ex.source, {}) for ex in examples
    ]
    bag = write_examples(folder / name, plain, storage='mcap', force=True)
    report = load_examples(bag, robot)
    if len(report.examples) != len(examples):
        raise RuntimeError(
            f'{name}: wrote {len(examples)} examples, read back {len(report.examples)}'
        )
    return list(report.examples)


# ---------------------------------------------------------------------------- choices
def _choices(robot, result) -> set[tuple[tuple[int, ...], str]]:
    """(assignment, posture) of a verified answer and of its alternatives."""
    if not getattr(result, 'success', False):
        return set()
    out = {(tuple(int(c) for c in result.assignment), robot.posture(np.asarray(result.positions)))}
    for alt in getattr(result, 'alternatives', None) or ():
        out.add((tuple(int(c) for c in alt['assignment']), str(alt['posture'])))
    return out


def egocentric_directions(points: np.ndarray) -> np.ndarray:
    """``(n, d)`` the contacts' directions from their centroid: towards the object, left, (up)."""
    points = np.asarray(points, dtype=float)
    centre = points.mean(axis=0)
    radial = np.array([centre[0], centre[1]]) / max(float(np.hypot(centre[0], centre[1])), 1e-12)
    left = np.array([-radial[1], radial[0]])
    d = points - centre
    d = d / np.maximum(np.linalg.norm(d, axis=1), 1e-12)[:, None]
    cols = [d[:, :2] @ radial, d[:, :2] @ left]
    if points.shape[1] == 3:
        cols.append(d[:, 2])
    return np.stack(cols, axis=1)


def side_pattern(example: Example) -> tuple:
    """Per finger (in finger order), the signs of its contact's direction seen from the robot."""
    dirs = egocentric_directions(example.contacts.points)[list(example.assignment)]
    signs = np.where(np.abs(dirs) < SIDE_DEAD_ZONE, 0, np.sign(dirs)).astype(int)
    return tuple(tuple(int(v) for v in row) for row in signs)


class Majority:
    """The examples' majority choices (see the module docstring)."""

    def __init__(self, robot, examples: list[Example]):
        """Count the examples' postures and side patterns."""
        q = np.array([ex.joint_vector(robot.joint_names) for ex in examples])
        self.postures = [p for p, _ in Counter(robot.postures_of(q)).most_common()]
        self.pattern = np.array(Counter(side_pattern(ex) for ex in examples).most_common(1)[0][0])

    def posture(self) -> str:
        """The examples' most common posture."""
        return self.postures[0]

    def assignment(self, contacts) -> tuple[int, ...]:
        """The assignment whose contacts' directions agree best with the majority pattern."""
        dirs = egocentric_directions(contacts.points)
        best, score = None, -np.inf
        for a in itertools.permutations(range(contacts.n)):
            s = float(np.sum(self.pattern * dirs[list(a)]))
            if s > score + 1e-12:
                best, score = a, s
        return best


# ---------------------------------------------------------------------------- one profile
def _solvers(robot, db: ExampleDatabase, name: str) -> dict:
    params = SolverParams()
    out = {}
    for mode in ('imitate', 'heuristic', 'hybrid'):
        solver = GraspSolver(robot, db, params.replaced(mode=mode))
        if hasattr(solver, 'prepare'):
            solver.prepare()  # what the node does when it loads examples; not timed
        out[mode] = solver
    n_assign = len(list(itertools.permutations(range(robot.n_fingers))))
    oracle = ('full', 2 * n_assign + 1) if name == 'scara' else ('imitate', ORACLE_K_BEST)
    out['oracle'] = GraspSolver(robot, db, params.replaced(mode=oracle[0], k_best=oracle[1]))
    if hasattr(out['oracle'], 'prepare'):
        out['oracle'].prepare()
    return out


def run_profile(
    name: str,
    robot,
    profile: HabitProfile,
    counts: tuple[int, int],
    cache: Path | None,
    work: Path,
) -> dict:
    """One profile's rows: ``{'posture': {column: [hits, total]}, 'assignment': {...}, ...}``."""
    t0 = time.perf_counter()
    data = recorded(robot, profile, counts, cache)
    examples = through_bag(data['examples'], robot, work, profile.name)
    db = ExampleDatabase(examples, joint_names=robot.joint_names)
    solvers = _solvers(robot, db, name)
    friction = float(getattr(robot, 'friction', DEFAULT_FRICTION))
    nearest = (
        None if name in CHOICE_COPY_ROBOTS else NearestCopyBaseline(robot, db, friction=friction)
    )
    majority = Majority(robot, examples)
    has_model = hasattr(solvers['imitate'], 'preferences')
    queries = []
    for h in data['held']:
        contacts = replace(h.contacts, meta={})
        q = make_query(robot, contacts, h.example, h.object, friction)
        if q.exists:
            queries.append(q)
    rows = {col: {c: [0, 0] for c in COLUMNS} for col in ('posture', 'assignment')}
    times: dict[str, list[float]] = {m: [] for m in (*IK_METHODS, 'model', 'oracle')}
    for q in queries:
        truth_posture = robot.posture(q.q)
        results = {}
        for m in ('imitate', 'heuristic', 'hybrid'):
            results[m] = solvers[m].solve(q.contacts)
            times[m].append(results[m].stats.get('time_ms', float('nan')))
        if nearest is not None:
            results['nearest_copy'] = nearest.solve(q.contacts)
            times['nearest_copy'].append(
                results['nearest_copy'].stats.get('time_ms', float('nan'))
            )
        feasible = {(q.assignment, truth_posture)}
        for res in results.values():
            feasible |= _choices(robot, res)
        if len({p for _a, p in feasible}) < 2 or len({a for a, _p in feasible}) < 2:
            tm = (
                time.perf_counter()
            )  # the exhaustive search, where the answers prove no second choice
            feasible |= _choices(robot, solvers['oracle'].solve(q.contacts))
            times['oracle'].append((time.perf_counter() - tm) * 1e3)
        picks = {
            m: (tuple(res.assignment), robot.posture(np.asarray(res.positions)))
            if res.success
            else (None, None)
            for m, res in results.items()
        }
        if nearest is None:  # the nearest example's choice, copied without IK
            nb = db.nearest(q.contacts, 1)[0]
            picks['nearest_copy'] = (
                tuple(int(c) for c in nb.ordering),
                robot.posture(db.joints[nb.index]),
            )
        postures = {p for _a, p in feasible}
        assignments = {a for a, _p in feasible}
        picks['majority'] = (majority.assignment(q.contacts), majority.posture())
        if has_model:
            tm = time.perf_counter()
            pref = solvers['imitate'].preferences(q.contacts)
            times['model'].append((time.perf_counter() - tm) * 1e3)
            if pref.assignment is not None:
                model_assignment = tuple(int(c) for c in pref.assignment)
            else:  # the model is silent on assignments (the paper's d_F ordering predicts them as well): that one
                model_assignment = tuple(int(c) for c in db.nearest(q.contacts, 1)[0].ordering)
            picks['model'] = (model_assignment, str(pref.posture))
        habit = q.truth.extra.get('habit', {})
        for col, ok, index, truth, key in (
            ('posture', len(postures) >= 2, 1, truth_posture, 'preferred_posture'),
            ('assignment', len(assignments) >= 2, 0, q.assignment, 'preferred_side'),
        ):
            if not ok:
                continue
            for c in COLUMNS:
                rows[col][c][1] += 1
                if c == 'ceiling':
                    rows[col][c][0] += bool(habit.get(key))
                elif c in picks:
                    rows[col][c][0] += picks[c][index] == truth
    if not has_model:
        for col in rows.values():
            col['model'] = None
    return {
        'profile': profile.name,
        'robot': name,
        'held_out': profile.held_out,
        'consistency': profile.consistency,
        'with_classes': profile.with_classes,
        'rule': profile.describe(),
        'note': profile.note,
        'examples': len(examples),
        'queries': len(queries),
        'drawn': counts[1],
        'rows': rows,
        'choice_copy': nearest is None,
        'model': has_model,
        'time_ms': {m: float(np.median(v)) if v else None for m, v in times.items()},
        'oracle_runs': len(times['oracle']),
        'record_seconds': data['seconds'],
        'cached': data['cached'],
        'seconds': time.perf_counter() - t0,
    }


def run(
    robots=ROBOTS, names=None, quick: bool = False, cache: Path | None = None, log=print
) -> dict:
    """Every selected profile of every selected robot: ``{'robots': {name: [rows]}, ...}``."""
    t0 = time.perf_counter()
    out: dict = {'robots': {}, 'quick': bool(quick), 'seeds': [DEMO_SEED, RECORD_SEED, QUERY_SEED]}
    with tempfile.TemporaryDirectory(prefix='grasp_ik_preferences_') as tmp:
        for name in robots:
            chosen = [p for p in PROFILES if p.robot == name and (not names or p.name in names)]
            if quick:
                chosen = [p for p in chosen if p.name == QUICK_PROFILE or names][:1]
            if not chosen:
                continue
            robot = make_robot(name)
            counts = QUICK_COUNTS if quick else COUNTS[name]
            rows = []
            for p in chosen:
                rows.append(run_profile(name, robot, p, counts, cache, Path(tmp)))
                row = rows[-1]
                made = '' if row['cached'] else f' (recorded in {row["record_seconds"]:.0f} s)'
                log(f'  {name} {p.name}: {row["queries"]} queries, {row["seconds"]:.0f} s{made}')
            out['robots'][name] = rows
    out['seconds'] = time.perf_counter() - t0
    return out


def main(argv=None) -> int:
    """Command line (see the module docstring)."""
    from grasp_ik_ros.bench import preferences_report as report

    parser = argparse.ArgumentParser(
        prog='python -m grasp_ik_ros.bench.preferences', description=__doc__.split('\n\n')[0]
    )
    parser.add_argument('--robots', nargs='+', choices=ROBOTS, default=list(ROBOTS))
    parser.add_argument(
        '--profiles',
        nargs='+',
        metavar='NAME',
        choices=[p.name for p in PROFILES],
        help='only these profiles (default: every profile of the robots)',
    )
    parser.add_argument(
        '--quick',
        action='store_true',
        help=f'a smoke run: one SCARA profile ({QUICK_PROFILE} unless --profiles), '
        f'{QUICK_COUNTS[0]} examples, {QUICK_COUNTS[1]} queries',
    )
    parser.add_argument('--out', default='bench_results', help='results folder (preferences.json)')
    parser.add_argument(
        '--cache',
        default=None,
        help='cache of the recordings (default: OUT/cache/preferences; "none": no cache)',
    )
    parser.add_argument('--no-docs', action='store_true', help='do not update docs/benchmarks.md')
    args = parser.parse_args(argv)
    robots = ['scara'] if args.quick and not args.profiles else args.robots
    cache = (
        None
        if args.cache == 'none'
        else Path(args.cache or Path(args.out) / 'cache' / 'preferences')
    )
    print(
        'imitating other demonstrators: habit profiles (bags written and read back; '
        'held-out queries with >= 2 feasible choices)',
        flush=True,
    )
    result = run(robots, args.profiles, args.quick, cache, log=lambda s: print(s, flush=True))
    report.print_result(result)
    if not args.quick:
        report.save(result, Path(args.out), docs=not args.no_docs)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
