"""``grasp-ik solve --contacts SETS.jsonl`` at scale: workers answer as the serial run, resume, bad lines, the bar.

Every run is the real command in its own process on real contact sets of the shipped SCARA (and the
Panda's numeric IK once); answers are compared without their timing fields (``stats.*_ms``), bit for
bit otherwise (the JSON text of every float).
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import pty
import re
import struct
import subprocess
import sys
import termios
import time
from pathlib import Path

import psutil
import pytest

from grasp_ik_ros.bench.throughput import comparable, write_sets
from grasp_ik_ros.cli.main import main

PACKAGE = Path(__file__).resolve().parents[2] / 'grasp_ik_ros'
SETS = 400
#: Lines replaced by bad input in the middle of the file (1-based): not JSON, blank, two contacts for three fingers.
NOT_JSON, BLANK, TWO_CONTACTS = 57, 150, 251


def solve(*args, **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', 'grasp_ik_ros.cli.main', 'solve', *map(str, args)],
                          capture_output=True, text=True, timeout=300, **kwargs)


def set_lines(tmp: Path, robot: str | None = None, count: int = SETS) -> list[str]:
    path = tmp / 'made.jsonl'
    write_sets(robot, count, path, seed=7)
    lines = path.read_text().splitlines(keepends=True)
    if robot is None:
        lines[NOT_JSON - 1] = '{"points": [[0.3, 0.2]], oops\n'
        lines[BLANK - 1] = '   \n'
        lines[TWO_CONTACTS - 1] = '{"points": [[0.3, 0.2], [0.32, 0.2]], "normals": [[1, 0], [-1, 0]]}\n'
    return lines


def answers_of(text: str) -> list[str]:
    return [comparable(line) for line in text.splitlines()]


def test_the_serial_run_answers_every_line_and_bad_lines_say_why(scara):
    lines, _path, reference, err = scara
    # standard error not a terminal: the summary alone, no progress bar
    assert err.startswith(f'{SETS - 1} sets answered') and '\r' not in err, err
    numbers = [json.loads(a)['line'] for a in reference]
    assert numbers == [n for n in range(1, SETS + 1) if n != BLANK]
    by_line = {json.loads(a)['line']: json.loads(a) for a in reference}
    assert 'not valid JSON' in by_line[NOT_JSON]['reason'] and f'sets.jsonl:{NOT_JSON}' in by_line[NOT_JSON]['reason']
    assert not by_line[TWO_CONTACTS]['success'] and '3 fingers' in by_line[TWO_CONTACTS]['reason']
    solved = [a for a in by_line.values() if a['success']]
    assert len(solved) >= 0.8 * SETS and all(a['max_error'] < 1e-6 for a in solved)


def test_two_local_workers_answer_as_the_serial_run(scara, tmp_path):
    _lines, path, reference, _err = scara
    out = tmp_path / 'answers.jsonl'
    run = solve('--contacts', path.name, '--workers', 2, '--output', out, cwd=path.parent)
    assert run.returncode == 3, run.stderr
    assert run.stdout == ''  # the answers went to --output
    assert answers_of(out.read_text()) == reference
    assert re.search(rf'^{SETS - 1} sets answered \(\d+ unsolved\) in .*2 local worker processes$', run.stderr, re.M)


def test_a_run_killed_half_way_and_resumed_writes_the_file_of_an_uninterrupted_run(scara, tmp_path):
    """The input comes through a FIFO: the run cannot finish before it is killed, whatever the machine's speed."""
    lines, _path, reference, _err = scara
    fifo, out = tmp_path / 'sets.jsonl', tmp_path / 'answers.jsonl'
    os.mkfifo(fifo)
    proc = subprocess.Popen([sys.executable, '-m', 'grasp_ik_ros.cli.main', 'solve', '--contacts', fifo.name,
                             '--workers', '2', '--output', str(out), '--quiet'],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    try:
        writer = _open_writer(fifo, proc)
        with os.fdopen(writer, 'w') as handle:
            handle.write(''.join(lines[:SETS // 2]))  # half the input; the FIFO stays open
            handle.flush()
            deadline = time.monotonic() + 120
            while _count(out) < SETS // 4 and time.monotonic() < deadline and proc.poll() is None:
                time.sleep(0.05)  # answers are written while the input is still being read
            assert proc.poll() is None and _count(out) >= SETS // 4, proc.stderr.read() if proc.poll() else ''
            workers = psutil.Process(proc.pid).children()
            assert len(workers) == 2
            proc.kill()
            proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    _, alive = psutil.wait_procs(workers, timeout=30)
    assert not alive  # the workers die with a killed parent
    answered = out.read_text().splitlines()
    assert SETS // 4 <= len(answered) < SETS // 2
    with open(out, 'a') as handle:
        handle.write('{"success": true, "rea')  # a line cut short by the kill
    fifo.unlink()
    fifo.write_text(''.join(lines))
    resumed = solve('--contacts', fifo.name, '--workers', 2, '--output', out, '--resume', cwd=tmp_path)
    assert resumed.returncode == 3, resumed.stderr
    assert answers_of(out.read_text()) == reference
    kept = json.loads(answered[-1])['line']
    assert f'{SETS - 1 - len(answered)} sets answered' in resumed.stderr
    assert f'{kept} input lines answered before, kept' in resumed.stderr
    again = solve('--contacts', fifo.name, '--output', out, '--resume', '--quiet', cwd=tmp_path)  # nothing left
    assert again.returncode == 3 and again.stderr == '' and answers_of(out.read_text()) == reference


def test_a_lost_worker_ends_the_run_in_one_line_and_resume_goes_on(scara, tmp_path):
    lines, _path, reference, _err = scara
    fifo, out = tmp_path / 'sets.jsonl', tmp_path / 'answers.jsonl'
    os.mkfifo(fifo)
    proc = subprocess.Popen([sys.executable, '-m', 'grasp_ik_ros.cli.main', 'solve', '--contacts', fifo.name,
                             '--workers', '2', '--output', str(out), '--quiet'],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    try:
        handle = os.fdopen(_open_writer(fifo, proc), 'w')
        handle.write(''.join(lines[:SETS // 2]))
        handle.flush()
        deadline = time.monotonic() + 120
        while _count(out) < SETS // 4 and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.05)
        psutil.Process(proc.pid).children()[0].kill()  # a worker killed (out of memory, say)
        with contextlib.suppress(BrokenPipeError):  # more input, unless the run has already ended (and the FIFO
            handle.write(''.join(lines[SETS // 2:]))  # with it: then closing it fails too)
            handle.close()
        err = proc.communicate(timeout=120)[1]
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 1
    assert 'error: a worker was lost' in err and '--resume' in err and len(err.strip().splitlines()) == 1, err
    fifo.unlink()
    fifo.write_text(''.join(lines))
    resumed = solve('--contacts', fifo.name, '--output', out, '--resume', '--quiet', cwd=tmp_path)
    assert resumed.returncode == 3 and answers_of(out.read_text()) == reference


def _open_writer(fifo: Path, proc: subprocess.Popen) -> int:
    """The FIFO's write end, once the command has opened it for reading (ENXIO until then)."""
    deadline = time.monotonic() + 120
    while True:
        try:
            fd = os.open(fifo, os.O_WRONLY | os.O_NONBLOCK)
        except OSError:
            assert proc.poll() is None and time.monotonic() < deadline, proc.stderr.read() if proc.poll() else 'slow'
            time.sleep(0.05)
            continue
        os.set_blocking(fd, True)
        return fd


def _count(path: Path) -> int:
    try:
        return path.read_bytes().count(b'\n')
    except OSError:
        return 0


def test_panda_workers_answer_as_the_serial_run(tmp_path):
    """The numeric partial IK draws random starts: per contact set, so a worker's order of sets does not matter."""
    path = tmp_path / 'panda.jsonl'
    path.write_text(''.join(set_lines(tmp_path, 'panda', 16)))
    serial = solve('--robot', 'panda', '--contacts', path)
    workers = solve('--robot', 'panda', '--contacts', path, '--workers', 2, '--quiet')
    assert serial.returncode in (0, 3) and workers.returncode == serial.returncode, serial.stderr + workers.stderr
    reference = answers_of(serial.stdout)
    assert len(reference) == 16 and sum(json.loads(a)['success'] for a in reference) >= 12
    assert answers_of(workers.stdout) == reference


def test_the_progress_bar_is_drawn_on_a_terminal_and_not_with_quiet(scara, tmp_path):
    lines, _path, _reference, _err = scara
    path = tmp_path / 'few.jsonl'
    path.write_text(''.join(lines[:40]))
    for quiet in (False, True):
        master, slave = pty.openpty()
        fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack('HHHH', 24, 100, 0, 0))  # a terminal 100 columns wide
        try:
            run = subprocess.run([sys.executable, '-m', 'grasp_ik_ros.cli.main', 'solve', '--contacts', str(path),
                                  '--output', str(tmp_path / 'a.jsonl'), *(['--quiet'] if quiet else [])],
                                 stderr=slave, stdout=subprocess.DEVNULL, timeout=300)
            os.close(slave)
            seen = _read_all(master)
        finally:
            os.close(master)
        assert run.returncode == 0
        bar = re.search(r'grasp-ik solve: 100%.*40/40', seen)
        assert (bar is None) == quiet, seen
    # standard error not a terminal: the summary alone (the serial run's, test_the_serial_run_answers_every_line...)


def _read_all(fd: int) -> str:
    chunks = []
    while True:
        try:
            data = os.read(fd, 65536)
        except OSError:  # EIO: the other end is closed
            break
        if not data:
            break
        chunks.append(data)
    return b''.join(chunks).decode(errors='replace')


@pytest.mark.parametrize(('options', 'message'), [
    (['--contacts', 'one.json', '--workers', '2'], '--workers answer(s) a JSONL file of contact sets'),
    (['--contacts', 'sets.jsonl', '--resume'], '--resume needs --output'),
])
def test_options_that_do_not_fit_are_refused_in_one_line(options, message, capsys):
    assert main(['solve', *options]) == 1
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1


def test_a_worker_count_below_one_is_a_usage_error(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(['solve', '--contacts', 'sets.jsonl', '--workers', '0'])
    assert exit_.value.code == 2 and 'worker processes >= 1' in capsys.readouterr().err


def test_resume_refuses_a_file_that_is_not_an_answer_file(scara, tmp_path):
    _lines, path, _reference, _err = scara
    out = tmp_path / 'notes.jsonl'
    out.write_text('my notes\n')
    run = solve('--contacts', path, '--output', out, '--resume')
    assert run.returncode == 1 and 'is not an answer of grasp-ik solve' in run.stderr
    assert out.read_text() == 'my notes\n'


def test_ray_is_imported_by_the_ray_engine_alone_and_its_absence_is_said(monkeypatch):
    importers = sorted(str(p.relative_to(PACKAGE)) for p in PACKAGE.rglob('*.py')
                       if re.search(r'^\s*(import ray\b|from ray\b)', p.read_text(), re.M))
    assert importers == ['cli/workers.py']
    from grasp_ik_ros.cli import workers
    from grasp_ik_ros.errors import InvalidParameterError

    monkeypatch.setitem(sys.modules, 'ray', None)  # as if the extra were not installed
    with pytest.raises(InvalidParameterError, match=r'pip install "grasp_ik_ros\[ray\]"'):
        workers.RayWorkers('local', 2, None, 'sets.jsonl')


def test_chunks_start_small_and_keep_every_line_in_order_once():
    """The first chunks are 1, 2, 4 lines (the first answer after one solve), then ``size``.

    Blank and already-answered lines are left out; the last chunk carries the last line number.
    """
    from grasp_ik_ros.cli.batch import read_chunks

    lines = [f'{{"n": {i}}}\n' if i % 7 else '\n' for i in range(1, 41)]
    chunks = list(read_chunks(lines, after=3, size=8))
    sizes = [len(c.lines) for c in chunks]
    assert sizes[:4] == [1, 2, 4, 8] and all(s <= 8 for s in sizes)
    numbers = [n for c in chunks for n, _ in c.lines]
    assert numbers == [i for i in range(4, 41) if i % 7]
    assert chunks[-1].last == 40
    assert [len(c.lines) for c in read_chunks(['{}\n'] * 3, size=8)] == [1, 2]


@pytest.mark.skipif(not sys.platform.startswith('linux'), reason='forked workers (the stand-in solve is inherited)')
def test_local_workers_pass_large_lines_and_answers_in_order_without_deadlock(monkeypatch):
    """Chunks and answers far above a pipe's buffer (64 KiB) both ways, solves of uneven length: all in order.

    A worker that did not take its next chunk off the pipe while it solves would block the parent's send while
    its own send of a large answer waits for the parent: the alarm ends such a hang as a failure. When a chunk is
    read, fewer than the window's lines (here 10 a worker) were sent and not yet written, whatever order they came
    back in.
    """
    import signal

    from grasp_ik_ros.cli import batch, workers

    def stand_in(robot, solver, source, chunk):  # inherited by the forked workers: no robot needed
        first = chunk.lines[0][0]
        time.sleep(0.02 * (first % 3))  # uneven: later chunks come back before earlier ones
        text = ''.join(f'{{"line": {n}, "echo": "{len(t)}", "pad": "{"x" * 150_000}"}}\n' for n, t in chunk.lines)
        return batch.Answers(text, 0, chunk.last)

    monkeypatch.setattr(batch, 'answer_chunk', stand_in)
    monkeypatch.setattr(batch, 'WINDOW_LINES_PER_WORKER', 10)
    lines = [f'{"y" * 200_000}{i}\n' for i in range(1, 61)]

    def hung(*_):
        raise TimeoutError('the local workers hung on large lines')

    written, behind = [], []

    def chunks():
        read = 0
        for chunk in batch.read_chunks(lines, size=4):
            behind.append(read - sum(len(a.text.splitlines()) for a in written))  # lines sent, not yet written
            read += len(chunk.lines)
            yield chunk

    previous = signal.signal(signal.SIGALRM, hung)
    signal.alarm(60)
    engine = workers.LocalWorkers(2, None, None, None, 'big.jsonl')
    try:
        for answers in engine.answers(chunks()):
            written.append(answers)
        got = [json.loads(row) for answers in written for row in answers.text.splitlines()]
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
        engine.close()
    assert [g['line'] for g in got] == list(range(1, 61))
    assert all(g['echo'] == str(len(lines[g['line'] - 1])) for g in got)
    assert 4 <= max(behind) < 2 * 10, behind  # the memory bound: answers wait only for older ones


def test_in_order_yields_the_answers_done_before_reading_on():
    """The Ray engine's ordering: chunks whose answers are done are yielded before the next chunk is read."""
    from concurrent.futures import Future

    from grasp_ik_ros.cli.batch import Answers, Chunk, in_order

    futures: list[Future] = []
    read_when = []  # for each chunk read: how many answers were yielded before it

    def submit(chunk):
        futures.append(Future())
        if chunk.last % 2 or chunk.last == 10:  # odd chunks (and the last) are done at once, even ones when the next
            # is submitted
            futures[-1].set_result(Answers(f'{chunk.last}\n', 0, chunk.last))
        if len(futures) > 1 and not futures[-2].done():
            futures[-2].set_result(Answers(f'{chunk.last - 1}\n', 0, chunk.last - 1))
        return futures[-1]

    yielded = []

    def chunks():
        for n in range(1, 11):
            read_when.append(len(yielded))
            yield Chunk(((n, '{}'),), n)

    for answers in in_order(chunks(), submit, window=6):
        yielded.append(answers.last)
    assert yielded == list(range(1, 11))
    assert read_when == [0, 1, 1, 3, 3, 5, 5, 7, 7, 9]  # never more than the one chunk in flight held back


def test_a_pipe_input_says_when_nothing_more_has_arrived():
    """``input_lines`` on a pipe: the lines as they come, a STALL when the writer has sent nothing more yet."""
    from grasp_ik_ros.cli.batch import STALL, input_lines

    read_end, write_end = os.pipe()
    with os.fdopen(read_end, 'r') as handle:
        lines = input_lines(handle)
        os.write(write_end, b'{"a": 1}\n{"b": 2}\n{"c"')
        assert [next(lines), next(lines), next(lines)] == ['{"a": 1}\n', '{"b": 2}\n', STALL]
        os.write(write_end, b': 3}\n\xff\n{"d": 4}')  # the rest of a line, a bad byte, a last line without newline
        os.close(write_end)
        assert list(lines) == ['{"c": 3}\n', '\ufffd\n', '{"d": 4}']
    assert list(input_lines(['{}\n', '{}\n'])) == ['{}\n', '{}\n']  # not a file: read as it is, no STALL
    import threading

    long = '{"pad": "' + 'x' * 300_000 + '"}'  # a line of several of the pipe's blocks
    read_end, write_end = os.pipe()
    writer = threading.Thread(target=lambda: (os.write(write_end, f'{long}\n{{}}\n{long}'.encode()),
                                              os.close(write_end)))
    writer.start()
    with os.fdopen(read_end, 'r') as handle:
        got = [line for line in input_lines(handle) if line is not STALL]
    writer.join()
    assert got == [long + '\n', '{}\n', long]


@pytest.mark.parametrize('options', [[], ['--workers', '2']], ids=['serial', 'workers'])
def test_the_lines_of_a_slow_pipe_are_answered_before_more_arrive(scara, tmp_path, options):
    """Lines into a FIFO that stays open: all answered while it is open.

    Not only the first chunks' 1 + 2 + 4, nor only those the workers had answered when the read began to wait.
    """
    lines, _path, _reference, _err = scara
    fifo, out = tmp_path / 'slow.jsonl', tmp_path / 'answers.jsonl'
    os.mkfifo(fifo)
    proc = subprocess.Popen([sys.executable, '-m', 'grasp_ik_ros.cli.main', 'solve', '--contacts', fifo.name,
                             '--output', str(out), '--quiet', *options],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    try:
        with os.fdopen(_open_writer(fifo, proc), 'w') as handle:
            for start, end in ((0, 10), (10, 140)):  # then the workers know the solve time: chunks of ~40 lines
                handle.write(''.join(lines[start:end]))
                handle.flush()
                deadline = time.monotonic() + 60
                while _count(out) < end and time.monotonic() < deadline and proc.poll() is None:
                    time.sleep(0.05)
                assert _count(out) == end
            assert proc.poll() is None  # still reading the open FIFO
    finally:
        proc.kill()
        proc.wait(timeout=30)
