"""``grasp-ik solve`` on descriptions over the limits, misplaced keys, and the notes of its plain output.

Issue 24 item 3: a URDF of 20 000 joints made ``grasp-ik solve`` allocate 3 GB (a dense mimic matrix, then an
11.9 GiB scatter) and end in a MemoryError traceback; now one line names the limit. Issue 25 item 5: a shape's
misplaced ``"pose"`` was dropped without a word; the plain output left out the answer's notes.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from description_limits import chain_urdf, hand_yaml, over_limit_urdf

from grasp_ik_ros.cli.main import main
from grasp_ik_ros.core.shapes import MAX_TRIANGLES, Shape
from grasp_ik_ros.robots.loading import load_robot
from grasp_ik_ros.robots.urdf.description import MAX_URDF_BYTES, MAX_URDF_JOINTS, MAX_URDF_LINKS
from grasp_ik_ros.robots.urdf.examples import example_files
from grasp_ik_ros.robots.urdf.hand import MAX_FINGERS
from grasp_ik_ros.sim.random_grasps import random_grasp

SCARA_SET = {'frame_id': 'base_link', 'points': [[0.44, -0.017, 0.0], [0.41, -0.01, 0.0], [0.416, -0.052, 0.0]],
             'normals': [[0.23, 0.97, 0.0], [0.23, 0.97, 0.0], [-0.14, -0.99, 0.0]]}

#: Runs ``grasp-ik solve`` in a fresh process and writes its peak resident memory (kB) to argv[1].
PEAK = f"""
import sys
sys.path.insert(0, {str(Path(__file__).resolve().parents[1])!r})
from description_limits import peak_kb
from grasp_ik_ros.cli.main import main
code = main(sys.argv[2:])
open(sys.argv[1], 'w').write(str(peak_kb()))
sys.exit(code)
"""


def solve(tmp_path, *args, peak: bool = False):
    """``grasp-ik solve ARGS`` in a subprocess: (exit status, stdout, stderr, peak kB or None)."""
    out_file = tmp_path / 'peak.txt'
    head = ['-c', PEAK, str(out_file)] if peak else ['-m', 'grasp_ik_ros.cli.main']
    out = subprocess.run([sys.executable, *head, 'solve', *map(str, args)], capture_output=True, text=True,
                         timeout=300)
    return out.returncode, out.stdout, out.stderr, int(out_file.read_text()) if peak else None


def in_process(capsys, *args):
    """``grasp-ik solve ARGS`` through main() in this process (no interpreter start-up): (status, stdout, stderr)."""
    capsys.readouterr()
    code = main(['solve', *map(str, args)])
    out = capsys.readouterr()
    return code, out.out, out.err


def document(tmp_path, doc, name='contacts.json'):
    path = tmp_path / name
    path.write_text(json.dumps(doc))
    return path


def test_a_20000_joint_urdf_is_refused_in_one_line_in_bounded_memory(tmp_path):
    joints = 20_000
    urdf = tmp_path / 'big.urdf'
    urdf.write_text(chain_urdf(joints))
    hand = tmp_path / 'hand.yaml'
    hand.write_text(hand_yaml([f'l{joints}', f'l{joints - 1}']))
    contacts = document(tmp_path, {'points': [[0, 0, 1], [0, 0, 0.9]], 'normals': [[1, 0, 0], [1, 0, 0]]})
    code, _out, err, peak_kb = solve(tmp_path, '--robot', urdf, '--hand', hand, '--contacts', contacts, peak=True)
    assert code == 1 and err.count('\n') == 1 and 'Traceback' not in err, err
    assert f'{joints} <joint> elements, more than the {MAX_URDF_JOINTS} accepted (MAX_URDF_JOINTS' in err
    # the code before allocated a 3.2 GB mimic matrix, then failed on an 11.9 GiB one; refused now at the parse
    assert peak_kb < 1_000_000, peak_kb


@pytest.mark.parametrize('what', ['links', 'bytes'])
def test_a_urdf_over_the_link_or_byte_limit_is_refused_in_one_line(tmp_path, what):
    urdf = tmp_path / 'over.urdf'
    urdf.write_text(over_limit_urdf(what))
    hand = tmp_path / 'hand.yaml'
    hand.write_text(hand_yaml(['l3']))
    code, _out, err, _ = solve(tmp_path, '--robot', urdf, '--hand', hand, '--contacts', document(tmp_path, SCARA_SET))
    assert code == 1 and err.count('\n') == 1, err
    assert (f'more than the {MAX_URDF_LINKS} accepted (MAX_URDF_LINKS' if what == 'links' else
            f'more than the {MAX_URDF_BYTES} read (MAX_URDF_BYTES') in err, err


def test_a_hand_over_the_finger_limit_is_refused_in_one_line(tmp_path):
    urdf = tmp_path / 'chain.urdf'
    urdf.write_text(chain_urdf(12))
    hand = tmp_path / 'hand.yaml'
    hand.write_text(hand_yaml([f'l{i}' for i in range(1, MAX_FINGERS + 2)]))
    code, _out, err, _ = solve(tmp_path, '--robot', urdf, '--hand', hand, '--contacts',
                               document(tmp_path, SCARA_SET))
    assert code == 1 and err.count('\n') == 1, err
    assert f'more than the {MAX_FINGERS} accepted (MAX_FINGERS' in err


@pytest.mark.parametrize('key, needle', [
    ('box', 'box: "box" belongs inside "shape", not in a contacts document'),
    ('pose', 'pose: "pose" belongs inside the shape\'s primitive'),
    ('contours', 'contours: unknown key "contours" (did you mean "contour"?); valid in a contacts document: '
                 'frame_id, points, normals'),
])
def test_a_misplaced_key_at_the_top_level_says_where_it_belongs(tmp_path, key, needle):
    code, _out, err, _ = solve(tmp_path, '--contacts', document(tmp_path, dict(SCARA_SET, **{key: {}})))
    assert code == 1 and err.count('\n') == 1 and needle in err, err


def test_the_plain_output_prints_the_answers_notes(tmp_path):
    code, out, err, _ = solve(tmp_path, '--contacts', document(tmp_path, SCARA_SET), '-T', 100_000)
    assert code == 0, err
    lines = out.splitlines()
    assert lines[0].startswith('solved: ')
    notes = [line for line in lines if line.startswith('note: ')]
    assert len(notes) == 1 and notes[0].startswith('note: T (examples_count) = 100000 is larger than the '), out


PANDA_URDF, PANDA_HAND = example_files('panda')


@pytest.fixture(scope='module')
def panda_set():
    _, contacts = random_grasp(load_robot(PANDA_URDF, PANDA_HAND), np.random.default_rng(11))
    doc = contacts.to_dict()
    doc.pop('com', None)
    centre = contacts.points.mean(axis=0)
    return doc, centre, float(np.linalg.norm(contacts.points[0] - centre))


def test_a_pose_beside_the_box_is_named_and_the_plain_output_notes_the_shape_ignored(tmp_path, panda_set, capsys):
    doc, centre, radius = panda_set
    shape = {'sphere': {'radius': radius}, 'pose': {'position': centre.tolist()}}  # pose beside, not inside
    code, out, err = in_process(capsys, '--robot', 'panda', '--contacts', document(tmp_path, dict(doc, shape=shape)))
    assert code == 0, err
    assert 'shape.pose: "pose" belongs inside "sphere", not in "shape"' in err
    assert 'from the surface' not in err  # the distance is not blamed
    notes = [line for line in out.splitlines() if line.startswith('note: ')]
    assert any(n.startswith('note: shape ignored') and 'belongs inside "sphere"' in n for n in notes), out


def test_a_mesh_over_the_triangle_limit_is_ignored_naming_the_limit(tmp_path, panda_set, capsys):
    doc, centre, radius = panda_set
    sphere = Shape.sphere(radius, frame_id=doc['frame_id'])
    faces = np.tile(sphere.faces, (MAX_TRIANGLES // len(sphere.faces) + 1, 1))  # one more than the limit, or so
    mesh = {'vertices': (sphere.vertices + centre).tolist(), 'faces': faces.tolist()}
    code, _out, err = in_process(capsys, '--robot', 'panda', '--contacts', document(tmp_path, dict(doc, shape=mesh)),
                                 '--json')
    assert code == 0, err
    message = f'the shape has {len(faces)} triangles; at most {MAX_TRIANGLES} are accepted (MAX_TRIANGLES)'
    assert message in err and err.count(message) == 1
    assert message in json.loads(_out)['shape']


def test_the_peak_memory_measure_is_the_childs_own():
    """``peak_kb`` of a child started from this (here made larger) process is the child's, not this one's."""
    ballast = np.ones(40_000_000)  # 320 MB resident here
    code = (f'import sys; sys.path.insert(0, {str(Path(__file__).resolve().parents[1])!r}); '
            'from description_limits import peak_kb; print(peak_kb())')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert int(out.stdout) < 200_000 < ballast.nbytes // 1024
