"""Who solves a batch's chunks: this process, N local worker processes, or the actors of a Ray cluster.

Each engine has ``answers(chunks)``: the chunks' :class:`~grasp_ik_ros.cli.batch.Answers` in input
order, ``chunk`` (lines a chunk), ``lost`` (the errors of a worker lost), ``description`` and
``close()``. Every worker holds one solver, loaded once, the model fitted and warmed as the serial
run's (``GraspSolver.prepare``); a solve depends on its contact set alone, so the answers are the
serial run's, bit for bit.

Local workers are forked from this process after it has loaded the solver (Linux: no second load,
the memory shared copy-on-write until written; elsewhere they are spawned and load it themselves),
each fed through its own pipe by this process's one thread.
Ray is imported only here and only for ``--ray`` (the optional extra ``grasp_ik_ros[ray]``): one
actor per worker, each loading the solver from the :class:`~grasp_ik_ros.cli.batch.SolverSpec`
(robot, hand and examples paths must exist on every node: the shipped ones always do), the input
streamed to them from here, each chunk to the actor with the fewest chunks in flight.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import queue
import signal
import sys
import threading
import time
from collections import deque
from collections.abc import Iterable, Iterator
from concurrent.futures import Future
from multiprocessing import connection

from grasp_ik_ros.cli import batch
from grasp_ik_ros.errors import GraspIKError, InvalidParameterError

#: The end of the chunks (None is batch.STALL, a pause of the input).
_END = object()
#: The solver of this worker process: (robot, solver, source name), set before the fork or by the initializer.
_STATE: tuple | None = None


def engine(workers: int | None, ray: str | None, spec: batch.SolverSpec, robot, solver, source: str,
           quiet: bool = False):
    """The engine of ``--workers`` / ``--ray``: :class:`~grasp_ik_ros.cli.batch.Serial` when neither is given."""
    if ray is not None:
        return RayWorkers(ray, workers, spec, source, quiet)
    if workers is None or workers == 1:
        return batch.Serial(robot, solver, source)
    return LocalWorkers(workers, spec, robot, solver, source)


# ---------------------------------------------------------------------------------------------- local processes
class WorkerLost(GraspIKError):
    """A local worker process ended (killed, out of memory) or failed outside a contact set's solve."""


def _init_worker(spec: batch.SolverSpec | None, source: str) -> None:
    """A worker process's start: Ctrl-C is the parent's to handle; load the solver unless it was forked with it."""
    global _STATE
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _die_with_parent()
    if spec is not None:
        robot, solver = spec.load()
        _STATE = (robot, solver, source)


def _die_with_parent() -> None:
    """Linux: this process gets SIGTERM when its parent dies (a killed run leaves no worker behind)."""
    if not sys.platform.startswith('linux'):
        return
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _solve_chunk(chunk: batch.Chunk):
    robot, solver, source = _STATE
    return batch.answer_chunk(robot, solver, source, chunk)


def _serve(conn, spec: batch.SolverSpec | None, source: str) -> None:
    """A worker process: say it is ready, then answer each chunk received, in order, until None or the pipe closes.

    Every message back is ``(True, answers)`` or ``(False, why)``: a chunk's sets never raise
    (each failure is an answer), so ``False`` is a fault of the worker itself (the solver not loaded, an answer
    not sent). A thread
    takes the chunks off the pipe as they come, so the parent's send of a large chunk never waits for a solve
    (nor this worker's send of a large answer for the parent's send: no deadlock whatever the lines' sizes).
    """
    try:
        _init_worker(spec, source)
    except Exception as exc:  # noqa: BLE001 - said to the parent, which ends the run in one line
        conn.send((False, f'could not load the solver: {type(exc).__name__}: {exc}'))
        return
    inbox: queue.SimpleQueue = queue.SimpleQueue()
    threading.Thread(target=_receive_all, args=(conn, inbox), daemon=True).start()
    conn.send((True, None))
    while (chunk := inbox.get()) is not None:
        try:
            reply = (True, _solve_chunk(chunk))
        except Exception as exc:  # noqa: BLE001
            reply = (False, f'{type(exc).__name__}: {exc}')
        conn.send(reply)


def _receive_all(conn, inbox: queue.SimpleQueue) -> None:
    """A worker's receiving thread: each chunk into the inbox; None at the end (told, or the parent gone)."""
    while True:
        try:
            chunk = conn.recv()
        except (EOFError, OSError):
            chunk = None
        inbox.put(chunk)
        if chunk is None:
            return


