"""Recorder benchmark and suite traffic generator.

``python bench/bench_recorder.py``            measure the sustained recording rate:
    1. the bag writer alone (serialized suite messages -> zstd MCAP), messages/s;
    2. end to end over DDS: a publisher process sends the suite's topics at a
       stepped total rate to a recorder process for ``--seconds`` each step;
       a step passes when the bag holds exactly what was published, per topic.
       The highest passing rate is the sustained rate.
``python bench/bench_recorder.py publish``    publish suite traffic (used by tests):
    ``--count`` messages per topic at ``--rate`` Hz per topic, after every topic has
    ``--subscribers`` matched subscriptions; prints the per-topic counts as JSON.

Every process runs with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and a run-unique
ROS_DOMAIN_ID (set here when the caller has not).
"""

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('ROS_DOMAIN_ID', str(os.getpid() % 100 + 1))
sys.path.insert(0, str(ROOT))

THRUSTERS = ('stern_port', 'stern_starboard', 'bow_vertical', 'stern_vertical')


def suite_messages(i, t, namespace='auv'):
    """One message of every suite topic, number ``i`` at sim time ``t`` s: {topic: msg}.

    Topic names are resolved in ``namespace`` (where the recorder under test runs).
    """
    from builtin_interfaces.msg import Time
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from geometry_msgs.msg import AccelStamped, Transform, Twist, WrenchStamped
    from nav_msgs.msg import Odometry
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Bool
    from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint
    from visualization_msgs.msg import Marker, MarkerArray

    from auv_reconfig.graph import names
    from auv_reconfig_interfaces.msg import (
        FaultEvent,
        MissionStatus,
        OptimizerProgress,
        ReconfigurationEvent,
    )

    stamp = Time(sec=int(t), nanosec=int((t % 1) * 1e9))
    odom = Odometry()
    odom.header.stamp, odom.header.frame_id, odom.child_frame_id = stamp, 'world_ned', \
        'base_link_frd'
    odom.pose.pose.position.x = 0.5 * t
    odom.pose.pose.orientation.w = 1.0
    odom.twist.twist.linear.x = 0.5
    state = JointState()
    state.header.stamp = stamp
    state.name = [f'{n}_{j}' for n in THRUSTERS for j in ('azimuth', 'elevation', 'propeller')]
    state.position = [0.1, 0.0, 0.0] * len(THRUSTERS)
    state.velocity = [0.0, 0.0, 200.0] * len(THRUSTERS)
    state.effort = [0.0, 0.0, 5.0 + (i % 7)] * len(THRUSTERS)
    command = JointState(header=state.header, name=[f'{n}_propeller' for n in THRUSTERS],
                         effort=[5.0] * len(THRUSTERS))
    setpoint = JointState(header=state.header,
                          name=[f'{n}_{a}' for n in THRUSTERS for a in ('azimuth', 'elevation')],
                          position=[0.1, 0.0] * len(THRUSTERS))
    wrench = WrenchStamped()
    wrench.header.stamp, wrench.header.frame_id = stamp, 'base_link_frd'
    wrench.wrench.force.x = 10.0
    ref = MultiDOFJointTrajectory()
    ref.header.stamp, ref.header.frame_id = stamp, 'world_ned'
    ref.joint_names = ['tracking_point']
    point = MultiDOFJointTrajectoryPoint(transforms=[Transform()], velocities=[Twist()],
                                         accelerations=[Twist()])
    point.transforms[0].translation.x = 0.5 * t
    point.transforms[0].rotation.w = 1.0
    ref.points = [point]
    status = MissionStatus(mission='bench', task_index=0, task_count=1, task_name='transit',
                           state='running', task_time=t, tracking_error=0.01,
                           configuration='rsm_fixed')
    status.header.stamp = stamp
    event = ReconfigurationEvent(task_name='transit', success=True, applied=True,
                                 latency=1.0, generations=40, evaluations=2560)
    event.new_config.name = f'cfg{i}'
    event.new_config.azimuth = [0.1] * 4
    event.new_config.elevation = [0.0] * 4
    progress = OptimizerProgress(task_name='transit', generation=i % 40, generations=40,
                                 evaluations=64 * (i % 40), best_objective=1.0 / (1 + i))
    integral = AccelStamped()
    integral.header.stamp, integral.header.frame_id = stamp, 'world_ned'
    integral.accel.linear.y = 0.001 * (i % 5)
    fault = FaultEvent(thruster=THRUSTERS[i % 4], kind='efficiency', efficiency=0.5,
                       source='injected')
    fault.header.stamp = stamp
    diagnostics = DiagnosticArray(status=[DiagnosticStatus(name=f'thruster {n}', message='ok')
                                          for n in THRUSTERS])
    diagnostics.header.stamp = stamp
    msgs = {
        names.CLOCK: Clock(clock=stamp),
        names.ODOM: odom,
        names.THRUSTER_STATE: state,
        names.THRUSTER_COMMAND: command,
        names.THRUSTER_SETPOINT: setpoint,
        names.WRENCH_DESIRED: wrench,
        names.WRENCH_ACHIEVED: wrench,
        names.ALLOCATION_SATURATED: Bool(data=bool(i % 2)),
        names.CONTROL_INTEGRAL: integral,
        names.REFERENCE: ref,
        names.MISSION_STATUS: status,
        names.RECONFIGURATION: event,
        names.FAULTS: fault,
        names.OPTIMIZER_PROGRESS: progress,
        names.DIAGNOSTICS: diagnostics,
        names.VISUALIZATION: MarkerArray(markers=[Marker(ns='thrust', id=k, type=Marker.ARROW)
                                                  for k in range(4)]),
    }
    if names.TF_AVAILABLE:
        from geometry_msgs.msg import TransformStamped
        from tf2_msgs.msg import TFMessage

        msgs[names.TF] = TFMessage(transforms=[TransformStamped()])
    assert set(msgs) == set(names.TOPIC_TYPES), 'a suite topic has no sample message'
    return {names.resolve(k, namespace): v for k, v in msgs.items()}


