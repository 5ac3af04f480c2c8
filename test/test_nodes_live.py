"""The live node in-process: loopback only, every suite topic advertised, messages relayed as sent.

A publisher in this process sends odometry; the independent client
(``foxglove_client``) receives the very CDR bytes rclpy serialised, on a channel
advertised with the ``ros2msg`` definition the recorder stores, whether it offers
``foxglove.websocket.v1`` (Lichtblick, Foxglove Studio) or ``foxglove.sdk.v1``
(current Foxglove); a client offering neither is refused, and a bad subscription
gets an error status.
"""

import json
import threading
import time

import pytest
from foxglove_client import WebSocket, decoder, listen
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message

from auv_reconfig.graph import names
from auv_reconfig.nodes.live import LiveNode
from auv_reconfig.recording.msgdefs import full_definition
from auv_reconfig.ros import conversions as cv
from auv_reconfig.ros.qos import LOOP_QOS

pytestmark = pytest.mark.ros


@pytest.mark.parametrize('host', ['0.0.0.0', '192.168.1.10', '::', 'example.org'])
def test_only_loopback_addresses(context, host):
    with pytest.raises(ValueError, match=r'^host: must be a loopback address'):
        LiveNode(context=context, namespace='auv',
                 parameter_overrides=[Parameter('host', value=host)])


@pytest.mark.parametrize('offer', [('foxglove.websocket.v1',), ('foxglove.sdk.v1',),
                                   ('foxglove.sdk.v1', 'foxglove.websocket.v1')])
def test_relays_the_bytes_it_received(context, offer):
    from nav_msgs.msg import Odometry

    node = LiveNode(context=context, namespace='auv',
                    parameter_overrides=[Parameter('port', value=0)])
    pub = node.create_publisher(Odometry, names.ODOM, LOOP_QOS)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    stop = threading.Event()
    sent = []

    def spin():
        k = 0
        while not stop.is_set():
            msg = cv.odometry_msg(k * 20_000_000, [1.0, 2.0, 3.0, 0.0, 0.0, 0.5], [0.1] * 6)
            pub.publish(msg)
            sent.append(serialize_message(msg))
            k += 1
            end = time.monotonic() + 0.02
            while time.monotonic() < end:
                executor.spin_once(timeout_sec=0.005)

    thread = threading.Thread(target=spin, daemon=True)
    thread.start()
    try:
        url = f'ws://127.0.0.1:{node.server.port}'
        session = listen(url, ['/auv/odom'],
                         lambda s: len(s.messages.get('/auv/odom', ())) >= 10, timeout=30.0,
                         subprotocols=offer)
        with pytest.raises(OSError):
            listen(url, [], lambda s: True, subprotocols=('other.v1',))
        ws = WebSocket(url)
        ws.send_text(json.dumps({'op': 'subscribe', 'subscriptions': [{'id': 0,
                                                                        'channelId': 999}]}))
        statuses = []
        while not statuses:
            kind, data = ws.recv()
            msg = json.loads(data) if kind == 1 else {}
            if msg.get('op') == 'status':
                statuses.append(msg)
        ws.close()
    finally:
        stop.set()
        thread.join(timeout=5)
        node.close()
        node.destroy_node()
    assert session.subprotocol == (offer[0] if len(offer) == 1 else 'foxglove.websocket.v1')
    assert statuses[0]['level'] == 2 and '999' in statuses[0]['message']
    assert set(session.channels) == {names.resolve(t, '/auv') for t in names.TOPIC_TYPES}
    ch = session.channels['/auv/odom']
    assert ch['schema'] == full_definition('nav_msgs/msg/Odometry')
    got = session.messages['/auv/odom']
    assert len(got) >= 10
    assert all(payload in sent for _, payload in got)  # the bytes as published
    odom = decoder(ch)(got[-1][1])
    assert odom.pose.pose.position.y == 2.0 and odom.header.frame_id == 'world_ned'
