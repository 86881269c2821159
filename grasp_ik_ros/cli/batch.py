"""``grasp-ik solve --contacts SETS.jsonl``: one answer line per contact set line, in input order, streamed.

Each non-empty input line is one contacts document (:mod:`grasp_ik_ros.cli.inputs`); its answer is
one JSON line, the solver's result with ``"line"`` (the input line number), or ``success: false``
and the reason when the line is not a valid set or has no solution: a bad line never ends the run.

The lines are read, solved and written as they go, in chunks of :data:`CHUNK_LINES`: in this
process (the default), by ``--workers N`` local processes (:mod:`grasp_ik_ros.cli.workers`) or by
the actors of a Ray cluster (``--ray``). At most a few chunks per worker are in flight, so the memory
does not grow with the file; the answers are written in input order whoever solved them (a local
worker's as soon as those of the lines before them are written), and are
those of the serial run (a solve depends on its contact set alone, not on what was solved before).
``--output FILE --resume`` continues an interrupted run: the answers already in FILE are kept
(a line cut short by the interruption is dropped) and the input is solved from the next line on.
"""

from __future__ import annotations

import argparse
import json
import os
import select
import stat
import sys
import time
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Future
from dataclasses import dataclass
from pathlib import Path

from grasp_ik_ros.cli import inputs
from grasp_ik_ros.errors import GraspIKError, InvalidContactsError, InvalidParameterError

#: Contact set lines sent at a time until the solve time is known, and by this process.
CHUNK_LINES = 8
#: Once the solve time is known, a local worker's chunk lasts about this long (its lines: this over the seconds a
#: set, 1 to CHUNK_MAX_LINES): each chunk costs both processes wake-ups (a SCARA set is ~2.5 ms: 40 lines, a Panda's
#: ~40 ms: 2), and the last chunks leave a worker idle for about as long.
CHUNK_SECONDS = 0.1
CHUNK_MAX_LINES = 64
#: A Ray actor's chunk: a Ray call costs more (2000 SCARA sets on 2 loaded cores, chunks of 8 -> 32 lines: 86 -> 106
#: sets/s), so about 0.25 s of solves (~100 SCARA lines, 6 Panda lines).
RAY_CHUNK_SECONDS = 0.25
RAY_CHUNK_MAX_LINES = 128
#: In the lines :func:`read_chunks` reads, and in the chunks it yields: nothing more has arrived yet (a pipe's
#: writer is slower than the solves); the chunks sent are answered before the next read, which may wait.
STALL = None
#: Chunks a local worker has at a time: one it solves and the next, waiting in its pipe (no idle gap between two).
QUEUED_PER_WORKER = 2
#: Chunks sent to a Ray actor and not yet written (the answers back before an older chunk's wait for it).
WINDOW_PER_WORKER = 3
#: Lines sent to a local worker and not yet written (memory bound): while one worker solves a slow set, the other
#: goes on up to this far ahead (3 chunks of 8 lines were ~1 s of Panda sets, and the other worker then waited).
WINDOW_LINES_PER_WORKER = 128
#: How an answer line of a failed set starts (``json.dumps`` of the answer dict, ``success`` first).
_FAILED = '{"success": false'


