"""The Jazzy ``main()`` every node shares: one-line start-up errors, a quick clean stop.

``run`` initialises rclpy with its own SIGINT/SIGTERM handling (a flag the spin
loop checks between callbacks, so no callback runs on a context that is going
down), builds the node, spins until the flag, a shutdown from outside or the
node's own ``exit_code``, then ``close()`` (timers, subscriptions and services
stop), ``destroy_node()`` and ``rclpy.try_shutdown()``. A ``ValueError`` from
*building* the node (a bad parameter or file, or a start-up value for a
parameter the node does not have) prints ``<node>: <reason>`` and exits with
status 2; an exception inside a callback keeps its traceback and ends the node
with status 1 — also one in a future's done callback (``SuiteNode.when_done``
keeps it, the spin loop raises it), which rclpy 7.1.6's EventsExecutor would
otherwise turn into a segmentation fault.

``entry`` wraps a node's ``main`` for its console script: once ``main`` has
returned and the output is flushed, the process ends at once (``os._exit``),
so stopping never waits for interpreter teardown (unloading numba, llvmlite
and DDS took seconds on a loaded machine). ``--help`` before ``--ros-args``
prints the node's usage and parameters (``ros.help``) and exits 0 without
starting it.
"""

import os
import signal
import sys
import threading
import traceback

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

from auv_reconfig.ros import intraprocess
from auv_reconfig.ros.params import undeclared_overrides
from auv_reconfig.ros.qos import BATCH_QOS

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def loop_executor():
    """Executor of the lockstep-loop nodes: rclpy's EventsExecutor unless told otherwise.

    The loop's speed is set by the per-message overhead of four processes in a
    ring; the events executor (C++ event queue) costs a fraction of the
    wait-set rebuild the SingleThreadedExecutor does per callback
    (``bench/bench_executor.py``: 0.45 of its CPU per control step, every loop
    node alike). ``AUV_RECONFIG_EXECUTOR=single`` selects the latter.

    rclpy 7.1.6's EventsExecutor segfaults on a *task* that raises (a future's
    done callback): the nodes react to futures only through
    ``SuiteNode.when_done``, which never lets one raise into it.
    """
    if os.environ.get('AUV_RECONFIG_EXECUTOR', 'events') == 'single':
        return SingleThreadedExecutor()
    from rclpy.experimental import EventsExecutor

    return EventsExecutor()


def install_stop_handlers():
    """SIGINT/SIGTERM set the returned event instead of raising wherever the code is."""
    stop = threading.Event()

    def handler(signum, frame):
        stop.set()

    if threading.current_thread() is threading.main_thread():
        for sig in STOP_SIGNALS:
            signal.signal(sig, handler)
    return stop


def _raise_callback_error(node):
    """Raise what a ``when_done`` callback of ``node`` raised (kept out of the executor)."""
    exc = getattr(node, 'callback_error', None)
    if exc is not None:
        node.callback_error = None
        raise exc


def run(node_factory, args=None, executor_factory=loop_executor, name='node',
        startup_errors=(ValueError,), intra_process=(), record_batch=None):
    """Build the node with ``node_factory()`` and spin it; return the exit status.

    ``node_factory`` may be a sequence of factories: the nodes are composed in one
    process and spun by one executor (``nodes/loop.py``), each with its own name,
    parameters and topics, and the process ends when the first of them ends.
    A node may end the spin itself by setting ``node.exit_code`` (not None); it
    may define ``finish(executor)`` (last messages out after its own exit),
    ``drain(executor)`` (what is still in flight after a stop signal) and ``close()``;
    a process of one node that defines ``spin(executor, timeout_sec)`` has it run each
    turn of the spin loop in place of ``executor.spin_once`` (the recorder's batches).
    ``startup_errors`` raised while building a node are printed as one line.
    ``intra_process`` names the topics composed nodes hand each other within the
    process (``ros.intraprocess``) instead of through the middleware alone;
    ``record_batch`` = (topics, batch topic): those of them that go to a batched
    recorder in batches, on the batch topic (published by the first node).
    """
    factories = tuple(node_factory) if isinstance(node_factory, (list, tuple)) \
        else (node_factory,)
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = install_stop_handlers()
    batched, batch_topic = record_batch or ((), None)
    bus = intraprocess.compose(rclpy.get_default_context(), intra_process, batched) \
        if intra_process else None
    nodes = []
    executor = None
    status = 0

    def ended():
        return [n for n in nodes if getattr(n, 'exit_code', None) is not None]

    def raise_errors():
        for n in nodes:
            _raise_callback_error(n)

    try:
        try:
            for factory in factories:
                nodes.append(factory())
                why = undeclared_overrides(nodes[-1])
                if why:
                    raise ValueError(why)
        except startup_errors as exc:
            print(f'{name}: {exc}', file=sys.stderr)
            return 2
        if bus is not None and batch_topic is not None:
            bus.attach_recorder(nodes[0], batch_topic, BATCH_QOS)
        executor = executor_factory()
        if bus is not None:
            executor = intraprocess.Executor(executor, bus)
        for n in nodes:
            executor.add_node(n)
        spin = getattr(nodes[0], 'spin', None) if len(nodes) == 1 else None
        while not stop.is_set() and rclpy.ok() and not ended():
            if spin is not None:
                spin(executor, 0.1)
            else:
                executor.spin_once(timeout_sec=0.1)
            raise_errors()
        done = ended()
        if done:
            status = int(done[0].exit_code)
            for n in done:
                if hasattr(n, 'finish'):
                    n.finish(executor)
        elif stop.is_set() and rclpy.ok():
            for n in nodes:
                if hasattr(n, 'drain'):
                    n.drain(executor)
        raise_errors()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for n in nodes:
            if hasattr(n, 'close'):
                n.close()
        for n in nodes:
            if executor is not None:
                executor.remove_node(n)
        if executor is not None and hasattr(executor, 'shutdown'):
            executor.shutdown(timeout_sec=0.5)
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown()
    return status


def node_help(main):
    """The ``--help`` text of the node whose module defines ``main`` (None: it has its own)."""
    from pathlib import Path

    from auv_reconfig.ros import help as node_help_text

    module = sys.modules.get(main.__module__)
    if module is None or getattr(module, 'OWN_HELP', False):
        return None
    name = Path(module.__file__).stem
    members = getattr(module, 'MEMBERS', None)
    if members is not None:  # a composed process: its nodes' parameters
        return node_help_text.composed_help(name, module.__doc__, [
            (cls.__module__.rsplit('.', 1)[-1], sys.modules[cls.__module__].PARAMS)
            for cls in members])
    return node_help_text.params_help(name, module.__doc__, getattr(module, 'PARAMS', ()))


def entry(main):
    """The console-script form of ``main``: run it, flush, end the process at once."""
    def console():
        from auv_reconfig.ros.help import wants_help

        if wants_help(sys.argv[1:]):
            text = node_help(main)
            if text is not None:
                try:
                    print(text)
                    sys.stdout.flush()
                except BrokenPipeError:  # piped into a reader that stopped (| head)
                    pass
                os._exit(0)
        try:
            status = main()
        except SystemExit as exc:
            status = exc.code if isinstance(exc.code, int) else 1
        except BaseException:  # noqa: BLE001 - printed like the interpreter would, then exit
            traceback.print_exc()
            status = 1
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(int(status or 0))
    console.__doc__ = main.__doc__
    return console
