"""bench.stability prints its two tables (a tiny run on the SCARA)."""

from __future__ import annotations

import numpy as np

from grasp_ik_ros.bench import stability
from grasp_ik_ros.core.contacts import ContactSet


def test_a_tiny_run_prints_both_tables(capsys):
    assert stability.main(['--robots', 'scara', '--sets', '3', '--copies', '6', '--refine', '0']) == 0
    out = capsys.readouterr().out
    one_shot = [line.split() for line in out.splitlines() if line.startswith('scara') and line.split()[1] == '0']
    assert one_shot and one_shot[0][2] == '3', out
    stream = {line.split()[1]: line.split() for line in out.splitlines()
              if line.startswith('scara') and line.split()[1] in ('off', 'on', 'plain')}
    assert set(stream) == {'off', 'on', 'plain'}, out
    assert int(stream['on'][4]) == 5, 'every copy after the first keeps the last choice'
    assert int(stream['on'][2]) == 0, 'no choice changes with coherence on'
    lines = out.splitlines()
    why = lines[next(i for i, line in enumerate(lines) if line.startswith('why')) + 2].split()
    assert why[:2] == ['scara', '0'], out
    unstable, missed, moved, refs, jumps, flips = (int(v) for v in why[2:])
    forced, failed = int(one_shot[0][8]), int(one_shot[0][9])
    assert unstable == 3 - failed - round(3 * float(one_shot[0][3].rstrip('%')) / 100) == forced + missed + moved
    assert 0 <= refs <= 3 and 0 <= flips <= jumps + flips <= 6


def test_a_noisy_copy_moves_each_point_and_turns_each_normal_by_the_amounts_asked():
    rng = np.random.default_rng(0)
    c = ContactSet.create([[0.1, 0.2, 0.3], [0.0, 0.1, 0.0]], [[1.0, 0, 0], [0, 0, 1.0]], spatial=True)
    n = stability.noisy_copy(c, rng, move=0.002, degrees=3.0)
    np.testing.assert_allclose(np.linalg.norm(n.points - c.points, axis=1), 0.002, rtol=1e-9)
    cos = np.sum(n.normals * c.normals, axis=1) / np.linalg.norm(n.normals, axis=1)
    np.testing.assert_allclose(np.degrees(np.arccos(cos)), 3.0, rtol=1e-6)
