"""The benchmark run on a tiny profile: every section, same queries per table, the markdown and the docs."""

import json
from pathlib import Path

import pytest

from grasp_ik_ros.bench import markdown, report
from grasp_ik_ros.bench.labels import label
from grasp_ik_ros.bench.methods import DEFAULT_MODE, PAPER_MODES, TREE_MODES, ordered
from grasp_ik_ros.core.config import SolverParams

TINY = {
    'queries': 3, 'baseline_queries': 2, 'dls_seeds': 1, 'alpha': [0.5], 'T': [1, 5],
    'R': [5, 10], 'sweep_queries': 2, 'examples': [10, 20], 'db_sizes': [20, 200], 'db_queries': 2,
    'finger_queries': 2, 'finger_examples': 5, 'finger_source': 'synthetic', 'tree_R': [5], 'tree_queries': 2,
    'node_requests': 2, 'loo_examples': 4, 'multi_queries': 60, 'multi_variant_queries': 10,
}
SECTIONS = [s for s in report.SECTIONS if s != 'node']
IMITATION_SECTIONS = ('baselines', 'leave_one_out', 'multi_assignment')


@pytest.fixture(scope='module')
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp('bench')
    bench = report.Bench('quick', out, docs=False, source='synthetic', log=False, cfg=TINY)
    bench.run(SECTIONS)
    return out, json.loads((out / 'results.json').read_text())


@pytest.mark.slow
def test_every_section_runs_and_every_plot_is_drawn(run):
    out, res = run
    assert res['machine']['nproc'] and res['machine']['numpy'] and res['machine']['cpu_model'] is not None
    assert set(SECTIONS) <= set(res['sections'])
    assert {k: v.get('error') for k, v in res['sections'].items() if 'error' in v} == {}
    for png in markdown.DOC_PLOTS:
        assert (out / png).stat().st_size > 1000, png


def test_every_method_of_a_table_answered_the_same_queries(run):
    _, res = run
    for name in ('modes', *IMITATION_SECTIONS):
        sec = res['sections'][name]
        methods = sec.get('methods') or sec['imitation']
        ids = sec['query_ids']
        assert ids and len(set(ids)) == len(ids), name
        assert {m: s['queries'] for m, s in methods.items()} == {m: len(ids) for m in methods}, name
        assert set(TREE_MODES) <= set(methods), name
    assert set(res['sections']['baselines']['methods']) == set(res['sections']['multi_assignment']['methods'])


def test_leave_one_out_and_multi_assignment_say_what_they_selected(run):
    _, res = run
    loo = res['sections']['leave_one_out']
    assert loo['queries'] == TINY['loo_examples'] and loo['database_size'] == res['data']['examples'] - 1
    assert len(loo['query_ids']) == loo['queries']
    multi = res['sections']['multi_assignment']
    assert multi['considered'] == TINY['multi_queries'] and multi['selected'] == len(multi['query_ids']) > 0
    assert all(int(k) >= 2 for k in multi['feasible_counts'])
    assert sum(multi['feasible_counts'].values()) == multi['selected']
    assert multi['variant']['considered'] == TINY['multi_variant_queries']


def test_the_markdown_names_the_default_and_lists_it_first(run):
    _, res = run
    md = markdown.render_markdown(res)
    default = f'**{label(DEFAULT_MODE)}**'
    assert DEFAULT_MODE == SolverParams().mode.value and '(default)' in label(DEFAULT_MODE)
    assert f'default search mode is **{DEFAULT_MODE}**' in md
    for title in ('## Speed', '## Imitation of the demonstrator', '## Leave-one-out', '## Multi-assignment'):
        table = md.split(title, 1)[1]
        first_row = next(line for line in table.splitlines() if line.startswith('| ') and '---' not in line
                         and not line.startswith('| method') and not line.startswith('| mode'))
        assert first_row.startswith(f'| {default} |'), title
    assert f'## Where {DEFAULT_MODE} (the default) wins, and where it loses' in md
    for mode in PAPER_MODES:
        assert f'| {label(mode)} |' in md
    assert '| nearest copy |' in md


def test_column_names_follow_the_robot(run):
    """The top joint's column is read from the run's robot facts; no joint name is written in the report."""
    _, res = run
    assert f'| {res["data"]["top_joint"]} err. ({res["data"]["top_joint_unit"]}), median |' in \
        markdown.render_markdown(res)
    other = json.loads(json.dumps(res))
    other['data'].update(top_joint='wrist_pitch', top_joint_unit='m', postures=['left', 'right'])
    md = markdown.render_markdown(other)
    imitation = md.split('## Imitation of the demonstrator')[1].split('## Where')[0]
    assert '| wrist pitch err. (m), median |' in imitation and 'abduction' not in imitation
    assert '(left, right)' in imitation and '| posture |' in imitation


def test_write_docs_finds_the_repository_docs(run, tmp_path, repo_root):
    out, res = run
    assert markdown.docs_folder() == repo_root / 'docs'
    assert (markdown.docs_folder() / 'benchmarks.md').is_file()
    docs = tmp_path / 'docs'
    docs.mkdir()
    written = markdown.write_docs(res, out, docs)
    assert written['markdown'] == 'docs/benchmarks.md' and (docs / 'benchmarks.md').read_text().startswith('# Bench')
    assert sorted(p.name for p in (docs / 'images').iterdir()) == sorted(markdown.DOC_PLOTS)
    assert 'skipped' in markdown.write_docs(res, out, tmp_path / 'absent')


@pytest.mark.slow
def test_main_runs_a_subset_and_exits_zero(tmp_path, monkeypatch):
    monkeypatch.setitem(report.PROFILES, 'quick', {**report.PROFILES['quick'], **TINY})
    assert report.main(['--out', str(tmp_path), '--no-docs', '--quiet', '--source', 'synthetic',
                        '--sections', 'timing', 'modes']) == 0
    res = json.loads((tmp_path / 'results.json').read_text())
    assert list(res['sections']) == ['timing', 'modes']
    assert list(res['sections']['timing']['modes']) == list(TREE_MODES)


def test_methods_are_ordered_default_first():
    assert ordered(['nearest_copy', 'full', 'hybrid', DEFAULT_MODE, 'heuristic']) == [
        DEFAULT_MODE, *PAPER_MODES, 'nearest_copy']


def test_bench_modules_read_in_one_sitting():
    folder = Path(report.__file__).parent
    sizes = {p.name: len(p.read_text().splitlines()) for p in folder.glob('*.py')}
    assert max(sizes.values()) <= 600, sizes
