"""Loading and validating YAML configuration with errors that name the file and field.

Every user-facing file (vehicle, cases, controller and flight parameter files, campaigns)
goes through here, so a misspelled key, a negative gain, a duplicate key or a malformed,
binary or absurdly large file always gives one line of the form ``FILE: FIELD: what is
wrong``, never a traceback.

Plain scalars are read the way ROS 2's own parameter parser (rcl_yaml_param_parser) reads
them, so one parameter file means the same to ``ros2 run ... --params-file``, ``quad-ftc
sim`` and ``quad-ftc fly``: ``1e3`` and ``6e-5`` are numbers (YAML 1.1 would make them
strings), ``010`` is octal 8, ``y``/``n`` are booleans, ``1_000`` is a string. One
extension: ``null``, ``~`` and an empty value are null (ROS reads the word as a string and
refuses an empty value), which parse_fields treats as "use the default".
"""

import difflib
import math
from pathlib import Path
import re
import stat

import yaml

MAX_FILE_BYTES = 1 << 20        # a configuration file is text a person writes
MAX_YAML_VALUES = 100_000       # scalars and collections after alias expansion
MAX_YAML_DEPTH = 64             # nesting levels
QUOTE_CHARS = 60                # of a value quoted in a message


class ConfigError(ValueError):
    """A configuration is wrong; the message names the file and the field."""


def cut(text, limit=QUOTE_CHARS):
    """``text`` on one line, at most ``limit`` characters (``...`` marks a cut)."""
    text = ' '.join(str(text).split())
    return text if len(text) <= limit else text[:limit - 3] + '...'


def quote(value, limit=QUOTE_CHARS):
    """``repr(value)`` cut to ``limit`` characters: a message stays one short line.

    The repr of a shared (aliased) structure can be exponentially long, so nested
    containers are summarised before they are printed.
    """
    if isinstance(value, dict):
        text = f'a mapping of {len(value)} key(s)'
    elif isinstance(value, (list, tuple)) and any(isinstance(v, (list, tuple, dict))
                                                  for v in value):
        text = f'a list of {len(value)} item(s)'
    else:
        text = repr(value)
    return cut(text, limit)


# -- the ROS 2 scalar dialect ----------------------------------------------------------------

_ROS_TRUE = {'Y', 'y', 'yes', 'Yes', 'YES', 'true', 'True', 'TRUE', 'on', 'On', 'ON'}
_ROS_FALSE = {'N', 'n', 'no', 'No', 'NO', 'false', 'False', 'FALSE', 'off', 'Off', 'OFF'}
_NULL = {'', '~', 'null', 'Null', 'NULL'}
# strtol(value, &end, 0) consuming the whole text: decimal, 0x hexadecimal, 0 octal.
_C_INT = re.compile(r'[+-]?(?:0[xX][0-9a-fA-F]+|0[0-7]*|[1-9][0-9]*)')
# strtod consuming the whole text: decimal, hexadecimal floats, inf/infinity/nan.
_C_DECIMAL = re.compile(r'[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?')
_C_HEX_FLOAT = re.compile(r'[+-]?0[xX](?:[0-9a-fA-F]+\.?[0-9a-fA-F]*|\.[0-9a-fA-F]+)'
                          r'(?:[pP][+-]?[0-9]+)?')
_C_SPECIAL = re.compile(r'[+-]?(?:inf|infinity|nan(?:\([0-9A-Za-z_]*\))?)', re.IGNORECASE)
_YAML_SPECIAL = {'.nan': math.nan, '.NaN': math.nan, '.NAN': math.nan}
_YAML_SPECIAL.update({f'{sign}.{word}': (-math.inf if sign == '-' else math.inf)
                      for sign in ('', '+', '-') for word in ('inf', 'Inf', 'INF')})
INT64 = (-2**63, 2**63 - 1)   # a ROS 2 integer (parameter, strtol in rcl)


