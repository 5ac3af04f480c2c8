"""The run report on synthetic bags whose metrics are known in closed form.

Two tasks: ``approach`` runs over sim time [0, 9.9] s, then the vehicle
reconfigures, then ``inspect`` runs over [12, 19.9] s. Sim time advances twice as
fast as the log (wall) time, so a report integrating over the wrong clock fails.
"""

import json
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rclpy.serialization import serialize_message

from auv_reconfig.analysis.metrics import hold_fraction, time_weighted_rms
from auv_reconfig.app.report import main
from auv_reconfig.core.vehicle import load_vehicle
from auv_reconfig.recording import BagWriter

ROOT = Path(__file__).resolve().parent.parent
VEHICLE = ROOT / 'config' / 'vehicles' / 'rsm.yaml'
MISSION = ROOT / 'config' / 'missions' / 'tidal_turbine.yaml'
T0_LOG = 1_700_000_000_000_000_000  # ns
T0_SIM = 100.0  # s
DT = 0.1  # s
THRUSTERS = ('stern_port', 'stern_starboard', 'bow_vertical', 'stern_vertical')
TP = (0.5, 0.0, 0.0)  # tracking point of the configuration applied for 'inspect', m


def _stamp(msg, t):
    s = T0_SIM + t
    msg.header.stamp.sec = int(s)
    msg.header.stamp.nanosec = int(round((s - int(s)) * 1e9))
    return msg


def make_run_bag(path, topics=None, attach=True):
    """Write the synthetic two-task run; ``topics`` limits what is written."""
    from geometry_msgs.msg import Transform, Twist
    from nav_msgs.msg import Odometry
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Bool
    from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

    from auv_reconfig_interfaces.msg import MissionStatus, OptimizerProgress, ReconfigurationEvent

    types = {'/clock': 'rosgraph_msgs/msg/Clock', '/auv/odom': 'nav_msgs/msg/Odometry',
             '/auv/thruster_state': 'sensor_msgs/msg/JointState',
             '/auv/thruster_command': 'sensor_msgs/msg/JointState',
             '/auv/thruster_setpoint': 'sensor_msgs/msg/JointState',
             '/auv/allocation_saturated': 'std_msgs/msg/Bool',
             '/auv/reference': 'trajectory_msgs/msg/MultiDOFJointTrajectory',
             '/auv/mission_status': 'auv_reconfig_interfaces/msg/MissionStatus',
             '/auv/reconfiguration': 'auv_reconfig_interfaces/msg/ReconfigurationEvent',
             '/auv/optimizer/progress': 'auv_reconfig_interfaces/msg/OptimizerProgress'}
    topics = set(types) if topics is None else set(topics)
    with BagWriter(path) as bag:
        for t, ty in types.items():
            if t in topics:
                bag.add_topic(t, ty)
        if attach:
            bag.add_attachment('vehicle.yaml', VEHICLE.read_bytes(), 'application/yaml')
            bag.add_attachment('mission.yaml', MISSION.read_bytes(), 'application/yaml')

        def put(topic, msg, t, eps=0):
            if topic in topics:
                bag.write(topic, serialize_message(msg), T0_LOG + int(t * 0.5e9) + eps)

        def event(t, task, index, latency, tp):
            ev = _stamp(ReconfigurationEvent(task_name=task, task_index=index, success=True,
                                             applied=True, latency=latency, generations=5), t)
            ev.new_config.name = f'cfg_{task}'
            ev.new_config.azimuth = [math.radians(30.0 if task == 'inspect' else 0.0)] * 4
            ev.new_config.elevation = [0.0] * 4
            ev.new_config.tracking_point.x, ev.new_config.tracking_point.y, \
                ev.new_config.tracking_point.z = tp
            put('/auv/reconfiguration', ev, t)

        event(0.0, 'approach', 0, 0.9, (0.0, 0.0, 0.0))
        for k in range(200):
            t = round(k * DT, 10)
            if t < 10.0:
                state, task, index, err, thrust, offset = 'running', 'approach', 0, 0.1, \
                    10.0, np.array([0.1, 0.0, 0.0])
            elif t < 12.0:
                state, task, index, err, thrust, offset = 'reconfiguring', 'inspect', 1, \
                    0.0, 0.0, np.zeros(3)
            else:
                state, task, index, err, thrust, offset = 'running', 'inspect', 1, 0.2, \
                    -5.0, np.array([0.0, 0.2, 0.0]) - np.array(TP)
            if t == 11.0:
                event(t, 'inspect', 1, 1.7, TP)
                for g in range(5):
                    put('/auv/optimizer/progress', OptimizerProgress(
                        task_name='inspect', generation=g, generations=5,
                        best_objective=1.0 / (g + 1)), t)
            put('/clock', Clock(clock=_stamp(Odometry(), t).header.stamp), t)
            ref_p = np.array([0.5 * t, 0.0, 3.0])
            ref = _stamp(MultiDOFJointTrajectory(joint_names=['tracking_point']), t)
            point = MultiDOFJointTrajectoryPoint(transforms=[Transform()],
                                                 velocities=[Twist()], accelerations=[Twist()])
            tr = point.transforms[0].translation
            tr.x, tr.y, tr.z = ref_p
            point.transforms[0].rotation.w = 1.0
            ref.points = [point]
            put('/auv/reference', ref, t)
            odom = _stamp(Odometry(), t)
            p = odom.pose.pose.position
            p.x, p.y, p.z = ref_p + offset
            odom.pose.pose.orientation.w = 1.0
            put('/auv/odom', odom, t, eps=1)
            js = _stamp(JointState(), t)
            js.name = [f'{n}_{j}' for n in THRUSTERS for j in ('azimuth', 'elevation',
                                                                'propeller')]
            js.position = [0.1, 0.2, 0.0] * 4
            js.velocity = [0.0, 0.0, 100.0] * 4
            js.effort = [0.0, 0.0, thrust] * 4
            put('/auv/thruster_state', js, t)
            cmd = _stamp(JointState(name=[f'{n}_propeller' for n in THRUSTERS],
                                    effort=[thrust] * 4), t)
            put('/auv/thruster_command', cmd, t)
            sp = _stamp(JointState(name=[f'{n}_azimuth' for n in THRUSTERS],
                                   position=[0.1] * 4), t)
            put('/auv/thruster_setpoint', sp, t)
            put('/auv/allocation_saturated', Bool(data=5.0 <= t < 10.0), t)
            st = _stamp(MissionStatus(mission='synthetic', task_index=index, task_count=2,
                                      task_name=task, state=state, tracking_error=err,
                                      configuration=f'cfg_{task}'), t)
            put('/auv/mission_status', st, t)


