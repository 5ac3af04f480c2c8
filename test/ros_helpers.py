"""In-process node fixtures shared by the node-tier tests."""

import contextlib
import threading

import rclpy
from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor
from rclpy.parameter import Parameter

from auv_reconfig.nodes.optimizer import OptimizerNode


@contextlib.contextmanager
def optimizer_in_thread(client_name, threads=4):
    """(optimizer node, client node, client executor) on a context of their own.

    The optimizer spins on a MultiThreadedExecutor in a thread, as in its main();
    the client node is spun by the test through the returned executor.
    """
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    # nice 0: an in-process node must not lower the priority of the whole test run.
    node = OptimizerNode(context=ctx, parameter_overrides=[Parameter('nice', value=0)])
    ex = MultiThreadedExecutor(num_threads=threads, context=ctx)
    ex.add_node(node)
    thread = threading.Thread(target=ex.spin, daemon=True)
    thread.start()
    client_node = rclpy.create_node(client_name, context=ctx)
    cex = SingleThreadedExecutor(context=ctx)
    cex.add_node(client_node)
    try:
        yield node, client_node, cex
    finally:
        node.close()
        ex.shutdown()
        cex.shutdown()
        client_node.destroy_node()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
        thread.join(timeout=5)
