"""One rule for optional inputs, in the CLI (issue 24, item 2): an unusable contour or com is ignored, not the file.

``grasp-ik solve`` on a document whose contour has no area, a NaN, crossing edges, a vertex off the
plane, passes far from the contacts, or is given to a 3-D robot, or whose ``com`` is not a finite
point: the answer is that of the contacts alone, its JSON says which input was ignored and why,
and standard error has one warning line per ignored input. The document is refused only for the
faults of its contacts.
"""

from __future__ import annotations

import json

import pytest

from grasp_ik_ros.cli import inputs
from grasp_ik_ros.cli.main import main
from grasp_ik_ros.core.contacts import IGNORED
from grasp_ik_ros.errors import InvalidContactsError

GOOD = {'frame_id': 'base_link', 'points': [[0.44, -0.017, 0.0], [0.41, -0.01, 0.0], [0.416, -0.052, 0.0]],
        'normals': [[0.23, 0.97, 0.0], [0.23, 0.97, 0.0], [-0.14, -0.99, 0.0]]}
#: An outline through the three contacts (they are on it).
AROUND = [[0.41, -0.01], [0.416, -0.052], [0.45, -0.05], [0.44, -0.017]]

CONTOURS = {
    'no area': ([[0.0, 0.0], [0.1, 0.1], [0.2, 0.2]], 'encloses no area'),
    'a NaN': ([AROUND[0], [float('nan'), -0.06], *AROUND[2:]], 'NaN'),
    'crossing edges': ([AROUND[i] for i in (0, 2, 1, 3)], 'cross'),
    'off the plane': ([[*p, 0.3 if i == 1 else 0.0] for i, p in enumerate(AROUND)], 'off the plane'),
    'far from the contacts': ([[x + 1.0, y] for x, y in AROUND], 'from the contour (at most 0.005 m)'),
    'not a list of points': ('abc', 'must be a list of points'),
}
COMS = {'NaN': [float('nan'), 0.0], 'a string': 'abc', 'four numbers': [1, 2, 3, 4]}


def _solve(tmp_path, capsys, document, *extra) -> tuple[int, dict, str]:
    path = tmp_path / 'contacts.json'
    path.write_text(json.dumps(document))  # NaN is written as NaN, which Python's JSON reads
    code = main(['solve', '--contacts', str(path), '--json', *extra])
    out = capsys.readouterr()
    return code, json.loads(out.out), out.err


@pytest.fixture
def alone(tmp_path, capsys):
    code, answer, _ = _solve(tmp_path, capsys, GOOD)
    return code, answer


def _same_answer(answer: dict, reference: dict) -> None:
    for key in ('success', 'assignment', 'joints', 'posture'):
        assert answer.get(key) == reference.get(key), (key, answer, reference)


@pytest.mark.parametrize('case', list(CONTOURS))
def test_an_unusable_contour_is_ignored_with_its_reason_and_the_contacts_solved_alone(tmp_path, capsys, alone,
                                                                                       case):
    contour, reason = CONTOURS[case]
    code, answer, err = _solve(tmp_path, capsys, dict(GOOD, contour=contour))
    assert code == alone[0]
    assert answer['contour'].startswith(IGNORED) and reason in answer['contour'], answer['contour']
    _same_answer(answer, alone[1])
    lines = [line for line in err.splitlines() if line.startswith('warning: the contour is ignored')]
    assert len(lines) == 1 and reason in lines[0], err


@pytest.mark.parametrize('case', list(COMS))
def test_an_unusable_com_is_ignored_and_the_contour_centroid_taken(tmp_path, capsys, case):
    code, with_contour, _ = _solve(tmp_path, capsys, dict(GOOD, contour=AROUND))
    assert with_contour['contour'].startswith('used')
    code_bad, answer, err = _solve(tmp_path, capsys, dict(GOOD, contour=AROUND, com=COMS[case]))
    assert code_bad == code and answer['com'].startswith(IGNORED) and '"com" must be a finite point' in answer['com']
    _same_answer(answer, with_contour)  # the contour is used, and its centroid is the centre of mass
    assert sum(line.startswith('warning: the centre of mass is ignored') for line in err.splitlines()) == 1, err


def test_a_usable_contour_and_com_are_used_and_said_so():
    contacts = inputs.contacts_from_document(dict(GOOD, contour=AROUND, com=[0.43, -0.03]))
    assert contacts.contour is not None and contacts.meta['contour'].startswith('used (4 vertices)')
    assert contacts.com.tolist() == [0.43, -0.03] and contacts.meta['com'] == 'used (given)'


def test_a_contour_given_to_a_3d_robot_is_ignored(tmp_path, capsys):
    from grasp_ik_ros.robots.urdf.examples import example_robot

    robot = example_robot('panda')
    document = {'frame_id': robot.base_frame, 'points': [[0.5, 0.03, 0.3], [0.5, -0.03, 0.3]],
                'normals': [[0, 1, 0], [0, -1, 0]], 'contour': AROUND}
    contacts = inputs.contacts_from_document(document, robot=robot)
    assert contacts.contour is None and contacts.meta['contour'].startswith(IGNORED)
    assert 'a spatial contact set takes none' in contacts.meta['contour']


@pytest.mark.parametrize('points, needle', [
    ([[0.44, -0.017, 0.0], [0.44, -0.017, 0.0], [0.416, -0.052, 0.0]], 'coincide'),
    ([[0.44, -0.017, 0.5], [0.41, -0.01, 0.0], [0.416, -0.052, 0.0]], 'off the plane'),
])
def test_the_contacts_are_still_refused_for_their_own_faults(points, needle):
    with pytest.raises(InvalidContactsError, match=needle):
        inputs.contacts_from_document(dict(GOOD, points=points, contour=AROUND))
