"""What a replacement subscription delivers again, recognised so it is recorded once.

When the recorder resubscribes a topic with another QoS (the rosbag2 rule: match
what the publishers offer), the new subscription receives again what the old one
got: messages in flight at the switch and, on a transient-local topic, the
publisher's whole history. :class:`Overlap` keeps the last payloads recorded per
topic; after a resubscribe it drops incoming payloads that match them *in the
order they were recorded*, so a message published twice with the same bytes (a
status before the clock starts, say) is still recorded twice. The first payload
that is not part of that sequence ends the replay: from there everything is new.
No rclpy: tested in the fast tier.
"""

from collections import deque

RECENT = 64  # payloads kept per topic: more than a transient-local history the suite offers


class Overlap:
    """Per-topic memory of recent payloads and the replays of new subscriptions."""

    def __init__(self, recent: int = RECENT, window: float = 1.0):
        self._recent: dict[str, deque[bytes]] = {}
        # topic -> (payloads the new subscription may deliver, until)
        self._replay: dict[str, tuple[list[bytes], float]] = {}
        self._size = int(recent)
        self.window = float(window)

    def resubscribed(self, topic: str, now: float) -> None:
        """A new subscription replaced the old one at monotonic time ``now``."""
        self._replay[topic] = (list(self._recent.get(topic, ())), now + self.window)

    def is_copy(self, topic: str, data: bytes, now: float) -> bool:
        """True when ``data`` is the new subscription's copy of a recorded message.

        Otherwise ``data`` is remembered as recorded (the caller writes it).
        """
        replay = self._replay.get(topic)
        if replay is not None:
            pending, until = replay
            if now <= until and data in pending:
                del pending[:pending.index(data) + 1]
                return True
            del self._replay[topic]
        self._recent.setdefault(topic, deque(maxlen=self._size)).append(data)
        return False
