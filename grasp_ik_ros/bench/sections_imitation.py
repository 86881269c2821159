"""Imitation sections: the tree modes and the baselines on held-out, leave-one-out and multi-assignment queries.

``modes``             every tree mode on the held-out queries; the paper's lazy modes and the
                      default against the full search (agreement, cost gap, speed ratio).
``baselines``         the DLS and nearest-copy baselines on the same held-out queries.
``leave_one_out``     each default example solved from the others, by the tree modes, the
                      nearest copy and DLS seeded from the example.
``multi_assignment``  held-out queries with at least two feasible finger assignments, every
                      method's assignment match there; the same count on a URDF variant.
"""

from __future__ import annotations

import collections
import time

import numpy as np

from grasp_ik_ros.bench.context import BenchContext, urdf_variants
from grasp_ik_ros.bench.machine import percentile
from grasp_ik_ros.bench.methods import (
    DEFAULT_MODE,
    NEAREST_COPY,
    PAPER_CHOICE,
    PAPER_MODES,
    TREE_MODES,
    baselines,
    dls_from_example,
    ordered,
    solve_factories,
)
from grasp_ik_ros.core.solver import GraspSolver
from grasp_ik_ros.evaluation.comparison import (
    answered_the_same,
    evaluate_folds,
    head_to_head,
    leave_one_out,
    multi_assignment,
)
from grasp_ik_ros.evaluation.imitation import Evaluation, data_source, evaluate, summarize
from grasp_ik_ros.robots.scara.model import RobotModel


def _optimality(ev: Evaluation, full: Evaluation) -> dict:
    """A mode's answers against the full search's on the same queries (costs without a posture term)."""
    same_a, same_q, gaps, rel, ratios, both = [], [], [], [], [], 0
    for a, b in zip(ev.results, full.results):
        if not (a.success and b.success):
            continue
        both += 1
        cost = a.cost - a.cost_terms.get('posture', 0.0)
        same_a.append(a.assignment == b.assignment)
        same_q.append(a.assignment == b.assignment and np.allclose(a.positions, b.positions, atol=1e-9))
        gaps.append(cost - b.cost)
        rel.append((cost - b.cost) / b.cost if b.cost > 0 else 0.0)
        ratios.append(b.stats['time_ms'] / a.stats['time_ms'] if a.stats['time_ms'] > 0 else None)
    t_mode = np.median([r.stats['time_ms'] for r in ev.results])
    t_full = np.median([r.stats['time_ms'] for r in full.results])
    return {
        'compared': both, 'assignment_agreement': float(np.mean(same_a)) if same_a else None,
        'solution_agreement': float(np.mean(same_q)) if same_q else None,
        'optimal_share': float(np.mean(np.array(gaps) <= 1e-12)) if gaps else None,
        'cost_gap_median': percentile(gaps, 50), 'cost_gap_max': float(np.max(gaps)) if gaps else None,
        'cost_gap_rel_median': percentile(rel, 50), 'cost_gap_rel_max': float(np.max(rel)) if rel else None,
        'negative_gaps': int(sum(g < -1e-12 for g in gaps)),
        'speedup_median_of_ratios': percentile(ratios, 50),
        'speedup_ratio_of_medians': float(t_full / t_mode) if t_mode > 0 else None,
        'nodes_median': float(np.median([r.stats.get('nodes', 0) for r in ev.results])),
        'full_nodes_median': float(np.median([r.stats.get('nodes', 0) for r in full.results])),
    }


def against_default(evs: dict[str, Evaluation]) -> dict[str, dict]:
    """Every other method against the default mode, query by query (:func:`head_to_head`)."""
    return {name: head_to_head(evs[DEFAULT_MODE], ev) for name, ev in evs.items() if name != DEFAULT_MODE}


def _without_posture_term(bench: BenchContext, ev: Evaluation) -> dict:
    """The default mode with ``posture_weight = 0``: how often the posture term changed the answer."""
    solver = bench.solver_with(mode=DEFAULT_MODE, posture_weight=0.0)
    plain = evaluate(bench.robot, solver.solve, bench.queries, f'{DEFAULT_MODE}, posture_weight 0', keep_results=True)
    changed = sum(a.success != b.success or a.assignment != b.assignment
                  or not np.allclose(a.positions, b.positions, atol=1e-12)
                  for a, b in zip(ev.results, plain.results))
    return {'changed': int(changed), 'queries': len(ev.results), 'summary': plain.summary,
            'head_to_head': head_to_head(ev, plain)}


