"""bench.first_solve measures fresh processes and prints its table (a tiny run on the SCARA)."""

from __future__ import annotations

import pytest

from grasp_ik_ros.bench import first_solve


def test_a_tiny_run_prints_one_line_per_robot(capsys):
    assert first_solve.main(['--robots', 'scara', '--processes', '2', '--sets', '3']) == 0
    out = capsys.readouterr().out
    row = next(line.split() for line in out.splitlines() if line.startswith('scara'))
    assert row[1] == '2', out
    assert row[-1] == '6/6', 'every set solved in both processes'
    ratio, worst = float(row[5].rstrip('x')), float(row[6].rstrip('x'))
    assert 0 < ratio <= worst, out


def test_measure_solves_its_first_set_first_and_then_every_set():
    got = first_solve.measure('scara', first=1, sets=2)
    assert got['first'] == 1 and got['first_ok']
    assert len(got['warm_ms']) == 2 and got['solved'] == 2
    assert got['load_ms'] > 0 and got['first_ms'] > 0


def test_bad_counts_are_refused_with_the_reason(capsys):
    with pytest.raises(SystemExit):
        first_solve.main(['--processes', '0'])
    assert '--processes and --sets must be >= 1' in capsys.readouterr().err
