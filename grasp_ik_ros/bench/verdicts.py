"""The report's verdicts: where the default mode wins and loses, written from a run's numbers.

Every column of the held-out, leave-one-out and multi-assignment tables where a paper mode or a
baseline beats the default is named, with the query-by-query counts behind it
(:func:`~grasp_ik_ros.evaluation.comparison.head_to_head`) and the reason; then the analysis of
the paper's hybrid mode and the posture that motivated the default.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from grasp_ik_ros.bench.labels import label, top_joint
from grasp_ik_ros.bench.methods import DEFAULT_MODE, NEAREST_COPY, PAPER_CHOICE, PAPER_MODES, ordered
from grasp_ik_ros.bench.plots import methods_table, section_ok
from grasp_ik_ros.bench.sections_parameters import ROBOT_HIERARCHY

#: A median time counts as faster only when it is lower by more than this share (timing noise).
TIME_TOLERANCE = 0.05


def fmt(value, pattern: str = '{:.2f}', none: str = '–') -> str:
    """A number in a pattern, ``none`` for a missing or non-finite value."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return none
    return pattern.format(value)


def pct(value) -> str:
    """A rate in [0, 1] as a whole percentage."""
    return fmt(None if value is None else 100 * value, '{:.0f} %')


@dataclass(frozen=True)
class Column:
    """A compared column: summary key, its name, whether higher is better, its number format."""

    key: str
    name: str
    higher: bool
    pattern: str

    def show(self, value) -> str:
        """The value as the tables write it."""
        return pct(value) if self.pattern == '%' else fmt(value, self.pattern)

    def beats(self, ours, theirs) -> bool:
        """True when ``theirs`` is strictly better (times: by more than :data:`TIME_TOLERANCE`)."""
        if ours is None or theirs is None:
            return False
        slack = TIME_TOLERANCE * abs(ours) if self.key == 'time_ms_median' else 1e-9
        return theirs > ours + slack if self.higher else theirs < ours - slack


def columns(data: dict) -> tuple[Column, ...]:
    """The columns of the imitation tables, in their order."""
    return (Column('success_when_exists', 'success', True, '%'),
            Column('assignment_match', 'assignment match', True, '%'),
            Column('posture_match', 'posture match', True, '%'),
            Column('top_joint_error_median', f'{top_joint(data)} error', False, '{:.4f}'),
            Column('joint_distance_median', 'joint distance', False, '{:.4f}'),
            Column('time_ms_median', 'time', False, '{:.2f} ms'))


@dataclass(frozen=True)
class Benchmark:
    """One imitation benchmark of a run: its name, method -> summary, queries, head-to-head counts."""

    name: str
    table: dict
    queries: int
    against_default: dict


def benchmarks(results: dict) -> list[Benchmark]:
    """The imitation benchmarks that ran (held-out, leave-one-out, multi-assignment)."""
    secs = results['sections']
    out = []
    table = methods_table(results)
    if table:
        base = secs.get('baselines', {})
        out.append(Benchmark('held-out', table, base.get('queries', secs.get('modes', {}).get('queries', 0)),
                             base.get('against_default', {})))
    for key, name in (('leave_one_out', 'leave-one-out'), ('multi_assignment', 'multi-assignment')):
        sec = secs.get(key, {})
        if section_ok(secs, key) and sec.get('methods'):
            out.append(Benchmark(name, {n: sec['methods'][n] for n in ordered(sec['methods'])},
                                 sec.get('queries', sec.get('selected', 0)), sec.get('against_default', {})))
    return out