def expected_power(thrust):
    """Total power of four thrusters at one thrust, W, from the core model."""
    v = load_vehicle(VEHICLE)
    return 4 * float(v.thrusters.power(thrust, v.rho))


def test_helpers():
    """RMS is time weighted; hold_fraction integrates a sample-and-hold flag."""
    assert time_weighted_rms([0, 1, 2], [1, 1, 1]) == pytest.approx(1.0)
    assert time_weighted_rms([0, 1], [0, 2]) == pytest.approx(math.sqrt(2.0))  # trapezoid of e^2
    assert hold_fraction([0, 1, 2, 3], [0, 1, 1, 0], 0, 4) == pytest.approx(0.5)
    assert hold_fraction([0, 3], [1, 0], 1, 2) == pytest.approx(1.0)


def test_metrics_of_a_full_run(tmp_path, capsys):
    """Every metric equals its closed form; six PNGs; report.md and metrics.json."""
    make_run_bag(tmp_path / 'bag')
    out = tmp_path / 'report'
    assert main([str(tmp_path / 'bag'), '--out', str(out)]) == 0
    printed = capsys.readouterr().out
    assert 'approach' in printed and 'inspect' in printed
    m = json.loads((out / 'metrics.json').read_text())
    a, b = m['tasks']
    assert (a['task'], b['task']) == ('approach', 'inspect')
    assert a['duration'] == pytest.approx(9.9) and b['duration'] == pytest.approx(7.9)
    assert b['start'] == pytest.approx(12.0)
    assert a['tracking_rms_status'] == pytest.approx(0.1)
    assert b['tracking_rms_status'] == pytest.approx(0.2)
    assert a['tracking_rms_odom'] == pytest.approx(0.1, abs=1e-9)
    assert b['tracking_rms_odom'] == pytest.approx(0.2, abs=1e-9)  # uses the new tracking point
    assert a['energy'] == pytest.approx(expected_power(10.0) * 9.9, rel=1e-9)
    assert b['energy'] == pytest.approx(expected_power(-5.0) * 7.9, rel=1e-9)
    assert a['saturated_percent'] == pytest.approx(100 * 4.9 / 9.9, abs=1e-6)
    assert b['saturated_percent'] == pytest.approx(0.0)
    assert a['reconfiguration_latency'] == pytest.approx(0.9)
    assert b['reconfiguration_latency'] == pytest.approx(1.7)
    assert b['configuration'] == 'cfg_inspect'
    assert len(m['reconfigurations']) == 2
    assert m['reconfigurations'][1]['new_tracking_point'] == pytest.approx(list(TP))
    assert ' -> cfg_inspect | 30 30 30 30 / 0 0 0 0 |' in (out / 'report.md').read_text()
    for name in ('path3d', 'tracking_error', 'thrusts', 'angles', 'energy', 'ga_convergence'):
        png = out / f'{name}.png'
        assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n', name
        assert f'({name}.png)' in (out / 'report.md').read_text()
    assert m['notes'] == []


