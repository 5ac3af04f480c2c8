"""QoS profiles as rosbag2 stores them: plain dicts, YAML in the bag.

rosbag2 (metadata version 9, Jazzy) writes a topic's offered QoS profiles as a
list of mappings with lower-case policy names (``reliable``, ``keep_last``, ...)
and durations as ``{sec, nsec}``; the MCAP channel metadata carries the same list
as a YAML string under ``offered_qos_profiles``. This module only deals with the
dicts; converting to and from ``rclpy.qos.QoSProfile`` is in :mod:`.rosqos`.
"""

from collections.abc import Iterable, Mapping
from typing import Any

import yaml

HISTORY = ('system_default', 'keep_last', 'keep_all', 'unknown')
RELIABILITY = ('system_default', 'reliable', 'best_effort', 'unknown', 'best_available')
DURABILITY = ('system_default', 'transient_local', 'volatile', 'unknown', 'best_available')
LIVELINESS = ('system_default', 'automatic', 'manual_by_node', 'manual_by_topic', 'unknown',
              'best_available')

# rmw's "infinite" duration as rosbag2 writes it.
INFINITE = {'sec': 2147483647, 'nsec': 4294967295}
_INFINITE_NS = 2**63 - 1


def duration_dict(nanoseconds: int) -> dict[str, int]:
    """``{sec, nsec}`` of a duration in ns; rmw's infinite maps to rosbag2's infinite."""
    ns = int(nanoseconds)
    if ns >= _INFINITE_NS:
        return dict(INFINITE)
    return {'sec': ns // 1_000_000_000, 'nsec': ns % 1_000_000_000}


def duration_ns(value: Mapping[str, int]) -> int:
    """Nanoseconds of a ``{sec, nsec}`` mapping (rosbag2's infinite -> 2**63 - 1)."""
    sec, nsec = int(value['sec']), int(value['nsec'])
    if sec == INFINITE['sec'] and nsec == INFINITE['nsec']:
        return _INFINITE_NS
    return sec * 1_000_000_000 + nsec


def profile(history: str = 'keep_last', depth: int = 10, reliability: str = 'reliable',
            durability: str = 'volatile', liveliness: str = 'automatic', deadline_ns: int = 0,
            lifespan_ns: int = 0, lease_ns: int = 0) -> dict[str, Any]:
    """One QoS profile dict in rosbag2's v9 form; policy names are checked."""
    for value, allowed, field in ((history, HISTORY, 'history'),
                                  (reliability, RELIABILITY, 'reliability'),
                                  (durability, DURABILITY, 'durability'),
                                  (liveliness, LIVELINESS, 'liveliness')):
        if value not in allowed:
            raise ValueError(f'QoS {field} must be one of {", ".join(allowed)}, got {value!r}')
    return {
        'history': history,
        'depth': int(depth),
        'reliability': reliability,
        'durability': durability,
        'deadline': duration_dict(deadline_ns),
        'lifespan': duration_dict(lifespan_ns),
        'liveliness': liveliness,
        'liveliness_lease_duration': duration_dict(lease_ns),
        'avoid_ros_namespace_conventions': False,
    }


def dump_profiles(profiles: Iterable[Mapping[str, Any]]) -> str:
    """YAML text of a list of profile dicts ('' for none, as rosbag2 writes)."""
    profiles = list(profiles)
    if not profiles:
        return ''
    return yaml.safe_dump(profiles, default_flow_style=False, sort_keys=False).strip()


def _policy(value, names):
    # rosbag2 before version 9 wrote the rmw enum integers.
    if isinstance(value, int) and 0 <= value < len(names):
        return names[value]
    value = str(value).lower()
    return value if value in names else 'unknown'


def load_profiles(text: str | list[Any]) -> list[dict[str, Any]]:
    """Profile dicts from a YAML string or list (either rosbag2 form); [] if empty."""
    if not text:
        return []
    items = yaml.safe_load(text) if isinstance(text, str) else text
    if not isinstance(items, list):
        raise ValueError(f'offered_qos_profiles must be a list, got {type(items).__name__}')
    out = []
    for item in items:
        if not isinstance(item, dict):
            raise ValueError(f'offered_qos_profiles entry must be a mapping, got {item!r}')
        out.append({
            'history': _policy(item.get('history', 'keep_last'), HISTORY),
            'depth': int(item.get('depth', 10)),
            'reliability': _policy(item.get('reliability', 'reliable'), RELIABILITY),
            'durability': _policy(item.get('durability', 'volatile'), DURABILITY),
            'deadline': item.get('deadline', {'sec': 0, 'nsec': 0}),
            'lifespan': item.get('lifespan', {'sec': 0, 'nsec': 0}),
            'liveliness': _policy(item.get('liveliness', 'automatic'), LIVELINESS),
            'liveliness_lease_duration': item.get('liveliness_lease_duration',
                                                  {'sec': 0, 'nsec': 0}),
            'avoid_ros_namespace_conventions': bool(
                item.get('avoid_ros_namespace_conventions', False)),
        })
    return out
