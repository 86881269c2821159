"""Fixtures the command-line tests share across modules: the SCARA batch and its serial run, made once a session."""

from __future__ import annotations

import pytest
from test_cli_batch import answers_of, set_lines, solve


@pytest.fixture(scope='session')
def scara(tmp_path_factory):
    """The SCARA sets with bad lines in the middle, and the serial run's answers (the reference).

    Read by test_cli_batch (the local workers, resume, the bar) and test_cli_batch_ray (the Ray actors).

    Returns:
        ``(lines, path of the sets file, the serial run's comparable answers, its standard error)``.
    """
    tmp = tmp_path_factory.mktemp('scara')
    lines = set_lines(tmp)
    path = tmp / 'sets.jsonl'
    path.write_text(''.join(lines))
    serial = solve('--contacts', path.name, cwd=tmp)  # relative: the reasons name the file as the other runs do
    assert serial.returncode == 3, serial.stderr  # some lines are not solved
    return lines, path, answers_of(serial.stdout), serial.stderr
