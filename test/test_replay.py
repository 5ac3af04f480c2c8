"""The replay node as a real process: a subscriber gets what was recorded.

Also topic filter, rate, offset, loop and /clock; record -> replay -> record round
trip; bad input.
"""

import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from rclpy.serialization import serialize_message

from auv_reconfig.graph import names
from auv_reconfig.recording import BagReader, BagWriter, validate
from auv_reconfig.recording.qos import profile

ROOT = Path(__file__).resolve().parent.parent
BENCH = ROOT / 'bench' / 'bench_recorder.py'
T0 = 1_700_000_000_000_000_000
DT = 20_000_000  # 20 ms between messages


def dds_bytes(msg):
    """CDR bytes as a DDS subscriber (so the recorder) receives them: padded to 4 bytes."""
    data = serialize_message(msg)
    return data + b'\x00' * (-len(data) % 4)


def make_bag(path, n=60):
    """A bag of n odom + n mission_status + n/5 /clock messages, 20 ms apart."""
    from nav_msgs.msg import Odometry
    from rosgraph_msgs.msg import Clock

    from auv_reconfig_interfaces.msg import MissionStatus

    recorded = []
    with BagWriter(path, chunk_size=4096) as bag:
        bag.add_topic('/auv/odom', 'nav_msgs/msg/Odometry', [profile()])
        bag.add_topic('/auv/mission_status', 'auv_reconfig_interfaces/msg/MissionStatus',
                      [profile()])
        bag.add_topic('/clock', 'rosgraph_msgs/msg/Clock', [profile(reliability='best_effort')])
        for i in range(n):
            odom = Odometry()
            odom.pose.pose.position.x = float(i)
            status = MissionStatus(task_index=i, task_name='survey', state='running')
            for topic, msg in (('/auv/odom', odom), ('/auv/mission_status', status)):
                data = dds_bytes(msg)
                t = T0 + (2 * i + (topic == '/auv/mission_status')) * DT // 2
                bag.write(topic, data, t)
                recorded.append((topic, data))
            if i % 5 == 0:
                c = Clock()
                c.clock.sec = i
                bag.write('/clock', dds_bytes(c), T0 + i * DT)
    return recorded


class Listener:
    """In-process raw subscriber on some topics, spun in a thread."""

    def __init__(self, topics):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        from auv_reconfig.recording.rosqos import message_class

        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('listener', context=self.context)
        self.got = []
        self.lock = threading.Lock()
        for topic, type_name in topics.items():
            best = topic == '/clock'
            qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT if best
                             else ReliabilityPolicy.RELIABLE)
            self.node.create_subscription(message_class(type_name), topic,
                                          lambda d, t=topic: self._on(t, d), qos, raw=True)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def _on(self, topic, data):
        with self.lock:
            self.got.append((topic, bytes(data), time.monotonic()))

    def on(self, topic):
        """Messages received on one topic so far."""
        with self.lock:
            return [g for g in self.got if g[0] == topic]

    def close(self):
        """Stop spinning and shut the context down."""
        import rclpy
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
        self.thread.join(5)


TYPES = {'/auv/odom': 'nav_msgs/msg/Odometry',
         '/auv/mission_status': 'auv_reconfig_interfaces/msg/MissionStatus'}


def replay(env, *args, timeout=60):
    """Run the replay node to completion."""
    return subprocess.run([sys.executable, '-m', 'auv_reconfig.nodes.replay', *map(str, args)],
                          env=env, cwd=ROOT, capture_output=True, text=True, timeout=timeout)


@pytest.fixture
def listener():
    """Factory of in-process listeners, closed after the test."""
    made = []

    def make(topics):
        made.append(Listener(topics))
        return made[-1]

    yield make
    for m in made:
        m.close()


@pytest.mark.ros
@pytest.mark.system
def test_subscriber_gets_what_was_recorded(tmp_path, ros_env, listener):
    """Count, order and bytes equal the bag; timing follows the log times."""
    recorded = make_bag(tmp_path / 'b')
    sub = listener(TYPES)
    t0 = time.monotonic()
    r = replay(ros_env, tmp_path / 'b', '--wait-for-subscribers', '--topics', *TYPES)
    assert r.returncode == 0, r.stderr
    time.sleep(0.3)
    for topic in TYPES:
        got = [d for _, d, _ in sub.on(topic)]
        assert got == [d for t, d in recorded if t == topic]  # count, order, content
    from rclpy.serialization import deserialize_message

    from auv_reconfig_interfaces.msg import MissionStatus
    status = [deserialize_message(d, MissionStatus) for _, d, _ in sub.on('/auv/mission_status')]
    assert [m.task_index for m in status] == list(range(60))
    # Timing: 60 messages per topic 20 ms apart -> about 1.2 s of publishing.
    odom_times = [w for _, _, w in sub.on('/auv/odom')]
    assert 0.9 < odom_times[-1] - odom_times[0] < 2.5
    assert odom_times[0] > t0


