"""Recording of a run: rosbag2-compatible MCAP bags, written and read without rclpy.

* :mod:`.writer` — :class:`BagWriter`, the crash-safe bag writer the recorder node uses;
* :mod:`.reader` — :class:`BagReader` for any rosbag2 MCAP bag, and :func:`validate`;
* :mod:`.repair` — :func:`repair`: a complete copy of a bag cut short by a crash;
* :mod:`.msgdefs` — complete ``ros2msg`` definitions from the ament index;
* :mod:`.qos` — QoS profiles in rosbag2's stored form;
* :mod:`.rosqos` — the one rclpy-aware module: QoSProfile <-> stored form, type lookup.
"""

from .errors import BagError, BagWriteError
from .reader import BagReader, RawMessage, TopicInfo, bag_segments, validate
from .repair import repair
from .writer import BagWriter

__all__ = ['BagError', 'BagReader', 'BagWriteError', 'BagWriter', 'RawMessage', 'TopicInfo',
           'bag_segments', 'repair', 'validate']
