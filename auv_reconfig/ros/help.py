"""``<node> --help``: usage and every parameter with its type, range and default.

A node answers ``--help`` (or ``-h``) before ``--ros-args`` by printing this and
exiting 0 without starting (``runner.entry``). The parameters come from the
node module's ``PARAMS`` table (``Param`` rows: the very rows the node
declares). Pure Python: nothing here imports rclpy.
"""


HELP_FLAGS = ('-h', '--help')
PACKAGE = 'auv_reconfig'
COMMON = (('use_sim_time', 'run on /clock (true for every node but the simulator and the '
           'recorder)'),
          ('counts_file', 'JSON file for the number of messages this node published per '
           'topic, written when it closes (empty: none)'))


def wants_help(argv):
    """True when ``argv`` (without the program name) asks for help before ``--ros-args``."""
    for arg in argv:
        if arg == '--ros-args':
            return False
        if arg in HELP_FLAGS:
            return True
    return False


def _type_name(value):
    if isinstance(value, bool):
        return 'bool'
    if isinstance(value, int):
        return 'int'
    if isinstance(value, float):
        return 'double'
    if isinstance(value, str):
        return 'string'
    if isinstance(value, (list, tuple)):
        inner = _type_name(value[0]) if value else 'double'
        return f'{inner}[]'
    return type(value).__name__


def _range(p):
    if isinstance(p.default, bool) or (p.lo is None and p.hi is None):
        return ''
    def fmt(v):
        return str(int(v)) if isinstance(p.default, int) else f'{v:g}'

    lo = '-inf' if p.lo is None else fmt(p.lo)
    hi = ('inf' if p.allow_inf else '') if p.hi is None else fmt(p.hi)
    each = 'each in ' if isinstance(p.default, (list, tuple)) else ''
    return f', {each}[{lo}, {hi}]' if hi else f', {each}>= {lo}'


def _wrap(text, indent=6, width=92):
    words, lines, line = text.split(), [], ''
    for w in words:
        if line and len(line) + 1 + len(w) > width - indent:
            lines.append(line)
            line = w
        else:
            line = f'{line} {w}' if line else w
    if line:
        lines.append(line)
    return '\n'.join(' ' * indent + x for x in lines)


def _usage(name):
    return (f'usage: ros2 run {PACKAGE} {name} [--help] [--ros-args [-p NAME:=VALUE ...] '
            f'[--params-file FILE] [-r __ns:=/NAMESPACE]]\n'
            f'   or: {name} [--help] [--ros-args ...]   (on PATH after sourcing the install)')


def _summary(doc):
    return (doc or '').strip().split('\n\n')[0].replace('\n', ' ')


def params_help(name, doc, params):
    """The help text of node ``name`` with module docstring ``doc`` and ``PARAMS`` rows."""
    out = [_usage(name), '', _summary(doc), '',
           f'parameters (defaults in config/{name}.yaml, equal to these):', *_rows(params)]
    out += _common()
    return '\n'.join(out)


def composed_help(name, doc, members):
    """The help text of executable ``name`` running ``members`` ((node, PARAMS) pairs)."""
    out = [_usage(name), '', _summary(doc), '',
           'its nodes, each with its own parameters (a --params-file section '
           '"/**/<node>:" per node; -p would set every node\'s):']
    for node, params in members:
        out += ['', f'{node} (defaults in config/{node}.yaml, equal to these):', *_rows(params)]
    out += _common()
    return '\n'.join(out)


def _rows(params):
    out = []
    for p in params:
        flags = _range(p) + (', read-only after start-up' if p.read_only else '')
        out.append(f'  {p.name} ({_type_name(p.default)}{flags}) = {p.default!r}')
        out.append(_wrap(p.description))
    return out


def _common():
    out = ['', 'every suite node also has:']
    for key, what in COMMON:
        out.append(f'  {key}')
        out.append(_wrap(what))
    return out