@pytest.mark.ros
@pytest.mark.system
def test_rate_filter_and_offset(tmp_path, ros_env, listener):
    """--rate 4, --topics and --start-offset select and speed up playback."""
    recorded = make_bag(tmp_path / 'b', n=100)
    sub = listener(TYPES)
    r = replay(ros_env, tmp_path / 'b', '--wait-for-subscribers', '--rate', '4',
               '--topics', '/auv/odom', '--start-offset', '1.0')
    assert r.returncode == 0, r.stderr
    time.sleep(0.3)
    odom = sub.on('/auv/odom')
    assert sub.on('/auv/mission_status') == []
    # Offset 1 s = 50 messages at 20 ms; the remaining 50 span 0.98 s / 4.
    assert [d for _, d, _ in odom] == [d for t, d in recorded if t == '/auv/odom'][50:]
    span = odom[-1][2] - odom[0][2]
    assert 0.15 < span < 0.7  # at rate 1 it would be 0.98 s


@pytest.mark.ros
@pytest.mark.system
def test_loop_and_clock(tmp_path, ros_env, listener):
    """--loop plays again; --clock publishes bag time instead of the recorded /clock."""
    make_bag(tmp_path / 'b', n=20)
    sub = listener({'/auv/odom': 'nav_msgs/msg/Odometry', '/clock': 'rosgraph_msgs/msg/Clock'})
    proc = subprocess.Popen([sys.executable, '-m', 'auv_reconfig.nodes.replay',
                             str(tmp_path / 'b'), '--loop', '--clock', '50',
                             '--topics', '/auv/odom', '/clock', '--wait-for-subscribers'],
                            env=ros_env, cwd=ROOT, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 30
    while len(sub.on('/auv/odom')) < 50 and time.monotonic() < deadline:
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    assert len(sub.on('/auv/odom')) >= 50  # 20 per pass: it looped
    from rclpy.serialization import deserialize_message
    from rosgraph_msgs.msg import Clock
    clocks = [deserialize_message(d, Clock).clock for _, d, _ in sub.on('/clock')]
    ns = [c.sec * 10**9 + c.nanosec for c in clocks]
    assert len(ns) >= 20
    # Generated from bag time: inside the bag's span, and no recorded /clock (sec 0..15).
    assert all(T0 <= t <= T0 + 20 * DT for t in ns)


@pytest.mark.system
def test_round_trip_record_replay_record(tmp_path, ros_env):
    """Record -> replay -> record: same topics, counts and payloads."""
    first, second = tmp_path / 'first', tmp_path / 'second'

    def recorder(out):
        return subprocess.Popen([sys.executable, '-m', 'auv_reconfig.nodes.recorder',
                                 '--ros-args', '-r', '__ns:=/auv', '-p', f'output:={out}'],
                                env=ros_env, cwd=ROOT,
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)

    rec = recorder(first)
    try:
        pub = subprocess.run([sys.executable, str(BENCH), 'publish', '--count', '100',
                              '--rate', '100'], env=ros_env, cwd=ROOT, capture_output=True,
                             text=True, timeout=120)
        assert pub.returncode == 0, pub.stderr
    finally:
        rec.send_signal(signal.SIGINT)
        rec.communicate(timeout=30)
    rec = recorder(second)
    try:
        r = replay(ros_env, first, '--wait-for-subscribers', '--rate', '2')
        assert r.returncode == 0, r.stderr
    finally:
        rec.send_signal(signal.SIGINT)
        _, err = rec.communicate(timeout=30)
    assert rec.returncode == 0, err
    validate(second)
    a, b = BagReader(first), BagReader(second)
    assert {t: (i.type, i.count) for t, i in a.topics.items()} == \
        {t: (i.type, i.count) for t, i in b.topics.items()}
    assert len(a.topics) == len(names.TOPIC_TYPES)
    for topic in a.topics:
        assert [m.data for m in a.messages([topic])] == [m.data for m in b.messages([topic])]


@pytest.mark.system
@pytest.mark.parametrize('args, match', [
    (['/nonexistent/bag'], 'no such bag'),
    (['{bag}', '--topics', '/nope'], 'no topic /nope in the bag'),
    (['{bag}', '--rate', '0'], '--rate must be > 0'),
    (['{junk}'], 'not an MCAP file'),
])
def test_bad_input(tmp_path, ros_env, args, match):
    """Bad bags and options: one line on stderr, status 2, no traceback."""
    make_bag(tmp_path / 'b', n=2)
    (tmp_path / 'junk.mcap').write_bytes(b'not a bag' * 100)
    args = [a.format(bag=tmp_path / 'b', junk=tmp_path / 'junk.mcap') for a in args]
    r = replay(ros_env, *args)
    assert r.returncode == 2
    assert match in r.stderr and 'Traceback' not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