class LocalWorkers:
    """``--workers N``: N processes of this machine, each fed chunks through its own pipe.

    This process only reads the input, sends each chunk (about :data:`~grasp_ik_ros.cli.batch.CHUNK_SECONDS`
    of solves: its lines follow the solve time the workers measure) to the worker with the fewest chunks in
    flight (at most :data:`~grasp_ik_ros.cli.batch.QUEUED_PER_WORKER` each: one solved, the next waiting in the
    pipe), and writes the answers in input order as soon as the oldest chunk's are back: no thread, no pool, few
    wake-ups, so the parent's share of the CPU stays small beside the workers' solves.
    """

    def __init__(self, count: int, spec: batch.SolverSpec, robot, solver, source: str):
        global _STATE
        fork = sys.platform.startswith('linux')
        context = multiprocessing.get_context('fork' if fork else 'spawn')
        if fork:
            _STATE = (robot, solver, source)  # inherited by the forked workers
        self.chunk = batch.ChunkSize(batch.CHUNK_SECONDS, batch.CHUNK_MAX_LINES)
        self.queued = batch.QUEUED_PER_WORKER
        self.window_lines = batch.WINDOW_LINES_PER_WORKER * count  # lines sent and not yet written
        self.description = f'{count} local worker processes'
        self.lost = (WorkerLost,)
        sys.stdout.flush()  # a forked worker flushes its copy of the buffers when it exits
        sys.stderr.flush()
        self._workers: list[_Worker] = []
        try:
            for _ in range(count):
                ours, theirs = context.Pipe()
                process = context.Process(target=_serve, args=(theirs, None if fork else spec, source), daemon=True)
                process.start()
                theirs.close()
                self._workers.append(_Worker(process, ours))
            for worker in self._workers:
                worker.receive()  # ready: loaded (spawned) or forked with the solver
        except WorkerLost as exc:
            self.close()
            raise InvalidParameterError(f'a local worker could not start: {exc}') from None

    def answers(self, chunks: Iterable[batch.Chunk]) -> Iterator[batch.Answers]:
        """Each chunk's answers, in input order, written as soon as they and those before them are back."""
        chunks = iter(chunks)
        back: dict[int, batch.Answers] = {}  # answers that came back before an older chunk's
        sent = written = 0  # chunks
        lines: deque[int] = deque()  # the lines of each chunk sent and not yet written
        more = True  # the input has more lines
        drain = False  # the input stalled: the chunks sent are answered and written before it is read on
        while True:
            while more and not drain and sum(lines) < self.window_lines:
                worker = min(self._workers, key=lambda w: len(w.inflight))
                if len(worker.inflight) >= self.queued:
                    break
                chunk = next(chunks, _END)
                if chunk is _END:
                    more = False
                elif chunk is batch.STALL:
                    drain = sent > written
                else:
                    worker.send(sent, chunk)
                    sent += 1
                    lines.append(len(chunk.lines))
            if written == sent:
                if not more:
                    return
                drain = False
                continue
            busy = {w.conn: w for w in self._workers if w.inflight}
            for conn in connection.wait(list(busy)):
                sequence, answers = busy[conn].receive()
                back[sequence] = answers
                self.chunk.observe(answers)
            while written in back:
                yield back.pop(written)
                written += 1
                lines.popleft()

    def close(self) -> None:
        """Stop the workers: idle ones are told to exit, one still solving is terminated (its answers not needed)."""
        for worker in self._workers:
            worker.stop()
        for worker in self._workers:
            worker.process.join(timeout=5)
            if worker.process.is_alive():
                worker.process.kill()
                worker.process.join()
        self._workers = []


class _Worker:
    """A local worker process, the parent's end of its pipe and the sequence numbers of its chunks in flight."""

    def __init__(self, process, conn):
        self.process, self.conn = process, conn
        self.inflight: deque[int] = deque()

    def send(self, sequence: int, chunk: batch.Chunk) -> None:
        try:
            self.conn.send(chunk)
        except OSError as exc:  # BrokenPipeError: the worker is gone
            raise WorkerLost(self._why(exc)) from None
        self.inflight.append(sequence)

    def receive(self):
        """(sequence, answers) of this worker's oldest chunk in flight, or None for its ready message."""
        try:
            ok, value = self.conn.recv()
        except (EOFError, OSError) as exc:
            raise WorkerLost(self._why(exc)) from None
        if not ok:
            raise WorkerLost(f'worker process {self.process.pid}: {value}')
        return (self.inflight.popleft(), value) if value is not None else None

    def stop(self) -> None:
        if self.inflight:
            self.process.terminate()
        else:
            with contextlib.suppress(OSError):
                self.conn.send(None)
        self.conn.close()

    def _why(self, exc: BaseException) -> str:
        self.process.join(timeout=1)
        code = self.process.exitcode
        how = (f'killed by signal {-code}' if code is not None and code < 0 else
               f'exited with status {code}' if code is not None else f'{type(exc).__name__}')
        return f'worker process {self.process.pid} {how}'


