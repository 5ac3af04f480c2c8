"""Bag writer/reader round trips (no DDS): rosbag2 layout, independent readers, crashes.

Messages are serialized with rclpy's own CDR serializer (no rclpy.init needed) and
cut to their CDR length, so the bytes are what a generic subscription hands the
recorder: ``serialize_message`` sizes its buffer by an estimate and can leave up to
8 bytes of padding behind a message (PropulsionConfig measured 196 bytes against 188
on the wire), which strict readers such as rosbags refuse.
"""

import functools
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader
from nav_msgs.msg import Odometry
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

from auv_reconfig.recording import BagError, BagReader, BagWriter, repair, validate
from auv_reconfig.recording.msgdefs import SEPARATOR, full_definition, normalize_type
from auv_reconfig.recording.qos import dump_profiles, load_profiles, profile
from auv_reconfig_interfaces.msg import ReconfigurationEvent

T0 = 1_700_000_000_000_000_000  # ns
ROOT = Path(__file__).resolve().parent.parent


def _odom(i):
    m = Odometry()
    m.header.frame_id = 'world_ned'
    m.child_frame_id = 'base_link_frd'
    m.header.stamp.sec = i
    m.pose.pose.position.x = 0.1 * i
    m.pose.pose.orientation.w = 1.0
    m.twist.twist.linear.x = 0.5
    return m


def _joints(i):
    m = JointState()
    m.name = ['a_azimuth', 'a_propeller']
    m.position = [0.01 * i, 0.0]
    m.velocity = [0.0, 100.0 + i]
    m.effort = [0.0, 2.0 * i]
    return m


def _event(i):
    m = ReconfigurationEvent()
    m.task_name = f'task{i}'
    m.success = True
    m.latency = 1.5 + i
    m.new_config.name = f'cfg{i}'
    m.new_config.azimuth = [0.1, 0.2]
    m.new_config.kp = [1.0] * 6
    m.predicted_new.tracking_rms = 0.02
    return m


MAKERS = {
    '/auv/odom': ('nav_msgs/msg/Odometry', _odom),
    '/auv/thruster_state': ('sensor_msgs/msg/JointState', _joints),
    '/auv/reconfiguration': ('auv_reconfig_interfaces/msg/ReconfigurationEvent', _event),
}


