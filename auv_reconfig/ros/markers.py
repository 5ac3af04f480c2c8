"""``core.scene`` shapes as visualization_msgs markers, and the vehicle's frames as /tf.

The one place the suite builds ``visualization_msgs/MarkerArray`` and
``tf2_msgs/TFMessage``. ``tf2_msgs`` is on every ROS 2 install but not in every
set of PyPI wheels: ``TF_AVAILABLE`` says whether it imports here, and without it
the nodes publish markers only (said once at start, ``tf_note``).
"""

import importlib.util

from geometry_msgs.msg import Point, TransformStamped
from visualization_msgs.msg import Marker, MarkerArray

from auv_reconfig.ros import conversions as cv

TF_AVAILABLE = importlib.util.find_spec('tf2_msgs') is not None

_TYPES = {
    'arrow': Marker.ARROW,
    'sphere': Marker.SPHERE,
    'cylinder': Marker.CYLINDER,
    'line_strip': Marker.LINE_STRIP,
    'line_list': Marker.LINE_LIST,
    'points': Marker.POINTS,
    'text': Marker.TEXT_VIEW_FACING,
}


def marker(shape, stamp_ns):
    """The ``visualization_msgs/Marker`` (action ADD) of one ``core.scene.Shape``."""
    m = Marker()
    m.header.stamp = cv.ns_to_time(stamp_ns)
    m.header.frame_id = shape.frame
    m.ns = shape.ns
    m.id = int(shape.id)
    m.type = _TYPES[shape.kind]
    m.action = Marker.ADD
    pos, q = shape.position, shape.orientation
    m.pose.position.x, m.pose.position.y, m.pose.position.z = (float(v) for v in pos)
    (m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z,
     m.pose.orientation.w) = (float(v) for v in q)
    m.scale.x, m.scale.y, m.scale.z = (float(v) for v in shape.scale)
    m.color.r, m.color.g, m.color.b, m.color.a = (float(v) for v in shape.color)
    if shape.points is not None:
        m.points = [Point(x=float(p[0]), y=float(p[1]), z=float(p[2]))
                    for p in shape.points.tolist()]
    m.text = shape.text
    return m


def append_point(m, p):
    """Append point ``p`` (3,) to marker ``m``'s points (a growing line strip)."""
    m.points.append(Point(x=float(p[0]), y=float(p[1]), z=float(p[2])))


def marker_array(shapes, stamp_ns):
    """A ``MarkerArray`` of ``shapes`` (``core.scene.Shape``), stamped ``stamp_ns`` ns."""
    return MarkerArray(markers=[marker(s, stamp_ns) for s in shapes])


def tf_note():
    """The one start-up line about /tf (None when it is published)."""
    if TF_AVAILABLE:
        return None
    return ('tf2_msgs is not importable in this Python environment: no /tf, markers only '
            '(every ROS 2 install has it)')


def transform(stamp_ns, parent, child, translation, quaternion):
    """A ``geometry_msgs/TransformStamped`` parent -> child (m, unit quaternion x y z w)."""
    t = TransformStamped()
    t.header.stamp = cv.ns_to_time(stamp_ns)
    t.header.frame_id = parent
    t.child_frame_id = child
    t.transform.translation.x, t.transform.translation.y, t.transform.translation.z = (
        float(v) for v in translation)
    (t.transform.rotation.x, t.transform.rotation.y, t.transform.rotation.z,
     t.transform.rotation.w) = (float(v) for v in quaternion)
    return t


def thruster_frame_id(name):
    """The /tf frame of thruster ``name`` (child of ``base_link_frd``)."""
    return f'{name}_thruster'


def tf_message(stamp_ns, eta, body_quaternion, thruster_frames):
    """``tf2_msgs/TFMessage``: world_ned -> base_link_frd -> one frame per thruster.

    ``eta`` (6,) the body pose (m), ``body_quaternion`` its attitude, and
    ``thruster_frames`` the rows of ``core.scene.thruster_frames`` (name, body
    position m, quaternion: x along the thrust). Raises ImportError without tf2_msgs.
    """
    from tf2_msgs.msg import TFMessage

    out = [transform(stamp_ns, cv.WORLD_FRAME, cv.BODY_FRAME, eta[:3], body_quaternion)]
    out += [transform(stamp_ns, cv.BODY_FRAME, thruster_frame_id(name), pos, q)
            for name, pos, q in thruster_frames]
    return TFMessage(transforms=out)