def _mechanism(name: str, column: Column, data: dict, speed: str) -> str:
    """How the method answers, in the terms that explain its lead on one column."""
    if column.key == 'time_ms_median':
        if name in PAPER_MODES:
            return (f'{DEFAULT_MODE} scores every leaf below the first joint level (e.g. both arm postures) '
                    "against every one of the T examples where the paper's lazy modes follow one descent, so it "
                    'evaluates more leaves')
        return 'it does less work per query'
    if name == 'full':
        if column.key == 'posture_match':
            return (f"there the leaf of least total cost had the demonstrator's posture while the preference model, "
                    f"which {DEFAULT_MODE}'s posture term follows, found the other one more probable")
        return ('both score the same leaves against every one of the T examples; where their answers differ, '
                f"{DEFAULT_MODE}'s posture term moved its answer to the posture the preference model found most "
                "probable, and "
                f"there the full search's leaf of least total cost had its {top_joint(data)} nearer the "
                f"demonstrator's{speed}")
    if name in PAPER_MODES:
        if column.key == 'posture_match':
            return ("there the value nearest the kept example at the posture-deciding level was right and the "
                    "preference model's most probable posture was not")
        if column.key == 'assignment_match':
            return f'its single greedy descent kept an assignment that {DEFAULT_MODE} ranked below another'
        return (f'{DEFAULT_MODE} ranks its leaves by total cost plus the posture term, and the leaf it ranked '
                f"first lies farther from the demonstrator's joints than the one this mode's greedy descent reached")
    if name == NEAREST_COPY:
        return ("it copies the single nearest example's assignment and joints and keeps the valid answer closest to "
                'them; where the nearest example is a grasp of the same kind, one close example beats the T '
                'examples the tree weighs')
    if name.startswith('dls'):
        if column.key in ('posture_match', 'assignment_match'):
            return ("seeded at the nearest example's joints, DLS stays in that example's posture and assignment, "
                    'which were right there')
        return 'DLS keeps the valid run closest in joint space to the nearest example, which minimizes that directly'
    return 'see its row'


def queries(count: int) -> str:
    """``'1 query'``, ``'3 queries'``."""
    return f'{count} {"query" if count == 1 else "queries"}'


def _evidence(column: Column, h2h: dict, default_label: str = DEFAULT_MODE) -> str:
    """The query-by-query counts behind a lead on one column ('' when there are none)."""
    if not h2h:
        return ''
    if column.key == 'posture_match':
        return (f' (it matched the posture on {queries(h2h["posture_only_other"])} where {default_label} did not, '
                f'{default_label} on {h2h["posture_only_reference"]} where it did not)')
    if column.key == 'assignment_match':
        return (f' (it chose the demonstrator\'s assignment on {queries(h2h["assignment_only_other"])} where '
                f'{default_label} did not, {default_label} on {h2h["assignment_only_reference"]})')
    if column.key == 'success_when_exists':
        return f' (it solved {queries(h2h["only_other_solved"])} {default_label} did not)'
    if column.key == 'joint_distance_median':
        return (f' (closer on {h2h["closer"]} of the {h2h["both_solved"]} queries both solved, farther on '
                f'{h2h["farther"]}; {h2h["closer_same_outcome"]} of the closer ones with the same posture and '
                'assignment outcome, i.e. the same kind of grasp, nearer)')
    if column.key == 'top_joint_error_median':
        return f' (lower on {h2h["top_closer"]} of {h2h["both_solved"]} queries)'
    if column.key == 'time_ms_median':
        return f' (faster on {h2h["faster"]} of {h2h["queries"]} queries)'
    return ''


def where_we_lose(results: dict) -> list[str]:
    """Bullets: every (benchmark, method) with a column that beats the default, with counts and reasons."""
    data = results.get('data', {})
    out = []
    for bench in benchmarks(results):
        ours = bench.table.get(DEFAULT_MODE)
        if not ours:
            continue
        for name, theirs in bench.table.items():
            if name == DEFAULT_MODE:
                continue
            lost = [c for c in columns(data) if c.beats(ours.get(c.key), theirs.get(c.key))]
            if not lost:
                continue
            ratio = (theirs['time_ms_median'] / ours['time_ms_median']
                     if theirs.get('time_ms_median') and ours.get('time_ms_median') else None)
            speed = f', at {fmt(ratio, "{:.1f}")}x the time' if ratio and ratio > 1 else ''
            by_reason: dict[str, list[str]] = {}
            for c in lost:
                by_reason.setdefault(_mechanism(name, c, data, speed), []).append(
                    f'{c.name} {c.show(theirs.get(c.key))} against {c.show(ours.get(c.key))}'
                    f'{_evidence(c, bench.against_default.get(name, {}))}')
            parts = [f'{"; ".join(cols)}. Why: {why}.' for why, cols in by_reason.items()]
            out.append(f'- {bench.name} ({bench.queries} queries), **{label(name)}**: ' + ' '.join(parts))
    return out


