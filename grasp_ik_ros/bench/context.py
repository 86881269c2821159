"""What every benchmark section shares: the robot, the examples, the held-out queries, the solver.

A :class:`BenchContext` is made once per run; the sections (``sections_*.py``) read it and keep
what several of them reuse (the tree modes' answers on the held-out queries, the pool of
recorded examples) in its caches.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from grasp_ik_ros.bench.machine import machine_info, repository_root
from grasp_ik_ros.bench.methods import DEFAULT_MODE, TREE_MODES
from grasp_ik_ros.bench.profiles import PAPER_SECONDS, PROFILES
from grasp_ik_ros.core.config import SolverParams
from grasp_ik_ros.core.database import ExampleDatabase
from grasp_ik_ros.core.example import Example
from grasp_ik_ros.core.robot import JointKind, Robot
from grasp_ik_ros.core.solver import GraspSolver
from grasp_ik_ros.evaluation.imitation import Evaluation, data_source, evaluate, summarize
from grasp_ik_ros.robots.scara.model import RobotModel


def urdf_variants() -> dict[int, Path]:
    """Finger count -> URDF of the shipped robot and its 4- and 5-finger variants (those present)."""
    from grasp_ik_ros.resources import default_robot_description

    base = Path(default_robot_description())
    out = {3: base}
    for n in (4, 5):
        path = base.with_name(f'{base.stem}_{n}f.urdf')
        if path.is_file():
            out[n] = path
    return out


def robot_facts(robot: Robot) -> dict:
    """What the report says about the robot: joints, hierarchy, the top joint and its unit, postures."""
    top = robot.hierarchy[0]
    kind = robot.joints[robot.index(top)].kind
    return {'robot': robot.name, 'joint_names': list(robot.joint_names), 'hierarchy': list(robot.hierarchy),
            'top_joint': top, 'top_joint_unit': 'm' if kind is JointKind.PRISMATIC else 'rad',
            'postures': list(robot.postures), 'fingers': robot.n_fingers}


class BenchContext:
    """The state of one benchmark run (see the module docstring).

    Args:
        profile: ``'quick'`` or ``'full'`` (:data:`~grasp_ik_ros.bench.profiles.PROFILES`).
        out: results folder (the demonstrator's recordings are cached under ``out/cache``).
        source: data source override ('auto', 'demonstrator', 'synthetic').
        log: print progress.
        cfg: profile values to override (tests use a tiny profile).
    """

    def __init__(self, profile: str = 'quick', out: str | Path = 'bench_results', source: str | None = None,
                 log: bool = True, cfg: dict | None = None):
        """Set up the robot, the data and the default solver."""
        self.t_start = time.perf_counter()
        self.profile = profile
        self.cfg = {**PROFILES[profile], **(cfg or {})}
        self.out = Path(out)
        self.out.mkdir(parents=True, exist_ok=True)
        self.log_enabled = log
        self.robot = RobotModel.from_urdf()
        self.source_choice = source
        self.source = data_source(self.robot, self.out, source)
        self.results: dict = {'profile': profile, 'machine': machine_info(), 'paper_seconds': PAPER_SECONDS,
                              'default_mode': DEFAULT_MODE, 'sections': {}, 'notes': []}
        self._mode_evals: dict[str, Evaluation] | None = None
        self._pool: list[Example] = []
        self._prepare_data()

    def log(self, msg: str) -> None:
        """Progress line with the elapsed time."""
        if self.log_enabled:
            print(f'[{time.perf_counter() - self.t_start:7.1f} s] {msg}', flush=True)

    def note(self, msg: str) -> None:
        """A note the report prints under its header."""
        self.results['notes'].append(msg)

    def _prepare_data(self) -> None:
        t0 = time.perf_counter()
        self.examples, origin = self._default_examples()
        self.db = ExampleDatabase(self.examples, joint_names=self.robot.joint_names)
        self.params = SolverParams(resolution=20, examples_count=5)
        self.solver = GraspSolver(self.robot, self.db, self.params)
        self.queries = self.source.queries(self.cfg['queries'], seed=1000)
        classes = sorted({q.object_class for q in self.queries if q.object_class})
        self.results['data'] = {
            'source': self.source.name, 'examples': len(self.examples), 'examples_origin': origin,
            'queries': len(self.queries), 'queries_with_valid_truth': int(sum(q.exists for q in self.queries)),
            'query_classes': classes, **robot_facts(self.robot), 'seconds': time.perf_counter() - t0,
        }
        bad = [q.problems for q in self.queries if not q.exists]
        if bad:
            self.note(f'{len(bad)} of {len(self.queries)} demonstrator answers fail the validity check themselves '
                      f'(first: {bad[0][:2]}); they are kept, and success_when_exists leaves them out')
        self.log(f'data: {self.source.name}, {len(self.examples)} examples ({origin}), {len(self.queries)} queries')

    def _default_examples(self) -> tuple[list[Example], str]:
        """The shipped default bag when present (and the source is not forced synthetic), else 50 examples."""
        if self.source.name != 'synthetic':
            try:
                from grasp_ik_ros.bags import reader as bags
                from grasp_ik_ros.resources import default_examples_bag

                path = Path(default_examples_bag())
                report = bags.load_examples(path, self.robot)
                if report.examples:
                    try:
                        shown = path.resolve().relative_to(repository_root())
                    except ValueError:
                        shown = path
                    return list(report.examples), f'bag {shown}'
            except Exception as exc:  # noqa: BLE001 - any problem with the shipped bag: fall back and say so
                self.note(f'default examples bag not used ({type(exc).__name__}: {exc}); '
                          f'50 examples from the {self.source.name} source instead')
        return self.source.examples(50, seed=0), f'{self.source.name} (50, seed 0)'

    def solver_with(self, **changes) -> GraspSolver:
        """The default solver (R = 20, T = 5, the default mode) with some parameters changed."""
        return self.solver.with_params(**changes) if changes else self.solver

    def mode_evaluations(self) -> dict[str, Evaluation]:
        """Every tree mode on the held-out queries (the default first), each after one warm-up solve.

        Then ``timing_rounds`` more passes of every mode (the modes' order rotated per pass, each
        query solved once per pass): each answer's time (its record's and its ``stats['time_ms']``)
        is the median of its solves, so that every mode's time is measured over the same stretches
        of a noisy machine. The answers scored are the first pass's (the later ones are the same).
        """
        if self._mode_evals is None:
            self._mode_evals = {}
            for mode in TREE_MODES:
                solver = self.solver_with(mode=mode)
                solver.solve(self.queries[0].contacts)  # warm-up (imports, caches)
                self._mode_evals[mode] = evaluate(self.robot, solver.solve, self.queries, mode, keep_results=True)
            rounds = int(self.cfg.get('timing_rounds') or 0)
            times = {m: [[rec['time_ms']] for rec in ev.records] for m, ev in self._mode_evals.items()}
            for r in range(rounds):
                for mode in TREE_MODES[r % len(TREE_MODES):] + TREE_MODES[:r % len(TREE_MODES)]:
                    solve = self.solver_with(mode=mode).solve
                    for per, q in zip(times[mode], self.queries):
                        per.append(float(solve(q.contacts).stats.get('time_ms', float('nan'))))
            for mode, ev in self._mode_evals.items():
                for rec, res, per in zip(ev.records, ev.results, times[mode]):
                    rec['time_ms'] = float(np.median(per))
                    res.stats['time_ms'] = rec['time_ms']
                ev.summary = summarize(ev.records)
        return self._mode_evals

    def pool(self, count: int) -> list[Example]:
        """``count`` recorded examples of the data source (seed 1), beyond the default ones."""
        if len(self._pool) < count:
            self._pool = self.source.examples(count, seed=1)
        return self._pool[:count]
