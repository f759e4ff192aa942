"""
The topics the live view serves, and how each is forwarded.

Each :class:`LiveTopic` is a graph topic (relative names are in the graph's namespace) and how
it is forwarded: a *stream* (1 kHz or 100 Hz) goes out at the display rate, its latest message
at each display tick (wall clock), unless the user asks for it at full rate (the topics a user
plots: every message); a *latched* topic (the robot description, the markers, ω0, the
controller's designs) is kept and sent again to each new subscriber, since the Foxglove
protocol has no latching; an *event* topic (``/diagnostics``) goes out as it comes.
``/tf`` and ``/tf_static`` are not graph topics: the view computes them from
``/joint_states`` (:data:`TF_TOPICS`).
"""

from __future__ import annotations

from dataclasses import dataclass
import struct

__all__ = ['header_stamp_ns', 'LIVE_TOPICS', 'LiveTopic', 'STREAM', 'LATCHED',
           'EVENT', 'TF_TOPICS', 'TF_TYPE']

#: How a topic is forwarded (see the module docstring).
STREAM, LATCHED, EVENT = 'stream', 'latched', 'event'
#: The transforms the view computes, and their type.
TF_TOPICS = ('tf', 'tf_static')
TF_TYPE = 'tf2_msgs/msg/TFMessage'


@dataclass(frozen=True)
class LiveTopic:
    """One graph topic the live view serves."""

    topic: str
    """The graph's name (relative: in the graph's namespace)."""
    type_name: str
    """The ROS message type, ``package/msg/Name``."""
    kind: str
    """:data:`STREAM`, :data:`LATCHED` or :data:`EVENT`."""


LIVE_TOPICS: tuple[LiveTopic, ...] = (
    LiveTopic('joint_states', 'sensor_msgs/msg/JointState', STREAM),
    LiveTopic('joint_setpoints', 'sensor_msgs/msg/JointState', STREAM),
    LiveTopic('motor_commands', 'sensor_msgs/msg/JointState', STREAM),
    LiveTopic('tip/reference', 'geometry_msgs/msg/PointStamped', STREAM),
    LiveTopic('tip/actual', 'geometry_msgs/msg/PointStamped', STREAM),
    LiveTopic('tip/error', 'geometry_msgs/msg/Vector3Stamped', STREAM),
    LiveTopic('robot_description', 'std_msgs/msg/String', LATCHED),
    LiveTopic('markers', 'visualization_msgs/msg/MarkerArray', LATCHED),
    LiveTopic('trajectory/omega0', 'std_msgs/msg/Float64', LATCHED),
    LiveTopic('controller/design', 'std_msgs/msg/String', LATCHED),
    LiveTopic('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray', EVENT),
)

_STAMP = struct.Struct('<iI')


def header_stamp_ns(cdr: bytes) -> int:
    """
    Return the header stamp of a serialized message whose first field is a ``std_msgs/Header``.

    Parameters
    ----------
    cdr
        The message as CDR, with its 4-byte encapsulation header (little endian: rmw's).

    Returns
    -------
    int
        ``stamp.sec * 10**9 + stamp.nanosec`` [ns].

    Raises
    ------
    ValueError
        If the data is shorter than a header stamp or not little-endian CDR.

    """
    if len(cdr) < 12 or cdr[1] not in (0x01, 0x03):
        raise ValueError(f'not a little-endian CDR message with a header ({len(cdr)} bytes)')
    sec, nanosec = _STAMP.unpack_from(cdr, 4)
    return sec * 1_000_000_000 + nanosec
