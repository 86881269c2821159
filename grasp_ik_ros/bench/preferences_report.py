"""The preference benchmark's tables: printed, saved (JSON) and as a section of docs/benchmarks.md.

:func:`print_result` prints per robot a posture table and an assignment table (one row per
profile, held-out ones marked) and the summary lines; :func:`save` writes
``bench_results/preferences.json`` and puts :func:`markdown_section` into docs/benchmarks.md
between :data:`BEGIN` and :data:`END` (replacing the previous run's; ``python -m
grasp_ik_ros.bench.report``, which writes the rest of that file, keeps it:
:func:`~grasp_ik_ros.bench.markdown.write_docs` appends the section of the saved JSON).
"""

from __future__ import annotations

import json
from pathlib import Path

from grasp_ik_ros.bench.preferences import COLUMNS

#: The markers of the section in docs/benchmarks.md.
BEGIN = '<!-- preferences: begin (python -m grasp_ik_ros.bench.preferences) -->'
END = '<!-- preferences: end -->'
#: The saved results' file name in the results folder.
JSON_NAME = 'preferences.json'
LABELS = {
    'imitate': 'imitate',
    'majority': 'majority',
    'nearest_copy': 'nearest copy',
    'heuristic': 'heuristic',
    'hybrid': 'hybrid',
    'model': 'model (no IK)',
    'ceiling': 'ceiling',
}
ROBOT_NAMES = {'scara': 'SCARA', 'panda': 'Panda', 'ur5_allegro': 'UR5 + Allegro'}


def cell(value) -> str:
    """``count/total pct`` of a ``[hits, total]`` pair; ``n/a`` for None, ``-`` for no query."""
    if value is None:
        return 'n/a'
    hits, total = value
    return f'{hits}/{total} {100.0 * hits / total:.0f}%' if total else '-'


def share(value) -> float | None:
    """The share of a ``[hits, total]`` pair (None: no query, or n/a)."""
    if value is None or not value[1]:
        return None
    return value[0] / value[1]


def summary(rows: list[dict], column: str, only_full: bool = False) -> dict[str, float | None]:
    """Per column, the mean share over the held-out profiles (``only_full``: consistency 1.0)."""
    chosen = [r for r in rows if r['held_out'] and (not only_full or r['consistency'] == 1.0)]
    out = {}
    for c in COLUMNS:
        shares = [share(r['rows'][column][c]) for r in chosen]
        shares = [s for s in shares if s is not None]
        out[c] = sum(shares) / len(shares) if shares else None
    out['profiles'] = len(chosen)
    return out


def _pct(value) -> str:
    return 'n/a' if value is None else f'{100.0 * value:.1f}%'


def _set(row: dict) -> str:
    return 'held-out' if row['held_out'] else 'design'


def print_result(result: dict) -> None:
    """Print every robot's tables and summaries."""
    for name, rows in result['robots'].items():
        first = rows[0]
        copy = (
            " (nearest copy: the nearest example's choice, no IK)" if first['choice_copy'] else ''
        )
        print(
            f'\n{ROBOT_NAMES.get(name, name)}: {first["examples"]} examples a profile (bag '
            f'written and read back), {first["drawn"]} held-out queries drawn{copy}'
        )
        for column in ('posture', 'assignment'):
            print(f'{column} match, queries with >= 2 feasible {column}s:')
            head = f'{"profile":<30}{"set":<10}{"c":>5}' + ''.join(
                f'{LABELS[c]:>14}' for c in COLUMNS
            )
            print(head)
            for r in rows:
                cells = ''.join(f'{cell(r["rows"][column][c]):>14}' for c in COLUMNS)
                print(f'{r["profile"]:<30}{_set(r):<10}{r["consistency"]:>5.2f}{cells}')
            for label, full in (('held-out mean', False), ('held-out, c = 1.0', True)):
                s = summary(rows, column, full)
                print(
                    f'{label + " (" + str(s["profiles"]) + ")":<45}'
                    + ''.join(f'{_pct(s[c]):>14}' for c in COLUMNS)
                )
        times = {
            m: [r['time_ms'][m] for r in rows if r['time_ms'].get(m) is not None]
            for m in ('imitate', 'heuristic', 'hybrid', 'nearest_copy', 'model')
        }
        print(
            'median ms per query (median over profiles): '
            + ', '.join(f'{m} {sorted(v)[len(v) // 2]:.1f}' for m, v in times.items() if v)
        )
        for r in rows:
            print(f'  {r["profile"]}: {r["rule"]}')
    print(f'\ntotal {result["seconds"]:.0f} s')