def test_missing_topics_degrade_with_notes(tmp_path, capsys):
    """A bag with only the mission status: RMS from status, the rest '—' with notes."""
    make_run_bag(tmp_path / 'bag', topics=['/auv/mission_status'], attach=False)
    assert main([str(tmp_path / 'bag'), '--out', str(tmp_path / 'r')]) == 0
    printed = capsys.readouterr().out
    m = json.loads((tmp_path / 'r' / 'metrics.json').read_text())
    assert [t['tracking_rms_status'] for t in m['tasks']] == pytest.approx([0.1, 0.2])
    assert all(t['energy'] is None and t['saturated_percent'] is None for t in m['tasks'])
    notes = ' '.join(m['notes'])
    for missing in ('/auv/allocation_saturated', '/auv/reconfiguration', 'energy',
                    '/auv/optimizer/progress', '/auv/odom'):
        assert missing in notes, missing
    assert 'note:' in printed
    assert [Path(p).name for p in m['plots']] == ['tracking_error.png']


def test_no_status_is_one_task(tmp_path):
    """Without /auv/mission_status the whole bag is one task; energy still computed."""
    make_run_bag(tmp_path / 'bag', topics=['/auv/thruster_state', '/clock'])
    assert main([str(tmp_path / 'bag'), '--out', str(tmp_path / 'r'), '--no-plots']) == 0
    m = json.loads((tmp_path / 'r' / 'metrics.json').read_text())
    (task,) = m['tasks']
    assert task['task'] == 'whole run' and task['duration'] == pytest.approx(19.9)
    e = expected_power(10.0) * 9.9 + expected_power(-5.0) * 7.9
    # 10 -> 0 -> -5 N steps are integrated as ramps over one 0.1 s sample each.
    ramps = 0.5 * DT * (expected_power(10.0) + expected_power(0.0)) \
        + 0.5 * DT * (expected_power(0.0) + expected_power(-5.0))
    assert task['energy'] == pytest.approx(e + ramps, rel=1e-9)


def test_vehicle_option_and_default_out(tmp_path):
    """--vehicle supplies k when the bag has no vehicle; default out is <bag>/../report."""
    make_run_bag(tmp_path / 'run' / 'bag', topics=['/auv/thruster_state',
                                                   '/auv/mission_status'], attach=False)
    assert main([str(tmp_path / 'run' / 'bag'), '--vehicle', str(VEHICLE), '--no-plots']) == 0
    m = json.loads((tmp_path / 'run' / 'report' / 'metrics.json').read_text())
    assert m['tasks'][0]['energy'] == pytest.approx(expected_power(10.0) * 9.9)


