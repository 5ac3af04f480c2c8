"""launch/mission.launch.py names the bring-up's executables and parameter files.

The ``launch`` package cannot be installed here, so the file is read with ``ast``:
every ``Node(...)`` call's ``executable=`` and the ``<name>.yaml`` parameter file
it passes must match ``auv_reconfig.bringup.NODES`` and the files the bring-up
uses (``config/<name>.yaml``), which must exist and be installed by setup.py.
"""

import ast
from pathlib import Path

import yaml

from auv_reconfig.app import mission as bringup

REPO = Path(__file__).resolve().parent.parent
LAUNCH = REPO / 'launch' / 'mission.launch.py'


def launch_nodes():
    """{executable: [yaml file names]} the launch file starts.

    Every node goes through its helper ``node(name, overrides)``, which must start
    executable ``name`` as node ``name`` with ``config/<name>.yaml``.
    """
    tree = ast.parse(LAUNCH.read_text())
    helper = next(f for f in ast.walk(tree)
                  if isinstance(f, ast.FunctionDef) and f.name == 'node')
    (call,) = [c for c in ast.walk(helper)
               if isinstance(c, ast.Call) and getattr(c.func, 'id', None) == 'Node']
    kw = {k.arg: k.value for k in call.keywords}
    assert kw['package'].value == 'auv_reconfig'
    assert kw['executable'].id == kw['name'].id == 'name'  # node name = executable name
    files = ast.unparse(kw['parameters'])
    assert "f'{name}.yaml'" in files
    nodes = {}
    for c in ast.walk(tree):
        if isinstance(c, ast.Call) and getattr(c.func, 'id', None) == 'node':
            name = c.args[0].value
            nodes[name] = [f'{name}.yaml']
    return nodes


def test_launch_file_matches_the_bringup():
    nodes = launch_nodes()
    assert set(nodes) == set(bringup.NODES) | {bringup.RECORDER}
    for name, files in nodes.items():
        assert f'{name}.yaml' in files
        assert bringup.params_file(Path('/p'), name).name == f'{name}.yaml'


def test_parameter_files_exist_keyed_by_node_name():
    for name in (*bringup.NODES, bringup.RECORDER):
        data = yaml.safe_load((REPO / 'config' / f'{name}.yaml').read_text())
        # '/**/<node>' matches the node in any namespace (a bare '<node>' would not).
        assert list(data) == [f'/**/{name}'] and 'ros__parameters' in data[f'/**/{name}']


def test_every_node_is_a_console_script():
    setup = (REPO / 'setup.py').read_text()
    for name in bringup.NODES:
        assert f"'{name} = auv_reconfig.nodes.{name}:main'" in setup


def test_yaml_defaults_equal_the_declared_defaults():
    """config/<node>.yaml and the code defaults agree, except paths set per install."""
    import importlib

    for name in bringup.NODES:
        module = importlib.import_module(f'auv_reconfig.nodes.{name}')
        data = yaml.safe_load((REPO / 'config' / f'{name}.yaml').read_text())[f'/**/{name}'][
            'ros__parameters']
        declared = {p.name: p.default for p in module.PARAMS}
        for key, value in data.items():
            if key == 'use_sim_time':
                continue
            assert key in declared, f'{name}.yaml: unknown parameter {key}'
            if key not in ('initial_pose', 'mission_file'):
                assert value == declared[key], f'{name}.{key}: {value} != {declared[key]}'