def ros_scalar(text):
    """Convert a plain (unquoted) scalar as rcl_yaml_param_parser's get_value() does."""
    if text in _NULL:
        return None
    if text in _ROS_TRUE:
        return True
    if text in _ROS_FALSE:
        return False
    if _C_INT.fullmatch(text):
        digits = text.lstrip('+-')
        base = 16 if digits[:2] in ('0x', '0X') else 8 if len(digits) > 1 and \
            digits[0] == '0' else 10
        value = int(text, base)
        if INT64[0] <= value <= INT64[1]:
            return value
        # strtol overflows (ERANGE): rcl tries strtod next, which reads it as a double.
    if text in _YAML_SPECIAL:
        return _YAML_SPECIAL[text]
    if _C_DECIMAL.fullmatch(text) or _C_HEX_FLOAT.fullmatch(text):
        value = float.fromhex(text) if 'x' in text.lower() else float(text)
        mantissa_zero = not any(c in '123456789abcdefABCDEF' for c in
                                re.split('[eEpP]', text.lower().replace('0x', ''))[0])
        if math.isinf(value) or (value == 0.0 and not mantissa_zero):
            return text   # strtod's ERANGE (overflow, underflow): rcl keeps the string
        return value
    if _C_SPECIAL.fullmatch(text):
        return float(text.split('(')[0])
    return text


_ROS_SCALAR = 'tag:quad_ftc:ros_scalar'


class _Loader(yaml.SafeLoader):
    """SafeLoader with ROS 2's scalars, no duplicate keys and bounded alias expansion."""

    def resolve(self, kind, value, implicit):
        if kind is yaml.ScalarNode and implicit[0] and value != '<<':
            return _ROS_SCALAR
        return super().resolve(kind, value, implicit)

    def construct_ros_scalar(self, node):
        return ros_scalar(node.value)

    def construct_mapping(self, node, deep=False):
        seen = {}
        if isinstance(node, yaml.MappingNode):
            for key_node, _ in node.value:
                if key_node.tag == 'tag:yaml.org,2002:merge':
                    continue
                if key_node.tag == _ROS_SCALAR:   # keys are names (rcl reads them as text)
                    key_node.tag = 'tag:yaml.org,2002:str'
                key = self.construct_object(key_node, deep=True)
                try:
                    first = seen.get(key)
                except TypeError:
                    raise yaml.constructor.ConstructorError(
                        None, None, f'a key must be a plain value, got {quote(key)}',
                        key_node.start_mark) from None
                line = key_node.start_mark.line + 1
                if first is not None:
                    raise yaml.constructor.ConstructorError(
                        None, None, f'duplicate key {quote(key)} (lines {first} and {line})',
                        key_node.start_mark)
                seen[key] = line
        return super().construct_mapping(node, deep=deep)


_Loader.add_constructor(_ROS_SCALAR, _Loader.construct_ros_scalar)


def _expanded_size(data):
    """Count values after alias expansion (memoised per object) and the nesting depth.

    Raises ConfigError past MAX_YAML_VALUES or MAX_YAML_DEPTH, or on a recursive alias.
    Iterative, so no nesting depth can exhaust Python's stack.
    """
    sizes = {}
    depths = {}
    stack = [(data, False)]
    on_path = set()
    while stack:
        obj, done = stack.pop()
        if not isinstance(obj, (list, dict)):
            continue
        key = id(obj)
        children = list(obj.keys()) + list(obj.values()) if isinstance(obj, dict) else obj
        if done:
            on_path.discard(key)
            size, depth = 1, 1
            for child in children:
                if isinstance(child, (list, dict)):
                    size += sizes[id(child)]
                    depth = max(depth, 1 + depths[id(child)])
                else:
                    size += 1
            sizes[key], depths[key] = size, depth
            if size > MAX_YAML_VALUES:
                raise ConfigError(f'aliases expand to more than {MAX_YAML_VALUES} values')
            if depth > MAX_YAML_DEPTH:
                raise ConfigError(f'nested deeper than {MAX_YAML_DEPTH} levels')
            continue
        if key in sizes:
            continue
        if key in on_path:
            raise ConfigError('a recursive alias (a value that contains itself)')
        on_path.add(key)
        stack.append((obj, True))
        stack.extend((c, False) for c in children if isinstance(c, (list, dict)))
        if len(on_path) > MAX_YAML_DEPTH:
            raise ConfigError(f'nested deeper than {MAX_YAML_DEPTH} levels')
    return sizes.get(id(data), 1)


def describe_non_file(path):
    """Why ``path`` cannot be read as a configuration file, or None if it can."""
    try:
        mode = path.stat().st_mode
    except FileNotFoundError:
        return 'no such file'
    except OSError as exc:
        return f'cannot be read ({exc.strerror})'
    if stat.S_ISDIR(mode):
        return 'is a directory, not a file'
    if stat.S_ISFIFO(mode):
        return 'is a FIFO (named pipe), not a file'
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return 'is a device, not a file'
    if stat.S_ISSOCK(mode):
        return 'is a socket, not a file'
    if not stat.S_ISREG(mode):
        return 'is not a regular file'
    return None


