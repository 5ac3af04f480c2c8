"""The recorder node as a real process over DDS: no loss, signals, SIGKILL, bad input.

Traffic comes from ``bench/bench_recorder.py publish`` (every suite topic, reliable,
waits until the recorder has matched every topic, then waits for all acks).
"""

import json
import signal
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import pytest

from auv_reconfig.graph import names
from auv_reconfig.nodes.recorder import SUITE_TOPICS, Recorder, parse_topic_entry, resolve_vehicle
from auv_reconfig.recording import BagReader, validate

ROOT = Path(__file__).resolve().parent.parent
BENCH = ROOT / 'bench' / 'bench_recorder.py'
MISSION = ROOT / 'config' / 'missions' / 'tidal_turbine.yaml'
VEHICLE = ROOT / 'config' / 'vehicles' / 'rsm.yaml'


def start_recorder(env, out, *params):
    """Start the recorder node process with ROS parameters."""
    args = [sys.executable, '-m', 'auv_reconfig.nodes.recorder', '--ros-args',
            '-r', '__ns:=/auv', '-p', f'output:={out}']
    for p in params:
        args += ['-p', p]
    return subprocess.Popen(args, env=env, cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def publish(env, count, rate, *extra, timeout=120):
    """Run the suite traffic publisher to completion; return its JSON summary."""
    pub = subprocess.run([sys.executable, str(BENCH), 'publish', '--count', str(count),
                          '--rate', str(rate), *extra], env=env, cwd=ROOT,
                         capture_output=True, text=True, timeout=timeout)
    assert pub.returncode == 0, pub.stderr
    return json.loads(pub.stdout.strip().splitlines()[-1])


def stop(proc, sig):
    """Signal a process and collect (status, stdout, stderr)."""
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=30)
    return proc.returncode, out, err


class _Queue:
    """An executor whose ready callbacks are a list: messages (True) and timers (False)."""

    def __init__(self, node, ready):
        self.node, self.ready, self.timeouts = node, list(ready), []

    def spin_once(self, timeout_sec=None):
        self.timeouts.append(timeout_sec)
        if self.ready and self.ready.pop(0):
            self.node.taken += 1


def test_a_batch_takes_what_came_during_the_take_period_back_to_back():
    """One wait for a message, the take period's sleep, then callbacks until one takes none."""
    node = SimpleNamespace(taken=0, _take_period=0.02)
    queue = _Queue(node, [True] * 5 + [False, True])
    start = time.monotonic()
    Recorder.spin(node, queue, 0.1)
    assert time.monotonic() - start >= 0.02
    # a timer's turn (False) ends the batch; the message behind it waits for the next one
    assert node.taken == 5 and queue.timeouts == [0.1] + [0.0] * 5 and queue.ready == [True]
    Recorder.spin(node, queue, 0.1)
    assert node.taken == 6
    idle = _Queue(node, [])  # nothing came: no sleep, no batch
    start = time.monotonic()
    Recorder.spin(node, idle, 0.1)
    assert idle.timeouts == [0.1] and time.monotonic() - start < 0.02
    node._take_period = 0.0  # each message as it comes
    each = _Queue(node, [True, True])
    Recorder.spin(node, each, 0.1)
    assert each.timeouts == [0.1] and each.ready == [True]


def test_topic_entries():
    """Topic entries parse as 'name[:type]', absolute or relative; the suite's own list."""
    assert parse_topic_entry('/auv/odom') == ('/auv/odom', None)
    assert parse_topic_entry('auv/odom') == ('auv/odom', None)
    assert parse_topic_entry('/a:std_msgs/Bool') == ('/a', 'std_msgs/msg/Bool')
    for bad in ('/', '', '/a:Bool', 'a b', '/a//b', '1odom'):
        with pytest.raises(ValueError):
            parse_topic_entry(bad)
    assert {parse_topic_entry(e)[0] for e in SUITE_TOPICS} == set(names.TOPIC_TYPES)
    assert Path(resolve_vehicle(MISSION)).resolve() == VEHICLE.resolve()


