"""A Foxglove WebSocket server (protocol v1) for the live view: channels out, nothing in.

Implements the server side of the Foxglove WebSocket protocol v1
(foxglove/ws-protocol, ``docs/spec.md``) that a viewer needs to show live data:

* the opening handshake selects the subprotocol ``foxglove.websocket.v1`` (what
  Lichtblick and Foxglove Studio offer) or, when only that is offered,
  ``foxglove.sdk.v1`` (the same v1 messages, what current Foxglove clients offer);
  a client offering neither is closed (1002);
* on connection: a JSON ``serverInfo``, then one ``advertise`` of every channel
  (``id``, ``topic``, ``encoding``, ``schemaName``, ``schema``, ``schemaEncoding``);
* ``subscribe`` / ``unsubscribe`` (subscription ids chosen by the client; a
  reused id or an unknown channel gets an error ``status``); other operations get
  a warning ``status`` (no client publishing, parameters or services here);
* binary Message Data frames: opcode 0x01, uint32 subscription id, uint64 receive
  time (ns), the payload; little-endian.

``publish`` is called from any thread (the node's ROS callbacks); the server runs
its own asyncio loop in a thread. A message goes only to the clients subscribed
to its channel, through a per-client queue of at most ``backlog`` frames: a slow
client loses its oldest frames, never blocks the publisher. Pure Python (the
``websockets`` library), no rclpy.

Why not foxglove-sdk's server: its 0.30 server negotiates only ``foxglove.sdk.v1``
and refuses the ``foxglove.websocket.v1`` handshake of Lichtblick and Foxglove
Studio (HTTP 400, tried); this one serves both.
"""

import asyncio
import json
import struct
import threading
import time
from dataclasses import dataclass

SUBPROTOCOLS = ('foxglove.websocket.v1', 'foxglove.sdk.v1')  # in order of preference
MESSAGE_DATA = 0x01
_HEADER = struct.Struct('<BIQ')
STATUS_INFO, STATUS_WARNING, STATUS_ERROR = 0, 1, 2


@dataclass(frozen=True)
class ChannelSpec:
    """One channel: a topic, its message encoding and its schema (name, text, encoding)."""

    topic: str
    schema_name: str
    schema: str
    encoding: str = 'cdr'
    schema_encoding: str = 'ros2msg'


def select_subprotocol(offered):
    """The subprotocol to answer a client offering ``offered`` with, or None."""
    for p in SUBPROTOCOLS:
        if p in offered:
            return p
    return None


class _Client:
    """One connection: its subscriptions and its bounded queue of frames to send."""

    def __init__(self, ws, backlog):
        self.ws = ws
        self.subscriptions = {}  # subscription id -> channel id
        self.queue = asyncio.Queue(maxsize=backlog)
        self.dropped = 0

    def enqueue(self, frame):
        if self.queue.full():
            self.queue.get_nowait()
            self.dropped += 1
        self.queue.put_nowait(frame)


