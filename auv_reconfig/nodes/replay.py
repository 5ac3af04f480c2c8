"""replay: publish a recorded bag's topics again, at the recorded timing x ``--rate``.

``ros2 run auv_reconfig replay <bag> [--rate R] [--topics T ...] [--loop]
[--start-offset S] [--clock [HZ]] [--wait-for-subscribers] [--delay S]``

Messages go out as the recorded serialized bytes (never decoded), in log-time
order, each at ``start + (log_time - first) / rate``. Publishers offer the QoS the
bag recorded (reliability, durability) with a deep history, and the node waits for
every publisher's messages to be acknowledged before it exits, so a reliable
subscriber gets all of them. ``--clock`` publishes /clock (rosgraph_msgs/Clock) at
HZ with the bag's time, as ``ros2 bag play --clock`` does; the recorded /clock
topic is then left out so that there is one clock. Any rosbag2 MCAP bag plays
provided its message types are installed.
"""

import argparse
import sys
import time

import rclpy
from rclpy.duration import Duration
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args

from auv_reconfig.graph import names
from auv_reconfig.recording import BagError, BagReader
from auv_reconfig.recording.qos import load_profiles
from auv_reconfig.recording.rosqos import dict_to_profile, message_class
from auv_reconfig.ros.runner import entry, install_stop_handlers

OWN_HELP = True  # --help is its argparse's (runner.entry does not answer it)