def is_batch(path: str) -> bool:
    """True when ``--contacts`` names a JSONL file of contact sets (one per line)."""
    return path.endswith('.jsonl')


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The batch options of ``grasp-ik solve`` (for a ``.jsonl`` contacts file)."""
    group = parser.add_argument_group('JSONL batches (--contacts SETS.jsonl)')
    group.add_argument('--workers', metavar='N', type=_workers,
                       help='solve in N local worker processes (each loads the robot and the examples once); with '
                            '--ray, the number of Ray actors (default: one per CPU of the cluster)')
    group.add_argument('--ray', metavar='ADDRESS', nargs='?', const='local',
                       help='solve on a Ray cluster: "auto" (the cluster this machine belongs to), an address '
                            '(HOST:PORT or ray://HOST:PORT), or nothing for a local cluster of this machine; needs '
                            'the extra: pip install "grasp_ik_ros[ray]"')
    group.add_argument('--coherent', action='store_true',
                       help='consecutive lines are a stream (a tracked object): a set close to the line before it '
                            '(coherence_tolerance) keeps the assignment and posture of its answer unless another is '
                            'cheaper by coherence_margin; each answer says so ("coherence": "kept"). In this process '
                            'only (not with --workers or --ray)')
    group.add_argument('--output', '-o', metavar='ANSWERS.jsonl',
                       help='write the answer lines to this file (default: standard output)')
    group.add_argument('--resume', action='store_true',
                       help='keep the answers already in --output and solve the input from the line after the last')
    group.add_argument('--quiet', '-q', action='store_true',
                       help='no progress bar (shown only when standard error is a terminal) and no summary line '
                            'on standard error')


def _workers(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f'must be a whole number of worker processes >= 1, got {text!r}')
    return value


def check_options(args: argparse.Namespace) -> None:
    """Refuse batch options that do not fit the contacts given (one line, saying what is valid)."""
    batch = is_batch(args.contacts)
    used = [name for name, on in (('--workers', args.workers is not None), ('--ray', args.ray is not None),
                                  ('--output', args.output is not None), ('--resume', args.resume),
                                  ('--coherent', args.coherent)) if on]
    if used and not batch:
        raise InvalidParameterError(f'{", ".join(used)} answer(s) a JSONL file of contact sets (--contacts '
                                    f'SETS.jsonl, one set per line); {args.contacts} is one document')
    if args.coherent and (args.workers is not None or args.ray is not None):
        raise InvalidParameterError(f'--coherent solves consecutive lines as one stream, in this process: drop '
                                    f'{"--workers" if args.workers is not None else "--ray"} (or --coherent)')
    if args.resume and args.output is None:
        raise InvalidParameterError('--resume needs --output ANSWERS.jsonl: the file of the interrupted run, whose '
                                    'answers are kept')


@dataclass(frozen=True)
class SolverSpec:
    """What a worker needs to load the robot and the solver (picklable; paths absolute for other processes)."""

    robot: str | None
    hand: str | None
    examples: str | None
    hierarchy: tuple[str, ...] | None
    params: object  # SolverParams
    package_dirs: tuple[str, ...] = ()  # --package-dir: the meshes' packages
    srdf: str | None = None  # --srdf: link pairs not checked for collision

    @classmethod
    def of(cls, robot, hand, examples, hierarchy, params) -> SolverSpec:
        """The spec of the CLI's options, file names made absolute (a worker may run in another directory)."""
        def absolute(path):
            return str(Path(path).resolve()) if path is not None and Path(path).exists() else path
        return cls(absolute(robot), absolute(hand), absolute(examples), tuple(hierarchy) if hierarchy else None,
                   params)

    def load_robot(self):
        """The robot of ``--robot`` / ``--hand`` / ``--hierarchy``."""
        return inputs.load_cli_robot(self.robot, self.hand, list(self.hierarchy) if self.hierarchy else None,
                                     self.package_dirs, self.srdf)

    def load_solver(self, robot):
        """(solver, load report) of the examples for ``robot``, the model fitted and warmed (``prepare``)."""
        from grasp_ik_ros.bags.solver import load_solver

        solver, report = load_solver(self.examples, robot, self.params)
        solver.prepare()  # the model fitted and the solve path warmed up before the first contact set
        return solver, report

    def load(self):
        """(robot, solver): what a worker process loads once."""
        robot = self.load_robot()
        return robot, self.load_solver(robot)[0]


# ---------------------------------------------------------------------------------------------- answering
@dataclass(frozen=True)
class Chunk:
    """Consecutive input lines: (line number, text) of the non-empty ones, and the last line number read."""

    lines: tuple[tuple[int, str], ...]
    last: int


@dataclass(frozen=True)
class Answers:
    """A chunk's answer lines (each ending with a newline), how many failed, its last input line number.

    ``per_line``: the seconds its solves took a line (what sizes the next chunks, :class:`ChunkSize`).
    """

    text: str
    failed: int
    last: int
    per_line: float = 0.0


class ChunkSize:
    """The lines of the next chunk: about ``seconds`` of solves at the measured seconds a line (1 to ``most``).

    ``observe`` each chunk's answers as they come back; until the first, :data:`CHUNK_LINES`.
    """

    def __init__(self, seconds: float, most: int):
        self.seconds, self.most = seconds, most
        self.per_line: float | None = None  # a running mean of the chunks' seconds a line

    def observe(self, answers: Answers) -> None:
        """Take a chunk's seconds a line into the running mean."""
        per = answers.per_line
        self.per_line = per if self.per_line is None else 0.7 * self.per_line + 0.3 * per

    def __call__(self) -> int:
        """The lines of the next chunk."""
        if self.per_line is None:
            return CHUNK_LINES
        return max(1, min(self.most, round(self.seconds / max(self.per_line, 1e-6))))


def answer_of(result, contacts) -> dict:
    """A result's JSON with ``"contour"``, ``"com"``, ``"shape"``: each optional input used, or why it was ignored."""
    answer = result.to_dict()
    for name in ('contour', 'com', 'shape'):
        if name in contacts.meta:
            answer[name] = contacts.meta[name]
    if 'obstacles_note' in contacts.meta:
        answer['obstacles'] = contacts.meta['obstacles_note']
    return answer


