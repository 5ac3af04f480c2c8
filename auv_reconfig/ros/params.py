"""Node parameters on a ROS node: declaration with descriptors, live checks, path lookup.

Each node lists its parameters once as ``graph.params.Param`` rows (name,
default, description, range or check). ``declare`` declares them with a
``ParameterDescriptor`` (FloatingPointRange / IntegerRange for scalars), checks
the start values with the same rules as live changes (a bad override fails
start-up with one line), and installs an ``add_on_set_parameters_callback`` that
refuses a bad value with a reason. The rows' defaults are what a bare ``ros2 run``
gets; ``config/<node>.yaml`` restates them (a test holds them equal) except the
suite-wide ones of ``core.defaults``.
"""

import os
from pathlib import Path

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.exceptions import ParameterException, ParameterNotDeclaredException

from auv_reconfig.graph.params import Param, problem

PACKAGE = 'auv_reconfig'


def descriptor(p: Param):
    """ParameterDescriptor of ``p`` (ranges for scalar numbers)."""
    d = ParameterDescriptor(description=p.description, read_only=p.read_only)
    rng = []
    if isinstance(p.default, bool):
        pass
    elif isinstance(p.default, int) and (p.lo is not None or p.hi is not None):
        rng = [IntegerRange(from_value=int(p.lo if p.lo is not None else -2**31),
                            to_value=int(p.hi if p.hi is not None else 2**31 - 1), step=1)]
        d.integer_range = rng
    elif isinstance(p.default, float) and not p.allow_inf and (p.lo is not None
                                                                or p.hi is not None):
        d.floating_point_range = [FloatingPointRange(
            from_value=float(p.lo if p.lo is not None else -1e308),
            to_value=float(p.hi if p.hi is not None else 1e308), step=0.0)]
    return d


def declare(node, params, on_change=None, check=None):
    """Declare ``params`` on ``node``; return {name: value}.

    Raises ValueError (one line naming the parameter and value) when a start
    value breaks its rule. Live changes follow the Jazzy contract: they are
    validated in the on-set callback (each value by its rule, then
    ``check(dict of new values)``, which may return a reason to refuse the whole
    change) and applied in the post-set callback by ``on_change(dict of new
    values)``, once they are set.
    """
    table = {p.name: p for p in params}
    for p in params:
        try:
            node.declare_parameter(p.name, p.default, descriptor(p))
        except ParameterException as exc:
            # A start-up override of the wrong type or out of range: one line, no traceback.
            raise ValueError(f'{p.name}: {str(exc).splitlines()[0]}') from None
    values = {p.name: node.get_parameter(p.name).value for p in params}
    for p in params:
        why = problem(p, values[p.name])
        if why:
            raise ValueError(why)
    if check is not None:
        why = check(dict(values))
        if why:
            raise ValueError(why)
    why = undeclared_overrides(node)  # before the node does any work with its values
    if why:
        raise ValueError(why)

    def ours(changes):
        return {c.name: c.value for c in changes if c.name in table}

    def validate(changes):
        new = ours(changes)
        for name, value in new.items():
            p = table[name]
            if p.read_only:
                return SetParametersResult(successful=False,
                                           reason=f'{p.name}: read-only after start-up')
            why = problem(p, value)
            if why:
                return SetParametersResult(successful=False, reason=why)
        if new and check is not None:
            why = check(new)
            if why:
                return SetParametersResult(successful=False, reason=why)
        return SetParametersResult(successful=True)

    def apply(changes):
        new = ours(changes)
        if new and on_change is not None:
            on_change(new)

    node.add_on_set_parameters_callback(validate)
    node.add_post_set_parameters_callback(apply)
    return values


def undeclared_overrides(node):
    """Why a start-up value (``-p name:=value``, a params file) is for no parameter, or None.

    rclpy keeps such a value and ignores it; a misspelt parameter would then
    leave the node running on its default without a word. Checked by ``declare``
    (a node declares its parameters there) and, for any node, by ``runner.run``
    once the node is built.
    """
    given = overrides(node)
    unknown = sorted(name for name in given
                     if not node.has_parameter(name) and not name.startswith('qos_overrides.'))
    if not unknown:
        return None
    values = ', '.join(f'{n}:={given[n].value!r}' for n in unknown)
    return (f'{values}: not a parameter of node {node.get_fully_qualified_name()} (its '
            f'parameters: {", ".join(declared(node))})')


def overrides(node):
    """{name: Parameter} given to ``node`` at start-up (``-p``, ``--params-file``).

    rclpy (Jazzy) keeps them only in the node's ``_parameter_overrides``, with no
    public accessor: this is the package's one read of it.
    """
    return dict(getattr(node, '_parameter_overrides', {}))


def declared(node):
    """The names of ``node``'s declared parameters, sorted (rclpy's public listing)."""
    return sorted(node.list_parameters([], 0).names)  # depth 0: every level


def name_undeclared(node):
    """Make a set of an undeclared parameter say which one and what exists.

    rclpy (Jazzy) reports it as "Invalid access to undeclared parameter(s): []"
    (the names are lost); this check raises the same exception with the names
    and the node's parameters, so `ros2 param set` prints a useful reason.
    """
    def check_undeclared(parameter_list):
        unknown = [p.name for p in parameter_list if not node.has_parameter(p.name)]
        if unknown:
            raise ParameterNotDeclaredException(
                f'{unknown} on node {node.get_name()} (its parameters: '
                f'{", ".join(declared(node))})')
        return parameter_list

    # A pre-set callback runs before rclpy's own check of undeclared names (public API).
    node.add_pre_set_parameters_callback(check_undeclared)


def share_dir():
    """The installed share/auv_reconfig directory (or the source tree's root)."""
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory(PACKAGE))
    except (ImportError, LookupError, ValueError):
        return Path(__file__).resolve().parents[2]


def resolve_path(value, field):
    """An existing path: absolute, relative to the cwd, or relative to the share dir.

    What exists is returned as it is, a directory or a FIFO too: its reader
    (``core.files``) refuses it with what it is.
    """
    if not value:
        raise ValueError(f'{field}: is required (a file path), got {value!r}')
    path = Path(os.path.expanduser(value))
    for candidate in ([path] if path.is_absolute() else [Path.cwd() / path,
                                                         share_dir() / path]):
        if candidate.exists():
            return candidate
    raise ValueError(f'{field}: no such file {value!r}')
