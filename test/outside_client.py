"""A user beside a running mission: keeps its optimizer busy and injects faults by hand.

Run as a process (``python test/outside_client.py --mission M.yaml ...``) with the
mission's DDS environment. It does what an operator does with ``ros2 service call``:

* ``--busy``: calls ``/<ns>/optimizer/reconfigure`` again and again (a task of the
  mission, the baseline configuration, ``--population`` and ``--deadline``, ``--pause``
  s between an answer and the next call), so the supervisor's own requests meet a busy
  optimizer some of the time;
* ``--inject THRUSTER=KIND@TASK:SECONDS``: calls ``/<ns>/simulator/inject_fault`` once
  the supervisor's ``mission_status`` says that task has flown that long.

It prints one line per answer and per injection, and runs until SIGINT/SIGTERM.
"""

import argparse
import signal
import sys
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor

from auv_reconfig.core.mission import load_mission
from auv_reconfig.core.policy import mission_tasks
from auv_reconfig.ros import conversions as cv
from auv_reconfig_interfaces.msg import MissionStatus, PropulsionConfig, TaskSpec
from auv_reconfig_interfaces.srv import InjectFault, Reconfigure


def parse_args(argv):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--mission', required=True)
    ap.add_argument('--namespace', default='auv')
    ap.add_argument('--control-rate', type=float, default=50.0)
    ap.add_argument('--busy', action='store_true')
    ap.add_argument('--population', type=int, default=64)
    ap.add_argument('--deadline', type=float, default=3.0)
    ap.add_argument('--pause', type=float, default=0.0,
                    help='wall s between an answer and the next call')
    ap.add_argument('--inject', action='append', default=[],
                    metavar='THRUSTER=KIND@TASK:SECONDS')
    return ap.parse_args(argv)


def main(argv=None):
    args = parse_args(argv)
    mission = load_mission(args.mission)
    tasks = mission_tasks(mission, args.control_rate)
    injections = []
    for spec in args.inject:
        what, when = spec.split('@')
        thruster, kind = what.split('=')
        task, seconds = when.split(':')
        injections.append([thruster, kind, task, float(seconds), False])
    stop = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.append(1))
    rclpy.init(signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    node = rclpy.create_node('outside_client', namespace=args.namespace)
    reconfigure = node.create_client(Reconfigure, 'optimizer/reconfigure')
    inject = node.create_client(InjectFault, 'simulator/inject_fault')

    def on_status(msg):
        for item in injections:
            thruster, kind, task, seconds, done = item
            if done or msg.task_name != task or msg.state != 'running' \
                    or msg.task_time < seconds or not inject.service_is_ready():
                continue
            item[4] = True
            inject.call_async(InjectFault.Request(thruster=thruster, kind=kind))
            print(f'outside_client: injected {thruster} {kind} at {msg.task_time:.2f} s '
                  f'into {task}', flush=True)

    node.create_subscription(MissionStatus, 'mission_status', on_status, 10)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    base = mission.vehicle.baseline_configuration
    pending, calls, next_call, give_up = None, 0, 0.0, 0.0
    try:
        while not stop and rclpy.ok():
            executor.spin_once(timeout_sec=0.05)
            if not args.busy:
                continue
            if pending is not None and (pending.done() or time.monotonic() > give_up):
                if not pending.done():
                    reconfigure.remove_pending_request(pending)
                else:
                    res = pending.result()
                    print(f'outside_client: answer {calls}: success={res.success} '
                          f'{res.message[:60]}', flush=True)
                pending = None
                next_call = time.monotonic() + args.pause
            if pending is None and time.monotonic() >= next_call \
                    and reconfigure.service_is_ready():
                req = Reconfigure.Request()
                task = tasks[calls % len(tasks)]
                req.task = cv.task_to_msg(task, TaskSpec)
                req.current = cv.config_to_msg(base, PropulsionConfig)
                req.population, req.generations = args.population, 1000
                req.deadline, req.seed = args.deadline, calls
                pending = reconfigure.call_async(req)
                give_up = time.monotonic() + args.deadline + 30.0
                calls += 1
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
