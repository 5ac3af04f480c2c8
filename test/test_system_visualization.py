"""The scene a user sees: markers in the bag, the live Foxglove view, the report's animation.

One short mission (``test_plant_loop``'s, real processes over DDS on loopback,
recorded) with ``--live`` on a free port:

* during the mission an independent client (``foxglove_client``: the published
  ``foxglove.websocket.v1`` spec, ``websockets`` and rosbags' CDR reader)
  connects, finds the suite's topics advertised with their ``ros2msg`` schemas,
  subscribes to odometry and markers and decodes what arrives; the server's
  listening socket is on 127.0.0.1 only (psutil, and the kernel's own
  ``/proc/net/tcp`` and ``tcp6``, as ``test_study`` checks the Dask sockets);
* afterwards the bag, read with rosbags, holds the simulator's and the
  supervisor's markers (``/tf`` too where tf2_msgs exists), every thruster arrow
  of every marker array points along the thrust direction of the angles measured
  at its stamp, and along the supervisor's commanded angles once the servos are
  there;
* the report wrote the animation (and its still) in under a minute.
"""

import json
import math
import os
import re
import socket
import time
from pathlib import Path

import numpy as np
import psutil
import pytest
from conftest import DDS_ENV
from foxglove_client import decoder, listen
from system_run import finish, start, stop
from test_plant_loop import write_short_mission

from auv_reconfig.core.math3d import Rzyx
from auv_reconfig.core.thrusters import directions
from auv_reconfig.core.vehicle import load_vehicle
from auv_reconfig.graph import names

pytestmark = [pytest.mark.system, pytest.mark.slow, pytest.mark.timeout(900)]

REPO = Path(__file__).resolve().parent.parent
NS = '/auv'
ODOM, MARKERS = f'{NS}/{names.ODOM}', f'{NS}/{names.VISUALIZATION}'


def _free_port():
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


def _listeners(port):
    """(pid, ip) of every LISTEN socket on ``port`` in this test's process tree."""
    out = []
    for proc in [psutil.Process(), *psutil.Process().children(recursive=True)]:
        try:
            conns = proc.net_connections(kind='inet')
        except psutil.NoSuchProcess:
            continue
        out += [(proc.pid, c.laddr.ip) for c in conns
                if c.status == psutil.CONN_LISTEN and c.laddr.port == port]
    return out


def _tcp_peers(port):
    """Local and remote addresses of every TCP socket of the process listening on ``port``."""
    for proc in psutil.Process().children(recursive=True):
        try:
            conns = proc.net_connections(kind='tcp')
        except psutil.NoSuchProcess:
            continue
        if any(c.status == psutil.CONN_LISTEN and c.laddr.port == port for c in conns):
            return [ip for c in conns for ip in (c.laddr.ip, c.raddr.ip if c.raddr else None)
                    if ip]
    return []


def _kernel_listeners(port):
    found = []
    for table in ('tcp', 'tcp6'):
        for line in Path(f'/proc/net/{table}').read_text().splitlines()[1:]:
            fields = line.split()
            address, hex_port = fields[1].split(':')
            if fields[3] == '0A' and int(hex_port, 16) == port:
                found.append((table, address))
    return found


def _namespaces(array):
    return {m.ns for m in array.markers}


@pytest.fixture(scope='module')
def flown(tmp_path_factory):
    """The mission, with the live client connected while it flies."""
    env = {**os.environ, **DDS_ENV}
    tmp = tmp_path_factory.mktemp('visual')
    mission = write_short_mission(tmp)
    port = _free_port()
    out = tmp / 'runs'
    proc = start(mission, out, env, '--live', '--live-port', str(port), rtf='2')
    seen = {}

    def enough(session):
        if not seen:
            seen['listeners'] = _listeners(port)
            seen['kernel'] = _kernel_listeners(port)
            seen['peers'] = _tcp_peers(port)
        got = session.messages
        return len(got.get(ODOM, ())) >= 50 and len(got.get(MARKERS, ())) >= 24

    try:
        session = None
        for _ in range(240):  # the server starts first; wait for it to listen
            try:
                session = listen(f'ws://127.0.0.1:{port}', [ODOM, MARKERS], enough,
                                 timeout=90.0)
                break
            except OSError:
                if proc.poll() is not None:
                    break
                time.sleep(0.5)
        run = finish(proc, out)
    finally:
        stop(proc)
    return {'session': session, 'run': run, 'seen': seen, 'port': port,
            'mission': mission}