class FoxgloveServer:
    """The server (see module docstring). ``start()`` binds and returns the port."""

    def __init__(self, channels, host='127.0.0.1', port=8765, name='auv_reconfig',
                 backlog=1024):
        self.channels = {i + 1: c for i, c in enumerate(channels)}
        self.host, self.requested_port, self.name = host, int(port), name
        self.backlog = int(backlog)
        self.port = None
        self.sent = 0
        self._routes = {}  # channel id -> tuple of (client, subscription id); replaced whole
        self._clients = set()
        self._loop = None
        self._server = None
        self._thread = None
        self._session = str(time.time_ns())

    # -- from any thread --------------------------------------------------------------
    def start(self, timeout=10.0):
        """Bind and serve in a background thread; the port. OSError when it cannot bind."""
        ready = threading.Event()
        failure = []

        def run():
            loop = asyncio.new_event_loop()
            self._loop = loop
            try:
                loop.run_until_complete(self._open())
            except OSError as exc:
                failure.append(exc)
                ready.set()
                loop.close()
                return
            ready.set()
            try:
                loop.run_forever()
            finally:
                loop.run_until_complete(self._close())
                loop.close()

        self._thread = threading.Thread(target=run, name='foxglove-server', daemon=True)
        self._thread.start()
        if not ready.wait(timeout):
            raise OSError(f'the server did not start within {timeout:g} s')
        if failure:
            raise failure[0]
        return self.port

    def has_subscribers(self, channel_id):
        """True when some client is subscribed to ``channel_id`` (a cheap read)."""
        return bool(self._routes.get(channel_id))

    def publish(self, channel_id, payload, receive_ns):
        """Send ``payload`` (bytes) on ``channel_id`` to its subscribers, at ``receive_ns``."""
        routes = self._routes.get(channel_id)
        if not routes or self._loop is None:
            return
        for client, sub in routes:
            frame = _HEADER.pack(MESSAGE_DATA, sub, receive_ns) + payload
            self._loop.call_soon_threadsafe(client.enqueue, frame)

    def stop(self, timeout=5.0):
        """Close every connection and stop serving (idempotent)."""
        loop, self._loop = self._loop, None
        if loop is not None and loop.is_running():
            loop.call_soon_threadsafe(loop.stop)
        if self._thread is not None:
            self._thread.join(timeout)
            self._thread = None

    # -- in the server's loop ---------------------------------------------------------
    async def _open(self):
        from websockets.asyncio.server import serve

        self._server = await serve(
            self._handle, self.host, self.requested_port, subprotocols=list(SUBPROTOCOLS),
            select_subprotocol=lambda _conn, offered: select_subprotocol(offered),
            compression=None, max_size=2**20, ping_interval=20, ping_timeout=20)
        self.port = self._server.sockets[0].getsockname()[1]

    async def _close(self):
        if self._server is not None:
            self._server.close()
            await self._server.wait_closed()

    def _route(self):
        routes = {}
        for client in self._clients:
            for sub, channel in client.subscriptions.items():
                routes.setdefault(channel, []).append((client, sub))
        self._routes = {k: tuple(v) for k, v in routes.items()}

    async def _status(self, ws, level, message):
        await ws.send(json.dumps({'op': 'status', 'level': level, 'message': message}))

    async def _handle(self, ws):
        if ws.subprotocol is None:
            await ws.close(1002, f'offer one of the subprotocols {", ".join(SUBPROTOCOLS)}')
            return
        client = _Client(ws, self.backlog)
        await ws.send(json.dumps({'op': 'serverInfo', 'name': self.name, 'capabilities': [],
                                  'metadata': {}, 'sessionId': self._session}))
        await ws.send(json.dumps({'op': 'advertise', 'channels': [
            {'id': cid, 'topic': c.topic, 'encoding': c.encoding, 'schemaName': c.schema_name,
             'schema': c.schema, 'schemaEncoding': c.schema_encoding}
            for cid, c in self.channels.items()]}))
        self._clients.add(client)
        writer = asyncio.create_task(self._write(client))
        try:
            async for message in ws:
                if isinstance(message, bytes):
                    await self._status(ws, STATUS_WARNING, 'binary client messages are not '
                                       'supported (no clientPublish)')
                    continue
                await self._on_request(client, message)
        except Exception:  # noqa: BLE001 - a broken connection ends only that client
            pass
        finally:
            self._clients.discard(client)
            self._route()
            writer.cancel()

    async def _write(self, client):
        while True:
            frame = await client.queue.get()
            await client.ws.send(frame)
            self.sent += 1

    async def _on_request(self, client, text):
        try:
            msg = json.loads(text)
            op = msg['op']
        except (ValueError, KeyError, TypeError):
            await self._status(client.ws, STATUS_ERROR, f'not a JSON operation: {text[:80]!r}')
            return
        if op == 'subscribe':
            for s in msg.get('subscriptions', []):
                sub, channel = s.get('id'), s.get('channelId')
                if not isinstance(sub, int) or sub in client.subscriptions:
                    await self._status(client.ws, STATUS_ERROR,
                                       f'subscription id {sub!r} is in use or not an integer')
                elif channel not in self.channels:
                    await self._status(client.ws, STATUS_ERROR, f'no channel {channel!r}')
                else:
                    client.subscriptions[sub] = channel
            self._route()
        elif op == 'unsubscribe':
            for sub in msg.get('subscriptionIds', []):
                client.subscriptions.pop(sub, None)
            self._route()
        else:
            await self._status(client.ws, STATUS_WARNING, f'operation {op!r} is not supported '
                               'by this server')
