"""Finding 9 of issue 12: ``grasp-ik solve`` and ``show`` on hostile input refuse with one line, never crash.

The CLI runs in this process (``main(argv)``), so a traceback fails the test; the contacts document is
also fuzzed: only errors of the package's hierarchy.
"""

from __future__ import annotations

import json
import subprocess

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from grasp_ik_ros.cli import inputs
from grasp_ik_ros.cli.main import main
from grasp_ik_ros.errors import GraspIKError
from grasp_ik_ros.resources import default_examples_bag

GOOD = {'frame_id': 'base_link', 'points': [[0.44, -0.017, 0.0], [0.41, -0.01, 0.0], [0.416, -0.052, 0.0]],
        'normals': [[0.23, 0.97, 0.0], [0.23, 0.97, 0.0], [-0.14, -0.99, 0.0]]}


def _run(capsys, *argv) -> tuple[int, str]:
    code = main([str(a) for a in argv])
    err = capsys.readouterr().err
    return code, err


def _document(tmp_path, content, name='contacts.json'):
    path = tmp_path / name
    path.write_bytes(content if isinstance(content, bytes) else json.dumps(content).encode())
    return path


@pytest.mark.parametrize('count', [20_000, 1_000_000])
def test_many_points_are_refused_before_any_work(tmp_path, capsys, monkeypatch, count):
    many = ', '.join(['[0.5, 0.25, 0.0]'] * count)
    doc = _document(tmp_path, f'{{"points": [{many}], "normals": [{many}]}}'.encode())
    checked = []  # before any work: no coordinate is checked, no contact set is made (no wall-clock bound)
    number = inputs._number
    monkeypatch.setattr(inputs, '_number', lambda v: checked.append(v) or number(v))
    monkeypatch.setattr('grasp_ik_ros.core.contacts.ContactSet.create',
                        classmethod(lambda *a, **k: pytest.fail('a contact set was made')))
    code, err = _run(capsys, 'solve', '--contacts', doc)
    assert code == 1 and f'"points" has {count} entries; at most 64 are read' in err
    assert err.count('\n') == 1 and not checked


@pytest.mark.parametrize('content, needle', [
    (b'{"points": "\xff\xfe"}', 'is not UTF-8 text'),
    (b'[' * 100_000 + b']' * 100_000, 'nested too deeply'),
    (b'{"points": [1, 2', 'is not valid JSON'),
    (dict(GOOD, stamp='abc'), '"stamp" must be a number of seconds >= 0, got "abc"'),
    (dict(GOOD, stamp=-1), '"stamp" must be a number'),
    (dict(GOOD, frame_id=5), '"frame_id" must be a string'),
    (dict(GOOD, contours=[[0, 0]]), 'contours: unknown key "contours" (did you mean "contour"?)'),
    (dict(GOOD, points=[[0, 0, 0], [1, 'a', 0], [2, 0, 0]]), '"points"[1] must be a point'),
    (dict(GOOD, points=[[0, 0, 0], [1, 10 ** 400, 0], [2, 0, 0]]), '"points"[1] must be a point'),
    ([1, 2, 3], 'a contacts document is a JSON object'),
])
def test_bad_documents_are_refused_in_one_line(tmp_path, capsys, content, needle):
    code, err = _run(capsys, 'solve', '--contacts', _document(tmp_path, content))
    assert code == 1 and needle in err and err.count('\n') == 1, err


def test_a_good_document_still_solves(tmp_path, capsys):
    code = main(['solve', '--contacts', str(_document(tmp_path, GOOD))])
    assert code in (0, 3), capsys.readouterr()


@pytest.mark.parametrize('args, needle', [
    (['--out', '{tmp}/a.xyz'], 'the suffix picks the format'),
    (['--out', '{tmp}/no_suffix'], 'the suffix picks the format'),
    (['--out', '{tmp}'], 'is a folder'),
    (['--out', '{tmp}/a.png', '--dpi', '100000'], '--dpi in 10..600'),
    (['--out', '{tmp}/a.png', '--index', *map(str, range(10_000))], 'one picture draws at most 100'),
    (['--out', '{tmp}/a.png', '--dpi', '600', '--index', *map(str, range(40))], 'megapixels'),
])
def test_show_refuses_before_reading_the_bag(tmp_path, capsys, args, needle):
    args = [a.replace('{tmp}', str(tmp_path)) for a in args]
    code, err = _run(capsys, 'show', tmp_path / 'no_such_bag', *args)
    assert code == 1 and needle in err and err.count('\n') == 1, err
    assert not list(tmp_path.iterdir())  # the bag is never read: it does not exist, and the error is not about it


def test_show_into_a_read_only_folder_fails_in_one_line_and_leaves_nothing(tmp_path, capsys):
    out = tmp_path / 'pictures'
    out.mkdir()
    lock, unlock = (['chattr', '+i', str(out)], ['chattr', '-i', str(out)])
    if subprocess.run(lock, capture_output=True).returncode != 0:
        pytest.skip('chattr +i does not work here')
    try:
        code, err = _run(capsys, 'show', default_examples_bag(), '--out', out / 'a.png')
    finally:
        subprocess.run(unlock, check=True)
    assert code == 1 and f'cannot write {out / "a.png"}' in err and err.count('\n') == 1, err
    assert not list(out.iterdir())


def test_show_writes_where_it_says(tmp_path, capsys):
    code = main(['show', str(default_examples_bag()), '--out', str(tmp_path / 'one.svg')])
    assert code == 0 and f'wrote {tmp_path / "one.svg"} ' in capsys.readouterr().out
    assert [p.name for p in tmp_path.iterdir()] == ['one.svg']


JSON = st.recursive(st.one_of(st.none(), st.booleans(), st.floats(), st.integers(), st.text(max_size=8)),
                    lambda children: st.lists(children, max_size=5) | st.dictionaries(
                        st.sampled_from([*inputs.KEYS, 'x']), children, max_size=6), max_leaves=30)
POINT = st.lists(st.one_of(st.floats(), st.integers(-10, 10), st.text(max_size=2)), min_size=0, max_size=4)
NEAR_DOCUMENTS = st.fixed_dictionaries({'points': st.lists(POINT, max_size=5), 'normals': st.lists(POINT, max_size=5)},
                                       optional={'contour': st.lists(POINT, max_size=6), 'com': POINT,
                                                 'stamp': st.one_of(st.floats(), st.text(max_size=3)),
                                                 'frame_id': st.one_of(st.text(max_size=5), st.integers())})


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.one_of(JSON, NEAR_DOCUMENTS))
def test_any_json_document_gives_a_contact_set_or_our_error(data):
    try:
        contacts = inputs.contacts_from_document(data, 'fuzz.json')
    except GraspIKError:
        return
    assert contacts.n <= 64


@settings(max_examples=100, deadline=None)
@given(st.binary(max_size=200))
def test_any_bytes_give_a_contact_set_or_our_error(raw):
    try:
        inputs.contacts_from_document(inputs.parse_document(raw.decode('utf-8', errors='replace')), 'fuzz.json')
    except GraspIKError:
        pass
