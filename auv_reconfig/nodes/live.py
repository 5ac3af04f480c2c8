"""live: the suite's topics on a Foxglove WebSocket server, for a live 3-D view and plots.

Subscribes generically (``raw=True``: the serialized CDR bytes, never decoded) to
every suite topic (``graph.names.TOPIC_TYPES``, relative names resolved in this
node's namespace) and relays each message as it arrives to the Foxglove
WebSocket server of ``live.server`` (protocol v1: ``foxglove.websocket.v1``, and
``foxglove.sdk.v1``) on ``host:port``: one channel per topic, message encoding
``cdr``, schema the topic's full ``ros2msg`` definition (the one the recorder
stores in the bag, ``recording.msgdefs``), so Foxglove or Lichtblick, connected
to ``ws://localhost:8765``, decodes every message without the message packages.
The bytes are passed on as they came (nothing is decoded or re-encoded), and a
message of a channel nobody subscribed to is dropped at once.

The server binds ``host``, which must be a loopback address: the view is for this
machine (a remote viewer reaches it through an SSH tunnel). The node publishes
nothing; start it with ``auv-reconfig mission --live`` or the launch argument
``live:=true``.
"""

import ipaddress
import time

from rclpy.qos import QoSProfile, ReliabilityPolicy

from auv_reconfig.graph import names
from auv_reconfig.graph.params import Param
from auv_reconfig.live.server import ChannelSpec, FoxgloveServer
from auv_reconfig.recording.msgdefs import full_definition, normalize_type
from auv_reconfig.recording.rosqos import message_class
from auv_reconfig.ros.node import SuiteNode
from auv_reconfig.ros.params import declare
from auv_reconfig.ros.runner import entry, run

# Volatile reliable matches every publisher of the suite (latched ones too); the
# server starts before the loop, and the markers come again at a few Hz anyway.
RELAY_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)


def _loopback(value):
    host = str(value)
    if host == 'localhost':
        return None
    try:
        if ipaddress.ip_address(host).is_loopback:
            return None
    except ValueError:
        pass
    return f'must be a loopback address (127.0.0.1, ::1 or localhost), got {value!r}'


def _entries(value):
    for entry_ in value:
        name, _, type_name = str(entry_).partition(':')
        if not name or not type_name:
            return f'every entry must be "name:pkg/msg/Type", got {entry_!r}'
        try:
            normalize_type(type_name)
        except ValueError as exc:
            return str(exc)
    return None


PARAMS = [
    Param('host', '127.0.0.1', 'address the WebSocket server binds (loopback only)',
          read_only=True, check=_loopback),
    Param('port', 8765, 'TCP port of the WebSocket server (0: any free port, logged)', lo=0,
          hi=65535, read_only=True),
    Param('topics', names.topic_entries(), 'topics relayed, "name:pkg/msg/Type" (relative '
          'names in this node\'s namespace)', read_only=True, check=_entries),
]


class LiveNode(SuiteNode):
    """Relay of the suite's topics to a Foxglove WebSocket server (see module docstring)."""

    def __init__(self, **kwargs):
        super().__init__(names.LIVE, sim_time=False, **kwargs)
        p = declare(self, PARAMS)
        self.server = None
        self.relayed = 0
        specs, classes = [], []
        for item in p['topics']:
            name, _, type_name = str(item).partition(':')
            type_name = normalize_type(type_name)
            try:
                classes.append(message_class(type_name))
                definition = full_definition(type_name)
            except (ValueError, LookupError) as exc:
                raise ValueError(f'topics: {name}: {exc}') from None
            specs.append(ChannelSpec(self.resolve_topic_name(name), type_name, definition))
        self.server = FoxgloveServer(specs, host=p['host'], port=int(p['port']),
                                     name=f'auv_reconfig {self.get_namespace()}')
        try:
            port = self.server.start()
        except OSError as exc:
            raise ValueError(f'port: cannot serve on {p["host"]}:{p["port"]}: {exc}') from None
        for (cid, spec), cls in zip(self.server.channels.items(), classes, strict=True):
            self.create_subscription(cls, spec.topic,
                                     lambda data, c=cid: self._relay(c, data), RELAY_QOS,
                                     raw=True)
        self.get_logger().info(f'serving ws://{p["host"]}:{port} ({len(specs)} topics, '
                               'Foxglove WebSocket protocol v1): open Foxglove or Lichtblick '
                               'and connect to it')

    def _relay(self, channel, data):
        if self.server.has_subscribers(channel):
            self.server.publish(channel, data, time.time_ns())
            self.relayed += 1

    def close(self):
        """Stop the server, then the subscriptions (base class)."""
        if getattr(self, 'server', None) is not None:
            self.server.stop()
            self.server = None
        super().close()


def main(args=None):
    """Run the live-view relay."""
    return run(LiveNode, args, name=names.LIVE)


console = entry(main)

if __name__ == '__main__':
    console()