@pytest.mark.parametrize('setup, match', [
    ('missing', 'no such bag'),
    ('junk', 'not an MCAP file'),
    ('truncated', 'none of the suite topics|truncated'),
    ('foreign', 'none of the suite topics'),
    ('badvehicle', r'v\.yaml: thruster_model'),
])
def test_bad_input_one_line_status_2(tmp_path, setup, match):
    """Missing, junk, truncated and foreign bags and a bad --vehicle: status 2, one line."""
    bag = tmp_path / 'bag'
    extra = []
    if setup == 'junk':
        bag = tmp_path / 'junk.mcap'
        bag.write_bytes(b'\x00' * 1000)
    elif setup == 'truncated':
        make_run_bag(bag)
        mcap = bag / 'bag_0.mcap'
        mcap.write_bytes(mcap.read_bytes()[:600])
    elif setup == 'foreign':
        with BagWriter(bag) as w:
            w.add_topic('/other', 'std_msgs/msg/Bool')
            w.write('/other', b'\x00\x01\x00\x00\x01', 1)
    elif setup == 'badvehicle':
        make_run_bag(bag, topics=['/auv/mission_status'])
        (tmp_path / 'v.yaml').write_text('mass: -1\n')
        extra = ['--vehicle', str(tmp_path / 'v.yaml')]
    r = subprocess.run([sys.executable, '-m', 'auv_reconfig.app.cli', 'report', str(bag),
                        '--out', str(tmp_path / 'r'), *extra],
                       cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stderr
    assert 'Traceback' not in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert re.search(match, r.stderr), r.stderr


def test_output_alias_as_bringup_calls_it(tmp_path):
    """``report.main([bag, '--output', run_dir])`` (the bring-up's call) writes into run_dir."""
    make_run_bag(tmp_path / 'run' / 'bag', topics=['/auv/mission_status'])
    assert main([str(tmp_path / 'run' / 'bag'), '--output', str(tmp_path / 'run')]) == 0
    assert (tmp_path / 'run' / 'report.md').is_file()
    assert (tmp_path / 'run' / 'tracking_error.png').is_file()


def test_run_that_never_ran_a_task(tmp_path):
    """An aborted run (no 'running' state) is reported as one span, with a note."""
    from auv_reconfig_interfaces.msg import MissionStatus

    with BagWriter(tmp_path / 'bag') as bag:
        bag.add_topic('/auv/mission_status', 'auv_reconfig_interfaces/msg/MissionStatus')
        for k, state in enumerate(['reconfiguring'] * 5 + ['aborted']):
            st = _stamp(MissionStatus(task_name='transit', state=state,
                                      tracking_error=0.5), k * 1.0)
            bag.write('/auv/mission_status', serialize_message(st), T0_LOG + k * 10**9)
    assert main([str(tmp_path / 'bag'), '--out', str(tmp_path / 'r'), '--no-plots']) == 0
    m = json.loads((tmp_path / 'r' / 'metrics.json').read_text())
    (task,) = m['tasks']
    assert task['task'] == 'whole run' and task['duration'] == pytest.approx(5.0)
    assert task['tracking_rms_status'] == pytest.approx(0.5)
    assert any('only: aborted, reconfiguring' in n for n in m['notes'])


def split_run(full, run_dir, at_s=11.5):
    """The synthetic run as a recorder restarted at sim ``at_s`` s left it: ``bag``, ``bag-2``.

    The reconfiguration events are latched (transient local, depth 1), so the restarted
    recorder's first message on that topic is a copy of the last event before the
    restart, byte for byte.
    """
    from auv_reconfig.recording import BagReader
    from auv_reconfig.recording.qos import profile

    src = BagReader(full)
    split = T0_LOG + int(at_s * 0.5e9)
    latched = '/auv/reconfiguration'
    msgs = list(src.messages())
    last_event = [m for m in msgs if m.topic == latched and m.log_time < split][-1]
    for name, part, replay in (('bag', [m for m in msgs if m.log_time < split], []),
                               ('bag-2', [m for m in msgs if m.log_time >= split],
                                [last_event])):
        with BagWriter(run_dir / name) as bag:
            for topic, info in src.topics.items():
                qos = [profile(durability='transient_local', depth=1)] if topic == latched \
                    else [profile()]
                bag.add_topic(topic, info.type, qos, definition=info.definition)
            for name_, data in src.attachments.items():
                bag.add_attachment(name_, data, 'application/yaml')
            for m in replay:
                bag.write(m.topic, m.data, split)
            for m in part:
                bag.write(m.topic, m.data, m.log_time)


def test_a_restarted_recording_is_read_from_every_segment(tmp_path, capsys):
    """The run folder, or its bags, give the report of the whole run; latched copies once."""
    make_run_bag(tmp_path / 'full')
    assert main([str(tmp_path / 'full'), '--out', str(tmp_path / 'r_full'), '--no-plots']) == 0
    whole = json.loads((tmp_path / 'r_full' / 'metrics.json').read_text())
    run = tmp_path / 'run'
    split_run(tmp_path / 'full', run)
    capsys.readouterr()
    # The first segment alone holds only the first task (what the report used to show).
    assert main([str(run / 'bag'), '--out', str(tmp_path / 'r_one'), '--no-plots']) == 0
    one = json.loads((tmp_path / 'r_one' / 'metrics.json').read_text())
    assert [t['task'] for t in one['tasks']] == ['approach']
    assert [t['task'] for t in whole['tasks']] == ['approach', 'inspect']
    for args, out in (([str(run)], run / 'report'),
                      ([str(run / 'bag'), str(run / 'bag-2')], tmp_path / 'r_both')):
        assert main([*args, '--no-plots'] + ([] if out == run / 'report'
                                             else ['--out', str(out)])) == 0
        printed = capsys.readouterr().out
        m = json.loads((out / 'metrics.json').read_text())
        assert m['tasks'] == whole['tasks']
        assert m['reconfigurations'] == whole['reconfigurations']  # the copy dropped
        (note,) = m['notes']
        assert note == ('read 2 segments of a restarted recording (bag, bag-2); 1 latched '
                        'messages a restarted recorder received again were dropped')
        assert f'note: {note}' in printed