# ---------------------------------------------------------------------------------------------- Ray
class RayWorkers:
    """``--ray [ADDRESS]``: one Ray actor per worker, each holding a solver.

    A local cluster (no address) is started with ``num_cpus`` = the workers asked (default: this machine's
    CPUs) and shut down at the end; a cluster given by address is only connected to. When this process has
    already called ``ray.init`` (a test, a notebook), that cluster is used and left running.
    """

    def __init__(self, address: str, count: int | None, spec: batch.SolverSpec, source: str, quiet: bool = False):
        try:
            import ray
        except ImportError:
            raise InvalidParameterError('--ray needs Ray, an optional extra: pip install "grasp_ik_ros[ray]" (or '
                                        'use --workers N for the processes of this machine)') from None
        self._ray = ray
        started = time.perf_counter()
        self._owns = not ray.is_initialized()
        if self._owns:
            import logging

            options = dict(logging_level=logging.ERROR, log_to_driver=False)
            if address == 'local':
                ray.init(num_cpus=count or os.cpu_count(), include_dashboard=False, **options)
            else:
                try:
                    ray.init(address=address, **options)
                except (ConnectionError, ValueError, RuntimeError) as exc:
                    raise InvalidParameterError(f'--ray {address}: cannot connect to a Ray cluster there ({exc}); '
                                                'give "auto", HOST:PORT of its head, ray://HOST:PORT, or nothing '
                                                'for a local cluster') from None
        cluster_s = time.perf_counter() - started
        count = count or max(1, int(ray.cluster_resources().get('CPU', 1)))
        actor = ray.remote(num_cpus=1)(_SolverActor)
        self._actors = [actor.remote(spec, source) for _ in range(count)]
        try:
            ray.get([a.ready.remote() for a in self._actors])
        except ray.exceptions.RayError as exc:
            self.close()
            raise InvalidParameterError(f'a Ray worker could not load the solver: {_cause(exc)}') from None
        self.startup_s = time.perf_counter() - started
        self.window = batch.WINDOW_PER_WORKER * count
        self.chunk = batch.ChunkSize(batch.RAY_CHUNK_SECONDS, batch.RAY_CHUNK_MAX_LINES)
        self.lost = (ray.exceptions.RayActorError, ray.exceptions.WorkerCrashedError, ray.exceptions.NodeDiedError)
        where = 'a local Ray cluster' if address == 'local' and self._owns else f'the Ray cluster {address}'
        self.description = f'{count} Ray actors on {where}'
        self._inflight: list[tuple[int, Future]] = []
        if not quiet:
            print(f'ray: {count} actors on {where} ready in {self.startup_s:.1f} s (cluster {cluster_s:.1f} s, '
                  f'actors loading the solver {self.startup_s - cluster_s:.1f} s)', file=sys.stderr)

    def answers(self, chunks: Iterable[batch.Chunk]) -> Iterator[batch.Answers]:
        """Each chunk's answers, in input order (at most ``window`` chunks sent and not yet written)."""
        for answers in batch.in_order(chunks, self.submit, self.window):
            self.chunk.observe(answers)
            yield answers

    def submit(self, chunk: batch.Chunk) -> Future:
        """Send the chunk to the actor with the fewest chunks in flight."""
        self._inflight = [(i, f) for i, f in self._inflight if not f.done()]
        loads = [0] * len(self._actors)
        for i, _ in self._inflight:
            loads[i] += 1
        index = loads.index(min(loads))
        future = self._actors[index].solve.remote(chunk).future()
        self._inflight.append((index, future))
        return future

    def close(self) -> None:
        """Kill the actors; shut the cluster down when this process started it."""
        for actor in getattr(self, '_actors', ()):
            self._ray.kill(actor)
        self._actors = []
        if self._owns:
            self._ray.shutdown()
            self._owns = False


class _SolverActor:
    """A Ray actor holding one solver (made a Ray actor class by :class:`RayWorkers`)."""

    def __init__(self, spec: batch.SolverSpec, source: str):
        self.robot, self.solver = spec.load()
        self.source = source

    def ready(self) -> bool:
        return True

    def solve(self, chunk: batch.Chunk):
        return batch.answer_chunk(self.robot, self.solver, self.source, chunk)


def _cause(exc: BaseException) -> str:
    """The one-line message of the error a Ray actor raised (not Ray's traceback)."""
    cause = getattr(exc, 'cause', None) or exc
    text = str(cause).strip().splitlines()
    return text[-1] if text else type(cause).__name__
