"""A publisher's first message waits for its writer's side of the match.

Discovery matches a topic's two ends apart: a subscriber in another process
may be in the graph, and even report the publisher matched, before the
publisher's writer matched it, and what the writer sends meanwhile never reaches
it. ``SuiteNode`` makes each publisher's first message wait until the writer
matched every subscription the graph shows whose QoS it can serve.
"""

import time
from collections import Counter
from types import SimpleNamespace

import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from auv_reconfig.ros.node import SuiteNode, _CountingPublisher

pytestmark = pytest.mark.ros

RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)


def test_unmatched_counts_the_compatible_subscriptions_the_writer_has_not_matched():
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    best_effort = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
    subs = [SimpleNamespace(qos_profile=q) for q in (RELIABLE, best_effort, latched)]
    for matched, left in ((0, 2), (1, 1), (2, 0), (3, 0)):
        pub = SimpleNamespace(qos_profile=RELIABLE, get_subscription_count=lambda m=matched: m)
        # the transient-local reader of a volatile writer is never matched: not counted
        assert SuiteNode.unmatched(None, pub, subs) == left


def test_the_first_message_waits_until_the_writer_matched_and_later_ones_do_not_ask():
    """Each publisher's first message goes only once nothing the graph shows is unmatched."""
    sent, asked = [], []
    left = [2, 1, 0]  # what the graph shows and the writer has not matched, look by look

    class Graph:
        def unmatched(self, _pub):
            asked.append(len(sent))
            return left.pop(0) if left else 0

        wait_matched = SuiteNode.wait_matched

    writer = SimpleNamespace(topic_name='/t', publish=sent.append)
    pub = _CountingPublisher(writer, Counter(), Graph())
    pub.publish('first')
    assert asked == [0, 0, 0] and sent == ['first']  # three looks, all before it went
    pub.publish('second')
    assert asked == [0, 0, 0] and sent == ['first', 'second']
    assert pub._counts['/t'] == 2


def test_a_first_message_waits_no_longer_than_the_bound():
    class Graph:
        def unmatched(self, _pub):
            return 1  # a subscriber that never matches (its process hangs)

    start = time.monotonic()
    SuiteNode.wait_matched(Graph(), None, 0.05)
    assert 0.05 <= time.monotonic() - start < 1.0