def section_modes(bench: BenchContext) -> dict:
    """Imitation per tree mode, and each lazy mode's optimality against the full search.

    The default mode's cost includes its posture term; the comparison leaves it out, so every
    mode is measured on the cost the full search minimizes.
    """
    evs = bench.mode_evaluations()
    full = evs['full']
    return {'queries': len(full.records), 'query_ids': answered_the_same(evs),
            'imitation': {m: ev.summary for m, ev in evs.items()},
            'optimality': {m: _optimality(evs[m], full) for m in TREE_MODES if m != 'full'},
            'without_posture_term': _without_posture_term(bench, evs[DEFAULT_MODE])}


def _baseline_details(name: str, results: list) -> dict:
    stats = [r.stats for r in results]
    det = {}
    if name.startswith('dls'):
        for key in ('runs', 'converged', 'valid', 'converged_invalid', 'valid_assignments',
                    'valid_from_example', 'valid_from_random', 'iterations_median'):
            det[f'{key}_median'] = percentile([s.get(key) for s in stats], 50)
        runs = sum(s.get('runs', 0) for s in stats)
        conv = sum(s.get('converged', 0) for s in stats)
        det['converged_share'] = conv / runs if runs else None
        det['valid_share'] = sum(s.get('valid', 0) for s in stats) / runs if runs else None
        det['invalid_among_converged'] = (sum(s.get('converged_invalid', 0) for s in stats) / conv
                                          if conv else None)
    if name == NEAREST_COPY:
        stages = [str(s.get('stage')) for s in stats]
        det['stages'] = {st: stages.count(st) for st in sorted(set(stages))}
        det['copied_assignment'] = float(np.mean([bool(s.get('copied_assignment')) for s in stats]))
    return det


def section_baselines(bench: BenchContext) -> dict:
    """The DLS and nearest-copy baselines next to the tree modes, on the same held-out queries.

    The tree modes' answers are those of the ``modes`` section on the same (first) queries.
    """
    evs = bench.mode_evaluations()
    n = min(bench.cfg['baseline_queries'], len(evs[DEFAULT_MODE].records))
    queries = bench.queries[:n]
    k = bench.cfg['dls_seeds']
    out = {'queries': n, 'dls_seeds': k, 'methods': {}, 'details': {}}
    answered = {}
    for mode in TREE_MODES:
        ev = evs[mode]
        answered[mode] = Evaluation(mode, ev.records[:n], ev.results[:n], summarize(ev.records[:n]))
        out['methods'][mode] = answered[mode].summary
    for name, method in baselines(bench.robot, bench.db, k).items():
        ev = evaluate(bench.robot, method.solve, queries, name, keep_results=True)
        answered[name] = ev
        out['methods'][name] = ev.summary
        out['details'][name] = _baseline_details(name, ev.results)
        bench.log(f'  {name}: success {ev.summary["success_rate"]}, '
                  f'assignment {ev.summary["assignment_match"]}, {ev.summary["time_ms_median"]:.1f} ms')
    out['query_ids'] = answered_the_same(answered)
    out['against_default'] = against_default(answered)
    return out


def loo_methods(dls_seeds: int) -> list[str]:
    """The tree modes, the nearest copy and DLS seeded from the example, in table order."""
    return ordered([*TREE_MODES, NEAREST_COPY, dls_from_example(dls_seeds)])