def answer_line(robot, solver, source: str, number: int, text: str) -> str:
    """The JSON answer line of one input line (no newline): the result with ``"line"``, or why it failed."""
    where = f'{source}:{number}'
    try:
        contacts = inputs.contacts_from_text(text, where, robot)
        answer = answer_of(solver.solve(contacts), contacts)
    except GraspIKError as exc:
        answer = {'success': False, 'reason': str(exc)}
    except Exception as exc:  # noqa: BLE001 - one set must not end a run of a million: said in its answer
        answer = {'success': False, 'reason': f'internal error (please report it with this line): {where}: '
                                              f'{type(exc).__name__}: {exc}'}
    answer['line'] = number
    return json.dumps(answer)


def answer_chunk(robot, solver, source: str, chunk: Chunk) -> Answers:
    """The answers of a chunk's lines, in order."""
    started = time.perf_counter()
    lines = [answer_line(robot, solver, source, number, text) for number, text in chunk.lines]
    return Answers(''.join(f'{line}\n' for line in lines), sum(line.startswith(_FAILED) for line in lines),
                   chunk.last, (time.perf_counter() - started) / max(1, len(lines)))


def input_lines(handle) -> Iterator[str | None]:
    """The lines of an input; from a pipe, a FIFO or a terminal also :data:`STALL` whenever no more has arrived yet.

    A regular file is read as it is (it never stalls). Another input is read from its descriptor as the bytes
    come, split at newlines (each line decoded alone, bad bytes replaced), so that the lines read so far can be
    sent to be solved while its writer is slower than the solves.
    """
    try:
        regular = stat.S_ISREG(os.fstat(handle.fileno()).st_mode) or sys.platform == 'win32'
    except (AttributeError, OSError, ValueError):  # not a file of the system (a list, a StringIO)
        regular = True
    if regular:
        yield from handle
        return
    fd, pending = handle.fileno(), []  # the blocks of a line not yet ended (a long line: joined once)
    while True:
        if not select.select([fd], [], [], 0)[0]:
            yield STALL
        block = os.read(fd, 1 << 16)  # waits for the next bytes, b'' at the end
        if not block:
            break
        if b'\n' not in block:
            pending.append(block)
            continue
        *rows, rest = block.split(b'\n')
        rows[0] = b''.join([*pending, rows[0]])
        pending = [rest] if rest else []
        for row in rows:
            yield row.decode('utf-8', errors='replace') + '\n'
    if pending:
        yield b''.join(pending).decode('utf-8', errors='replace')


def read_chunks(handle: Iterable[str | None], after: int = 0,
                size: int | Callable[[], int] = CHUNK_LINES) -> Iterator[Chunk | None]:
    """Chunks of the non-empty lines of ``handle`` numbered above ``after``, read as they are needed.

    The first chunks are smaller (1, 2, 4, ... lines, up to ``size``, a number or a function giving the current
    one): the first answer is written after one solve, not after a whole chunk's (a Panda chunk of 8 is ~0.3 s),
    and each worker gets work at once. A :data:`STALL` in the lines (:func:`input_lines`: nothing more has
    arrived yet) sends the lines read so far as a chunk, whatever its size, and is passed on: an engine answers
    what it was sent before it reads on (the next read may wait for the writer).
    """
    size_now = size if callable(size) else (lambda: size)
    lines: list[tuple[int, str]] = []
    number, want, sent = 0, 1, after
    for line in handle:
        if line is STALL:
            if lines:
                yield Chunk(tuple(lines), number)
                lines, sent = [], number
            yield STALL
            continue
        number += 1
        if number <= after or not line.strip():
            continue
        lines.append((number, line))
        if len(lines) >= min(want, size_now()):
            yield Chunk(tuple(lines), number)
            lines, want, sent = [], want * 2, number
    if lines or number > sent:  # the rest, or trailing blank lines: the last line number is said
        yield Chunk(tuple(lines), number)


def in_order(chunks: Iterable[Chunk], submit: Callable[[Chunk], Future], window: int) -> Iterator[Answers]:
    """Each chunk's answers in input order, at most ``window`` chunks submitted and not yet yielded.

    The answers done are yielded before the next chunk is read (a slow input holds back only those still
    being solved); when the window is full, the oldest chunk's are waited for.
    """
    pending: deque[Future] = deque()
    for chunk in chunks:
        if chunk is STALL:  # nothing more has arrived: every chunk sent is answered before the next read waits
            while pending:
                yield pending.popleft().result()
            continue
        pending.append(submit(chunk))
        if len(pending) >= window:
            yield pending.popleft().result()
        while pending and pending[0].done():
            yield pending.popleft().result()
    while pending:
        yield pending.popleft().result()