@functools.cache
def _msgdef(name):
    """Rosbags' definition of message type ``name`` (pkg/msg/Type), with its type store."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(full_definition(name), name))
    return store, store.get_msgdef(name)


def wire_bytes(msg):
    """CDR bytes of ``msg`` as DDS carries them: serialized, without trailing padding."""
    data = serialize_message(msg)
    name = normalize_type(f'{type(msg).__module__.split(".")[0]}/{type(msg).__name__}')
    store, md = _msgdef(name)
    _, end = md.deserialize_cdr_le(data[4:], 0, md.cls, store)
    return data[:4 + end]


def write_bag(path, n=50, **kwargs):
    """Write n messages per topic, interleaved, 10 ms apart; return the payloads."""
    sent = {t: [] for t in MAKERS}
    kwargs.setdefault('fsync', False)  # what is on disk is read back in this process
    with BagWriter(path, **kwargs) as bag:
        for topic, (type_name, _) in MAKERS.items():
            bag.add_topic(topic, type_name, [profile(depth=10)])
        bag.add_attachment('mission.yaml', b'name: test\n', 'application/yaml')
        bag.add_metadata('auv_reconfig', {'mission_file': 'm.yaml'})
        k = 0
        for i in range(n):
            for topic, (_, make) in MAKERS.items():
                data = wire_bytes(make(i))
                bag.write(topic, data, T0 + k * 10_000_000)
                sent[topic].append(data)
                k += 1
    return sent


def test_definition_has_all_dependencies():
    """Odometry carries each nested type once; bare names resolve to their package."""
    text = full_definition('nav_msgs/msg/Odometry')
    for dep in ('std_msgs/msg/Header', 'builtin_interfaces/msg/Time',
                'geometry_msgs/msg/PoseWithCovariance', 'geometry_msgs/msg/Pose',
                'geometry_msgs/msg/Point', 'geometry_msgs/msg/Quaternion',
                'geometry_msgs/msg/TwistWithCovariance', 'geometry_msgs/msg/Twist',
                'geometry_msgs/msg/Vector3'):
        assert text.count(f'{SEPARATOR}\nMSG: {dep}\n') == 1, dep
    # Bare names resolve to the defining package.
    ev = full_definition('auv_reconfig_interfaces/msg/ReconfigurationEvent')
    assert 'MSG: auv_reconfig_interfaces/msg/PropulsionConfig\n' in ev
    assert 'MSG: auv_reconfig_interfaces/msg/TaskFitness\n' in ev


def test_normalize_type_rejects_garbage():
    """Type names are normalised to pkg/msg/Type; a bare name is refused."""
    assert normalize_type('std_msgs/Bool') == 'std_msgs/msg/Bool'
    with pytest.raises(ValueError, match='pkg/msg/Type'):
        normalize_type('Bool')


def test_qos_yaml_round_trip():
    """QoS dicts survive YAML; the integer form of older bags is read too."""
    profiles = [profile(depth=7, reliability='best_effort', durability='transient_local')]
    assert load_profiles(dump_profiles(profiles)) == profiles
    # rosbag2 < v9 wrote integers
    old = load_profiles('- {history: 1, depth: 5, reliability: 2, durability: 1, '
                        'liveliness: 1}')
    assert old[0]['reliability'] == 'best_effort' and old[0]['durability'] == 'transient_local'


def test_rosbag2_layout(tmp_path):
    """metadata.yaml, profile, encodings, channel QoS, rosbag2 record, zstd chunks."""
    bag = tmp_path / 'run'
    write_bag(bag, n=20)
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['version'] == 9 and meta['storage_identifier'] == 'mcap'
    assert meta['relative_file_paths'] == ['run_0.mcap']
    assert meta['message_count'] == 60
    counts = {t['topic_metadata']['name']: t['message_count']
              for t in meta['topics_with_message_count']}
    assert counts == {t: 20 for t in MAKERS}
    assert meta['duration']['nanoseconds'] == 59 * 10_000_000
    with open(bag / 'run_0.mcap', 'rb') as f:
        reader = make_reader(f, validate_crcs=True)
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
        assert {s.encoding for s in summary.schemas.values()} == {'ros2msg'}
        assert {c.message_encoding for c in summary.channels.values()} == {'cdr'}
        for ch in summary.channels.values():
            qos = load_profiles(ch.metadata['offered_qos_profiles'])
            assert qos[0]['depth'] == 10 and qos[0]['reliability'] == 'reliable'
            assert ch.metadata['topic_type_hash'].startswith('RIHS01_')
        assert all(c.compression == 'zstd' for c in summary.chunk_indexes)
        records = {m.name: m.metadata for m in reader.iter_metadata()}
        assert records['rosbag2']['ROS_DISTRO'] == 'jazzy'
        inner = yaml.safe_load(records['rosbag2']['serialized_metadata'])
        assert inner['message_count'] == 60
        assert [a.name for a in reader.iter_attachments()] == ['mission.yaml']
        assert sum(1 for _ in reader.iter_messages()) == 60
    assert validate(bag)['messages'] == 60


def test_rosbags_reads_and_decodes_every_message(tmp_path):
    """The independent rosbags reader decodes every message from our schemas."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    sent = write_bag(tmp_path / 'b', n=30)
    store = get_typestore(Stores.EMPTY)
    with Reader(tmp_path / 'b') as reader:
        for conn in reader.connections:
            store.register(get_types_from_msg(conn.msgdef.data, conn.msgtype))
        got = {t: [] for t in MAKERS}
        for conn, _, raw in reader.messages():
            msg = store.deserialize_cdr(raw, conn.msgtype)
            got[conn.topic].append((raw, msg))
        assert reader.message_count == 90
    for topic, items in got.items():
        assert [bytes(r) for r, _ in items] == sent[topic]
    assert [m.pose.pose.position.x for _, m in got['/auv/odom']] == \
        pytest.approx([0.1 * i for i in range(30)])
    assert [m.new_config.name for _, m in got['/auv/reconfiguration']] == \
        [f'cfg{i}' for i in range(30)]
    assert got['/auv/thruster_state'][5][1].effort.tolist() == [0.0, 10.0]


