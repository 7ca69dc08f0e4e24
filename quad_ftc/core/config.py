"""Loading and validating YAML configuration with errors that name the file and field.

Every user-facing file (vehicle, cases, controller parameter files) goes through here, so a
misspelled key, a negative gain or a malformed file always gives one line of the form
``FILE: FIELD: what is wrong``.
"""

import difflib
import math
from pathlib import Path

import yaml


class ConfigError(ValueError):
    """A configuration is wrong; the message names the file and the field."""


def load_yaml_mapping(path):
    """Read a YAML file whose top level must be a mapping."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f'{path}: no such file')
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        where = f' (line {mark.line + 1}, column {mark.column + 1})' if mark else ''
        problem = getattr(exc, 'problem', None) or str(exc).splitlines()[0]
        raise ConfigError(f'{path}: malformed YAML{where}: {problem}') from None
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
            raise ConfigError(f'{source}: {node_name}: expected a ROS 2 parameter section '
                              f'with ros__parameters')
        params = section['ros__parameters']
        if not isinstance(params, dict):
            raise ConfigError(f'{source}: {node_name}.ros__parameters: expected a mapping')
        merged.update(params)
    return merged


class Field:
    """One expected key: its kind, bounds, length and default."""

    def __init__(self, kind, default=None, required=False, minimum=None, maximum=None,
                 length=None, choices=None, exclusive_minimum=False):
        self.kind = kind  # 'float', 'int', 'bool', 'str', 'floats', 'any'
        self.default = default
        self.required = required
        self.minimum = minimum
        self.maximum = maximum
        self.exclusive_minimum = exclusive_minimum
        self.length = length
        self.choices = choices

    def _check_number(self, value, where):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f'{where}: expected a number, got {value!r}')
        value = float(value)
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

    def parse(self, value, where):
        """Return the validated value or raise ConfigError naming ``where``."""
        if self.kind == 'any':
            return value
        if self.kind == 'bool':
            if not isinstance(value, bool):
                raise ConfigError(f'{where}: expected true or false, got {value!r}')
            return value
        if self.kind == 'str':
            if not isinstance(value, str):
                raise ConfigError(f'{where}: expected a string, got {value!r}')
            if self.choices and value not in self.choices:
                raise ConfigError(f'{where}: expected one of {", ".join(self.choices)}, '
                                  f'got {value!r}')
            return value
        if self.kind == 'int':
            if isinstance(value, bool) or not isinstance(value, int):
                raise ConfigError(f'{where}: expected an integer, got {value!r}')
            if self.choices and value not in self.choices:
                raise ConfigError(f'{where}: expected one of '
                                  f'{", ".join(str(c) for c in self.choices)}, got {value!r}')
            self._check_number(value, where)
            return value
        if self.kind == 'float':
            return self._check_number(value, where)
        if self.kind == 'floats':
            if not isinstance(value, (list, tuple)):
                raise ConfigError(f'{where}: expected a list of numbers, got {value!r}')
            if self.length is not None and len(value) != self.length:
                raise ConfigError(f'{where}: expected {self.length} numbers, got {len(value)}')
            if not value:
                raise ConfigError(f'{where}: expected at least one number')
            return tuple(self._check_number(v, f'{where}[{i}]') for i, v in enumerate(value))
        raise AssertionError(self.kind)


def join_where(where, key):
    """``'FILE:'`` + ``'k'`` gives ``'FILE: k'``; ``'FILE: a'`` + ``'k'`` gives ``'FILE: a.k'``."""
    return f'{where} {key}' if where.endswith(':') else f'{where}.{key}'


def parse_fields(data, fields, where):
    """Validate ``data`` (a mapping) against ``fields``; return a complete dict.

    Unknown keys are errors (with a did-you-mean hint), so a misspelled key never silently
    falls back to a default.
    """
    if not isinstance(data, dict):
        raise ConfigError(f'{where.rstrip(":")}: expected a mapping, got {data!r}')
    for key in data:
        if key not in fields:
            close = difflib.get_close_matches(str(key), list(fields), n=1)
            hint = f' (did you mean {close[0]!r}?)' if close else ''
            raise ConfigError(f'{join_where(where, str(key))}: unknown key{hint}')
    out = {}
    for key, field in fields.items():
        if key in data and data[key] is not None:
            out[key] = field.parse(data[key], join_where(where, key))
        elif field.required:
            raise ConfigError(f'{where.rstrip(":")}: missing required key {key!r}')
        else:
            out[key] = field.default
    return out
