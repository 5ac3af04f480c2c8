"""What a replacement subscription delivers again, recognised so it is recorded once.

When the recorder resubscribes a topic with another QoS (the rosbag2 rule: match
what the publishers offer), the new subscription receives again what the old one
got: messages in flight at the switch and, on a transient-local topic, the
publisher's whole history. :class:`Overlap` keeps the last payloads recorded per
topic; after a resubscribe it drops incoming payloads that match them *in the
order they were recorded*, so a message published twice with the same bytes (a
status before the clock starts, say) is still recorded twice. The first payload
that is not part of that sequence ends the replay: from there the new
subscription delivers only new messages.

The replaced subscription may still deliver what it had taken before it was
destroyed (the executor had it queued). Such a *stale* message is recorded, and
the new subscription's copy of it, which may come later, is dropped; if the new
subscription delivered it first, the stale one is the copy and is dropped.
No rclpy: tested in the fast tier.
"""

from collections import deque
from dataclasses import dataclass, field

RECENT = 64  # payloads kept per topic: more than a transient-local history the suite offers


@dataclass
class _Replay:
    """One resubscription's overlap, until the window closes."""

    until: float
    pending: list[bytes]  # recorded, and the new subscription may still deliver them
    delivered: list[bytes] = field(default_factory=list)  # new ones the old may still deliver


def _take(seen: list[bytes], data: bytes) -> bool:
    """Drop ``data`` and what precedes it from ``seen`` if it is there (in-order match)."""
    if data not in seen:
        return False
    del seen[:seen.index(data) + 1]
    return True


class Overlap:
    """Per-topic memory of recent payloads and the replays of new subscriptions."""

    def __init__(self, recent: int = RECENT, window: float = 1.0):
        self._recent: dict[str, deque[bytes]] = {}
        self._replay: dict[str, _Replay] = {}
        self._size = int(recent)
        self.window = float(window)

    def resubscribed(self, topic: str, now: float) -> None:
        """A new subscription replaced the old one at monotonic time ``now``."""
        self._replay[topic] = _Replay(now + self.window, list(self._recent.get(topic, ())))

    def is_copy(self, topic: str, data: bytes, now: float, stale: bool = False) -> bool:
        """True when ``data`` is a second copy of a message already recorded.

        ``stale`` says the replaced subscription delivered it. Otherwise ``data``
        is remembered as recorded (the caller writes it).
        """
        replay = self._replay.get(topic)
        if replay is not None and now > replay.until:
            del self._replay[topic]
            replay = None
        if replay is not None:
            if stale:
                if _take(replay.delivered, data):
                    return True
                replay.pending.append(data)  # recorded now; the new one's copy may follow
            else:
                if _take(replay.pending, data):
                    return True
                replay.pending.clear()  # the replay is over: the rest is new
                replay.delivered.append(data)
        self._recent.setdefault(topic, deque(maxlen=self._size)).append(data)
        return False