def test_the_live_view_serves_odometry_and_markers_on_loopback(flown):
    session, seen = flown['session'], flown['seen']
    assert flown['run'].returncode == 0, flown['run'].stdout[-3000:]
    assert session is not None, 'the live view never accepted a connection'
    assert session.subprotocol == 'foxglove.websocket.v1'
    assert session.server_info['op'] == 'serverInfo'
    for topic, type_name in names.TOPIC_TYPES.items():
        ch = session.channels[names.resolve(topic, NS)]
        assert (ch['encoding'], ch['schemaEncoding'], ch['schemaName']) == (
            'cdr', 'ros2msg', type_name), ch
    odom = decoder(session.channels[ODOM])
    msgs = [odom(p) for _, p in session.messages[ODOM]]
    assert len(msgs) >= 50
    assert {(m.header.frame_id, m.child_frame_id) for m in msgs} == {('world_ned',
                                                                        'base_link_frd')}
    stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in msgs]
    # In step order, each once but the first: the simulator offers it again until the loop
    # closes, as often as the start takes (7 times on a loaded machine).
    again = stamps.count(stamps[0])
    assert stamps == sorted(stamps) and len(set(stamps[again:])) == len(stamps) - again
    markers = decoder(session.channels[MARKERS])
    arrays = [markers(p) for _, p in session.messages[MARKERS]]
    spaces = set().union(*(_namespaces(a) for a in arrays))
    assert {'hull', 'thrust', 'path', 'tracking_point', 'task_reference'} <= spaces
    assert all(m.header.frame_id == 'world_ned' for a in arrays for m in a.markers)
    # Loopback only: what psutil says of the sockets, and the kernel's own tables.
    assert seen['listeners'], 'no process of the run listened on the live port'
    assert {ip for _, ip in seen['listeners']} == {'127.0.0.1'}, seen['listeners']
    assert seen['kernel'] == [('tcp', '0100007F')], seen['kernel']
    # ... and the live node talks TCP to nothing else (no connection leaves the machine).
    assert seen['peers'] and set(seen['peers']) == {'127.0.0.1'}, seen['peers']


