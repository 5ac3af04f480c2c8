"""Fast-tier architecture rules: core never depends on ROS, one home per fact.

What is tested and why
----------------------
The numerics in ``auv_reconfig/core`` are shared by the ROS nodes, the optimiser
and the offline tools, and are tested without ROS (the package's first rule,
README "Layout": ``core/`` imports no rclpy and no message package). So:

* statically, no module under ``auv_reconfig/core`` imports ``rclpy`` or a
  package whose name ends in ``_msgs`` (every ``import`` and ``from … import``
  node of every ``.py`` file, at any depth in the file, parsed with ``ast``),
  and relative imports do not climb out of the package (``from .. import x``
  could pull in a node module);
* dynamically, importing every core module in a fresh interpreter loads
  neither ``rclpy`` nor any ``*_msgs`` module (catches indirect imports through
  a third-party package);
* the checker itself flags each forbidden form, so this test cannot pass by
  looking at nothing.

Across the package: no import circle; no module imports another's private
(``_``) name; only the ROS adapters (``nodes``, ``ros``, ``live``) import
``ros`` or ``nodes`` (the bring-up reads the nodes' parameter tables by name at
run time, nothing more); the graph's names and parameter rows (``graph``) import
without rclpy; and the suite's defaults (``core.defaults``) are spelled once.
"""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parent.parent
CORE = REPO_ROOT / "auv_reconfig" / "core"


def _forbidden(top):
    return top == "rclpy" or top.endswith("_msgs")


def violations(source, filename="<source>"):
    """Forbidden imports in Python ``source``: list of (line, description)."""
    found = []
    for node in ast.walk(ast.parse(source, filename=filename)):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if _forbidden(alias.name.split(".")[0]):
                    found.append((node.lineno, f"import {alias.name}"))
        elif isinstance(node, ast.ImportFrom):
            module = node.module or ""
            if node.level == 0 and _forbidden(module.split(".")[0]):
                found.append((node.lineno, f"from {module} import ..."))
            elif node.level > 1:
                found.append((node.lineno, f"from {'.' * node.level}{module} import ... "
                              "(leaves auv_reconfig.core)"))
    return found


def _core_files():
    return sorted(CORE.rglob("*.py"))


def test_core_modules_exist():
    """The scan below covers the modules the suite is built on."""
    names = {p.stem for p in _core_files()}
    assert {"math3d", "schema", "vehicle", "thrusters", "configuration", "allocation",
            "control", "tasks", "mission", "kernels", "rollout"} <= names


@pytest.mark.parametrize("path", _core_files(), ids=lambda p: str(p.relative_to(CORE)))
def test_core_module_imports_no_ros(path):
    """No rclpy, no *_msgs, no relative import out of core."""
    assert violations(path.read_text(encoding="utf-8"), str(path)) == []


@pytest.mark.parametrize("source", [
    "import rclpy\n",
    "import rclpy.node as n\n",
    "from rclpy.node import Node\n",
    "import std_msgs.msg\n",
    "from geometry_msgs.msg import Pose\n",
    "import numpy, auv_reconfig_interfaces_msgs\n",
    "def f():\n    from sensor_msgs.msg import Imu\n",
    "try:\n    import rclpy\nexcept ImportError:\n    pass\n",
    "from .. import nodes\n",
])
def test_checker_flags_forbidden_imports(source):
    """Each forbidden form is caught, including imports inside functions or try blocks."""
    assert violations(source)


@pytest.mark.parametrize("source", [
    "import numpy as np\nfrom scipy import optimize\n",
    "from . import kernels\nfrom .math3d import Rzyx\n",
    "import yaml\nimport msgpack\n",  # a look-alike, not a *_msgs package
])
def test_checker_accepts_allowed_imports(source):
    """Ordinary imports, relative imports within core, and look-alike names pass."""
    assert violations(source) == []