class Serial:
    """The chunks solved in this process, one after the other (the reference every engine must match)."""

    chunk = CHUNK_LINES
    description = 'in this process'
    lost = ()

    def __init__(self, robot, solver, source: str):
        self.robot, self.solver, self.source = robot, solver, source

    def answers(self, chunks: Iterable[Chunk]) -> Iterator[Answers]:
        """Each chunk's answers, solved here as it is read."""
        for chunk in chunks:
            if chunk is not STALL:
                yield answer_chunk(self.robot, self.solver, self.source, chunk)

    def close(self) -> None:
        """Nothing to stop."""


# ---------------------------------------------------------------------------------------------- resuming
def resume_point(path: str) -> tuple[int, int]:
    """(last input line answered, answers that failed) of an interrupted run's output; a cut last line dropped.

    Raises:
        InvalidParameterError: the file is not an answer file of ``grasp-ik solve`` (naming the line).
    """
    if not os.path.exists(path):
        return 0, 0
    failed = 0
    last_line = b''
    keep = 0  # bytes of whole answer lines
    try:
        with open(path, 'rb') as handle:
            for row in handle:
                if not row.endswith(b'\n'):
                    break  # cut short by the interruption: solved again
                keep += len(row)
                last_line = row
                failed += row.startswith(_FAILED.encode())
    except OSError as exc:
        raise InvalidParameterError(f'cannot read the answers to resume, {path}: {exc.strerror or exc}') from None
    if not last_line:
        _truncate(path, 0)
        return 0, 0
    try:
        number = json.loads(last_line)['line']
    except (ValueError, KeyError, TypeError):
        number = None
    if not isinstance(number, int) or isinstance(number, bool) or number < 1:
        raise InvalidParameterError(f'{path}: its last line is not an answer of grasp-ik solve (a JSON object with '
                                    '"line"); --resume continues a file written by grasp-ik solve --output')
    _truncate(path, keep)
    return number, failed


def _truncate(path: str, size: int) -> None:
    if os.path.getsize(path) != size:
        os.truncate(path, size)


# ---------------------------------------------------------------------------------------------- the run
def run(args: argparse.Namespace, spec: SolverSpec, robot, solver) -> int:
    """Answer every line of ``args.contacts``; exit status 0 when every set is solved, 3 when one is not."""
    from grasp_ik_ros.cli import progress, workers

    source = args.contacts
    after, failed = resume_point(args.output) if args.resume else (0, 0)
    try:
        handle = sys.stdin if source == '-' else open(source, encoding='utf-8', errors='replace')  # noqa: SIM115
    except OSError as exc:
        raise InvalidContactsError(f'cannot read contacts file {source}: {exc.strerror}') from None
    out = sys.stdout if args.output is None else open(args.output, 'a' if args.resume else 'w',  # noqa: SIM115
                                                      encoding='utf-8')
    if args.coherent:  # one stream, in this process (check_options refused workers): the tracker solves each line
        from grasp_ik_ros.core.coherence import Coherence

        solver = Coherence(solver)
    engine = workers.engine(args.workers, args.ray, spec, robot, solver, source, quiet=args.quiet)
    show = progress.shown(args.quiet)
    bar = progress.Bar(progress.count_lines(source) if show else None, after, show)
    started, solved, count = time.perf_counter(), 0, 0
    try:
        with handle:
            for answers in engine.answers(read_chunks(input_lines(handle), after, engine.chunk)):
                out.write(answers.text)
                out.flush()
                failed += answers.failed
                count += answers.text.count('\n')
                solved += answers.text.count('\n') - answers.failed
                bar.advance_to(answers.last)
    except engine.lost as exc:
        raise GraspIKError(f'a worker was lost ({type(exc).__name__}: {exc}) after input line {bar.done}; the answers '
                           'written are kept: run the same command with --output and --resume to go on') from None
    finally:
        bar.close()
        engine.close()
        if out is not sys.stdout:
            out.close()
    if not args.quiet:
        seconds = time.perf_counter() - started
        rate = f', {count / seconds:.1f} sets/s' if seconds > 0 and count else ''
        print(f'{count} sets answered ({count - solved} unsolved) in {seconds:.1f} s{rate}, {engine.description}'
              + (f'; {after} input lines answered before, kept' if after else ''), file=sys.stderr)
    return 3 if failed else 0
