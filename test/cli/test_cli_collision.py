"""``grasp-ik solve`` with obstacles, ``--srdf`` and ``--package-dir``: the collision check from the command line."""

import json
from types import SimpleNamespace

import numpy as np

from grasp_ik_ros.cli.main import main
from grasp_ik_ros.robots.urdf.examples import example_robot
from grasp_ik_ros.sim.demonstrator3d import Demonstrator3D


def solve(capsys, *args):
    """``grasp-ik solve ARGS`` through main() in this process (no interpreter start-up): its status and output."""
    capsys.readouterr()
    code = main(['solve', *map(str, args)])
    out = capsys.readouterr()
    return SimpleNamespace(returncode=code, stdout=out.out, stderr=out.err)


def held_out_document(seed=1):
    robot = example_robot('panda')
    h = Demonstrator3D(robot, seed=0).held_out_queries(1, seed=seed)[0]
    doc = h.contacts.to_dict()
    doc.pop('com', None)
    doc['shape'] = h.contacts.shape.to_dict()
    lo, hi = h.object.table.bounds
    centre = (0.5 * (lo + hi)).tolist()
    doc['obstacles'] = [{'box': {'size': (hi - lo).tolist(), 'pose': {'position': centre}}},
                        {'sphere': {'radius': -1}}]
    return doc, h


def test_obstacles_in_the_document_are_checked_and_a_bad_one_is_said(tmp_path, capsys):
    doc, _h = held_out_document()
    path = tmp_path / 'q.json'
    path.write_text(json.dumps(doc))
    out = solve(capsys, '--robot', 'panda', '--contacts', path, '--json')
    assert 'warning: obstacle 1 ignored:' in out.stderr and out.stderr.count('obstacle 1') == 1, out.stderr
    answer = json.loads(out.stdout)
    assert answer['obstacles'].startswith('obstacle 1 ignored:')
    if answer['success']:
        report = answer['stats']['collision']
        assert report['collisions'] == [] and report['clearance_m'] > -1e-3 and ' / ' in report['pair']
    else:
        assert 'inside' in answer['reason'] or 'collide' in answer['reason']
    # a wall over the grasp: every candidate collides, the reason names the pair
    centre = np.mean(doc['points'], axis=0)
    doc['obstacles'] = [{'box': {'size': [0.6, 0.6, 0.6], 'pose': {'position': (centre + [0, 0, 0.33]).tolist()}}},
                        {'box': {'size': [0.6, 0.6, 0.6], 'pose': {'position': (centre - [0, 0, 0.33]).tolist()}}}]
    path.write_text(json.dumps(doc))
    out = solve(capsys, '--robot', 'panda', '--contacts', path, '--json')
    answer = json.loads(out.stdout)
    assert out.returncode == 3 and not answer['success']
    assert 'inside obstacle' in answer['reason'] and 'panda_' in answer['reason'], answer['reason']


def test_srdf_and_package_dir_options(tmp_path, capsys):
    import trimesh

    (tmp_path / 'pkgs' / 'my_robot').mkdir(parents=True)
    trimesh.creation.box([0.02, 0.02, 0.02]).export(str(tmp_path / 'pkgs' / 'my_robot' / 'tip.stl'))
    urdf = tmp_path / 'robot.urdf'
    tips = ''.join(f'<link name="t{k}"><collision><geometry><mesh filename="package://my_robot/tip.stl"/></geometry>'
                   f'</collision></link><joint name="j{k}" type="prismatic"><parent link="base"/><child link="t{k}"/>'
                   f'<origin xyz="0 {0.1 * k} 0"/><axis xyz="1 0 0"/><limit lower="-1" upper="1" effort="1" '
                   'velocity="1"/></joint>' for k in (1, 2))
    urdf.write_text(f'<robot name="r"><link name="base"/>{tips}</robot>')
    hand = tmp_path / 'hand.yaml'
    hand.write_text('base_frame: base\nfingers:\n  - {name: a, tip_link: t1, contact_offset: [0, 0, 0.01]}\n'
                    '  - {name: b, tip_link: t2, contact_offset: [0, 0, 0.01]}\n')
    doc = tmp_path / 'q.json'
    doc.write_text(json.dumps({'points': [[0.3, 0.1, 0.01], [0.2, 0.2, 0.01]], 'normals': [[0, 0, 1], [0, 0, 1]]}))
    robot = ('--robot', urdf, '--hand', hand, '--contacts', doc)
    out = solve(capsys, *robot, '--json')
    assert "package 'my_robot' not found" in out.stderr and 'not checked' in out.stderr
    out = solve(capsys, *robot, '--json', '--package-dir', tmp_path / 'pkgs')
    assert 'collision check' not in out.stderr, out.stderr
    assert json.loads(out.stdout)['success'], out.stdout
    bad = tmp_path / 'bad.srdf'
    bad.write_text('<robot><disable_collisions link1="base"/></robot>')
    out = solve(capsys, *robot, '--package-dir', tmp_path / 'pkgs', '--srdf', bad)
    assert out.returncode != 0
    lines = [line for line in out.stderr.splitlines() if 'lacks link1 or link2' in line]
    assert len(lines) == 1 and 'bad.srdf' in lines[0], out.stderr
