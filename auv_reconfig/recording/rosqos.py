"""rclpy side of recording: QoSProfile <-> rosbag2's stored form, message classes by name.

The only module of :mod:`auv_reconfig.recording` that imports rclpy; the writer and
reader work without it.
"""

import importlib
from collections.abc import Mapping
from typing import Any

from rclpy.duration import Duration
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

from .msgdefs import normalize_type
from .qos import duration_ns, profile


def _name(policy):
    return policy.name.lower()


def profile_to_dict(qos: QoSProfile) -> dict[str, Any]:
    """A ``rclpy.qos.QoSProfile`` (e.g. from ``get_publishers_info_by_topic``) as a dict."""
    return profile(history=_name(qos.history), depth=qos.depth,
                   reliability=_name(qos.reliability), durability=_name(qos.durability),
                   liveliness=_name(qos.liveliness), deadline_ns=qos.deadline.nanoseconds,
                   lifespan_ns=qos.lifespan.nanoseconds,
                   lease_ns=qos.liveliness_lease_duration.nanoseconds)


def dict_to_profile(d: Mapping[str, Any], depth: int | None = None) -> QoSProfile:
    """A QoSProfile for publishing again what a bag recorded with profile dict ``d``.

    Reliability and durability are what matter for matching subscribers; deadline,
    lifespan and liveliness are kept when they are finite and set.
    """
    history = HistoryPolicy.KEEP_ALL if d['history'] == 'keep_all' else HistoryPolicy.KEEP_LAST
    reliability = (ReliabilityPolicy.BEST_EFFORT if d['reliability'] == 'best_effort'
                   else ReliabilityPolicy.RELIABLE)
    durability = (DurabilityPolicy.TRANSIENT_LOCAL if d['durability'] == 'transient_local'
                  else DurabilityPolicy.VOLATILE)
    kwargs: dict[str, Any] = {}
    for key, field in (('deadline', 'deadline'), ('lifespan', 'lifespan'),
                       ('liveliness_lease_duration', 'liveliness_lease_duration')):
        ns = duration_ns(d[key])
        if 0 < ns < 2**63 - 1:
            kwargs[field] = Duration(nanoseconds=ns)
    if d['liveliness'] == 'manual_by_topic':
        kwargs['liveliness'] = LivelinessPolicy.MANUAL_BY_TOPIC
    return QoSProfile(history=history, depth=max(1, int(depth or d['depth'] or 10)),
                      reliability=reliability, durability=durability, **kwargs)


def message_class(type_name: str) -> type:
    """The Python class of ``pkg/msg/Type``; ValueError naming the type if not installed."""
    pkg, sub, name = normalize_type(type_name).split('/')
    try:
        module = importlib.import_module(f'{pkg}.{sub}')
        return getattr(module, name)
    except (ImportError, AttributeError):
        raise ValueError(f'message type {pkg}/{sub}/{name} is not installed here') from None
