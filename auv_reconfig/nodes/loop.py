"""The lockstep loop composed: simulator, controller, allocator and supervisor in one process.

What a ROS 2 component container does for C++ nodes: the four nodes of the
control loop, each with its own name, parameters (``--params-file`` sections
keyed by node name, as for the separate executables), topics and services, built
in one process and spun by one executor (rclpy's EventsExecutor, see
``ros.runner.loop_executor``). The graph a user sees is the same four nodes;
what goes is the middleware's work between them: what one of them publishes
for another (``graph.names.INTRA_PROCESS``) is handed over within the process
as the same message object (``ros.intraprocess``, as rclcpp's intra-process
communication does), and published on the middleware too for the recorder and
any other process; for a batched recorder (``batched: true``, what
``--composed`` starts) the per-step topics go in one ``RecordBatch`` per
``ros.intraprocess.RECORD_PERIOD`` in place of nine messages per step. So the
loop costs under half the CPU of the separate processes (``bench/bench_loop.py``'s
composed way) and takes one core at most, leaving the other to the search. An
outside publisher on one of those topics is not heard by the composed loop (run
the separate executables to drive one of its nodes by hand).

The process ends when the supervisor ends the mission, with its exit status
(0 complete, 3 degraded, 1 failed, 2 refused); a stop signal or an exception in
any of the four ends all four, each closed as the separate node would be (the
simulator's final loop statistics, every node's message counts).
``auv-reconfig mission --composed`` runs it in place of the four executables.

Usage::

    ros2 run auv_reconfig loop --ros-args -r __ns:=/auv --params-file simulator.yaml
        --params-file controller.yaml --params-file allocator.yaml
        --params-file supervisor.yaml

(one command line; each file keyed ``/**/<node>:``, as ``config/<node>.yaml``).

Parameters: those of each node (``ros2 run auv_reconfig simulator --help`` and so on).
"""

from auv_reconfig.graph import names
from auv_reconfig.nodes.allocator import AllocatorNode
from auv_reconfig.nodes.controller import ControllerNode
from auv_reconfig.nodes.simulator import SimulatorNode
from auv_reconfig.nodes.supervisor import SupervisorNode
from auv_reconfig.ros.runner import entry, run

# names.LOOP_MEMBERS, in the order the separate executables start: the clock's owner
# first. Each node's name is its module's (``nodes/<name>.py``), as for every suite node.
MEMBERS = (SimulatorNode, ControllerNode, AllocatorNode, SupervisorNode)


def main(args=None):
    """Run the four loop nodes in one process."""
    return run(MEMBERS, args, name=names.LOOP, intra_process=names.INTRA_PROCESS,
               record_batch=(names.RECORD_BATCHED, names.RECORD_BATCH))


console = entry(main)

if __name__ == '__main__':
    console()