def read_config_text(path):
    """Read a configuration file as UTF-8 text, refusing what is not one (one line)."""
    path = Path(path)
    problem = describe_non_file(path)
    if problem:
        raise ConfigError(f'{path}: {problem}')
    size = path.stat().st_size
    if size > MAX_FILE_BYTES:
        raise ConfigError(f'{path}: {size} bytes; a configuration file may have at most '
                          f'{MAX_FILE_BYTES} (1 MiB)')
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ConfigError(f'{path}: cannot be read ({exc.strerror})') from None
    nul = raw.find(b'\0')
    if nul >= 0:
        raise ConfigError(f'{path}: a binary file (NUL byte at offset {nul}), not YAML text')
    try:
        text = raw.decode('utf-8')
    except UnicodeDecodeError as exc:
        raise ConfigError(f'{path}: not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset '
                          f'{exc.start})') from None
    if not text.strip():
        raise ConfigError(f'{path}: empty file')
    return text


def _check_depth(text):
    """Refuse deep nesting from the event stream, before composing (which recurses)."""
    depth = 0
    for event in yaml.parse(text, Loader=_Loader):
        if isinstance(event, (yaml.SequenceStartEvent, yaml.MappingStartEvent)):
            depth += 1
            if depth > MAX_YAML_DEPTH:
                raise ConfigError(f'nested deeper than {MAX_YAML_DEPTH} levels')
        elif isinstance(event, (yaml.SequenceEndEvent, yaml.MappingEndEvent)):
            depth -= 1


def parse_yaml(text, source):
    """Parse YAML text in the project's dialect (module docstring); errors name ``source``."""
    try:
        _check_depth(text)
        data = yaml.load(text, Loader=_Loader)   # noqa: S506 - a SafeLoader subclass
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        where = f' (line {mark.line + 1}, column {mark.column + 1})' if mark else ''
        problem = getattr(exc, 'problem', None) or str(exc).splitlines()[0]
        raise ConfigError(f'{source}: malformed YAML{where}: {cut(problem, 120)}') from None
    except RecursionError:
        raise ConfigError(f'{source}: nested deeper than {MAX_YAML_DEPTH} levels') from None
    except ConfigError as exc:
        raise ConfigError(f'{source}: {exc}') from None
    try:
        _expanded_size(data)
    except ConfigError as exc:
        raise ConfigError(f'{source}: {exc}') from None
    return data


def load_yaml_mapping(path):
    """Read a YAML file whose top level must be a mapping."""
    path = Path(path)
    data = parse_yaml(read_config_text(path), path)
    if not isinstance(data, dict):
        raise ConfigError(f'{path}: expected a mapping at the top level, got '
                          f'{type(data).__name__}')
    return data


def ros_parameters(data, source):
    """Return the ``ros__parameters`` of a ROS 2 parameter file (``/**:`` or a node name).

    Several node sections are merged, so one file can feed every node with ``--params-file``.
    """
    merged = {}
    for node_name, section in data.items():
        if not isinstance(section, dict) or 'ros__parameters' not in section:
            raise ConfigError(f'{source}: {quote(node_name)}: expected a ROS 2 parameter '
                              'section with ros__parameters')
        params = section['ros__parameters']
        if not isinstance(params, dict):
            raise ConfigError(f'{source}: {node_name}.ros__parameters: expected a mapping')
        merged.update(params)
    return merged