class UsageError(ValueError):
    """Bad command line: one line, exit status 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise UsageError(message)


def parse_args(argv):
    """Parse the replay command line (ROS arguments already removed); UsageError if bad."""
    parser = _Parser(prog='replay', description=__doc__.split('\n')[0],
                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument('bag', help='bag directory or .mcap file')
    parser.add_argument('--rate', type=float, default=1.0, help='playback speed factor')
    parser.add_argument('--topics', nargs='+', default=None, help='only these topics')
    parser.add_argument('--loop', action='store_true', help='play again and again')
    parser.add_argument('--start-offset', type=float, default=0.0,
                        help='s into the bag to start at')
    parser.add_argument('--clock', type=float, nargs='?', const=100.0, default=None,
                        metavar='HZ', help='publish /clock at HZ (default 100) from bag time')
    parser.add_argument('--wait-for-subscribers', action='store_true',
                        help='start once every topic has a matched subscriber')
    parser.add_argument('--delay', type=float, default=0.0, help='s to wait before playing')
    parser.add_argument('--queue-depth', type=int, default=1000,
                        help='publisher history depth')
    parser.add_argument('--timeout', type=float, default=30.0,
                        help='s to wait for subscribers and acknowledgements')
    parser.add_argument('--quiet', action='store_true', help='no progress bar')
    args = parser.parse_args(argv)
    if not args.rate > 0:
        raise UsageError(f'--rate must be > 0, got {args.rate}')
    if args.start_offset < 0:
        raise UsageError(f'--start-offset must be >= 0 s, got {args.start_offset}')
    if args.clock is not None and not args.clock > 0:
        raise UsageError(f'--clock must be > 0 Hz, got {args.clock}')
    if args.queue_depth < 1:
        raise UsageError(f'--queue-depth must be >= 1, got {args.queue_depth}')
    return args


def playback_topics(bag, wanted, clock):
    """Topics to publish: ``wanted`` (all when None), minus /clock when generating one."""
    if wanted is not None:
        missing = sorted(set(wanted) - set(bag.topics))
        if missing:
            raise UsageError(f'{bag.mcap_path}: no topic {", ".join(missing)} in the bag '
                             f'(it has {", ".join(sorted(bag.topics))})')
    topics = [t for t in bag.topics if wanted is None or t in wanted]
    if clock is not None:
        topics = [t for t in topics if t != names.CLOCK]
    return topics


def schedule(t_bag, first, t0_wall, rate):
    """Wall time (monotonic s) at which the message logged at ``t_bag`` ns goes out."""
    return t0_wall + (t_bag - first) * 1e-9 / rate


class Player:
    """Publishes one bag through one node."""

    def __init__(self, node, bag, args):
        self.node, self.bag, self.args = node, bag, args
        self.topics = playback_topics(bag, args.topics, args.clock)
        self.pubs = {}
        for name in self.topics:
            info = bag.topics[name]
            try:
                cls = message_class(info.type)
            except ValueError as exc:
                raise UsageError(f'{bag.mcap_path}: cannot play {name}: {exc}') from None
            profiles = load_profiles(info.offered_qos_profiles)
            qos = (dict_to_profile(profiles[0], depth=args.queue_depth) if profiles else
                   QoSProfile(depth=args.queue_depth, reliability=ReliabilityPolicy.RELIABLE))
            qos.depth = args.queue_depth
            self.pubs[name] = node.create_publisher(cls, name, qos)
        self.clock_pub = None
        if args.clock is not None:
            from rosgraph_msgs.msg import Clock
            self.clock_pub = node.create_publisher(Clock, names.CLOCK, 10)
            self._clock_msg = Clock
        times = [m.log_time for m in bag.messages(self.topics or None)] if self.topics else []
        self.first = min(times) if times else 0
        self.count = 0

    def wait_for_subscribers(self, stop):
        """Block until every publisher has a match; UsageError after ``--timeout``."""
        deadline = time.monotonic() + self.args.timeout
        while any(p.get_subscription_count() < 1 for p in self.pubs.values()):
            if stop.is_set():
                return
            if time.monotonic() > deadline:
                lonely = [n for n, p in self.pubs.items() if p.get_subscription_count() < 1]
                raise UsageError(f'no subscriber on {", ".join(lonely)} within '
                                 f'{self.args.timeout:g} s')
            time.sleep(0.02)
        time.sleep(0.2)  # matching completes on both sides

    def _publish_clock(self, t_ns):
        msg = self._clock_msg()
        msg.clock.sec, msg.clock.nanosec = divmod(int(t_ns), 1_000_000_000)
        self.clock_pub.publish(msg)

    def _sleep_until(self, wall, t0_wall, stop):
        """Sleep until ``wall``; publish /clock on the way when asked."""
        while not stop.is_set():
            now = time.monotonic()
            if self.clock_pub is not None:
                self._publish_clock(self.start + (now - t0_wall) * self.args.rate * 1e9)
            if now >= wall:
                return
            step = wall - now
            if self.clock_pub is not None:
                step = min(step, 1.0 / self.args.clock)
            time.sleep(step)

    def play_once(self, stop):
        """Publish the bag from the start offset; False if stopped."""
        from tqdm import tqdm

        self.start = self.first + int(self.args.start_offset * 1e9)
        t0_wall = time.monotonic()
        total = sum(1 for _ in self.bag.messages(self.topics, start=self.start))
        bar = tqdm(total=total, unit='msg', desc='replay', file=sys.stderr,
                   disable=self.args.quiet, leave=False)
        try:
            for m in self.bag.messages(self.topics, start=self.start):
                self._sleep_until(schedule(m.log_time, self.start, t0_wall, self.args.rate),
                                  t0_wall, stop)
                if stop.is_set():
                    return False
                self.pubs[m.topic].publish(m.data)
                self.count += 1
                bar.update(1)
        finally:
            bar.close()
        return True

    def wait_acked(self):
        """Wait until reliable subscribers acknowledged everything; True when they did."""
        timeout = Duration(seconds=self.args.timeout)
        return all(p.wait_for_all_acked(timeout) for p in self.pubs.values())


def run(argv, stop):
    """Replay as asked by ``argv``; return the exit status."""
    args = parse_args(remove_ros_args(argv)[1:])
    bag = BagReader(args.bag)
    if bag.recovered:
        print(f'replay: warning: {bag.mcap_path} was not closed (the recorder was killed?); '
              f'playing the {bag.message_count} messages up to its last complete chunk '
              "(auv-reconfig bag repair writes a complete copy)", file=sys.stderr)
    node = rclpy.create_node(names.REPLAY)
    try:
        player = Player(node, bag, args)
        if not player.topics:
            raise UsageError(f'{bag.mcap_path}: nothing to play')
        if args.wait_for_subscribers:
            player.wait_for_subscribers(stop)
        if args.delay > 0:
            stop.wait(args.delay)
        t0 = time.monotonic()
        while not stop.is_set():
            if not player.play_once(stop) or not args.loop:
                break
        acked = player.wait_acked()
        node.get_logger().info(f'replayed {player.count} messages on {len(player.topics)} '
                               f'topics in {time.monotonic() - t0:.2f} s'
                               f'{"" if acked else " (not all acknowledged)"}')
        return 0
    finally:
        node.destroy_node()


def main(args=None):
    """Entry point of ``ros2 run auv_reconfig replay``."""
    argv = list(sys.argv if args is None else ['replay', *args])
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    stop = install_stop_handlers()
    try:
        return run(argv, stop)
    except (BagError, UsageError) as exc:
        print(f'replay: {exc}', file=sys.stderr)
        return 2
    finally:
        rclpy.try_shutdown()


console = entry(main)

if __name__ == '__main__':
    console()
