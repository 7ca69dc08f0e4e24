"""The rosbag2 side of a bag: errors, topic and QoS descriptions, metadata YAML.

rosbag2 (Jazzy) writes its YAML with yaml-cpp: block style, sequences indented under their
key, empty strings as ``""``, an empty map as ``~`` and no line wrapping. The emitter here
reproduces that layout so that ``metadata.yaml``, the ``offered_qos_profiles`` channel
metadata and the ``rosbag2`` MCAP metadata record look like the ones ``ros2 bag record``
writes. No wall clock enters any of it.
"""

from dataclasses import dataclass
import json
import re

import yaml

# rosbag2 stores an unset starting time as the largest time point.
TIME_MAX = 2**63 - 1
# RMW_DURATION_INFINITE, as a Jazzy recording of a Fast DDS publisher shows it.
DURATION_INFINITE = {'sec': 9223372036, 'nsec': 854775807}

RELIABILITIES = ('reliable', 'best_effort')
DURABILITIES = ('volatile', 'transient_local')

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
        if self.reliability not in RELIABILITIES:
            raise BagError(f'QoS reliability {self.reliability!r}: expected one of '
                           f'{", ".join(RELIABILITIES)}')
        if self.durability not in DURABILITIES:
            raise BagError(f'QoS durability {self.durability!r}: expected one of '
                           f'{", ".join(DURABILITIES)}')
        if isinstance(self.depth, bool) or not isinstance(self.depth, int) or self.depth < 0:
            raise BagError(f'QoS depth {self.depth!r}: expected a non-negative integer')

    @classmethod
    def coerce(cls, qos):
        """Return a QosSpec from a QosSpec, a mapping of its fields, or None (defaults)."""
        if qos is None:
            return cls()
        if isinstance(qos, cls):
            return qos
        if isinstance(qos, dict):
            unknown = sorted(set(qos) - {'reliability', 'durability', 'depth'})
            if unknown:
                raise BagError(f'QoS field {unknown[0]!r}: expected reliability, durability '
                               'or depth')
            return cls(**qos)
        raise BagError(f'QoS {qos!r}: expected a QosSpec, a dict or None')

    def profile(self):
        """Return the rosbag2 v9 profile mapping (keys in the order rosbag2 writes them)."""
        return {
            'history': 'keep_last',
            'depth': self.depth,
            'reliability': self.reliability,
            'durability': self.durability,
            'deadline': dict(DURATION_INFINITE),
            'lifespan': dict(DURATION_INFINITE),
            'liveliness': 'automatic',
            'liveliness_lease_duration': dict(DURATION_INFINITE),
            'avoid_ros_namespace_conventions': False,
        }

    @classmethod
    def from_profiles(cls, profiles):
        """Return the QosSpec of the first rosbag2 profile in a list, or None if unusable."""
        if not profiles or not isinstance(profiles[0], dict):
            return None
        prof = profiles[0]
        rel = _policy(prof.get('reliability'), {1: 'reliable', 2: 'best_effort'})
        dur = _policy(prof.get('durability'), {1: 'transient_local', 2: 'volatile'})
        depth = prof.get('depth', 0)
        try:
            return cls(rel if rel in RELIABILITIES else 'reliable',
                       dur if dur in DURABILITIES else 'volatile',
                       depth if isinstance(depth, int) and depth >= 0 else 0)
        except BagError:
            return None


def _policy(value, numeric):
    """Map a v9 name or a pre-v9 integer policy to its name."""
    if isinstance(value, int) and not isinstance(value, bool):
        return numeric.get(value, 'unknown')
    return str(value).lower() if value is not None else 'unknown'


@dataclass(frozen=True)
class TopicSpec:
    """A topic declared before writing: name, message type and offered QoS."""

    name: str
    msgtype: str
    qos: QosSpec = QosSpec()


def normalize_msgtype(msgtype):
    """Return ``pkg/msg/Name`` for ``pkg/msg/Name`` or ``pkg/Name``."""
    if not isinstance(msgtype, str):
        raise BagError(f'message type {msgtype!r}: expected a string like std_msgs/msg/Header')
    parts = msgtype.split('/')
    if len(parts) == 2 and all(parts):
        return f'{parts[0]}/msg/{parts[1]}'
    if len(parts) == 3 and all(parts):
        return msgtype
    raise BagError(f'message type {msgtype!r}: expected pkg/msg/Name')


def parse_qos_profiles(value):
    """Return a list of profile mappings from v9 YAML data or an older YAML string."""
    if isinstance(value, str):
        if not value.strip():
            return []
        try:
            value = yaml.load(value, Loader=_SafeLoader)
        except yaml.YAMLError as exc:
            raise BagError(f'offered_qos_profiles is not valid YAML: {exc}'.splitlines()[0]) \
                from None
    if value is None:
        return []
    if not isinstance(value, list):
        raise BagError('offered_qos_profiles is not a list of profiles')
    return value


