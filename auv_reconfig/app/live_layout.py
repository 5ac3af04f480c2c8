"""The Foxglove / Lichtblick layout of the live view (and of a bag opened in either).

``layout(thruster_names, namespace)`` builds the layout file's JSON (the
``configById`` + ``layout`` form that Foxglove exports and both Foxglove and
Lichtblick import): a 3-D panel with the markers of ``visualization`` in
``world_ned``, plots of the tracking error and of each thruster's thrust and
angles, the mission status as state transitions, and the latest status and
reconfiguration as raw messages. The shipped file,
``config/foxglove/auv_reconfig.json``, is this for the RSM's four thrusters under
``/auv``; ``python -m auv_reconfig.app.live_layout --vehicle FILE --namespace NS
--output FILE`` writes one for another vehicle or namespace.

The scene is drawn in NED (x north, y east, z down): a viewer shows +z up, so
the camera looks from below the frame's x-y plane (``phi`` > 90 deg), which puts
the water surface on top.
"""

import argparse
import json
import sys
from pathlib import Path

from auv_reconfig.core import defaults
from auv_reconfig.graph import names

SHIPPED = Path('config') / 'foxglove' / 'auv_reconfig.json'
TARGET = (45.0, 0.0, 12.0)  # m NED: the shipped mission's survey circle, before the turbine


def _path(value, label):
    return {'value': value, 'enabled': True, 'timestampMethod': 'receiveTime', 'label': label}


def _plot(paths, title):
    return {'paths': paths, 'showXAxisLabels': True, 'showYAxisLabels': True,
            'showLegend': True, 'legendDisplay': 'floating', 'isSynced': True,
            'xAxisVal': 'timestamp', 'foxglovePanelTitle': title}


def layout(thruster_names, namespace=names.DEFAULT_NAMESPACE, target=TARGET):
    """The layout (a JSON-ready dict) for a vehicle with ``thruster_names`` in ``namespace``.

    ``target``: the point (NED, m) the 3-D panel's camera looks at.
    """
    ns = '/' + namespace.strip('/') if namespace.strip('/') else ''

    def topic(name):
        return names.resolve(name, ns)

    n = len(thruster_names)
    state = topic(names.THRUSTER_STATE)
    status = topic(names.MISSION_STATUS)
    # thruster_state: every azimuth, then every elevation, then every propeller
    # (effort = thrust, N): ros.conversions.thruster_joint_names.
    thrusts = [_path(f'{state}.effort[{2 * n + i}]', f'{t} thrust, N')
               for i, t in enumerate(thruster_names)]
    azimuths = [_path(f'{state}.position[{i}]', f'{t} azimuth, rad')
                for i, t in enumerate(thruster_names)]
    elevations = [_path(f'{state}.position[{n + i}]', f'{t} elevation, rad')
                  for i, t in enumerate(thruster_names)]
    config = {
        '3D!scene': {
            'cameraState': {'distance': 35.0, 'perspective': True, 'phi': 125.0,
                            'thetaOffset': -60.0, 'targetOffset': [float(v) for v in target],
                            'target': [0.0, 0.0, 0.0], 'targetOrientation': [0, 0, 0, 1],
                            'fovy': 45.0, 'near': 0.05, 'far': 5000.0},
            'followMode': 'follow-none',
            'followTf': 'world_ned',
            'scene': {'transforms': {'showLabel': True, 'axisScale': 0.5}},
            'transforms': {},
            'topics': {topic(names.VISUALIZATION): {'visible': True},
                       topic(names.ODOM): {'visible': False}},
            'layers': {'grid': {'layerId': 'foxglove.Grid', 'instanceId': 'grid',
                                'visible': True, 'frameId': 'world_ned', 'size': 100,
                                'divisions': 20,
                                'position': [float(target[0]), float(target[1]), 0.0]}},
            'foxglovePanelTitle': 'scene (world_ned: x north, y east, z down)',
        },
        'Plot!tracking': _plot([_path(f'{status}.tracking_error', 'tracking error, m')],
                               'tracking error, m'),
        'Plot!thrusts': _plot(thrusts, 'thrusts, N'),
        'Plot!angles': _plot(azimuths + elevations, 'thruster angles, rad'),
        'StateTransitions!status': {
            'paths': [{'value': f'{status}.state', 'timestampMethod': 'receiveTime',
                       'label': 'state'},
                      {'value': f'{status}.task_name', 'timestampMethod': 'receiveTime',
                       'label': 'task'},
                      {'value': f'{status}.configuration', 'timestampMethod': 'receiveTime',
                       'label': 'configuration'}],
            'isSynced': True, 'foxglovePanelTitle': 'mission status'},
        'RawMessages!status': {'topicPath': status, 'diffEnabled': False, 'expansion': 'all',
                               'foxglovePanelTitle': 'mission status'},
        'RawMessages!reconfiguration': {
            'topicPath': topic(names.RECONFIGURATION), 'diffEnabled': False,
            'foxglovePanelTitle': 'last reconfiguration'},
    }
    mosaic = {
        'direction': 'row', 'splitPercentage': 55,
        'first': {'direction': 'column', 'splitPercentage': 75, 'first': '3D!scene',
                  'second': 'StateTransitions!status'},
        'second': {'direction': 'column', 'splitPercentage': 70,
                   'first': {'direction': 'column', 'first': 'Plot!tracking',
                             'second': {'direction': 'column', 'first': 'Plot!thrusts',
                                        'second': 'Plot!angles'}, 'splitPercentage': 33},
                   'second': {'direction': 'row', 'first': 'RawMessages!status',
                              'second': 'RawMessages!reconfiguration'}},
    }
    return {'configById': config, 'globalVariables': {}, 'userNodes': {},
            'playbackConfig': {'speed': 1.0}, 'layout': mosaic}


def main(argv=None):
    """Write a layout file; returns the exit status."""
    from auv_reconfig.core.vehicle import load_vehicle

    ap = argparse.ArgumentParser(prog='python -m auv_reconfig.app.live_layout',
                                 description=__doc__.split('\n\n')[0])
    ap.add_argument('--vehicle', default=defaults.VEHICLE, help='vehicle YAML')
    ap.add_argument('--namespace', default=names.DEFAULT_NAMESPACE)
    ap.add_argument('--output', default=str(SHIPPED))
    args = ap.parse_args(argv)
    try:
        vehicle = load_vehicle(args.vehicle)
    except (OSError, ValueError) as exc:
        print(f'live_layout: {exc}', file=sys.stderr)
        return 2
    out = Path(args.output)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(layout(vehicle.thrusters.names, args.namespace), indent=2) + '\n')
    print(f'wrote {out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
