"""Running ``grasp_ik_node``: its executors and threads, the stop signals, ``main`` and its exit status.

:class:`NodeRunner` spins the node's solve node (``~/solve``) on a single-threaded executor and
thread of its own, its intake (the input subscriptions, :mod:`grasp_ik_ros.ros.intake`) on another,
and the node (its other services and parameters, in callback groups) on a multi-threaded executor.
:func:`main` handles SIGINT and SIGTERM itself: they ask the node to stop
while it is still up, so the teaching bag is saved and the last events published before rclpy is
shut down, and a long solve is abandoned after :data:`~grasp_ik_ros.ros.node.SHUTDOWN_GRACE`.
"""

from __future__ import annotations

import faulthandler
import gc
import os
import signal
import sys
import threading
import time
import traceback
from collections.abc import Sequence

import rclpy
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

from grasp_ik_ros.ros.command import NODE_NAME, build_parser, params_file_problem, split_ros_args
from grasp_ik_ros.ros.errors import StartupError, one_line
from grasp_ik_ros.ros.node import SHUTDOWN_GRACE, GraspIKNode

#: Longest wait (s) of one executor turn (bounds the reaction to a stop signal).
SPIN_PERIOD = 0.1
#: Threads of the multi-threaded executor: one per callback group (record, reload, parameters), one spare.
EXECUTOR_THREADS = 4


class NodeRunner:
    """Spins a :class:`GraspIKNode`: solve node and intake on threads of their own, the rest multi-threaded.

    Args:
        node: the node.
        stop: set to make :meth:`spin` return (a signal handler's); default a new one (:meth:`stop`).
    """

    def __init__(self, node: GraspIKNode, stop: threading.Event | None = None):
        self.node = node
        self._stopping = stop if stop is not None else threading.Event()
        self._solving = SingleThreadedExecutor(context=node.context)
        self._solving.add_node(node.solve_node)
        self._others = MultiThreadedExecutor(num_threads=EXECUTOR_THREADS, context=node.context)
        self._others.add_node(node)
        self._thread = threading.Thread(target=self._spin, args=(self._solving,), name='grasp_ik_solve', daemon=True)
        self._intakes = node.intakes
        self._intake_threads = [threading.Thread(target=self._take, args=(intake,), name=f'grasp_ik_{intake.role}',
                                                 daemon=True) for intake in self._intakes]

    def spin(self) -> None:
        """Spin until the node's context is shut down (SIGINT, SIGTERM, ``rclpy.shutdown``) or :meth:`stop`."""
        self._thread.start()
        for thread in self._intake_threads:
            thread.start()
        self._spin(self._others)

    def stop(self, timeout: float = 5.0) -> None:
        """Make :meth:`spin` return (within :data:`SPIN_PERIOD`) and let the executors go."""
        self._stopping.set()
        self.finish(timeout)

    def finish(self, timeout: float) -> bool:
        """After :meth:`spin` returned: wait for the solve and intake threads, then shut the executors down.

        Returns:
            Whether the threads ended within ``timeout`` (else one is still in a callback).
        """
        self._stopping.set()
        deadline = time.monotonic() + timeout
        threads = [self._thread, *self._intake_threads]
        for thread in threads:
            if thread.ident is not None:
                thread.join(max(0.0, deadline - time.monotonic()))
        if any(thread.is_alive() for thread in threads):
            return False
        for executor in (self._solving, *(intake.executor for intake in self._intakes), self._others):
            executor.shutdown(timeout_sec=0)
        return True

    def _take(self, intake) -> None:
        self._spin(intake)

    def _spin(self, executor) -> None:
        # spin with a timeout: the loop sees a stop or a shut-down context within SPIN_PERIOD (and, very
        # rarely, rclpy 7.1 loses the wake-up of a wait without a timeout)
        while self.node.context.ok() and not self._stopping.is_set():
            try:
                executor.spin_once(timeout_sec=SPIN_PERIOD)
            except ExternalShutdownException:
                return
            except Exception as exc:
                if not self.node.context.ok():
                    return  # shut down between two waits (rclpy raises "the given context is not valid")
                # an error outside the callbacks (which catch their own), e.g. sending a response to a
                # client that has gone: the executor goes on serving
                self.node.get_logger().error(f'executor: {type(exc).__name__}: {one_line(exc)}',
                                             throttle_duration_sec=1.0)


