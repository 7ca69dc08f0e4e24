"""How a flight is recorded: compression and split options, and the bag's size before it flies.

The size of a bag is the topic table's rates times each message's record size times the
flight's duration: a flight that would fill its filesystem is refused before it starts, with
one line (``--no-space-check`` overrides). No rclpy here.
"""

import math
from pathlib import Path
import re
import shutil

from quad_ftc.core.config.parse import ConfigError
from quad_ftc.graph.topics import recorded_in

# CDR payload bytes of each recorded message, as the nodes fill them (a test compares them
# with recorded flights). The status messages vary with their text: a bound is taken.
PAYLOAD_BYTES = {
    '/clock': 12, '/quad/state': 724, '/quad/rotor_effectiveness': 116,
    '/quad/attitude_setpoint': 228, '/quad/thrust_setpoint': 52, '/quad/rotor_cmd': 156,
    '/quad/attitude_controller/internals': 148, '/quad/rotor_effectiveness_estimate': 188,
    '/quad/fault_injector/status': 496, '/quad/plant_sim/status': 512,
    '/quad/fault_detector/status': 700, '/quad/attitude_controller/active_law': 76,
    '/quad/parameter_changes': 120,
    # World flights only.
    '/quad/state/truth': 724, '/quad/imu': 324, '/quad/wind': 52, '/quad/rotor_speed': 120,
}
# Messages per simulated second of the topics not published every tick: /clock every
# CLOCK_EVERY_TICKS ticks, setpoints at the position rate (None below), statuses once a
# second at most, the active law on a switch only.
EVENT_RATES_HZ = {'/quad/fault_injector/status': 1.0, '/quad/plant_sim/status': 1.0,
                  '/quad/fault_detector/status': 1.0, '/quad/attitude_controller/active_law': 0.0,
                  '/quad/parameter_changes': 0.0}   # only on a runtime `ros2 param set`
# An MCAP message record's header (opcode, length, channel, sequence, two times) and its
# message index entry (time, offset).
RECORD_OVERHEAD_BYTES = 9 + 22 + 16
# plant_sim publishes /clock every clock_every_ticks ticks (its default).
CLOCK_EVERY_TICKS = 5
# Compressed size over uncompressed, case 3 (100 s, MASMC), 768 KiB chunks.
COMPRESSED_FRACTION = {'': 1.0, 'lz4': 0.27, 'zstd': 0.23}
# The check asks for this much more than the estimate: the node logs, the flight's own
# variation (compression above all), and a filesystem that is never quite empty.
SPACE_MARGIN = 1.25
COMPRESSIONS = ('none', 'zstd', 'lz4')
# How the recorder's one line saying why it could not write the bag starts in its log (the
# launcher quotes that line; the recorder then exits node_list.EXIT_WRITE_FAILED).
RECORDING_FAILED = 'recording failed: '


def message_rates_hz(flight, controller='masmc', world=False):
    """Messages per simulated second on each topic a flight of ``controller`` records.

    ``world``: a world flight (its topics too).
    """
    per_topic = {'/clock': flight.attitude_rate_hz / CLOCK_EVERY_TICKS,
                 '/quad/attitude_setpoint': flight.position_rate_hz,
                 '/quad/thrust_setpoint': flight.position_rate_hz, **EVENT_RATES_HZ}
    return {t.name: flight.attitude_rate_hz if t.per_tick else per_topic[t.name]
            for t in recorded_in(controller, world)}


def bag_bytes_per_s(flight, compression='', controller='masmc', world=False):
    """Bytes of bag per simulated second (MCAP records and their indexes)."""
    raw = sum(rate * (PAYLOAD_BYTES[name] + RECORD_OVERHEAD_BYTES)
              for name, rate in message_rates_hz(flight, controller, world).items())
    return raw * COMPRESSED_FRACTION[compression]


def _megabytes(n_bytes):
    return f'{n_bytes / 1e6:.3g} MB'


class RecordingFailed(RuntimeError):
    """The recorder could not write the bag; the message is its one line."""


def recording_failure(log_text):
    """Return the recorder's one-line reason from its log text, or None."""
    for line in reversed(log_text.splitlines()):
        at = line.find(RECORDING_FAILED)
        if at >= 0:
            return line[at:]
    return None


def check_space(out, duration_s, flight, compression='', controller='masmc', world=False):
    """Raise ConfigError (one line) when the filesystem of ``out`` cannot hold the bag."""
    need = bag_bytes_per_s(flight, compression, controller, world) * duration_s
    where = Path(out).resolve()
    while not where.exists():
        where = where.parent
    free = shutil.disk_usage(where).free
    if need * SPACE_MARGIN <= free:
        return need
    how = f'{compression}-compressed' if compression else 'uncompressed'
    hint = '' if compression else (f', compress it (--compression zstd: about '
                                   f'{_megabytes(need * COMPRESSED_FRACTION["zstd"])})')
    raise ConfigError(f'{out}: the bag of this {duration_s:g} s flight needs about '
                      f'{_megabytes(need)} ({_megabytes(need / duration_s)} per simulated '
                      f'second, {how}) and {where} has {_megabytes(free)} free: free some '
                      f'space, record elsewhere (--out){hint}, or fly anyway '
                      '(--no-space-check)')


def parse_size(text):
    """Bytes from ``123``, ``500k``, ``20M`` or ``2G`` (SI units, as rosbag2 counts bytes)."""
    match = re.fullmatch(r'\s*(\d+(?:\.\d+)?)\s*([kKMG]?)B?\s*', str(text))
    if not match:
        raise ConfigError(f'--max-bag-size {text}: expected bytes, e.g. 500000, 500k, 20M, 2G')
    return math.ceil(float(match[1]) * {'': 1, 'k': 1e3, 'K': 1e3, 'M': 1e6, 'G': 1e9}[match[2]])


def add_recording_arguments(parser):
    """Add the bag options of ``quad-ftc fly``/``rerun`` (rosbag2's names where it has one)."""
    parser.add_argument('--compression', choices=COMPRESSIONS, default='none',
                        help='MCAP chunk compression (default none, as rosbag2)')
    parser.add_argument('--max-bag-size', type=str, default='0', metavar='BYTES',
                        help='split the bag: a new NAME_k.mcap file once one holds this '
                             'many bytes (500k, 20M, 2G; default 0: one file)')
    parser.add_argument('--max-bag-duration', type=float, default=0.0, metavar='SECONDS',
                        help='split the bag: a new file every this many simulated seconds '
                             '(default 0: one file)')
    parser.add_argument('--no-space-check', action='store_true',
                        help='fly even when the bag looks larger than the free space')


def recorder_options(args):
    """Return (compression, ['-p', ...] recorder parameters) of parsed recording arguments."""
    if args.max_bag_duration < 0 or not math.isfinite(args.max_bag_duration):
        raise ConfigError(f'--max-bag-duration {args.max_bag_duration:g}: expected a '
                          'non-negative number of seconds')
    compression = '' if args.compression == 'none' else args.compression
    size = parse_size(args.max_bag_size)
    return compression, ((['-p', f'compression:={compression}'] if compression else [])
                         + (['-p', f'max_bag_size_bytes:={size}'] if size else [])
                         + (['-p', f'max_bag_duration_s:={float(args.max_bag_duration)}']
                            if args.max_bag_duration else []))