def test_own_reader_round_trip_and_decode(tmp_path):
    """BagReader returns the written bytes in log-time order and decodes them."""
    sent = write_bag(tmp_path / 'b', n=40, chunk_size=4096)
    with BagReader(tmp_path / 'b') as r:
        assert not r.recovered
        assert {t: i.count for t, i in r.topics.items()} == {t: 40 for t in MAKERS}
        assert r.attachments['mission.yaml'] == b'name: test\n'
        assert r.metadata['auv_reconfig'] == {'mission_file': 'm.yaml'}
        raws = list(r.messages())
        assert [m.log_time for m in raws] == sorted(m.log_time for m in raws)
        for topic in MAKERS:
            assert [m.data for m in raws if m.topic == topic] == sent[topic]
        odom = [msg for raw, msg in r.decoded(['/auv/odom'])]
        assert odom[3].pose.pose.position.x == pytest.approx(0.3)
        window = list(r.messages(start=T0 + 30 * 10_000_000, end=T0 + 60 * 10_000_000))
        assert len(window) == 30
    back = deserialize_message(sent['/auv/reconfiguration'][2], ReconfigurationEvent)
    assert back.latency == pytest.approx(3.5)


def test_chunking_bounds_loss(tmp_path):
    """A chunk is closed every chunk_size bytes: many chunks for a long bag."""
    write_bag(tmp_path / 'b', n=300, chunk_size=8192)
    assert validate(tmp_path / 'b')['chunks'] >= 10


def _truncate(path, keep):
    data = path.read_bytes()
    path.write_bytes(data[:keep])


def test_truncated_file_recovers_complete_chunks(tmp_path):
    """A file cut inside a chunk yields exactly the messages of the earlier chunks."""
    write_bag(tmp_path / 'b', n=200, chunk_size=8192)
    mcap = tmp_path / 'b' / 'b_0.mcap'
    full = mcap.stat().st_size
    with open(mcap, 'rb') as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    # Log times rise through the file: the first three chunks hold exactly these.
    kept = [m.data for m in BagReader(tmp_path / 'b').messages()
            if m.log_time <= chunks[2].message_end_time]
    # Cut in the middle of the 4th chunk: the first 3 chunks' messages remain.
    cut = chunks[3].chunk_start_offset + chunks[3].chunk_length // 2
    _truncate(mcap, cut)
    assert cut < full
    r = BagReader(tmp_path / 'b')
    assert r.recovered
    with pytest.raises(BagError):
        validate(tmp_path / 'b')
    assert [m.data for m in r.messages()] == kept
    assert r.message_count == len(kept) > 0


@pytest.mark.parametrize('content, match', [
    (None, 'no such bag'),
    (b'', 'not an MCAP file'),
    (b'hello, this is not a bag at all' * 10, 'not an MCAP file'),
    (b'\x89MCAP0\r\n', 'truncated before the MCAP header'),
])
def test_bad_input_errors(tmp_path, content, match):
    """Missing, empty, foreign and truncated files raise BagError naming the fault."""
    path = tmp_path / 'x.mcap'
    if content is not None:
        path.write_bytes(content)
    with pytest.raises(BagError, match=match):
        BagReader(path)


def test_foreign_mcap_is_rejected(tmp_path):
    """An MCAP file that is not a ROS 2 bag is refused by profile."""
    from mcap.writer import Writer
    path = tmp_path / 'foreign.mcap'
    with open(path, 'wb') as f:
        w = Writer(f)
        w.start(profile='', library='other')
        sid = w.register_schema('x', 'jsonschema', b'{}')
        cid = w.register_channel('/x', 'json', sid)
        w.add_message(cid, 1, b'{}', 1)
        w.finish()
    with pytest.raises(BagError, match='not a ROS 2 bag'):
        BagReader(path)


def test_corrupt_chunk_is_named(tmp_path):
    """A flipped byte inside a chunk fails the CRC check, as a BagError."""
    write_bag(tmp_path / 'b', n=50, chunk_size=4096)
    mcap = tmp_path / 'b' / 'b_0.mcap'
    data = bytearray(mcap.read_bytes())
    with open(mcap, 'rb') as f:
        c = make_reader(f).get_summary().chunk_indexes[1]
    data[c.chunk_start_offset + c.chunk_length - 20] ^= 0xFF
    mcap.write_bytes(bytes(data))
    with pytest.raises(BagError):
        validate(tmp_path / 'b')
    with pytest.raises(BagError):
        list(BagReader(tmp_path / 'b').messages())


