"""The rosbag2 side of a bag: errors, topic and QoS descriptions, metadata.yaml.

The YAML (``metadata.yaml``, the ``offered_qos_profiles`` channel metadata and the
``rosbag2`` MCAP metadata record) is written by PyYAML: every reader of it (rosbag2's
yaml-cpp, rosbags, Foxglove, ``mcapcheck -rosbag2``) parses YAML, none needs yaml-cpp's byte
layout. No wall clock enters any of it.
"""

from collections import Counter
from dataclasses import dataclass

import yaml

# rosbag2 stores an unset starting time as the largest time point.
TIME_MAX = 2**63 - 1
# RMW_DURATION_INFINITE, as a Jazzy recording of a Fast DDS publisher shows it.
DURATION_INFINITE = {'sec': 9223372036, 'nsec': 854775807}
RELIABILITIES = ('reliable', 'best_effort')
DURABILITIES = ('volatile', 'transient_local')
METADATA_FILE = 'metadata.yaml'

_SafeLoader = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)


class BagError(ValueError):
    """A bag cannot be written or read; the one-line message names the problem."""


@dataclass(frozen=True)
class QosSpec:
    """The QoS a topic's publisher offered: reliability, durability and history depth."""

    reliability: str = 'reliable'
    durability: str = 'volatile'
    depth: int = 10

    def __post_init__(self):
        """Reject values rosbag2 could not play back."""
        for policy, allowed in (('reliability', RELIABILITIES), ('durability', DURABILITIES)):
            if getattr(self, policy) not in allowed:
                raise BagError(f'QoS {policy} {getattr(self, policy)!r}: expected one of '
                               f'{", ".join(allowed)}')
        if isinstance(self.depth, bool) or not isinstance(self.depth, int) or self.depth < 0:
            raise BagError(f'QoS depth {self.depth!r}: expected a non-negative integer')

    def profile(self):
        """Return the rosbag2 v9 profile mapping (keys in the order rosbag2 writes them)."""
        return {'history': 'keep_last', 'depth': self.depth, 'reliability': self.reliability,
                'durability': self.durability, 'deadline': dict(DURATION_INFINITE),
                'lifespan': dict(DURATION_INFINITE), 'liveliness': 'automatic',
                'liveliness_lease_duration': dict(DURATION_INFINITE),
                'avoid_ros_namespace_conventions': False}

    @classmethod
    def from_profiles(cls, profiles):
        """Return the QosSpec of the first (Jazzy, v9) profile of a list, or None if none.

        A value rosbag2 could not replay with (system_default, an older distro's integer
        policies) reads as the default.
        """
        if not profiles or not isinstance(profiles[0], dict):
            return None
        rel, dur, depth = (profiles[0].get(key) for key in ('reliability', 'durability', 'depth'))
        return cls(rel if rel in RELIABILITIES else 'reliable',
                   dur if dur in DURABILITIES else 'volatile',
                   depth if type(depth) is int and depth >= 0 else 0)   # YAML's bool is no depth


@dataclass(frozen=True)
class TopicSpec:
    """A topic declared before writing: name, message type and offered QoS."""

    name: str
    msgtype: str
    qos: QosSpec = QosSpec()


def load_yaml(text, what):
    """Parse YAML text, raising BagError naming ``what`` on failure."""
    try:
        return yaml.load(text, Loader=_SafeLoader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        where = f' (line {mark.line + 1})' if mark else ''
        raise BagError(f'{what}: malformed YAML{where}') from None


def parse_qos_profiles(text):
    """Return the profiles of a channel's ``offered_qos_profiles`` (a YAML string)."""
    value = load_yaml(text, 'offered_qos_profiles') if text.strip() else []
    if not isinstance(value, list):
        raise BagError('offered_qos_profiles is not a list of profiles')
    return value


def dump_yaml(node):
    """YAML text of a mapping or list: block style, keys in order, no line wrapping."""
    return yaml.safe_dump(node, sort_keys=False, allow_unicode=True, width=2**31 - 1)


def bag_metadata(files, topics, custom_data):
    """Return the rosbag2 v9 BagMetadata mapping, keys in the order rosbag2 writes them.

    ``files`` is a list of (file name, start_ns, end_ns, {topic: count}); ``topics`` have a
    name, msgtype, (QoS) profiles and type_hash.
    """
    def span(count, start, end):   # an empty file starts at the largest time point
        return {'starting_time': {'nanoseconds_since_epoch': start if count else TIME_MAX},
                'duration': {'nanoseconds': end - start if count else 0}}
    counts = sum((Counter(file_counts) for *_, file_counts in files), Counter())
    busy = [(s, e) for _, s, e, c in files if sum(c.values())]
    whole = span(busy, min(busy)[0] if busy else 0, max(e for _, e in busy) if busy else 0)
    return {
        'version': 9, 'storage_identifier': 'mcap', 'duration': whole['duration'],
        'starting_time': whole['starting_time'], 'message_count': counts.total(),
        'topics_with_message_count': [
            {'topic_metadata': {'name': t.name, 'type': t.msgtype, 'serialization_format': 'cdr',
                                'offered_qos_profiles': list(t.profiles),
                                'type_description_hash': t.type_hash},
             'message_count': counts[t.name]} for t in topics],
        # Chunk compression is the MCAP storage's (rosbag2's storage config), not rosbag2's
        # file or message compressor: these stay empty, as `ros2 bag record` leaves them.
        'compression_format': '', 'compression_mode': '',
        'relative_file_paths': [name for name, *_ in files],
        'files': [{'path': name, **span(sum(c.values()), s, e), 'message_count': sum(c.values())}
                  for name, s, e, c in files],
        'custom_data': {k: custom_data[k] for k in sorted(custom_data)} or None,
        'ros_distro': 'jazzy',
    }
