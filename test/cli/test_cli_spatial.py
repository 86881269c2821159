"""``grasp-ik solve`` for any robot: a URDF and a hand description, one set or a JSONL batch, cold start.

The Panda set from the files and a URDF without a hand run the real command in its own process; the other
runs go through main() in the test process (the same code, no interpreter start-up and imports per run).
"""

import json
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest

from grasp_ik_ros.cli.main import main
from grasp_ik_ros.robots.loading import load_robot
from grasp_ik_ros.robots.urdf.examples import example_files
from grasp_ik_ros.sim.random_grasps import random_grasp

URDF, HAND = example_files('panda')
ROBOT = load_robot(URDF, HAND)


def solve(*args):
    return subprocess.run([sys.executable, '-m', 'grasp_ik_ros.cli.main', 'solve', *map(str, args)],
                          capture_output=True, text=True, timeout=120)


def in_process(capsys, *args):
    """``grasp-ik solve ARGS`` through main() in this process (no interpreter start-up): its status and output."""
    capsys.readouterr()
    code = main(['solve', *map(str, args)])
    out = capsys.readouterr()
    return SimpleNamespace(returncode=code, stdout=out.out, stderr=out.err)


def contact_documents(count, seed):
    rng = np.random.default_rng(seed)
    docs = []
    for _ in range(count):
        _, contacts = random_grasp(ROBOT, rng)
        doc = contacts.to_dict()
        doc.pop('com', None)
        docs.append(doc)
    return docs


def check_answer(answer, doc):
    assert answer['success'], answer['reason']
    q = ROBOT.vector(answer['joints'])
    from grasp_ik_ros.core.contacts import ContactSet

    cs = ContactSet.from_dict(doc, spatial=True)
    assert not ROBOT.violations(q, cs, answer['assignment'], tol=1e-6)
    assert answer['max_error'] < 1e-6
    assert set(answer['joints']) == set(ROBOT.joint_names)  # actuated joints only: no mimic joint
    assert 'panda_finger_joint2' not in answer['joints']


@pytest.fixture(scope='module')
def by_files(tmp_path_factory):
    """One Panda contact set solved by the real command from the URDF and hand files: (document, path, run)."""
    doc = contact_documents(1, seed=13)[0]
    path = tmp_path_factory.mktemp('panda_one') / 'q.json'
    path.write_text(json.dumps(doc))
    return doc, path, solve('--robot', URDF, '--hand', HAND, '--contacts', path, '--json')


def test_one_panda_contact_set_imitates_the_shipped_panda_examples(by_files):
    doc, _path, out = by_files
    assert out.returncode == 0, out.stderr
    answer = json.loads(out.stdout)
    check_answer(answer, doc)
    # no --examples: the shipped bag of this robot (examples/panda_examples), not a cold start
    assert not answer['stats'].get('cold_start') and answer['example']['id'].startswith('panda_examples:')
    assert 'cold start' not in out.stderr


def test_solve_takes_an_example_robots_name_as_record_and_show_do(by_files, capsys):
    """``--robot panda`` is example-robot-data's Panda with config/hands/panda.yaml: the same answer as the files."""
    doc, path, files_run = by_files
    by_name = in_process(capsys, '--robot', 'panda', '--contacts', path, '--json')
    assert by_name.returncode == 0 == files_run.returncode, by_name.stderr + files_run.stderr
    named, filed = json.loads(by_name.stdout), json.loads(files_run.stdout)
    check_answer(named, doc)
    assert named['joints'] == filed['joints'] and named['assignment'] == filed['assignment']
    unknown = in_process(capsys, '--robot', 'no_such_robot', '--contacts', path)
    assert unknown.returncode != 0 and 'no_such_robot' in unknown.stderr


def test_a_jsonl_batch_answers_one_line_per_set(tmp_path, capsys):
    docs = contact_documents(3, seed=12)
    path = tmp_path / 'sets.jsonl'
    lines = [json.dumps(d) for d in docs] + ['', '{"points": [[0, 0, 0]], "normals": [[1, 0, 0]]}', 'not json']
    path.write_text('\n'.join(lines) + '\n')
    out = in_process(capsys, '--robot', URDF, '--hand', HAND, '--contacts', path)
    answers = [json.loads(line) for line in out.stdout.splitlines()]
    assert [a['line'] for a in answers] == [1, 2, 3, 5, 6]
    for answer, doc in zip(answers[:3], docs):
        check_answer(answer, doc)
    assert not answers[3]['success'] and '2 fingers' in answers[3]['reason']
    assert not answers[4]['success'] and 'not valid JSON' in answers[4]['reason']
    assert 'sets.jsonl:6' in answers[4]['reason']
    assert out.returncode == 3  # some set unsolved


def test_a_urdf_without_a_hand_description_is_refused_with_what_to_do(tmp_path):
    path = tmp_path / 'q.json'
    path.write_text(json.dumps(contact_documents(1, seed=13)[0]))
    out = solve('--robot', URDF, '--contacts', path)
    assert out.returncode == 1
    assert 'not a planar SCARA' in out.stderr and 'hand description' in out.stderr and 'Traceback' not in out.stderr


def test_a_shape_in_the_contacts_document_is_used_or_ignored_with_the_reason(tmp_path, capsys):
    doc = contact_documents(1, seed=13)[0]
    centre = np.mean(doc['points'], axis=0)
    radius = float(np.linalg.norm(np.array(doc['points'][0]) - centre))
    sphere = {'sphere': {'radius': radius, 'pose': {'position': centre.tolist()}}}
    lines = [dict(doc, shape=sphere),
             dict(doc, shape={'vertices': [[0, 0, 0], [1, 0, 0], [0, 1, 0]], 'faces': [[0, 1, 2]]}),
             dict(doc, shape=dict(sphere, frame_id='world')),
             dict(doc, shape={'sphere': {'radius': radius, 'pose': {'position': (centre + 0.1).tolist()}}})]
    path = tmp_path / 'shapes.jsonl'
    path.write_text('\n'.join(json.dumps(d) for d in lines) + '\n')
    out = in_process(capsys, '--robot', URDF, '--hand', HAND, '--contacts', path)
    assert out.returncode == 0, out.stderr
    answers = [json.loads(line) for line in out.stdout.splitlines()]
    for answer in answers:
        check_answer(answer, doc)
    assert answers[0]['shape'].startswith('used (')
    assert answers[1]['shape'].startswith('ignored, the contacts are solved alone: ')
    assert 'at least 4' in answers[1]['shape']
    assert 'frame "world"' in answers[2]['shape'] and 'from the surface of the shape' in answers[3]['shape']
    single = tmp_path / 'bad.json'
    single.write_text(json.dumps(lines[2]))
    out = in_process(capsys, '--robot', URDF, '--hand', HAND, '--contacts', single, '--json')
    assert out.returncode == 0 and 'warning: the shape is ignored' in out.stderr
    assert 'frame "world"' in json.loads(out.stdout)['shape']