def test_output_must_be_new(tmp_path):
    """The writer never writes into a non-empty directory."""
    (tmp_path / 'b').mkdir()
    (tmp_path / 'b' / 'file').write_text('x')
    with pytest.raises(BagError, match='exists already'):
        BagWriter(tmp_path / 'b')


def test_sigkill_mid_write_leaves_readable_file(tmp_path):
    """A writer process killed with SIGKILL: everything before the last chunk survives."""
    script = (
        'import sys, time\n'
        'from auv_reconfig.recording import BagWriter\n'
        'bag = BagWriter(sys.argv[1], chunk_size=4096, flush_interval=0.05)\n'
        "bag.add_topic('/n', 'std_msgs/msg/UInt32')\n"
        'i = 0\n'
        'while True:\n'
        "    bag.write('/n', b'\\x00\\x01\\x00\\x00' + i.to_bytes(4, 'little'), i)\n"
        '    i += 1\n'
        '    if i % 100 == 0:\n'
        "        print(i, flush=True)\n"
        '        time.sleep(0.01)\n'
    )
    proc = subprocess.Popen([sys.executable, '-c', script, str(tmp_path / 'k')],
                            stdout=subprocess.PIPE, text=True, cwd=ROOT)
    try:
        for line in proc.stdout:
            if int(line) >= 3000:
                break
        proc.kill()
    finally:
        proc.wait(10)
    r = BagReader(tmp_path / 'k')
    assert r.recovered
    values = [int.from_bytes(m.data[4:], 'little') for m in r.messages()]
    assert len(values) >= 2000
    assert values == list(range(len(values)))  # a prefix, nothing lost in between
    meta = yaml.safe_load((tmp_path / 'k' / 'metadata.yaml').read_text())
    assert meta['rosbag2_bagfile_information']['message_count'] <= len(values)
    assert os.path.getsize(r.mcap_path) > 0


def test_writer_needs_no_rclpy():
    """The writer, reader and report import without rclpy."""
    code = ('import sys\nfrom auv_reconfig.recording import BagWriter, BagReader\n'
            "import auv_reconfig.app.report\n"
            "assert 'rclpy' not in sys.modules, [m for m in sys.modules if 'rcl' in m]\n")
    subprocess.run([sys.executable, '-c', code], check=True, cwd=ROOT)


def test_unknown_topic_is_named(tmp_path):
    """Writing to a topic never added names the topic."""
    with BagWriter(tmp_path / 'b') as bag, pytest.raises(BagError, match='/nope'):
        bag.write('/nope', b'', 0)


# -- a write that fails (a full disk) -------------------------------------------------------
# The file-size limit (RLIMIT_FSIZE) stands in for a full disk: writes past it fail with
# EFBIG where a full disk fails with ENOSPC, through the same code (checked by hand on a
# 3 MB tmpfs: ENOSPC, the same outcome).
LIMITED = (
    'import resource, signal, sys\n'
    'signal.signal(signal.SIGXFSZ, signal.SIG_IGN)\n'
    'limit = int(sys.argv[2])\n'
    'resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))\n'
    'from auv_reconfig.recording import BagError, BagWriter, repair\n'
)
WRITE_UNTIL_FULL = LIMITED + (
    'try:\n'
    '    bag = BagWriter(sys.argv[1], chunk_size=4096, flush_interval=100)\n'
    "    bag.add_topic('/n', 'std_msgs/msg/UInt32')\n"
    '    for i in range(10**6):\n'
    "        bag.write('/n', b'\\x00\\x01\\x00\\x00' + i.to_bytes(4, 'little'), i)\n"
    '    bag.close()\n'
    'except BagError as exc:\n'
    '    print(exc)\n'
)


