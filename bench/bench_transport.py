"""What one message costs the middleware alone: the floor under the loop's CPU per step.

``python bench/bench_transport.py [--round-trips 4000] [--runs 2]`` runs two rclpy
processes that only pass messages: this one publishes ``ping``, an echo process
(``--echo``, started here) republishes each one on ``pong``, and each ``pong``
sends the next ``ping`` — no computation, nothing else on the graph. Both
processes use the loop nodes' executor (``ros.runner.loop_executor``) and QoS
(``ros.qos.LOOP_QOS``), so a message crosses Fast DDS's shared-memory transport
exactly as the suite's do. With ``--listener`` a third process subscribes to both
topics as the recorder does (raw), so every message has two readers.

Per message type (std_msgs/Bool, the smallest; nav_msgs/Odometry, the loop's
largest) it prints the CPU µs (user + system, from ``/proc``, over the timed
round trips only) that one message costs all processes together: one publish and
its takes. The loop passes 9 messages per control step with 12 takes (21 with the
recorder): the ``BENCH`` line gives the per-message cost and that floor,

    BENCH transport_us_per_message=<Bool, one reader> transport_us_per_message_odom=<..>
    transport_us_per_message_two_readers=<Bool, two readers>
    loop_floor_ms_per_step=<9 messages and 12 takes> loop_floor_ms_per_step_recorded=<..>

which is what the five nodes would cost per step if their callbacks did no work.
Every process runs with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and a run-unique
ROS_DOMAIN_ID (set here when the caller has not).
"""

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('ROS_DOMAIN_ID', str(os.getpid() % 100 + 1))

# What the loop passes per control step (README, "The node suite"): 9 messages
# published (thruster_state, odom, /clock; reference; wrench_desired,
# control_integral; thruster_command, wrench_achieved, allocation_saturated) and the
# takes of their loop readers (12); the recorder takes all 9 as well.
PUBLISHED = 9
TAKES = 12
TAKES_RECORDED = TAKES + PUBLISHED
TICK = os.sysconf('SC_CLK_TCK')


def _cpu_seconds(pid):
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICK


def _message(kind):
    if kind == 'bool':
        from std_msgs.msg import Bool
        return Bool
    from nav_msgs.msg import Odometry
    return Odometry


def _node(name):
    import rclpy
    rclpy.init()
    return rclpy, rclpy.create_node(name)


def _serve(rclpy, node):
    """Spin ``node`` as the suite's runner does, until this process's stdin closes."""
    import threading

    from auv_reconfig.ros.runner import loop_executor
    closed = threading.Event()
    threading.Thread(target=lambda: (sys.stdin.read(), closed.set()), daemon=True).start()
    ex = loop_executor()
    ex.add_node(node)
    print('ready', flush=True)
    while not closed.is_set():
        ex.spin_once(timeout_sec=0.1)
    ex.remove_node(node)
    node.destroy_node()
    rclpy.shutdown()


def echo(kind):
    """The echo process: every ``ping`` back on ``pong``."""
    from auv_reconfig.ros.qos import LOOP_QOS
    rclpy, node = _node('echo')
    cls = _message(kind)
    pub = node.create_publisher(cls, 'pong', LOOP_QOS)
    node.create_subscription(cls, 'ping', pub.publish, LOOP_QOS)
    _serve(rclpy, node)


def listen():
    """The recorder-like listener: both topics, raw, nothing done with them."""
    from std_msgs.msg import Bool

    from auv_reconfig.ros.qos import LOOP_QOS
    rclpy, node = _node('listener')
    for topic in ('ping', 'pong'):
        node.create_subscription(Bool, topic, lambda _m: None, LOOP_QOS, raw=True)
    _serve(rclpy, node)


def _start(*flags):
    proc = subprocess.Popen([sys.executable, __file__, *flags], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True)
    if proc.stdout.readline().strip() != 'ready':
        raise SystemExit(f'bench_transport: {" ".join(flags)} did not start')
    return proc


