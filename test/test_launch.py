"""launch/mission.launch.py: the suite of app/suite.py, its arguments and its exit rule.

``launch`` and ``launch_ros`` are not installable here (users have them on a
ROS install, where the file was run by hand), so the launch file is loaded
against small stand-ins of the classes it uses that record what they are
given. That is enough to check what the file decides: every node of
``app.suite.SUITE`` (and only the recorder left out without recording), the
namespace and sim-time arguments reaching every node, the parameter files and
overrides the bring-up uses, the run folder, and the supervisor's exit:
shutdown when it succeeds, an exception (``ros2 launch`` then exits 1) when it
fails.
"""

import importlib.util
import sys
import types
from pathlib import Path

import pytest
import yaml

from auv_reconfig.app import mission as bringup
from auv_reconfig.app import suite
from auv_reconfig.graph import names

REPO = Path(__file__).resolve().parent.parent
LAUNCH = REPO / 'launch' / 'mission.launch.py'


class _Recorded:
    """A stand-in action: remembers its positional and keyword arguments."""

    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


class _Config:
    def __init__(self, name):
        self.name = name

    def perform(self, context):
        return context[self.name]


@pytest.fixture
def launch_file(monkeypatch):
    """The launch file as a module, on stand-ins of launch and launch_ros."""
    fake = {}
    for mod in ('launch', 'launch.actions', 'launch.event_handlers', 'launch.events',
                'launch.substitutions', 'launch_ros', 'launch_ros.actions'):
        fake[mod] = types.ModuleType(mod)
    fake['launch'].LaunchDescription = lambda actions: list(actions)
    for cls in ('DeclareLaunchArgument', 'EmitEvent', 'LogInfo', 'OpaqueFunction',
                'RegisterEventHandler'):
        setattr(fake['launch.actions'], cls, type(cls, (_Recorded,), {}))
    fake['launch.event_handlers'].OnProcessExit = type('OnProcessExit', (_Recorded,), {})
    fake['launch.events'].Shutdown = type('Shutdown', (_Recorded,), {})
    fake['launch.substitutions'].LaunchConfiguration = _Config
    fake['launch_ros.actions'].Node = type('Node', (_Recorded,), {})
    for name, mod in fake.items():
        monkeypatch.setitem(sys.modules, name, mod)
    share = types.ModuleType('ament_index_python.packages')
    share.get_package_share_directory = lambda pkg: str(REPO)
    monkeypatch.setitem(sys.modules, 'ament_index_python.packages', share)
    spec = importlib.util.spec_from_file_location('mission_launch', LAUNCH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    yield module
    for fh in module._CLAIMS:  # what a launch holds until it exits
        fh.close()


def _defaults(description):
    return {a.args[0]: a.kwargs['default_value'] for a in description
            if type(a).__name__ == 'DeclareLaunchArgument'}


def _nodes(launch_file, tmp_path, hold=False, **arguments):
    """One launch's nodes and actions; its claims let go when done unless ``hold``."""
    description = launch_file.generate_launch_description()
    context = {**_defaults(description), 'output_dir': str(tmp_path / 'run'), **arguments}
    (opaque,) = [a for a in description if type(a).__name__ == 'OpaqueFunction']
    actions = opaque.kwargs['function'](context)
    if not hold:  # this launch has ended
        while launch_file._CLAIMS:
            launch_file._CLAIMS.pop().close()
    return [a for a in actions if type(a).__name__ == 'Node'], actions


def test_arguments(launch_file):
    args = _defaults(launch_file.generate_launch_description())
    assert set(args) == {'mission', 'plan', 'tasks', 'vehicle', 'namespace', 'use_sim_time',
                         'real_time_factor', 'control_rate_hz', 'record', 'namespaced_clock',
                         'output_dir', 'live', 'live_port', 'composed'}
    assert args['live'] == 'false' and args['live_port'] == str(suite.LIVE_PORT)
    assert args['namespace'] == names.DEFAULT_NAMESPACE and args['use_sim_time'] == 'true'


def test_nodes_are_the_suite_with_its_parameters(launch_file, tmp_path):
    nodes, _ = _nodes(launch_file, tmp_path, namespace='auv2')
    started = [s for s in suite.SUITE if not s.on_request]
    assert [n.kwargs['executable'] for n in nodes] == [s.name for s in started]
    mission = str(REPO / 'config' / 'missions' / 'tidal_turbine.yaml')
    for node, spec in zip(nodes, started, strict=True):
        kw = node.kwargs
        assert kw['name'] == kw['executable'] == spec.name and kw['namespace'] == 'auv2'
        assert kw['respawn'] == spec.respawn
        files, overrides, sim = kw['parameters']
        assert Path(files) == REPO / 'config' / f'{spec.name}.yaml'
        assert sim == {'use_sim_time': spec.sim_time}
        assert overrides['counts_file'].startswith(str(tmp_path / 'run'))
        assert 'batched' not in overrides  # separate loop nodes: each topic of its own
        if spec.name == names.SUPERVISOR:
            assert overrides['mission_file'] == mission
            assert overrides['results_file'] == str(tmp_path / 'run' / 'results.json')
        if spec.name == names.RECORDER:
            assert overrides['output'] == str(tmp_path / 'run' / 'bag')
    no_record, _ = _nodes(launch_file, tmp_path, record='false', use_sim_time='false')
    assert names.RECORDER not in [n.kwargs['executable'] for n in no_record]
    assert all(n.kwargs['parameters'][2] == {'use_sim_time': False} for n in no_record)
    assert all(n.kwargs['remappings'] == [] for n in no_record)
    own, _ = _nodes(launch_file, tmp_path, namespaced_clock='true')
    assert all(n.kwargs['remappings'] == [('/clock', 'clock')] for n in own)
    live, _ = _nodes(launch_file, tmp_path, live='true', live_port='9001')
    (server,) = [n for n in live if n.kwargs['executable'] == names.LIVE]
    assert server.kwargs['parameters'][1]['host'] == '127.0.0.1'
    assert server.kwargs['parameters'][1]['port'] == 9001
    assert [n.kwargs['executable'] for n in live] == [s.name for s in suite.SUITE]


def test_composed_runs_the_loop_executable_with_each_nodes_parameters(launch_file, tmp_path):
    nodes, actions = _nodes(launch_file, tmp_path, composed='true', namespace='auv2')
    assert [n.kwargs['executable'] for n in nodes] == [names.RECORDER, names.OPTIMIZER,
                                                       names.LOOP]
    loop = nodes[-1].kwargs
    assert loop['namespace'] == 'auv2' and 'name' not in loop  # each node keeps its name
    # The recorder takes the composed loop's per-step topics from its batches.
    assert nodes[0].kwargs['parameters'][1]['batched'] is True
    files = [Path(f) for f in loop['parameters']]
    assert files[0::2] == [REPO / 'config' / f'{m}.yaml' for m in names.LOOP_MEMBERS]
    for member, path in zip(names.LOOP_MEMBERS, files[1::2], strict=True):
        data = yaml.safe_load(path.read_text())
        assert list(data) == [f'/**/{member}'], data  # read by that node only
        values = data[f'/**/{member}']['ros__parameters']
        assert values['use_sim_time'] == suite.spec(member).sim_time
        assert values['counts_file'].startswith(str(tmp_path / 'run'))
    (handler,) = [a for a in actions if type(a).__name__ == 'RegisterEventHandler']
    assert handler.args[0].kwargs['target_action'] is nodes[-1]  # its exit is the mission's


def test_supervisor_exit_ends_the_launch_with_its_status(launch_file, tmp_path):
    nodes, actions = _nodes(launch_file, tmp_path)
    (handler,) = [a for a in actions if type(a).__name__ == 'RegisterEventHandler']
    on_exit = handler.args[0]
    supervisor = [n for n in nodes if n.kwargs['executable'] == names.SUPERVISOR][0]
    assert on_exit.kwargs['target_action'] is supervisor
    callback = on_exit.kwargs['on_exit']
    (shutdown,) = callback(types.SimpleNamespace(returncode=0), None)
    assert type(shutdown).__name__ == 'EmitEvent'
    with pytest.raises(launch_file.MissionFailed, match='status 1'):
        callback(types.SimpleNamespace(returncode=1), None)


def test_bringup_uses_the_same_suite_and_files(tmp_path):
    assert set(bringup.NODES) | {bringup.RECORDER} == {s.name for s in suite.SUITE
                                                       if not s.on_request}
    for s in suite.SUITE:
        assert bringup.params_file(Path('/p'), s.name).name == f'{s.name}.yaml'


def test_parameter_files_exist_keyed_by_node_name():
    for s in suite.SUITE:
        data = yaml.safe_load((REPO / 'config' / f'{s.name}.yaml').read_text())
        # '/**/<node>' matches the node in any namespace (a bare '<node>' would not).
        assert list(data) == [f'/**/{s.name}'] and 'ros__parameters' in data[f'/**/{s.name}']


def test_every_node_is_a_console_script():
    setup = (REPO / 'setup.py').read_text()
    for s in suite.SUITE:
        assert f"'{s.name} = auv_reconfig.nodes.{s.name}:console'" in setup


def test_yaml_defaults_equal_the_declared_defaults():
    """config/<node>.yaml and the code defaults agree: a bare ros2 run behaves as a launch."""
    import importlib

    for s in suite.SUITE:
        module = importlib.import_module(f'auv_reconfig.nodes.{s.name}')
        data = yaml.safe_load((REPO / 'config' / f'{s.name}.yaml').read_text())[
            f'/**/{s.name}']['ros__parameters']
        declared = {p.name: p.default for p in module.PARAMS}
        for key, value in data.items():
            if key == 'use_sim_time':
                assert value == s.sim_time, f'{s.name}.yaml: use_sim_time must be {s.sim_time}'
                continue
            assert key in declared, f'{s.name}.yaml: unknown parameter {key}'
            assert value == declared[key], f'{s.name}.{key}: {value} != {declared[key]}'


def test_nodes_get_the_suite_dds_profile_unless_the_shell_names_one(launch_file, tmp_path,
                                                                      monkeypatch):
    """config/fastdds.xml: 50 ms heartbeats, given to every node unless the user has a file."""
    import xml.etree.ElementTree as ET

    profile = REPO.joinpath(*suite.DDS_PROFILE)
    ns = {'d': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}
    period = ET.parse(profile).find('.//d:data_writer/d:times/d:heartbeatPeriod', ns)
    assert int(period.find('d:sec', ns).text) == 0
    assert int(period.find('d:nanosec', ns).text) == 50_000_000
    for var in suite.DDS_PROFILE_VARIABLES:
        monkeypatch.delenv(var, raising=False)
    nodes, _ = _nodes(launch_file, tmp_path)
    assert all(n.kwargs['additional_env'] == {'FASTRTPS_DEFAULT_PROFILES_FILE': str(profile)}
               for n in nodes)
    for var in suite.DDS_PROFILE_VARIABLES:
        assert suite.dds_environment(REPO, {var: '/mine.xml'}) == {}
    assert suite.dds_environment(tmp_path, {}) == {}  # a share folder without the file
    installed = Path(bringup.install_prefix()) / 'share' / suite.PACKAGE
    assert suite.dds_environment(installed, {}), 'make setup did not install config/fastdds.xml'


def test_the_installed_missions_find_their_plans():
    """A mission from the install's share folder names its plan there (``../plans/``)."""
    from auv_reconfig.core.mission import load_mission
    from auv_reconfig.core.plan import default_plan_path

    installed = Path(bringup.install_prefix()) / 'share' / suite.PACKAGE / 'config'
    missions = sorted((installed / 'missions').glob('*.yaml'))
    assert len(missions) == len(list((REPO / 'config' / 'missions').glob('*.yaml')))
    for path in missions:
        plan = default_plan_path(load_mission(path))
        assert plan.is_file(), f'make setup did not install {plan}'


def test_a_claim_cannot_be_taken_twice(tmp_path, monkeypatch):
    """Two starts at the same moment: the second is refused, whatever DDS saw yet."""
    monkeypatch.setattr(suite, 'claim_dir', lambda: tmp_path / 'claims')
    first = suite.claim('42', 'auv', '/clock')
    with pytest.raises(suite.ClaimError, match=r'ROS domain 42 namespace /auv is claimed by '
                       r'process \d+ on this machine'):
        suite.claim('42', '/auv/', '/clock')
    with pytest.raises(suite.ClaimError, match='clock /clock'):
        suite.claim('42', 'auv2', '/clock')  # another namespace, the same clock
    other = suite.claim('42', 'auv2', '/auv2/clock')  # both its own: free
    assert suite.claim('43', 'auv', '/clock')  # another domain: free
    for fh in first:
        fh.close()
    assert suite.claim('42', 'auv', '/clock')  # let go when its holder ends
    assert other


def test_a_second_launch_on_the_same_names_is_refused(launch_file, tmp_path):
    _nodes(launch_file, tmp_path, hold=True, namespace='auv7')
    with pytest.raises(suite.ClaimError, match='namespace /auv7 is claimed'):
        _nodes(launch_file, tmp_path / 'second', namespace='auv7')