def _cut_bag(path, n):
    """A bag of ``n`` messages per topic in small chunks, cut in half (a killed recorder)."""
    write_bag(path, n=n, chunk_size=1024)
    mcap = next(Path(path).glob('*.mcap'))
    data = mcap.read_bytes()
    mcap.write_bytes(data[:len(data) // 2])
    return path


def _limited(script, *args):
    return subprocess.run([sys.executable, '-c', script, *map(str, args)], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)


def test_a_write_that_fails_ends_the_bag_at_its_last_complete_chunk(tmp_path):
    """One line naming the file and the reason; the file cut to whole chunks; no .tmp."""
    run = _limited(WRITE_UNTIL_FULL, tmp_path / 'b', 200_000)
    lines = run.stdout.strip().splitlines()
    assert len(lines) == 1 and not run.stderr, run.stdout + run.stderr
    assert lines[0].startswith(f'{tmp_path / "b" / "b_0.mcap"}: cannot write (File too '
                               'large): the bag ends at its last complete chunk, ')
    kept = int(lines[0].split('chunk, ')[1].split(' messages')[0])
    assert sorted(p.name for p in (tmp_path / 'b').iterdir()) == ['b_0.mcap', 'metadata.yaml']
    assert os.path.getsize(tmp_path / 'b' / 'b_0.mcap') <= 200_000
    r = BagReader(tmp_path / 'b')
    assert r.recovered and r.message_count == kept > 1000
    values = [int.from_bytes(m.data[4:], 'little') for m in r.messages()]
    assert values == list(range(kept))  # every message of every whole chunk, nothing else
    meta = yaml.safe_load((tmp_path / 'b' / 'metadata.yaml').read_text())
    assert meta['rosbag2_bagfile_information']['message_count'] == kept


def test_a_bag_that_cannot_start_leaves_nothing(tmp_path):
    run = _limited(WRITE_UNTIL_FULL, tmp_path / 'b', 10)
    assert run.stdout.strip() == f'{tmp_path / "b"}: cannot create the bag (File too large)'
    assert not (tmp_path / 'b').exists()


def test_repair_refuses_a_bag_without_a_complete_chunk(tmp_path):
    """Header only (the recorder stopped before its first chunk): nothing to repair."""
    with BagWriter(tmp_path / 'b') as bag:
        bag.add_topic('/n', 'std_msgs/msg/UInt32')
    mcap = tmp_path / 'b' / 'b_0.mcap'
    data = mcap.read_bytes()
    mcap.write_bytes(data[:data.index(b'auv_reconfig.recording') + 30])  # magic + header
    assert BagReader(tmp_path / 'b').recovered
    with pytest.raises(BagError, match=r'b_0\.mcap: nothing to repair: no complete chunk'):
        repair(tmp_path / 'b')
    assert mcap.read_bytes() == data[:data.index(b'auv_reconfig.recording') + 30]


def test_repair_output_writes_elsewhere_and_leaves_the_bag(tmp_path):
    _cut_bag(tmp_path / 'b', n=100)
    before = {p.name: p.read_bytes() for p in (tmp_path / 'b').iterdir()}
    kept = BagReader(tmp_path / 'b').message_count
    result = repair(tmp_path / 'b', output=tmp_path / 'elsewhere' / 'fixed')
    assert result['output'] == str(tmp_path / 'elsewhere' / 'fixed')
    assert result['messages'] == kept and result['damaged'] is None
    assert {p.name: p.read_bytes() for p in (tmp_path / 'b').iterdir()} == before
    fixed = BagReader(tmp_path / 'elsewhere' / 'fixed')
    assert not fixed.recovered and fixed.message_count == kept
    validate(tmp_path / 'elsewhere' / 'fixed')
    (tmp_path / 'full').mkdir()
    (tmp_path / 'full' / 'x').write_text('x')
    with pytest.raises(BagError, match='exists already and is not an empty directory'):
        repair(tmp_path / 'b', output=tmp_path / 'full')


@pytest.mark.parametrize('where', ['in_place', 'output'])
def test_a_repair_that_cannot_be_written_changes_nothing(tmp_path, where):
    """A full disk: one line, the bag as it was, no partial copy or temporary left."""
    _cut_bag(tmp_path / 'b', n=300)
    before = {p.name: p.read_bytes() for p in (tmp_path / 'b').iterdir()}
    out = tmp_path / 'copy'
    script = LIMITED + (
        'try:\n'
        f'    repair(sys.argv[1], output={str(out)!r} if sys.argv[3] == "output" else None)\n'
        'except BagError as exc:\n'
        '    print(exc)\n')
    run = _limited(script, tmp_path / 'b', 2000, where)
    lines = run.stdout.strip().splitlines()
    assert len(lines) == 1 and not run.stderr, run.stdout + run.stderr
    assert 'File too large' in lines[0]
    assert ('cannot repair in place' if where == 'in_place' else 'cannot write the repaired '
            'copy') in lines[0]
    assert {p.name: p.read_bytes() for p in (tmp_path / 'b').iterdir()} == before
    assert not out.exists()
