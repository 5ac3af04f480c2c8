"""The Foxglove / Lichtblick layout: the shipped file is the generator's, and every path resolves.

Each panel of the mosaic has a configuration; every topic a panel reads is a suite
topic under ``/auv``; every message path names a field of that topic's type
(read from the ``.msg`` files of the ament index), array indices within the
thruster count of the vehicle; the README's command for another vehicle writes a
layout with that vehicle's thrusters.
"""

import json
import re
from pathlib import Path

import readme

from auv_reconfig.app.live_layout import SHIPPED, layout
from auv_reconfig.core.vehicle import load_vehicle
from auv_reconfig.graph import names
from auv_reconfig.recording.msgdefs import find_msg_file

REPO = Path(__file__).resolve().parent.parent


def _fields(type_name):
    text = find_msg_file(type_name).read_text()
    out = set()
    for line in text.splitlines():
        line = line.split('#', 1)[0].strip()
        if line and '=' not in line.split()[1 if len(line.split()) > 1 else 0]:
            out.add(line.split()[1])
    return out


def _panel_ids(node):
    if isinstance(node, str):
        return [node]
    return _panel_ids(node['first']) + _panel_ids(node['second'])


def _paths(config):
    for panel in config.values():
        for p in panel.get('paths', []):
            yield p['value']
        if 'topicPath' in panel:
            yield panel['topicPath']


def test_the_shipped_layout_is_the_generators():
    rsm = load_vehicle(REPO / 'config' / 'vehicles' / 'rsm.yaml')
    assert json.loads((REPO / SHIPPED).read_text()) == layout(rsm.thrusters.names, 'auv')


def test_every_panel_and_path_resolves():
    data = json.loads((REPO / SHIPPED).read_text())
    config = data['configById']
    assert sorted(_panel_ids(data['layout'])) == sorted(config)
    topics = {names.resolve(t, '/auv'): ty for t, ty in names.TOPIC_TYPES.items()}
    scene = config['3D!scene']
    assert scene['followTf'] == 'world_ned'
    assert scene['topics']['/auv/visualization']['visible'] is True
    assert set(scene['topics']) <= set(topics)
    n = 4
    seen = 0
    for path in _paths(config):
        m = re.fullmatch(r'(/[a-z_/]+?)(?:\.([a-z_]+)(?:\[(\d+)\])?)?', path)
        assert m, path
        topic, field, index = m.groups()
        assert topic in topics, path
        if field:
            assert field in _fields(topics[topic]), path
        if index is not None:
            assert int(index) < 3 * n, path
        seen += 1
    assert seen >= 12  # tracking error, 4 thrusts, 8 angles, status ...
    assert {'Plot!tracking', 'Plot!thrusts', 'StateTransitions!status'} <= set(config)


def test_a_layout_for_another_vehicle(tmp_path, ros_env):
    work = readme.workdir(tmp_path)
    proc = readme.run('python -m auv_reconfig.app.live_layout --vehicle '
                      'config/vehicles/bluerov2_heavy.yaml --output heavy_layout.json', work,
                      ros_env)
    assert proc.returncode == 0, proc.stderr
    data = json.loads((work / 'heavy_layout.json').read_text())
    thrusts = data['configById']['Plot!thrusts']['paths']
    assert len(thrusts) == 8 and thrusts[-1]['value'] == '/auv/thruster_state.effort[23]'