#: The interpreter's thread switch interval (s) while the node shuts down (see ``_stop``).
SHUTDOWN_SWITCH_INTERVAL = 2e-4


def _cannot_start(reason: str) -> int:
    print(f'{NODE_NAME}: cannot start: {reason}', file=sys.stderr, flush=True)
    return 2


def main(args: Sequence[str] | None = None) -> int:
    """Run the node until SIGINT or SIGTERM (or ``rclpy`` shutdown).

    The signals only ask the node to stop (rclpy's own handlers, which shut the context down at once,
    are not installed): the teaching bag is then saved and the last events published while the node
    is still up, what is running is waited for at most :data:`~grasp_ik_ros.ros.node.SHUTDOWN_GRACE`
    (a long solve is abandoned: every taught example is on the disk already), so SIGTERM exits within
    1 s. A signal during the start (the bags still loading) ends the process at once.

    Args:
        args: command-line arguments without the program name; None reads ``sys.argv[1:]``.

    Returns:
        The exit status: 0 after a clean shutdown, 1 when taught examples were lost at shutdown (the
        teaching folder was taken away), 2 when the node cannot start (the reason is one line on
        standard error).
    """
    own, ros_args = split_ros_args(list(sys.argv[1:] if args is None else args))
    build_parser().parse_args(own)
    if hasattr(faulthandler, 'register') and hasattr(signal, 'SIGUSR1'):
        faulthandler.register(signal.SIGUSR1, all_threads=True)  # `kill -USR1 <pid>`: Python stacks to stderr
    stop = threading.Event()
    started = threading.Event()

    def on_signal(*_) -> None:
        if not started.is_set():  # still starting (loading its bags): nothing is held yet, every write is atomic
            os._exit(0)
        stop.set()

    for number in (signal.SIGINT, signal.SIGTERM):
        signal.signal(number, on_signal)
    problem = params_file_problem(ros_args)
    if problem:
        return _cannot_start(problem)
    try:
        rclpy.init(args=[NODE_NAME, *ros_args], signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:
        return _cannot_start(f'the ROS arguments were refused: {one_line(exc)}')
    node = runner = None
    status = 0
    try:
        node = GraspIKNode()
        # what the start made (robot, examples, compiled kernels) is kept out of the collector's sweeps: a full
        # collection stops every thread, the intake's too (seen on a Panda node: 4 of 130-320 ms in 75 s)
        gc.collect()
        gc.freeze()
        started.set()
        runner = NodeRunner(node, stop)
        runner.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except StartupError as exc:
        status = _cannot_start(str(exc))
    except Exception as exc:
        if node is None:
            status = _cannot_start(f'{type(exc).__name__}: {one_line(exc)}')
        else:
            node.get_logger().fatal(f'stopped by an error: {traceback.format_exc()}')
            status = 1
    finally:
        if node is not None:
            status = _stop(node, runner, status)
        rclpy.try_shutdown()
    return status


def _stop(node: GraspIKNode, runner: NodeRunner | None, status: int) -> int:
    stop_started = time.monotonic()
    # A solve still running holds the GIL between its switch intervals; every file operation of the
    # teaching bag's save gives the GIL up and waits up to one interval to get it back (5 ms by
    # default: ~0.9 s for one save seen). A short interval from here on keeps the exit within 1 s.
    sys.setswitchinterval(SHUTDOWN_SWITCH_INTERVAL)
    finished = node.close()
    if node.close_error and status == 0:
        status = 1
    if finished and runner is not None:  # no executor thread may be in rcl when the nodes are destroyed
        finished = runner.finish(max(0.1, SHUTDOWN_GRACE - (time.monotonic() - stop_started)) + SPIN_PERIOD)
    if not finished:
        # a callback still runs (a long solve): Python would wait for its thread at exit
        node.get_logger().warning(f'stopping while {", ".join(node.running()) or "the outbox"} still runs '
                                  '(abandoned; every taught example is saved)')
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(status)
    node.destroy_node()
    return status


if __name__ == '__main__':
    sys.exit(main())