def test_importing_core_loads_no_ros_module():
    """A fresh interpreter importing every core module has no rclpy or *_msgs in sys.modules."""
    modules = [f"auv_reconfig.core.{p.stem}" for p in _core_files() if p.stem != "__init__"]
    code = ("import importlib, sys\n"
            f"for name in {modules!r}:\n"
            "    importlib.import_module(name)\n"
            "bad = sorted(m for m in sys.modules\n"
            "             if m.split('.')[0] == 'rclpy' or m.split('.')[0].endswith('_msgs'))\n"
            "print('\\n'.join(bad))\n")
    result = subprocess.run([sys.executable, "-c", code], cwd=REPO_ROOT, capture_output=True,
                            text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == ""


# -- the house: packages only, no import circle, the names module ROS-free ---------------
PACKAGE = REPO_ROOT / "auv_reconfig"


def test_the_package_holds_only_packages():
    """``auv_reconfig/`` has its ``__init__.py`` and sub-packages, nothing else."""
    loose = sorted(p.name for p in PACKAGE.iterdir()
                   if p.suffix == ".py" and p.name != "__init__.py")
    assert loose == []
    for d in (p for p in PACKAGE.iterdir() if p.is_dir() and p.name != "__pycache__"):
        assert (d / "__init__.py").is_file(), d.name


def _module_name(path):
    rel = path.relative_to(REPO_ROOT).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


def _imports(path):
    """Fully qualified auv_reconfig modules imported anywhere in ``path``."""
    me = _module_name(path)
    package = me if path.name == "__init__.py" else me.rpartition(".")[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.startswith("auv_reconfig.")}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            if module.startswith("auv_reconfig"):
                out.add(module)
                out |= {f"{module}.{a.name}" for a in node.names}
    return out


def import_graph():
    """{module: modules of the package it imports} over every module of auv_reconfig."""
    files = {_module_name(p): p for p in PACKAGE.rglob("*.py")}
    return {m: {i for i in _imports(p) if i in files and i != m} for m, p in files.items()}


def cycles(graph):
    """Import circles of ``graph`` (each as a list of modules), by depth-first search."""
    found, state = [], {}

    def visit(m, path):
        state[m] = 1
        for n in sorted(graph.get(m, ())):
            if state.get(n) == 1:
                found.append(path[path.index(n):] + [n])
            elif n not in state:
                visit(n, path + [n])
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m, [m])
    return found


def test_no_import_circle():
    """Between modules of the package, imports go one way (packages' __init__ excluded)."""
    graph = {m: {n for n in deps if not (PACKAGE / Path(*n.split(".")[1:]) / "__init__.py")
                 .is_file()}
             for m, deps in import_graph().items()}
    assert cycles(graph) == []