class Field:
    """One expected key: its kind, bounds, length and default.

    ``minimum``/``maximum`` bound every number (each element of a list); ``ros_types``
    (set by parse_fields for ROS 2 parameter files) refuses an integer where a double is
    expected, as rclpy does.
    """

    def __init__(self, kind, default=None, required=False, minimum=None, maximum=None,
                 length=None, choices=None, exclusive_minimum=False, max_length=None,
                 description=''):
        self.kind = kind  # 'float', 'int', 'bool', 'str', 'floats', 'ints', 'any'
        self.default = default
        self.required = required
        self.minimum = minimum
        self.maximum = maximum
        self.exclusive_minimum = exclusive_minimum
        self.length = length
        self.max_length = max_length
        self.choices = choices
        self.description = description

    def _check_number(self, value, where, ros_types=False):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f'{where}: expected a number, got {quote(value)}')
        if ros_types and self.kind in ('float', 'floats') and isinstance(value, int):
            raise ConfigError(f'{where}: expected a floating-point number, got the integer '
                              f'{value} (ROS 2 refuses an integer for a double parameter: '
                              f'write {value}.0)')
        try:
            value = float(value)
        except OverflowError:
            raise ConfigError(f'{where}: must be finite, got an integer of '
                              f'{len(str(abs(value)))} digits') from None
        if not math.isfinite(value):
            raise ConfigError(f'{where}: must be finite, got {value!r}')
        if self.minimum is not None:
            if self.exclusive_minimum and value <= self.minimum:
                raise ConfigError(f'{where}: must be > {self.minimum:g}, got {value:g}')
            if value < self.minimum:
                raise ConfigError(f'{where}: must be >= {self.minimum:g}, got {value:g}')
        if self.maximum is not None and value > self.maximum:
            raise ConfigError(f'{where}: must be <= {self.maximum:g}, got {value:g}')
        return value

    def parse(self, value, where, ros_types=False):
        """Return the validated value or raise ConfigError naming ``where``."""
        if self.kind == 'any':
            return value
        if self.kind == 'bool':
            if not isinstance(value, bool):
                raise ConfigError(f'{where}: expected true or false, got {quote(value)}')
            return value
        if self.kind == 'str':
            if not isinstance(value, str):
                raise ConfigError(f'{where}: expected a string, got {quote(value)}')
            if self.choices and value not in self.choices:
                raise ConfigError(f'{where}: expected one of {", ".join(self.choices)}, '
                                  f'got {quote(value)}')
            return value
        if self.kind == 'int':
            if isinstance(value, bool) or not isinstance(value, int):
                raise ConfigError(f'{where}: expected an integer, got {quote(value)}')
            if self.choices and value not in self.choices:
                raise ConfigError(f'{where}: expected one of '
                                  f'{", ".join(str(c) for c in self.choices)}, '
                                  f'got {quote(value)}')
            self._check_number(value, where)
            return value
        if self.kind == 'float':
            return self._check_number(value, where, ros_types)
        if self.kind == 'floats':
            if not isinstance(value, (list, tuple)):
                raise ConfigError(f'{where}: expected a list of numbers, got {quote(value)}')
            if self.length is not None and len(value) != self.length:
                raise ConfigError(f'{where}: expected {self.length} numbers, got {len(value)}')
            if not value:
                raise ConfigError(f'{where}: expected at least one number')
            if self.max_length is not None and len(value) > self.max_length:
                raise ConfigError(f'{where}: expected at most {self.max_length} numbers, got '
                                  f'{len(value)}')
            return tuple(self._check_number(v, f'{where}[{i}]', ros_types)
                         for i, v in enumerate(value))
        if self.kind == 'ints':
            # A list of whole numbers, possibly empty (a world flight's entropy: empty is
            # the case's seed); each element checked as an 'int' field is.
            if not isinstance(value, (list, tuple)):
                raise ConfigError(f'{where}: expected a list of integers, got {quote(value)}')
            if self.max_length is not None and len(value) > self.max_length:
                raise ConfigError(f'{where}: expected at most {self.max_length} integers, got '
                                  f'{len(value)}')
            element = Field('int', minimum=self.minimum, maximum=self.maximum)
            return tuple(element.parse(v, f'{where}[{i}]') for i, v in enumerate(value))
        raise AssertionError(self.kind)


def join_where(where, key):
    """``'FILE:'`` + ``'k'`` gives ``'FILE: k'``; ``'FILE: a'`` + ``'k'`` gives ``'FILE: a.k'``."""
    return f'{where} {key}' if where.endswith(':') else f'{where}.{key}'


def parse_fields(data, fields, where, ros_types=False):
    """Validate ``data`` (a mapping) against ``fields``; return a complete dict.

    Unknown keys are errors (with a did-you-mean hint), so a misspelled key never silently
    falls back to a default. ``ros_types``: the mapping is a ROS 2 parameter file's.
    """
    if not isinstance(data, dict):
        raise ConfigError(f'{where.rstrip(":")}: expected a mapping, got {quote(data)}')
    for key in data:
        if key not in fields:
            close = difflib.get_close_matches(str(key), list(fields), n=1)
            hint = f' (did you mean {close[0]!r}?)' if close else ''
            name = str(key) if len(str(key)) <= 40 else str(key)[:37] + '...'
            raise ConfigError(f'{join_where(where, name)}: unknown key{hint}')
    out = {}
    for key, field in fields.items():
        if key in data and data[key] is not None:
            out[key] = field.parse(data[key], join_where(where, key), ros_types)
        elif field.required:
            raise ConfigError(f'{where.rstrip(":")}: missing required key {key!r}')
        else:
            out[key] = field.default
    return out
