"""rosbag2 (ROS 2 Jazzy, v9) MCAP bags in pure Python: write, read, validate, repair.

No rclpy: messages are rosbags message objects (``jazzy_typestore().types[...]``) serialized
with rosbags' typestore, so equal messages give equal bytes.
"""

from ._format import BagError, QosSpec, TopicSpec
from .mcap_bag import (
    BagReader, BagWriter, DEFAULT_CHUNK_SIZE, jazzy_typestore, open_bag, repair_bag,
    TopicInfo, validate_bag,
)

__all__ = [
    'BagError', 'BagReader', 'BagWriter', 'DEFAULT_CHUNK_SIZE', 'QosSpec', 'TopicInfo',
    'TopicSpec', 'jazzy_typestore', 'open_bag', 'repair_bag', 'validate_bag',
]