def test_the_bag_holds_markers_whose_arrows_point_along_the_angles(flown):
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    run = flown['run']
    assert run.returncode == 0, run.stdout[-3000:]
    vehicle = load_vehicle(REPO / 'config' / 'vehicles' / 'rsm.yaml')
    thrusters = list(vehicle.thrusters.names)
    n = len(thrusters)
    store = get_typestore(Stores.EMPTY)
    decoded = {}
    with Reader(run.run_dir / 'bag') as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        assert types[MARKERS] == 'visualization_msgs/msg/MarkerArray'
        if names.TF_AVAILABLE:
            assert types[names.TF] == 'tf2_msgs/msg/TFMessage'
        for conn in reader.connections:
            store.register(get_types_from_msg(conn.msgdef.data, conn.msgtype))
        wanted = [c for c in reader.connections if c.topic in (
            MARKERS, ODOM, f'{NS}/{names.THRUSTER_STATE}', f'{NS}/{names.THRUSTER_SETPOINT}')]
        for conn, _, raw in reader.messages(connections=wanted):
            decoded.setdefault(conn.topic, []).append(store.deserialize_cdr(raw, conn.msgtype))

    def ns(msg):
        return msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec

    odom = {ns(m): m for m in decoded[ODOM]}
    state = {ns(m): m for m in decoded[f'{NS}/{names.THRUSTER_STATE}']}
    setpoints = sorted(decoded[f'{NS}/{names.THRUSTER_SETPOINT}'], key=ns)
    vehicle_arrays = [a for a in decoded[MARKERS] if 'thrust' in _namespaces(a)]
    mission_arrays = [a for a in decoded[MARKERS] if 'tracking_point' in _namespaces(a)]
    assert len(vehicle_arrays) >= 40 and len(mission_arrays) >= 40
    # The slowly changing parts in every 4th array: the path, the mission's structure.
    assert 4 <= sum('path' in _namespaces(a) for a in vehicle_arrays) <= len(vehicle_arrays) / 2
    assert 4 <= sum('task_reference' in _namespaces(a) for a in mission_arrays) <= \
        len(mission_arrays) / 2 + 3  # and at each of the 3 task changes
    checked = along_setpoint = 0
    for array in vehicle_arrays:
        stamp = ns(array.markers[0])
        pose, js = odom[stamp].pose.pose, state[stamp]
        q = pose.orientation
        phi = math.atan2(2 * (q.w * q.x + q.y * q.z), 1 - 2 * (q.x**2 + q.y**2))
        theta = math.asin(2 * (q.w * q.y - q.z * q.x))
        psi = math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y**2 + q.z**2))
        R = Rzyx(phi, theta, psi)  # noqa: N806
        az, el = np.array(js.position[:n]), np.array(js.position[n:2 * n])
        thrust = np.array(js.effort[2 * n:])
        arrows = {m.id: m for m in array.markers if m.ns == 'thrust'}
        assert sorted(arrows) == list(range(n))
        earlier = [s for s in setpoints if ns(s) <= stamp]
        commanded = (np.array(earlier[-1].position[:n]), np.array(earlier[-1].position[n:2 * n])
                     ) if earlier else None
        for i in range(n):
            p0, p1 = (np.array([p.x, p.y, p.z]) for p in arrows[i].points)
            assert p0 == pytest.approx([pose.position.x, pose.position.y, pose.position.z]
                                       + R @ vehicle.thrusters.positions[i], abs=1e-6)
            if abs(thrust[i]) < 0.5:
                continue  # an arrow of (almost) no length has no direction to check
            d = (p1 - p0) / np.linalg.norm(p1 - p0) * np.sign(thrust[i])
            assert d == pytest.approx(R @ directions(az[i], el[i]), abs=1e-6)
            checked += 1
            if commanded is not None and abs(az[i] - commanded[0][i]) < 1e-3 and \
                    abs(el[i] - commanded[1][i]) < 1e-3:
                want = R @ directions(commanded[0][i], commanded[1][i])
                assert d == pytest.approx(want, abs=2e-3)
                along_setpoint += 1
    assert checked >= 40 and along_setpoint >= 20, (checked, along_setpoint)
    summary = json.loads((run.run_dir / 'summary.json').read_text())
    counts = summary['messages'][MARKERS]
    assert counts['recorded'] == counts['published'] == len(decoded[MARKERS])


def test_the_report_animates_the_mission_in_under_a_minute(flown):
    run = flown['run']
    gif, still = run.run_dir / 'animation.gif', run.run_dir / 'scene.png'
    assert gif.stat().st_size > 10_000 and still.stat().st_size > 10_000
    from PIL import Image

    with Image.open(gif) as im:
        assert im.n_frames >= 100
    took = re.search(r'animation animation\.gif in ([0-9.]+) s', run.stdout)
    assert took, run.stdout[-2000:]
    assert float(took.group(1)) < 60.0
    metrics = json.loads((run.run_dir / 'metrics.json').read_text())
    assert Path(metrics['animation']).resolve() == gif.resolve()
