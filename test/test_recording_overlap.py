"""recording.overlap: a resubscription's replay is recorded once, repeats are not lost."""

from auv_reconfig.recording.overlap import Overlap


def _record(overlap, topic, payloads, now):
    return [p for p in payloads if not overlap.is_copy(topic, p, now)]


def test_the_replay_of_a_history_is_dropped_and_what_follows_kept():
    o = Overlap()
    assert _record(o, 't', [b'a', b'b', b'c'], now=0.0) == [b'a', b'b', b'c']
    o.resubscribed('t', now=1.0)
    # A transient-local history (the last two) again, then new messages.
    assert _record(o, 't', [b'b', b'c', b'd', b'e'], now=1.1) == [b'd', b'e']


def test_a_message_published_twice_with_the_same_bytes_is_recorded_twice():
    o = Overlap()
    assert _record(o, 't', [b'ok', b'ok'], now=0.0) == [b'ok', b'ok']
    o.resubscribed('t', now=1.0)
    # The replay of both, then the same status a third time: a new message.
    assert _record(o, 't', [b'ok', b'ok', b'ok'], now=1.2) == [b'ok']
    o.resubscribed('t', now=2.0)
    # No replay at all this time: the first new message ends the replay window.
    assert _record(o, 't', [b'new', b'ok'], now=2.1) == [b'new', b'ok']


def test_after_the_window_nothing_is_taken_for_a_copy_and_topics_are_apart():
    o = Overlap(window=0.5)
    _record(o, 't', [b'x'], now=0.0)
    _record(o, 'u', [b'x'], now=0.0)
    o.resubscribed('t', now=1.0)
    assert _record(o, 'u', [b'x'], now=1.1) == [b'x']  # another topic: not a replay
    assert _record(o, 't', [b'x'], now=1.6) == [b'x']  # too late to be the replay


def test_a_stale_message_after_the_swap_is_recorded_once_whichever_copy_comes_first():
    # The old subscription still delivers what it had taken; the new one's replay
    # of the same latched status then follows: recorded once, not ending the replay.
    o = Overlap()
    o.resubscribed('t', now=1.0)
    assert not o.is_copy('t', b'waiting', 1.01, stale=True)
    assert o.is_copy('t', b'waiting', 1.02)
    assert _record(o, 't', [b'next'], now=1.03) == [b'next']
    # The other order: the new subscription delivers first, the old one's copy is dropped.
    o.resubscribed('t', now=2.0)
    assert not o.is_copy('t', b'later', 2.01)
    assert o.is_copy('t', b'later', 2.02, stale=True)
    # A stale message the new subscription never saw is new, and recorded.
    assert not o.is_copy('t', b'only-old', 2.03, stale=True)


def test_stale_messages_keep_their_repeats_and_the_window_still_closes():
    o = Overlap(window=0.5)
    _record(o, 't', [b'ok'], now=0.0)
    o.resubscribed('t', now=1.0)
    # History replay of one 'ok', then the old subscription's queued second 'ok'
    # (a genuine repeat), then the new subscription's copy of that repeat.
    assert o.is_copy('t', b'ok', 1.1)
    assert not o.is_copy('t', b'ok', 1.2, stale=True)
    assert o.is_copy('t', b'ok', 1.3)
    assert not o.is_copy('t', b'ok', 1.6, stale=True)  # after the window: recorded
