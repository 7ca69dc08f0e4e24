"""rosbag2 (ROS 2 Jazzy, v9) MCAP bags in pure Python: write, read, validate, repair.

No rclpy: messages are rosbags message objects (``jazzy_typestore().types[...]``) serialized
with rosbags' typestore, so equal messages give equal bytes. ``writer`` writes with mcap's
Writer, ``reader`` reads (one file or a split bag, compressed chunks or not), ``check``
validates and repairs; ``data_section`` is the one pass over a file's data section they share.
"""

from ._format import BagError, QosSpec, TopicSpec
from .check import repair_bag, validate_bag
from .reader import BagReader, jazzy_typestore, open_bag, TopicInfo
from .writer import BagWriteError, BagWriter, COMPRESSIONS, DEFAULT_CHUNK_SIZE

__all__ = [
    'BagError', 'BagReader', 'BagWriteError', 'BagWriter', 'COMPRESSIONS',
    'DEFAULT_CHUNK_SIZE', 'QosSpec', 'TopicInfo', 'TopicSpec', 'jazzy_typestore', 'open_bag',
    'repair_bag', 'validate_bag',
]
