"""
rosbag2-compatible MCAP recording and reading, without rclpy.

:class:`~resonant_ctrl.bag.writer.BagWriter` writes a bag directory from raw CDR bytes;
:class:`~resonant_ctrl.bag.reader.BagReader` reads one back (also a crashed, unclosed one).
"""

from resonant_ctrl.bag.qos import QosProfileData
from resonant_ctrl.bag.reader import (
    BagMessage,
    BagReader,
    BagReadError,
    BagWarning,
    MissingTopicsError,
    TruncatedBagWarning,
)
from resonant_ctrl.bag.writer import BagWriteError, BagWriter

__all__ = [
    'QosProfileData', 'BagMessage', 'BagReader', 'BagReadError', 'BagWarning',
    'MissingTopicsError', 'TruncatedBagWarning', 'BagWriteError', 'BagWriter',
]
