"""The habit-profile benchmark (issue 22): --quick on one SCARA profile, every column, the docs."""

import copy
import json

from grasp_ik_ros.bench import preferences, preferences_report
from grasp_ik_ros.sim.profiles import profiles_for


def test_quick_runs_one_scara_profile_and_prints_every_column(capsys, tmp_path):
    assert (
        preferences.main(['--quick', '--cache', str(tmp_path / 'cache'), '--out', str(tmp_path)])
        == 0
    )
    out = capsys.readouterr().out
    assert preferences.QUICK_PROFILE in out and 'SCARA' in out and 'Panda' not in out
    for label in preferences_report.LABELS.values():
        assert out.count(label) >= 2, label  # in the posture and the assignment table
    table = [line for line in out.splitlines() if line.startswith(preferences.QUICK_PROFILE + ' ')]
    assert len(table) == 2 and all('design' in line for line in table)
    for line in table:
        cells = line.split()[3:]
        assert len(cells) == 2 * len(preferences.COLUMNS) or 'n/a' in cells  # count/total pct
    assert 'held-out mean' in out and 'total' in out
    assert not (tmp_path / preferences_report.JSON_NAME).exists()  # a smoke run saves nothing
    assert any((tmp_path / 'cache').iterdir())  # the recording is cached


def test_the_tables_say_n_a_without_a_model_and_the_docs_keep_the_section(tmp_path):
    rows = {c: [1, 2] for c in preferences.COLUMNS}
    row = {
        'profile': 'p',
        'robot': 'scara',
        'held_out': True,
        'consistency': 1.0,
        'rule': 'r',
        'examples': 3,
        'drawn': 2,
        'choice_copy': False,
        'time_ms': {'imitate': 1.0},
        'rows': {'posture': dict(rows, model=None), 'assignment': dict(rows, model=None)},
    }
    other = copy.deepcopy(row)
    other.update(profile='q', consistency=0.8)
    other['rows']['posture']['imitate'] = [2, 2]
    result = {'robots': {'scara': [row, other]}, 'seconds': 1.0}
    text = preferences_report.markdown_section(result)
    assert text.startswith(preferences_report.BEGIN) and text.rstrip().endswith(
        preferences_report.END
    )
    assert 'n/a' in text and '1/2 50%' in text
    assert preferences_report.summary([row, other], 'posture')['imitate'] == 0.75
    assert preferences_report.summary([row, other], 'posture', only_full=True)['imitate'] == 0.5
    doc = preferences_report.put_section('# Benchmarks\n\nold\n', text)
    again = preferences_report.put_section(doc, text.replace('1/2 50%', '2/2 100%'))
    assert again.count(preferences_report.BEGIN) == 1 and '2/2 100%' in again and 'old' in again
    (tmp_path / preferences_report.JSON_NAME).write_text(json.dumps(result))
    assert preferences_report.saved_section(tmp_path) == text


def test_every_robot_has_held_out_and_design_profiles():
    for robot in preferences.ROBOTS:
        assert profiles_for(robot, held_out=True) and profiles_for(robot, held_out=False)