@pytest.mark.system
def test_records_every_topic_without_loss_and_stores_mission(tmp_path, ros_env):
    """Recorded equals published per topic; mission and vehicle are in the bag."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    out = tmp_path / 'bag'
    rec = start_recorder(ros_env, out, f'mission_file:={MISSION}')
    try:
        sent = publish(ros_env, 300, 150.0)
    finally:
        code, _, err = stop(rec, signal.SIGINT)
    assert code == 0, err
    assert sent['acked']
    summary = validate(out)
    with BagReader(out) as bag:
        assert not bag.recovered
        counts = {t: i.count for t, i in bag.topics.items()}
        assert counts == sent['counts'] == {names.resolve(parse_topic_entry(e)[0], 'auv'): 300
                                           for e in SUITE_TOPICS}
        assert bag.attachments['mission.yaml'] == MISSION.read_bytes()
        assert bag.attachments['vehicle.yaml'] == VEHICLE.read_bytes()
        assert bag.metadata['auv_reconfig']['mission_file'] == str(MISSION.resolve())
        odom = [m.pose.pose.position.x for _, m in bag.decoded(['/auv/odom'])]
        assert odom == pytest.approx([0.5 * i / 150.0 for i in range(300)])
        qos = bag.topics['/auv/odom'].offered_qos_profiles
        # DDS discovery conveys reliability and durability (history and depth it does not).
        assert 'reliability: reliable' in qos and 'durability: volatile' in qos
    assert summary['messages'] == 300 * len(SUITE_TOPICS)
    store = get_typestore(Stores.EMPTY)
    decoded = 0
    with Reader(out) as reader:
        for conn in reader.connections:
            store.register(get_types_from_msg(conn.msgdef.data, conn.msgtype))
        for conn, _, raw in reader.messages():
            store.deserialize_cdr(raw, conn.msgtype)
            decoded += 1
    assert decoded == 300 * len(SUITE_TOPICS)


def test_config_file_leaves_the_topics_to_the_names_module():
    """config/recorder.yaml does not repeat the topic list: one source, graph/names.py."""
    import yaml
    conf = yaml.safe_load((ROOT / 'config' / 'recorder.yaml').read_text())
    assert 'topics' not in conf['/**/recorder']['ros__parameters']
    assert list(SUITE_TOPICS) == names.topic_entries()


@pytest.mark.system
def test_sigterm_finalises_the_bag(tmp_path, ros_env):
    """SIGTERM closes the bag with a valid summary (installed executable, params file)."""
    out = tmp_path / 'bag'
    exe = ROOT / 'install' / 'auv_reconfig' / 'lib' / 'auv_reconfig' / 'recorder'
    assert exe.is_file(), f'{exe} missing: run tools/setup_env.sh'
    rec = subprocess.Popen([str(exe), '--ros-args', '-r', '__ns:=/auv', '--params-file',
                            str(ROOT / 'config' / 'recorder.yaml'), '-p', f'output:={out}'],
                           env=ros_env, cwd=tmp_path, stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True)
    try:
        sent = publish(ros_env, 50, 100.0, '--topics', '/auv/odom,/auv/mission_status')
    finally:
        code, _, err = stop(rec, signal.SIGTERM)
    assert code == 0, err
    assert validate(out)['messages'] == 100
    assert {t: i.count for t, i in BagReader(out).topics.items()} == sent['counts']


@pytest.mark.system
def test_sigkill_leaves_bag_readable_up_to_last_chunk(tmp_path, ros_env):
    """After kill -9 the bag reads back as a gap-free prefix of what was sent."""
    out = tmp_path / 'bag'
    rec = start_recorder(ros_env, out, 'chunk_size:=16384', 'flush_interval:=0.2')
    pub = subprocess.Popen([sys.executable, str(BENCH), 'publish', '--count', '100000',
                            '--rate', '100', '--topics', '/auv/odom,/auv/thruster_state'],
                           env=ros_env, cwd=ROOT, stdout=subprocess.PIPE, text=True)
    try:
        mcap = out / 'bag_0.mcap'
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:  # wait for some complete chunks on disk
            if mcap.exists() and mcap.stat().st_size > 60_000:
                break
            time.sleep(0.1)
        time.sleep(1.0)
        rec.send_signal(signal.SIGKILL)
        rec.wait(10)
    finally:
        pub.terminate()
        pub.wait(10)
        rec.stdout.close()
        rec.stderr.close()
    with pytest.raises(Exception, match='not a complete MCAP file|footer'):
        validate(out)
    bag = BagReader(out)
    assert bag.recovered
    odom = [m.pose.pose.position.x for _, m in bag.decoded(['/auv/odom'])]
    n = len(odom)
    assert n >= 100  # > 1 s of 100 Hz survived
    # What survived is the beginning of the stream, with nothing missing in between.
    assert odom == pytest.approx([0.5 * i / 100.0 for i in range(n)])
    assert abs(bag.topics['/auv/thruster_state'].count - n) <= 50  # one chunk apart at most

    # `auv-reconfig bag repair` writes a bag the independent rosbags reader opens whole.
    done = subprocess.run([sys.executable, '-m', 'auv_reconfig.app.cli', 'bag', 'repair',
                           str(out)], env=ros_env, cwd=ROOT, capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    assert validate(out)['messages'] == bag.message_count
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.EMPTY)
    with Reader(out) as reader:
        for conn in reader.connections:
            store.register(get_types_from_msg(conn.msgdef.data, conn.msgtype))
        xs = [store.deserialize_cdr(raw, conn.msgtype).pose.pose.position.x
              for conn, _, raw in reader.messages() if conn.topic == '/auv/odom']
        assert reader.message_count == bag.message_count
    assert xs == odom


@pytest.mark.system
def test_bad_parameters_give_one_line_and_status_2(tmp_path, ros_env):
    """A missing mission file or used output gives one line and status 2."""
    rec = start_recorder(ros_env, tmp_path / 'b', 'mission_file:=/nonexistent/m.yaml')
    out, err = rec.communicate(timeout=30)
    assert rec.returncode == 2
    assert err.strip() == ('recorder: mission_file: /nonexistent/m.yaml: cannot be read (No '
                           'such file or directory)'), err
    (tmp_path / 'full').mkdir()
    (tmp_path / 'full' / 'x').write_text('x')
    rec = start_recorder(ros_env, tmp_path / 'full')
    out, err = rec.communicate(timeout=30)
    assert rec.returncode == 2 and 'exists already' in err and 'Traceback' not in err


@pytest.mark.ros
@pytest.mark.system
def test_latched_topic_is_recorded_once(tmp_path, ros_env):
    """A transient-local publisher: its latched sample and later ones, no duplicates."""
    import rclpy
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node('latched_pub', context=ctx)
    try:
        qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
        pub = node.create_publisher(JointState, '/auv/thruster_setpoint', qos)
        for i in range(3):  # before the recorder exists: only the last is latched
            pub.publish(JointState(name=['a_azimuth'], position=[float(i)]))
        out = tmp_path / 'bag'
        rec = start_recorder(ros_env, out, 'discovery_period:=0.05')
        try:
            deadline = time.monotonic() + 20
            while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
                time.sleep(0.05)
            time.sleep(2.0)  # the recorder discovers the latched publisher, resubscribes
            for i in range(3, 5):
                pub.publish(JointState(name=['a_azimuth'], position=[float(i)]))
                time.sleep(0.1)
            assert pub.wait_for_all_acked(rclpy.duration.Duration(seconds=10))
            time.sleep(0.3)
        finally:
            code, _, err = stop(rec, signal.SIGINT)
        assert code == 0, err
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    got = [m.position[0] for _, m in BagReader(out).decoded(['/auv/thruster_setpoint'])]
    assert got == [2.0, 3.0, 4.0]


@pytest.mark.system
def test_record_all_discovers_unlisted_topics(tmp_path, ros_env):
    """record_all: a topic not in the list is found on the graph and recorded in full."""
    out = tmp_path / 'bag'
    rec = start_recorder(ros_env, out, "topics:=['/auv/odom']", 'record_all:=true',
                         'discovery_period:=0.05')
    try:
        sent = publish(ros_env, 40, 50.0, '--topics', '/auv/odom,/auv/reference')
    finally:
        code, _, err = stop(rec, signal.SIGINT)
    assert code == 0, err
    got = {t: i.count for t, i in BagReader(out).topics.items()}
    assert got == sent['counts'] == {'/auv/odom': 40, '/auv/reference': 40}
    assert BagReader(out).topics['/auv/reference'].type == \
        'trajectory_msgs/msg/MultiDOFJointTrajectory'


def _file_size_limit(limit):
    """preexec_fn: writes past ``limit`` bytes fail (EFBIG), as on a full disk (ENOSPC)."""
    import resource

    def apply():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    return apply


@pytest.mark.system
def test_a_full_disk_ends_the_bag_at_its_last_chunk_in_one_line(tmp_path, ros_env):
    """The recorder says so in one error line, exits 1, leaves no .tmp, and the bag reads.

    The file-size limit stands in for a full disk (checked by hand on a 3 MB tmpfs:
    ``No space left on device``, the same outcome); ``bag repair --output`` then writes
    the complete bag elsewhere.
    """
    out = tmp_path / 'bag'
    args = [sys.executable, '-m', 'auv_reconfig.nodes.recorder', '--ros-args', '-r',
            '__ns:=/auv', '-p', f'output:={out}', '-p',
            f'counts_file:={tmp_path / "counts" / "recorder.json"}']
    rec = subprocess.Popen(args, env=ros_env, cwd=ROOT, stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True,
                           preexec_fn=_file_size_limit(400_000))
    try:
        publish(ros_env, 3000, 500, '--subscribers', '1')
        status, stdout, stderr = rec.wait(timeout=60), rec.stdout.read(), rec.stderr.read()
    finally:
        if rec.poll() is None:
            rec.kill()
            rec.wait(10)
    log = stdout + stderr
    assert status == 1, log
    assert 'Traceback' not in log
    (line,) = [ln for ln in log.splitlines() if '[ERROR]' in ln]
    assert f'recording stopped: {out / "bag_0.mcap"}: cannot write (File too large): the bag ' \
           'ends at its last complete chunk' in line
    assert not list(tmp_path.rglob('*.tmp'))
    bag = BagReader(out)
    assert bag.recovered and bag.message_count > 1000
    fixed = subprocess.run([sys.executable, '-m', 'auv_reconfig.app.cli', 'bag', 'repair',
                            str(out), '--output', str(tmp_path / 'fixed')], cwd=ROOT,
                           env=ros_env, capture_output=True, text=True, timeout=120)
    assert fixed.returncode == 0, fixed.stderr
    validate(tmp_path / 'fixed')
    assert BagReader(tmp_path / 'fixed').message_count == bag.message_count
