"""A minimal Foxglove WebSocket client, written from the published specifications alone.

Independent of the server's code and of its WebSocket library: the transport is
RFC 6455 by hand on a plain socket (the opening handshake with its
``Sec-WebSocket-Accept`` check, masked client frames, unmasked server frames,
fragmentation, ping/pong, close), and the protocol is Foxglove's v1
(foxglove/ws-protocol, ``docs/spec.md``): the client offers
``foxglove.websocket.v1``; the server sends a JSON ``serverInfo`` and one or
more ``advertise`` messages (channels: ``id``, ``topic``, ``encoding``,
``schemaName``, ``schema``, ``schemaEncoding``); the client sends
``{"op": "subscribe", "subscriptions": [{"id", "channelId"}]}``; the server then
sends binary Message Data frames: opcode 0x01, uint32 subscription id, uint64
receive time (ns), the payload, little-endian. Payloads of ``cdr`` channels with
``ros2msg`` schemas are decoded with rosbags' CDR reader from the schema text the
server advertised.
"""

import base64
import hashlib
import json
import os
import socket
import struct
import time
from dataclasses import dataclass, field
from urllib.parse import urlparse

SUBPROTOCOL = 'foxglove.websocket.v1'
GUID = '258EAFA5-E914-47DA-95CA-C5AB0DC85B11'  # RFC 6455, section 1.3
MESSAGE_DATA = 0x01
_HEADER = struct.Struct('<BIQ')
TEXT, BINARY, CLOSE, PING, PONG, CONTINUATION = 0x1, 0x2, 0x8, 0x9, 0xA, 0x0


class HandshakeError(OSError):
    """The server refused the opening handshake or answered it wrongly."""


@dataclass
class Session:
    """What a client saw: the server info, the channels by topic, the messages received."""

    server_info: dict = None
    channels: dict = field(default_factory=dict)  # topic -> channel dict
    messages: dict = field(default_factory=dict)  # topic -> [(receive ns, payload bytes)]
    statuses: list = field(default_factory=list)
    subprotocol: str = None


class WebSocket:
    """RFC 6455 client on a socket: ``send_text``, ``recv`` (opcode, bytes), ``close``."""

    def __init__(self, url, subprotocols=(SUBPROTOCOL,), timeout=10.0):
        u = urlparse(url)
        self.sock = socket.create_connection((u.hostname, u.port or 80), timeout=timeout)
        key = base64.b64encode(os.urandom(16)).decode()
        request = (f'GET {u.path or "/"} HTTP/1.1\r\nHost: {u.hostname}:{u.port}\r\n'
                   'Upgrade: websocket\r\nConnection: Upgrade\r\n'
                   f'Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n'
                   f'Sec-WebSocket-Protocol: {", ".join(subprotocols)}\r\n\r\n')
        self.sock.sendall(request.encode())
        self._buf = b''
        while b'\r\n\r\n' not in self._buf:
            chunk = self.sock.recv(4096)
            if not chunk:
                raise HandshakeError('connection closed during the handshake')
            self._buf += chunk
        head, self._buf = self._buf.split(b'\r\n\r\n', 1)
        lines = head.decode('latin-1').split('\r\n')
        if lines[0].split()[1] != '101':
            raise HandshakeError(f'handshake refused: {lines[0]}')
        headers = {k.strip().lower(): v.strip() for k, _, v in
                   (line.partition(':') for line in lines[1:])}
        accept = base64.b64encode(hashlib.sha1((key + GUID).encode()).digest()).decode()
        if headers.get('sec-websocket-accept') != accept:
            raise HandshakeError('wrong Sec-WebSocket-Accept')
        self.subprotocol = headers.get('sec-websocket-protocol')
        if self.subprotocol not in subprotocols:
            raise HandshakeError(f'server chose subprotocol {self.subprotocol!r}')

    def _read(self, n):
        while len(self._buf) < n:
            chunk = self.sock.recv(65536)
            if not chunk:
                raise ConnectionError('connection closed')
            self._buf += chunk
        out, self._buf = self._buf[:n], self._buf[n:]
        return out

    def _frame(self):
        b0, b1 = self._read(2)
        fin, opcode, masked, n = b0 & 0x80, b0 & 0x0F, b1 & 0x80, b1 & 0x7F
        if masked:
            raise ConnectionError('a server frame must not be masked (RFC 6455 5.1)')
        if n == 126:
            n = struct.unpack('>H', self._read(2))[0]
        elif n == 127:
            n = struct.unpack('>Q', self._read(8))[0]
        return bool(fin), opcode, self._read(n)

    def send(self, opcode, payload):
        """One masked frame (FIN set) of ``opcode`` with ``payload`` bytes."""
        n = len(payload)
        head = bytes([0x80 | opcode])
        if n < 126:
            head += bytes([0x80 | n])
        elif n < 1 << 16:
            head += bytes([0x80 | 126]) + struct.pack('>H', n)
        else:
            head += bytes([0x80 | 127]) + struct.pack('>Q', n)
        mask = os.urandom(4)
        body = bytes(b ^ mask[i % 4] for i, b in enumerate(payload))
        self.sock.sendall(head + mask + body)

    def send_text(self, text):
        """A text message."""
        self.send(TEXT, text.encode())

    def recv(self):
        """The next data message: (TEXT or BINARY, bytes); answers pings on the way."""
        parts, kind = [], None
        while True:
            fin, opcode, payload = self._frame()
            if opcode == PING:
                self.send(PONG, payload)
                continue
            if opcode == PONG:
                continue
            if opcode == CLOSE:
                raise ConnectionError(f'closed by the server: {payload[2:].decode()!r}')
            if opcode != CONTINUATION:
                kind = opcode
            parts.append(payload)
            if fin:
                return kind, b''.join(parts)

    def close(self):
        """Send a close frame (1000) and shut the socket."""
        try:
            self.send(CLOSE, struct.pack('>H', 1000))
        except OSError:
            pass
        self.sock.close()


