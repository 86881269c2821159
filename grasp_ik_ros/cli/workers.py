"""Who solves a batch's chunks: this process, N local worker processes, or the actors of a Ray cluster.

Each engine has ``submit(chunk) -> Future`` of the chunk's :class:`~grasp_ik_ros.cli.batch.Answers`,
``chunk`` (lines a chunk), ``window`` (chunks in flight), ``lost`` (the errors of a worker lost),
``description`` and ``close()``. Every worker holds one solver, loaded
once, the model fitted and warmed as the serial run's (``GraspSolver.prepare``); a solve depends on
its contact set alone, so the answers are the serial run's, bit for bit.

Local workers are forked from this process after it has loaded the solver (Linux: no second load,
the memory shared copy-on-write until written; elsewhere they are spawned and load it themselves).
Ray is imported only here and only for ``--ray`` (the optional extra ``grasp_ik_ros[ray]``): one
actor per worker, each loading the solver from the :class:`~grasp_ik_ros.cli.batch.SolverSpec`
(robot, hand and examples paths must exist on every node: the shipped ones always do), the input
streamed to them from here, each chunk to the actor with the fewest chunks in flight.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import sys
import time
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool

from grasp_ik_ros.cli import batch
from grasp_ik_ros.errors import InvalidParameterError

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


class LocalWorkers:
    """``--workers N``: N processes of this machine (a process pool fed chunks in order)."""

    def __init__(self, count: int, spec: batch.SolverSpec, robot, solver, source: str):
        global _STATE
        fork = sys.platform.startswith('linux')
        context = multiprocessing.get_context('fork' if fork else 'spawn')
        if fork:
            _STATE = (robot, solver, source)  # inherited by the forked workers
        self.window = batch.WINDOW_PER_WORKER * count
        self.chunk = batch.CHUNK_LINES
        self.description = f'{count} local worker processes'
        self.lost = (BrokenProcessPool,)  # a worker died (killed, out of memory)
        sys.stdout.flush()  # a forked worker flushes its copy of the buffers when it exits
        sys.stderr.flush()
        self._pool = ProcessPoolExecutor(count, mp_context=context, initializer=_init_worker,
                                         initargs=(None if fork else spec, source))
        self._pool.submit(int).result()  # every worker started now, before this process starts any thread

    def submit(self, chunk: batch.Chunk) -> Future:
        """Queue the chunk for the next free worker."""
        return self._pool.submit(_solve_chunk, chunk)

    def close(self) -> None:
        """Cancel what is queued, let the workers finish their chunk and exit."""
        self._pool.shutdown(wait=True, cancel_futures=True)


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
        self.chunk = batch.RAY_CHUNK_LINES
        self.lost = (ray.exceptions.RayActorError, ray.exceptions.WorkerCrashedError, ray.exceptions.NodeDiedError)
        where = 'a local Ray cluster' if address == 'local' and self._owns else f'the Ray cluster {address}'
        self.description = f'{count} Ray actors on {where}'
        self._inflight: list[tuple[int, Future]] = []
        if not quiet:
            print(f'ray: {count} actors on {where} ready in {self.startup_s:.1f} s (cluster {cluster_s:.1f} s, '
                  f'actors loading the solver {self.startup_s - cluster_s:.1f} s)', file=sys.stderr)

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