def load_yaml(text, what):
    """Parse YAML text, raising BagError naming ``what`` on failure."""
    try:
        return yaml.load(text, Loader=_SafeLoader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        where = f' (line {mark.line + 1})' if mark else ''
        raise BagError(f'{what}: malformed YAML{where}') from None


# ---------------------------------------------------------------------------------------------
# yaml-cpp style emitter
# ---------------------------------------------------------------------------------------------

_PLAIN = re.compile(r'[A-Za-z0-9_/.(][A-Za-z0-9_ ./()=+@,-]*')
# Numbers in YAML 1.2 (PyYAML, a YAML 1.1 reader, would keep some of them strings).
_NUMBER = re.compile(r'[-+]?(\.[0-9]+|[0-9]+(\.[0-9]*)?)([eE][-+]?[0-9]+)?'
                     r'|0x[0-9a-fA-F]+|0o[0-7]+')


def _scalar(value):
    """Render a scalar the way yaml-cpp does, quoting a string only when YAML needs it."""
    if value is None:
        return '~'
    if value is True:
        return 'true'
    if value is False:
        return 'false'
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value)
    text = str(value)
    if text == '':
        return '""'
    if (_PLAIN.fullmatch(text) and not text.endswith(' ') and not _NUMBER.fullmatch(text)
            and yaml.load(text, Loader=_SafeLoader) == text):
        return text
    return json.dumps(text, ensure_ascii=False)


def _emit_map(mapping, indent, out, lead=None):
    pad = ' ' * indent
    for i, (key, value) in enumerate(mapping.items()):
        head = f'{lead if (i == 0 and lead is not None) else pad}{_scalar(key)}:'
        if isinstance(value, dict) and value:
            out.append(head)
            _emit_map(value, indent + 2, out)
        elif isinstance(value, (list, tuple)) and value:
            out.append(head)
            _emit_seq(value, indent + 2, out)
        elif isinstance(value, (list, tuple)):
            out.append(f'{head} []')
        elif isinstance(value, dict):
            out.append(f'{head} ~')
        else:
            out.append(f'{head} {_scalar(value)}')


def _emit_seq(items, indent, out):
    pad = ' ' * indent
    for item in items:
        if isinstance(item, dict) and item:
            _emit_map(item, indent + 2, out, lead=f'{pad}- ')
        elif isinstance(item, (list, tuple, dict)):
            raise BagError('cannot emit nested or empty collections inside a sequence')
        else:
            out.append(f'{pad}- {_scalar(item)}')


def dump_yaml(node):
    """Serialize a mapping or a list as yaml-cpp's ``YAML::Dump`` does (no final newline)."""
    out = []
    if isinstance(node, dict):
        _emit_map(node, 0, out)
    else:
        _emit_seq(node, 0, out)
    return '\n'.join(out)


def dump_qos_profiles(profiles):
    """Return the ``offered_qos_profiles`` channel metadata string rosbag2 writes."""
    return dump_yaml(profiles) if profiles else '[]'


def bag_metadata(file_name, topics, counts, start_ns, end_ns, custom_data):
    """Return the rosbag2 v9 BagMetadata mapping, keys in the order rosbag2 writes them.

    ``topics`` is a list of (name, msgtype, profiles, type_hash) and ``counts`` the number of
    messages per topic name.
    """
    total = sum(counts.values())
    if total:
        start, duration = start_ns, end_ns - start_ns
    else:
        start, duration = TIME_MAX, 0
    return {
        'version': 9,
        'storage_identifier': 'mcap',
        'duration': {'nanoseconds': duration},
        'starting_time': {'nanoseconds_since_epoch': start},
        'message_count': total,
        'topics_with_message_count': [
            {
                'topic_metadata': {
                    'name': name,
                    'type': msgtype,
                    'serialization_format': 'cdr',
                    'offered_qos_profiles': list(profiles),
                    'type_description_hash': type_hash,
                },
                'message_count': counts.get(name, 0),
            }
            for name, msgtype, profiles, type_hash in topics
        ],
        'compression_format': '',
        'compression_mode': '',
        'relative_file_paths': [file_name],
        'files': [{
            'path': file_name,
            'starting_time': {'nanoseconds_since_epoch': start},
            'duration': {'nanoseconds': duration},
            'message_count': total,
        }],
        'custom_data': {k: custom_data[k] for k in sorted(custom_data)} or None,
        'ros_distro': 'jazzy',
    }


def metadata_yaml_text(info):
    """Return the metadata.yaml text for a BagMetadata mapping."""
    return dump_yaml({'rosbag2_bagfile_information': info})