def publish_main(argv=None):
    """Publish suite traffic; print {topic: count} as JSON on stdout. Exit 0 when acked."""
    parser = argparse.ArgumentParser(prog='bench_recorder.py publish')
    parser.add_argument('--count', type=int, default=100, help='messages per topic')
    parser.add_argument('--rate', type=float, default=100.0, help='per-topic rate, Hz')
    parser.add_argument('--subscribers', type=int, default=1,
                        help='matched subscriptions to wait for on every topic')
    parser.add_argument('--topics', default='', help='comma-separated subset')
    parser.add_argument('--depth', type=int, default=1000, help='publisher history depth')
    parser.add_argument('--timeout', type=float, default=30.0, help='s to wait for matches')
    args = parser.parse_args(argv)

    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    rclpy.init()
    node = rclpy.create_node('suite_traffic')
    sample = suite_messages(0, 0.0)
    topics = [t for t in sample if not args.topics or t in args.topics.split(',')]
    qos = QoSProfile(depth=args.depth, reliability=ReliabilityPolicy.RELIABLE)
    pubs = {t: node.create_publisher(type(sample[t]), t, qos) for t in topics}
    deadline = time.monotonic() + args.timeout
    while any(p.get_subscription_count() < args.subscribers for p in pubs.values()):
        if time.monotonic() > deadline:
            print('suite_traffic: subscribers did not match in time', file=sys.stderr)
            return 3
        time.sleep(0.05)
    time.sleep(0.3)  # let both sides finish matching before the first message
    period = 1.0 / args.rate
    start = time.monotonic()
    counts = dict.fromkeys(topics, 0)
    for i in range(args.count):
        msgs = suite_messages(i, i * period)
        for t in topics:
            pubs[t].publish(msgs[t])
            counts[t] += 1
        delay = start + (i + 1) * period - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    elapsed = time.monotonic() - start
    acked = all(p.wait_for_all_acked(rclpy.duration.Duration(seconds=30)) for p in pubs.values())
    print(json.dumps({'counts': counts, 'elapsed': elapsed, 'acked': acked}), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0 if acked else 4


def bench_writer(n_rounds=2000):
    """Messages/s the bag writer alone sustains on the suite mix (serialized beforehand)."""
    from rclpy.serialization import serialize_message

    from auv_reconfig.recording import BagWriter

    payloads = [(t, serialize_message(m)) for i in range(50)
                for t, m in suite_messages(i, i * 0.05).items()]
    types = {t: f'{type(m).__module__.split(".")[0]}/msg/{type(m).__name__}'
             for t, m in suite_messages(0, 0.0).items()}
    with tempfile.TemporaryDirectory() as tmp:
        bag = BagWriter(Path(tmp) / 'b')
        for t, ty in types.items():
            bag.add_topic(t, ty)
        n = 0
        t0 = time.perf_counter()
        for r in range(n_rounds):
            for t, data in payloads[(r % 50) * len(types):(r % 50 + 1) * len(types)]:
                bag.write(t, data, time.time_ns())
                n += 1
        bag.close()
        elapsed = time.perf_counter() - t0
        size = bag.mcap_path.stat().st_size
    return n / elapsed, n, size


def run_step(total_rate, seconds, env, depth=1000):
    """Record a publisher at ``total_rate`` msg/s; return (published, recorded) dicts."""
    from auv_reconfig.graph import names
    from auv_reconfig.recording import BagReader

    n_topics = len(names.TOPIC_TYPES)
    per_topic = total_rate / n_topics
    count = max(1, int(per_topic * seconds))
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / 'bag'
        rec = subprocess.Popen(
            [sys.executable, '-m', 'auv_reconfig.nodes.recorder', '--ros-args', '-r',
             '__ns:=/auv', '-p', f'output:={out}', '-p', f'queue_depth:={depth}'],
            env=env, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        try:
            pub = subprocess.run(
                [sys.executable, __file__, 'publish', '--count', str(count), '--rate',
                 str(per_topic), '--depth', str(depth)],
                env=env, cwd=ROOT, capture_output=True, text=True, timeout=seconds * 5 + 60)
        finally:
            rec.send_signal(signal.SIGINT)
            rec.wait(30)
        if pub.returncode != 0:
            raise RuntimeError(f'publisher failed: {pub.stderr.strip()}')
        sent = json.loads(pub.stdout.strip().splitlines()[-1])
        got = {t: i.count for t, i in BagReader(out).topics.items()}
    return sent, got


def bench_main(argv=None):
    """Print the writer rate and the highest lossless end-to-end rate."""
    parser = argparse.ArgumentParser(prog='bench_recorder.py')
    parser.add_argument('--seconds', type=float, default=5.0, help='duration of each step, s')
    parser.add_argument('--rates', default='1200,2400,4800,9600',
                        help='total message rates to try, msg/s')
    args = parser.parse_args(argv)
    rate, n, size = bench_writer()
    print(f'bag writer alone: {rate:,.0f} msg/s ({n} suite messages, {size / n:.0f} B/msg '
          'on disk, zstd)')
    env = dict(os.environ)
    sustained = 0.0
    for total in (float(r) for r in args.rates.split(',')):
        sent, got = run_step(total, args.seconds, env)
        lost = {t: c - got.get(t, 0) for t, c in sent['counts'].items() if got.get(t, 0) != c}
        achieved = sum(sent['counts'].values()) / sent['elapsed']
        ok = not lost and sent['acked']
        print(f'end to end, asked {total:,.0f} msg/s: published {achieved:,.0f} msg/s for '
              f'{sent["elapsed"]:.1f} s, recorded {sum(got.values())}/'
              f'{sum(sent["counts"].values())} -> {"no loss" if ok else f"LOST {lost}"}')
        if not ok:
            break
        sustained = achieved
    print(f'sustained recording rate without loss: {sustained:,.0f} msg/s')
    return 0


if __name__ == '__main__':
    if len(sys.argv) > 1 and sys.argv[1] == 'publish':
        sys.exit(publish_main(sys.argv[2:]))
    sys.exit(bench_main(sys.argv[1:]))