def parse_message_data(frame):
    """(subscription id, receive time ns, payload) of a binary Message Data frame."""
    opcode, sub, t = _HEADER.unpack_from(frame)
    if opcode != MESSAGE_DATA:
        raise ValueError(f'opcode: expected 0x01 (message data), got {opcode:#x}')
    return sub, t, bytes(frame[_HEADER.size:])


def listen(url, topics, enough, timeout=60.0, subprotocols=(SUBPROTOCOL,)):
    """Connect to ``url``, subscribe to ``topics`` as they are advertised, collect messages.

    Stops when ``enough(session)`` is true or after ``timeout`` s; returns the Session.
    OSError when nothing listens or the handshake is refused.
    """
    ws = WebSocket(url, subprotocols)
    out = Session(subprotocol=ws.subprotocol)
    subscribed = {}  # subscription id -> topic
    end = time.monotonic() + timeout
    try:
        while time.monotonic() < end and not enough(out):
            ws.sock.settimeout(max(0.05, end - time.monotonic()))
            try:
                kind, data = ws.recv()
            except TimeoutError:
                break
            if kind == TEXT:
                msg = json.loads(data)
                if msg['op'] == 'serverInfo':
                    out.server_info = msg
                elif msg['op'] == 'status':
                    out.statuses.append(msg)
                elif msg['op'] == 'advertise':
                    new = []
                    for ch in msg['channels']:
                        out.channels[ch['topic']] = ch
                        if ch['topic'] in topics and ch['topic'] not in subscribed.values():
                            sid = len(subscribed)
                            subscribed[sid] = ch['topic']
                            new.append({'id': sid, 'channelId': ch['id']})
                    if new:
                        ws.send_text(json.dumps({'op': 'subscribe', 'subscriptions': new}))
                continue
            sub, t, payload = parse_message_data(data)
            out.messages.setdefault(subscribed[sub], []).append((t, payload))
    finally:
        ws.close()
    return out


def decoder(channel):
    """A function payload -> message for a ``cdr`` channel with a ``ros2msg`` schema."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    if channel['encoding'] != 'cdr' or channel.get('schemaEncoding') != 'ros2msg':
        raise ValueError(f'{channel["topic"]}: not cdr / ros2msg: {channel}')
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(channel['schema'], channel['schemaName']))
    return lambda payload: store.deserialize_cdr(payload, channel['schemaName'])