def test_the_circle_finder_finds_circles():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == [["a", "b", "c", "a"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


@pytest.mark.parametrize("module", ["auv_reconfig.graph.names", "auv_reconfig.graph.params",
                                    "auv_reconfig.app.suite"])
def test_names_and_suite_import_without_ros(module):
    """The names and the suite description are read by tools that have no ROS."""
    code = (f"import sys, {module}\n"
            "print(sorted(m for m in sys.modules if m.split('.')[0] == 'rclpy'))\n")
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO_ROOT, capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


def test_publishers_table_is_what_the_nodes_create():
    """``names.PUBLISHERS`` lists exactly the topics each node module creates publishers for."""
    from auv_reconfig.graph import names

    for node, topics in names.PUBLISHERS.items():
        tree = ast.parse((PACKAGE / "nodes" / f"{node}.py").read_text(encoding="utf-8"))
        created = set()
        for call in ast.walk(tree):
            if (isinstance(call, ast.Call) and isinstance(call.func, ast.Attribute)
                    and call.func.attr == "create_publisher" and len(call.args) >= 2):
                arg = call.args[1]
                if isinstance(arg, ast.Call):  # names.private_topic(names.X): ~/X
                    created.add(names.private(node, getattr(names, arg.args[0].attr)))
                else:
                    created.add(getattr(names, arg.attr))
        if not names.TF_AVAILABLE:
            created.discard(names.TF)  # created only where tf2_msgs imports
        assert created == set(topics), node


def private_imports(source, package):
    """Private names ``source`` (a module of ``package``) imports from the package: [text]."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if not isinstance(node, ast.ImportFrom):
            continue
        if node.level:
            base = package.split(".")[: len(package.split(".")) - node.level + 1]
            module = ".".join(base + ([node.module] if node.module else []))
        else:
            module = node.module or ""
        if module.split(".")[0] != "auv_reconfig":
            continue
        found += [f"from {module} import {a.name}" for a in node.names
                  if a.name.startswith("_") and not a.name.startswith("__")]
    return found


@pytest.mark.parametrize("path", sorted(PACKAGE.rglob("*.py")),
                         ids=lambda p: str(p.relative_to(PACKAGE)))
def test_no_private_name_is_imported_across_modules(path):
    me = _module_name(path)
    package = me if path.name == "__init__.py" else me.rpartition(".")[0]
    assert private_imports(path.read_text(encoding="utf-8"), package) == []


def test_the_private_import_finder_finds_them():
    source = ("from .optimizer import _Space, optimize\n"
              "from auv_reconfig.core.ga import SearchSpace as _S, _x\n"
              "from numpy import _private_numpy\n"
              "def f():\n    from ..ros.params import _internal\n")
    assert private_imports(source, "auv_reconfig.core") == [
        "from auv_reconfig.core.optimizer import _Space", "from auv_reconfig.core.ga import _x",
        "from auv_reconfig.ros.params import _internal"]


ADAPTERS = ("nodes", "ros", "live")


def test_only_the_ros_adapters_import_ros_or_nodes():
    """core, graph, recording, analysis and app import no ``ros`` and no ``nodes`` module."""
    bad = []
    for module, deps in import_graph().items():
        layer = module.split(".")[1] if "." in module else ""
        if layer in ADAPTERS or module == "auv_reconfig":
            continue
        bad += [f"{module} -> {d}" for d in deps if d.split(".")[1] in ("ros", "nodes")]
    assert bad == []


def test_the_suite_defaults_are_spelled_once():
    """The default mission and vehicle paths are written only in core/defaults.py.

    The nodes' parameter rows, the command line and the launch file take them (and
    the rate and the GA budget) from there; config/<node>.yaml does not restate them.
    """
    from auv_reconfig.core import defaults

    literals = (defaults.MISSION, defaults.VEHICLE)
    home = PACKAGE / "core" / "defaults.py"
    spelled = []
    for path in [*PACKAGE.rglob("*.py"), *(REPO_ROOT / "launch").glob("*.py")]:
        if path == home:
            continue
        tree = ast.parse(path.read_text(encoding="utf-8"))
        docs = {id(n.body[0].value) for n in ast.walk(tree)
                if isinstance(n, (ast.Module, ast.ClassDef, ast.FunctionDef))
                and n.body and isinstance(n.body[0], ast.Expr)}
        spelled += [f"{path.relative_to(REPO_ROOT)}:{c.lineno}: {c.value}" for c in ast.walk(tree)
                    if isinstance(c, ast.Constant) and isinstance(c.value, str)
                    and id(c) not in docs and any(lit in c.value for lit in literals)]
    for path in (REPO_ROOT / "config").glob("*.yaml"):
        spelled += [f"{path.name}: {lit}" for lit in literals
                    if lit in path.read_text(encoding="utf-8")]
    assert spelled == []
    rows = {"vehicle_file": "VEHICLE", "mission_file": "MISSION",
            "control_rate_hz": "CONTROL_RATE_HZ", "population": "POPULATION",
            "generations": "GENERATIONS"}
    seen = 0
    for path in (PACKAGE / "nodes").glob("*.py"):
        for call in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if (isinstance(call, ast.Call) and getattr(call.func, "id", "") == "Param"
                    and isinstance(call.args[0], ast.Constant) and call.args[0].value in rows):
                default = call.args[1]
                if isinstance(default, ast.Constant) and default.value == "":
                    continue  # '' = "the mission's" (a different default, said so)
                assert (isinstance(default, ast.Attribute) and default.value.id == "defaults"
                        and default.attr == rows[call.args[0].value]), (path.name,
                                                                         call.args[0].value)
                seen += 1
    assert seen >= 8  # simulator 2, controller, allocator, optimizer 3, supervisor 2