def where_we_win(results: dict) -> list[str]:
    """Per benchmark, the default's numbers and the columns where no other method beats it."""
    data = results.get('data', {})
    out = []
    for bench in benchmarks(results):
        ours = bench.table.get(DEFAULT_MODE)
        if not ours:
            continue
        best = [c.name for c in columns(data)
                if not any(c.beats(ours.get(c.key), s.get(c.key)) for n, s in bench.table.items()
                           if n != DEFAULT_MODE)]
        values = ', '.join(f'{c.name} {c.show(ours.get(c.key))}' for c in columns(data))
        out.append(f'- {bench.name} ({bench.queries} queries): {values}. '
                   + (f'Best or tied best of the {len(bench.table)} methods on {", ".join(best)}.' if best
                      else 'Not the best on any column.'))
    return out


def hybrid_analysis(results: dict) -> list[str]:
    """The paper's hybrid mode and the posture: what motivated the default mode (from the numbers)."""
    secs = results['sections']
    tables = [b for b in benchmarks(results) if PAPER_CHOICE in b.table and DEFAULT_MODE in b.table]
    if not tables:
        return []

    def rate(bench: Benchmark, mode: str):
        return bench.table.get(mode, {}).get('posture_match')

    rates = '; '.join(f'{b.name}: hybrid {pct(rate(b, PAPER_CHOICE))}, full {pct(rate(b, "full"))}, '
                      f'{DEFAULT_MODE} {pct(rate(b, DEFAULT_MODE))}' for b in tables)
    lower = [b.name for b in tables if (rate(b, PAPER_CHOICE) or 0) < (rate(b, DEFAULT_MODE) or 0)]
    text = (f"Posture match of the paper's choice against the full search and {DEFAULT_MODE}: {rates}. "
            + (f'Hybrid matches the posture less often than {DEFAULT_MODE} on the {", ".join(lower)} '
               f'queries. ' if lower else f'Hybrid matches the posture at least as often as {DEFAULT_MODE}. '))
    hier = secs.get('sweeps', {}).get('hierarchy') or {}
    joint, above = hier.get('posture_joint'), hier.get('above')
    if joint and above:
        text += (f"In the robot's hierarchy ({', '.join(results['data'].get('hierarchy', []))}) the posture is "
                 f"decided at the {above} level, by the {above} value nearest the kept example's, before {joint} "
                 f'(the joint whose value alone separates the examples\' postures, {pct(hier.get("separation"))} of '
                 f'them) is compared; the {above} value of a posture also depends on where the object lies in the '
                 'workspace, so it is a weak proxy for the posture. ')
        rows = {(r['hierarchy'], r['mode']): r for r in hier.get('rows', [])}
        swapped, paper = rows.get((hier.get('variant'), PAPER_CHOICE)), rows.get((ROBOT_HIERARCHY, PAPER_CHOICE))
        if swapped and paper:
            text += (f"Putting {joint} before {above} changes hybrid's posture match from "
                     f'{pct(paper["posture_match"])} to {pct(swapped["posture_match"])} on the sweep queries '
                     '(Joint hierarchy, below). ')
    text += (f"{DEFAULT_MODE} keeps the robot's hierarchy and instead scores every leaf below the first joint "
             "level's values (both postures) against every one of the T examples, as the full search does, adds a "
             "posture term from the preference model learnt from the examples (posture_weight (1 - P / max P)), "
             'and verifies the answers lazily in cost order.')
    plain = secs.get('modes', {}).get('without_posture_term')
    if plain and plain.get('summary'):
        text += (f' Without its posture term (posture_weight 0) it matches the posture on '
                 f'{pct(plain["summary"]["posture_match"])} of the held-out queries; the term changed '
                 f'{plain["changed"]} of the {plain["queries"]} answers.')
    return ["### Why a new default: the paper's hybrid mode and the posture", '', text]


def verdicts(results: dict) -> list[str]:
    """The verdict section (markdown lines)."""
    if not benchmarks(results):
        return []
    out = [f'## Where {DEFAULT_MODE} (the default) wins, and where it loses', '',
           'Against every paper mode and baseline, on the three imitation benchmarks above. A column is lost '
           f'when another method is strictly better there (a median time only when more than '
           f'{TIME_TOLERANCE:.0%} lower).', '']
    out += where_we_win(results)
    lost = where_we_lose(results)
    out += ['', f'Every column where another method beats {DEFAULT_MODE}:', '']
    out += lost or [f'- none: {DEFAULT_MODE} is at least as good as every other method on every column.']
    out += ['', *hybrid_analysis(results)]
    return out