def section_leave_one_out(bench: BenchContext) -> dict:
    """Each default example solved from the other ones (contacts shuffled, seed 0), per method."""
    folds = leave_one_out(bench.robot, bench.examples, seed=0, count=bench.cfg.get('loo_examples'))
    k = bench.cfg['dls_seeds']
    evs = {}
    for name, factory in solve_factories(bench.robot, bench.params, k, loo_methods(k)).items():
        evs[name] = evaluate_folds(bench.robot, factory, folds, name)
        s = evs[name].summary
        bench.log(f'  {name}: posture {s["posture_match"]}, assignment {s["assignment_match"]}, '
                  f'{s["time_ms_median"]:.1f} ms')
    nearest_same = [bench.robot.posture(f.database.joints[f.database.nearest(f.query.contacts, 1)[0].index])
                    == bench.robot.posture(f.query.q) for f in folds]
    preferred = [f.query.truth.extra.get('preferred_posture') for f in folds]
    known = [bool(p) for p in preferred if p is not None]
    return {'queries': len(folds), 'database_size': len(folds[0].database) if folds else 0,
            'nearest_example_posture': float(np.mean(nearest_same)) if folds else None,
            'demonstrator_preferred_posture': float(np.mean(known)) if known else None,
            'examples_origin': bench.results['data'].get('examples_origin'), 'dls_seeds': k,
            'query_ids': answered_the_same(evs), 'methods': {n: ev.summary for n, ev in evs.items()},
            'against_default': against_default(evs)}


def _variant_count(bench: BenchContext) -> dict:
    """How many queries of a URDF variant (more fingers) have a choice of assignment, and what it costs."""
    fingers = bench.cfg.get('multi_variant_fingers')
    count = bench.cfg.get('multi_variant_queries') or 0
    variants = urdf_variants()
    if not count or fingers not in variants:
        return {'skipped': f'no {fingers}-finger variant' if count else 'not in this profile'}
    robot = RobotModel.from_urdf(variants[fingers])
    choice = 'synthetic' if bench.source_choice == 'synthetic' else bench.cfg['multi_variant_source']
    src = data_source(robot, bench.out, choice)
    t0 = time.perf_counter()
    queries = src.queries(count, seed=bench.cfg['multi_seed'])
    data_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    picked = multi_assignment(queries, GraspSolver(robot, None, bench.params.replaced(mode=PAPER_CHOICE)).solve)
    return {'fingers': robot.n_fingers, 'urdf': variants[fingers].name, 'data': src.name,
            'considered': picked.considered, 'selected': len(picked.queries),
            'data_seconds': data_s, 'recorded_seconds': sum(getattr(src, 'record_seconds', {}).values()),
            'select_seconds': time.perf_counter() - t0}


def section_multi_assignment(bench: BenchContext) -> dict:
    """Held-out queries with >= 2 feasible finger assignments: every method's assignment match there.

    The candidates are drawn with their own seed (``multi_seed``); the paper's choice (which
    decides every assignment's feasibility, where the default prunes) selects them by its
    ``stats['feasible_assignments']``. The tree modes and the baselines then answer exactly the
    selected queries.
    """
    t0 = time.perf_counter()
    candidates = bench.source.queries(bench.cfg['multi_queries'], seed=bench.cfg['multi_seed'])
    data_s = time.perf_counter() - t0
    picked = multi_assignment(candidates, bench.solver_with(mode=PAPER_CHOICE).solve)
    queries = list(picked.queries)
    out = {'considered': picked.considered, 'selected': len(queries), 'seed': bench.cfg['multi_seed'],
           'feasible_counts': dict(collections.Counter(picked.feasible)), 'data_seconds': data_s,
           'classes': dict(collections.Counter(q.object_class for q in queries)),
           'truth_assignments': len({q.assignment for q in queries}), 'methods': {}}
    if not queries:
        out['variant'] = _variant_count(bench)
        return out
    evs = {}
    for mode in TREE_MODES:
        evs[mode] = evaluate(bench.robot, bench.solver_with(mode=mode).solve, queries, mode)
    for name, method in baselines(bench.robot, bench.db, bench.cfg['dls_seeds']).items():
        evs[name] = evaluate(bench.robot, method.solve, queries, name)
    out['query_ids'] = answered_the_same(evs)
    out['methods'] = {n: ev.summary for n, ev in evs.items()}
    out['against_default'] = against_default(evs)
    for name in (DEFAULT_MODE, *PAPER_MODES):
        bench.log(f'  {name}: assignment {out["methods"][name]["assignment_match"]}')
    out['variant'] = _variant_count(bench)
    return out