def measure(kind, round_trips, listener):
    """CPU µs per message (one publish, its takes) over ``round_trips`` ping-pongs."""
    from auv_reconfig.ros.qos import LOOP_QOS
    others = [_start('--echo', kind)] + ([_start('--listen')] if listener else [])
    try:
        from auv_reconfig.ros.runner import loop_executor
        rclpy, node = _node('ping')
        cls = _message(kind)
        pub = node.create_publisher(cls, 'ping', LOOP_QOS)
        state = {'left': 0, 'done': None}

        def on_pong(msg):
            state['left'] -= 1
            if state['left'] > 0:
                pub.publish(msg)
            else:
                state['done'] = time.monotonic()

        sub = node.create_subscription(cls, 'pong', on_pong, LOOP_QOS)
        ex = loop_executor()
        ex.add_node(node)
        deadline = time.monotonic() + 30.0
        # Matched both ways, and a first round trip through (a ping sent before the
        # echo's writer matched this reader is lost: sent again until one comes back).
        while pub.get_subscription_count() < len(others) or sub.get_publisher_count() < 1:
            ex.spin_once(timeout_sec=0.05)
            if time.monotonic() > deadline:
                raise SystemExit('bench_transport: the echo did not match')
        state.update(left=1, done=None)
        while state['done'] is None:
            pub.publish(cls())
            ex.spin_once(timeout_sec=0.2)
            if time.monotonic() > deadline:
                raise SystemExit('bench_transport: no answer from the echo')
        pids = [os.getpid()] + [p.pid for p in others]
        for left in (200, round_trips):  # a warm-up, then the timed round trips
            state.update(left=left, done=None)
            cpu0 = [_cpu_seconds(p) for p in pids]
            t0 = time.monotonic()
            pub.publish(cls())
            while state['done'] is None:
                ex.spin_once(timeout_sec=1.0)
                if time.monotonic() - t0 > 120.0:
                    raise SystemExit('bench_transport: the round trips stalled')
            cpu = sum(_cpu_seconds(p) - c for p, c in zip(pids, cpu0, strict=True))
        wall = state['done'] - t0
        ex.remove_node(node)
        node.destroy_node()
        rclpy.shutdown()
        return cpu / (2 * round_trips) * 1e6, wall / round_trips * 1e6
    finally:
        for p in others:
            p.stdin.close()
            p.wait(timeout=30)


def main(argv=None):
    """Run the bench (or, with --echo/--listen, one of its helper processes)."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--round-trips', type=int, default=4000)
    ap.add_argument('--runs', type=int, default=2, help='repeats of each case (default 2)')
    ap.add_argument('--echo', choices=('bool', 'odom'), help=argparse.SUPPRESS)
    ap.add_argument('--listen', action='store_true', help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.echo:
        return echo(a.echo)
    if a.listen:
        return listen()
    if a.round_trips < 100 or a.runs < 1:
        ap.error(f'--round-trips must be >= 100 and --runs >= 1, got {a.round_trips} '
                 f'and {a.runs}')
    cases = (('bool', False), ('odom', False), ('bool', True))
    found = {c: [] for c in cases}
    print(f'load average {os.getloadavg()[0]:.1f}; {a.round_trips} round trips per run',
          flush=True)
    for _ in range(a.runs):
        for case in cases:  # interleaved: a change of the machine's load hits all alike
            us, rtt = measure(case[0], a.round_trips, case[1])
            found[case].append(us)
            print(f'  {case[0]:<5} {"two readers" if case[1] else "one reader":<12}'
                  f' {us:7.1f} µs CPU per message   round trip {rtt:7.1f} µs wall',
                  flush=True)
    bool1, odom1, bool2 = (statistics.median(found[c]) for c in cases)
    take = bool2 - bool1  # what a second reader adds to a message
    floor = (PUBLISHED * (bool1 - take) + TAKES * take) / 1000
    floor_rec = (PUBLISHED * (bool1 - take) + TAKES_RECORDED * take) / 1000
    print(f'load average {os.getloadavg()[0]:.1f} after')
    print(f'BENCH transport_us_per_message={bool1:.1f} transport_us_per_message_odom={odom1:.1f} '
          f'transport_us_per_message_two_readers={bool2:.1f} '
          f'loop_floor_ms_per_step={floor:.2f} loop_floor_ms_per_step_recorded={floor_rec:.2f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