def markdown_section(result: dict) -> str:
    """The docs/benchmarks.md section of a run (between :data:`BEGIN` and :data:`END`)."""
    lines = [
        BEGIN,
        '',
        '## Imitating other demonstrators (habit profiles)',
        '',
        'Reproduce with `python -m grasp_ik_ros.bench.preferences` (part of `make bench`; '
        f'{_timing(result)}). Each habit profile '
        '(`grasp_ik_ros/sim/profiles.py`) is a simulated demonstrator whose preferred posture and '
        "thumb side are a plain function of the object's class, size, form, place or approach "
        '(or constant), followed with the given consistency; its examples are written to an MCAP '
        'bag and read back. Counted: held-out queries with at least two feasible postures '
        '(assignments) proven by verified IK on their contacts; cells are matches/queries. '
        "*majority*: the examples' most common posture / side pattern, no IK; "
        "*model*: the preference model's own prediction without IK; *ceiling*: how often the "
        'demonstrator itself took its preferred choice on these queries (no strict bound: where '
        "it fell back from its preference, the fallback can be predictable too; the SCARA's "
        'assignment column holds few queries, most contact sets allowing one assignment only). '
        'Held-out profiles were '
        'committed before any solver ran on them and are used for nothing but this report '
        '(see the module docstring of `grasp_ik_ros/bench/preferences.py`).',
    ]
    for name, rows in result['robots'].items():
        for column in ('posture', 'assignment'):
            lines += ['', f'### {ROBOT_NAMES.get(name, name)}: {column} match', '']
            header = ['profile', 'set', 'consistency', *[LABELS[c] for c in COLUMNS]]
            lines += [
                '| ' + ' | '.join(header) + ' |',
                '|' + '|'.join('---' for _ in header) + '|',
            ]
            for r in rows:
                cells = [cell(r['rows'][column][c]) for c in COLUMNS]
                lines.append(
                    '| '
                    + ' | '.join([f'`{r["profile"]}`', _set(r), f'{r["consistency"]:g}', *cells])
                    + ' |'
                )
            for label, full in (('held-out mean', False), ('held-out, consistency 1.0', True)):
                s = summary(rows, column, full)
                lines.append(
                    '| '
                    + ' | '.join(
                        [f'*{label}* ({s["profiles"]})', '', '', *[_pct(s[c]) for c in COLUMNS]]
                    )
                    + ' |'
                )
        if rows[0]['choice_copy']:
            lines += [
                '',
                f"{ROBOT_NAMES.get(name, name)}: the nearest copy is the nearest example's "
                "choice without IK (its tree is too deep for the baseline's fallback).",
            ]
    lines += ['', 'The profiles:', '']
    for rows in result['robots'].values():
        lines += [f'- `{r["profile"]}` ({_set(r)}): {r["rule"]}' for r in rows]
    return '\n'.join([*lines, '', END]) + '\n'


def _timing(result: dict) -> str:
    recorded = sum(
        r.get('record_seconds', 0.0) for rows in result['robots'].values() for r in rows
    )
    how = (
        f'of which {recorded:.0f} s recording examples and queries'
        if recorded
        else 'every recording from the cache'
    )
    return f'{result["seconds"]:.0f} s in this run, {how}'


def saved_section(out: Path) -> str:
    """The section of the results saved in ``out`` ('' when there are none)."""
    path = Path(out) / JSON_NAME
    if not path.is_file():
        return ''
    try:
        return markdown_section(json.loads(path.read_text()))
    except (ValueError, KeyError, TypeError):
        return ''


def put_section(text: str, section: str) -> str:
    """``text`` with its section replaced by ``section`` (appended when it has none)."""
    if BEGIN in text and END in text:
        head, rest = text.split(BEGIN, 1)
        tail = rest.split(END, 1)[1]
        return head.rstrip('\n') + '\n\n' + section.rstrip('\n') + '\n' + tail.lstrip('\n')
    return text.rstrip('\n') + '\n\n' + section


def save(result: dict, out: Path, docs: bool = True) -> None:
    """Write the JSON and, with ``docs``, the section of docs/benchmarks.md."""
    out.mkdir(parents=True, exist_ok=True)
    (out / JSON_NAME).write_text(json.dumps(result, indent=1))
    if docs:
        from grasp_ik_ros.bench.markdown import docs_folder

        path = docs_folder() / 'benchmarks.md'
        if path.is_file():
            path.write_text(put_section(path.read_text(), markdown_section(result)))
