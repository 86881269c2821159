"""``grasp-ik solve --contacts SETS.jsonl --coherent``: consecutive lines solved as one stream (issue 24 item 1).

The real command in its own process on noisy copies of one SCARA contact set: with ``--coherent`` every
answer after the first keeps the first one's assignment and posture and says ``"coherence": "kept"``;
without it every answer is fresh (``""``); ``--coherent`` with ``--workers`` is refused in one line.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np

from grasp_ik_ros.bench.stability import noisy_copy
from grasp_ik_ros.robots.scara.model import RobotModel
from grasp_ik_ros.sim.random_grasps import random_grasp

ROBOT = RobotModel.from_urdf()


def solve(*args) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', 'grasp_ik_ros.cli.main', 'solve', *map(str, args)],
                          capture_output=True, text=True, timeout=300)


def stream_file(path, copies=8, seed=6):
    rng = np.random.default_rng(seed)
    _, base = random_grasp(ROBOT, rng)
    with open(path, 'w') as f:
        for _ in range(copies):
            c = noisy_copy(base, rng)
            f.write(json.dumps({'frame_id': c.frame_id, 'points': c.points.tolist(),
                                'normals': c.normals.tolist()}) + '\n')
    return path


def test_coherent_lines_keep_one_choice_and_plain_lines_are_fresh(tmp_path):
    path = stream_file(tmp_path / 'stream.jsonl')
    coherent = solve('--contacts', path, '--coherent', '--quiet')
    assert coherent.returncode == 0, coherent.stderr
    answers = [json.loads(line) for line in coherent.stdout.splitlines()]
    assert len(answers) == 8 and all(a['success'] for a in answers)
    assert [a['coherence'] for a in answers] == [''] + ['kept'] * 7
    assert len({(tuple(a['assignment']), ROBOT.posture(a['positions'])) for a in answers}) == 1
    plain = solve('--contacts', path, '--quiet')
    assert plain.returncode == 0, plain.stderr
    assert [json.loads(line)['coherence'] for line in plain.stdout.splitlines()] == [''] * 8


def test_coherent_with_workers_or_one_document_is_refused_in_one_line(tmp_path):
    path = stream_file(tmp_path / 'stream.jsonl', copies=2)
    refused = solve('--contacts', path, '--coherent', '--workers', '2')
    assert refused.returncode != 0 and '--coherent' in refused.stderr and '--workers' in refused.stderr
    assert len(refused.stderr.strip().splitlines()) == 1, refused.stderr
    one = tmp_path / 'one.json'
    one.write_text(path.read_text().splitlines()[0])
    refused = solve('--contacts', one, '--coherent')
    assert refused.returncode != 0 and '--coherent' in refused.stderr and 'JSONL' in refused.stderr, refused.stderr
