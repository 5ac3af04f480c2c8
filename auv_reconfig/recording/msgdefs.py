"""Complete ``ros2msg`` message definitions, read from the ament index.

A bag carries, for every channel, the definition of its type *and of every type it
uses*, so that a reader without the message packages (Foxglove, ``rosbags``,
``mcap_ros2``) can still decode it. The encoding is rosbag2's (``docs/
message_definition_encoding.md`` in ros2/rosbag2): the top-level ``.msg`` text
first, then each dependency once, preceded by a line of 80 ``=`` and a line
``MSG: <pkg>/msg/<Type>``.

The ``.msg`` files are found under ``<prefix>/share/<pkg>/msg/`` for every prefix of
``AMENT_PREFIX_PATH`` (the venv's ROS prefix and the colcon ``install/`` overlay).
Pure Python: nothing here imports rclpy.
"""

import json
import os
import re
from collections.abc import Mapping, Sequence
from pathlib import Path

SEPARATOR = '=' * 80

# Primitive field types of the ROS 2 .msg language (rosidl_adapter).
PRIMITIVES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring',
})

_TYPE_RE = re.compile(r'^([A-Za-z][A-Za-z0-9_]*)/(?:msg/)?([A-Za-z][A-Za-z0-9_]*)$')


class DefinitionNotFound(LookupError):
    """A message type whose .msg file is not in any ament prefix."""


def normalize_type(type_name: str) -> str:
    """Return ``pkg/msg/Type`` for ``pkg/Type`` or ``pkg/msg/Type``; ValueError otherwise."""
    m = _TYPE_RE.match(str(type_name).strip())
    if not m:
        raise ValueError(f'message type must look like pkg/msg/Type, got {type_name!r}')
    return f'{m.group(1)}/msg/{m.group(2)}'


def ament_prefixes(env: Mapping[str, str] | None = None) -> list[Path]:
    """The prefixes of ``AMENT_PREFIX_PATH``, in search order."""
    env = os.environ if env is None else env
    return [Path(p) for p in env.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]


def find_msg_file(type_name: str, prefixes: Sequence[str | Path] | None = None) -> Path:
    """Path of the ``.msg`` file of ``type_name`` (``pkg/msg/Type``) in the ament index."""
    pkg, _, name = normalize_type(type_name).split('/')
    prefixes = ament_prefixes() if prefixes is None else prefixes
    for prefix in prefixes:
        candidate = Path(prefix) / 'share' / pkg / 'msg' / f'{name}.msg'
        if candidate.is_file():
            return candidate
    searched = ', '.join(str(p) for p in prefixes) or '(AMENT_PREFIX_PATH is empty)'
    raise DefinitionNotFound(f'no definition of {pkg}/msg/{name} under {searched}')


def field_types(text: str, package: str) -> list[str]:
    """Non-primitive field types used by a .msg text, as ``pkg/msg/Type``, in order.

    ``package`` resolves bare names (``PropulsionConfig``) to the defining package,
    as rosidl does; ``Header`` alone is ``std_msgs/Header`` (the ROS 1 legacy rule
    rosidl_adapter keeps).
    """
    found = []
    for raw in text.splitlines():
        line = raw.split('#', 1)[0].strip()
        if not line:
            continue
        token = line.split()[0]
        if '=' in token:  # "int32 X=1" keeps '=' in the name, not the type; be safe anyway
            token = token.split('=', 1)[0]
        base = re.sub(r'\[.*\]$', '', token)
        base = re.sub(r'<=\d+$', '', base)  # bounded strings: string<=10
        if base in PRIMITIVES:
            continue
        if '/' not in base:
            base = 'std_msgs/Header' if base == 'Header' else f'{package}/{base}'
        full = normalize_type(base)
        if full not in found:
            found.append(full)
    return found


def full_definition(type_name: str, prefixes: Sequence[str | Path] | None = None) -> str:
    """The complete ``ros2msg`` definition of ``type_name``, dependencies included.

    Dependencies follow in depth-first order of first use, each once.
    """
    top = normalize_type(type_name)
    texts = {}
    order = []

    def visit(t):
        if t in texts:
            return
        text = find_msg_file(t, prefixes).read_text(encoding='utf-8')
        texts[t] = text
        order.append(t)
        for dep in field_types(text, t.split('/')[0]):
            visit(dep)

    visit(top)
    parts = [texts[top].rstrip('\n')]
    for t in order[1:]:
        parts.append(f'{SEPARATOR}\nMSG: {t}\n{texts[t].rstrip(chr(10))}')
    return '\n'.join(parts) + '\n'


def type_hash(type_name: str, prefixes: Sequence[str | Path] | None = None) -> str:
    """The RIHS01 type-description hash rosidl generated for ``type_name``; '' if absent.

    rosbag2 (Jazzy) stores it as ``type_description_hash`` in metadata.yaml and as
    ``topic_type_hash`` in channel metadata.
    """
    try:
        msg_file = find_msg_file(type_name, prefixes)
    except (DefinitionNotFound, ValueError):
        return ''
    json_file = msg_file.with_suffix('.json')
    if not json_file.is_file():
        return ''
    try:
        hashes = json.loads(json_file.read_text(encoding='utf-8'))['type_hashes']
    except (OSError, ValueError, KeyError, TypeError):
        return ''
    top = normalize_type(type_name)
    for entry in hashes:
        if entry.get('type_name') == top:
            return str(entry.get('hash_string', ''))
    return ''
