"""Validation helpers shared by every file format of the stack (vehicle, mission, world).

Every problem is reported as one :class:`ConfigError` that names the file, the field
(a dotted path such as ``waypoints[3].pos``) and the offending value, so a user can fix
the file without reading code. Nothing here imports rclpy.
"""
from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import yaml


#: Longest value repr a message prints in full; a longer one (a 400-digit integer, a pasted
#: blob) is cut so that the error stays one readable line. Integers are cut sooner: no
#: field needs more than 19 digits, and a path or a name must stay whole to be found.
MAX_VALUE_CHARS = 240
MAX_INT_CHARS = 60
#: Magnitude bound of an integer field without explicit bounds: what int64 holds (numpy,
#: ROS parameters and MAVLink fields overflow beyond it).
INT_BOUND = 2**63 - 1


def short_repr(value: Any, limit: int | None = None) -> str:
    """``repr(value)``, cut to about ``limit`` characters with its full length said."""
    text = repr(value)
    what = "digits" if isinstance(value, int) and not isinstance(value, bool) else "chars"
    if limit is None:
        limit = MAX_INT_CHARS if what == "digits" else MAX_VALUE_CHARS
    if len(text) <= limit:
        return text
    n = len(str(abs(value))) if what == "digits" else len(text)
    return f"{text[:limit - 20]}... ({n} {what})"


class ConfigError(ValueError):
    """A configuration file is unusable. ``str(err)`` is a complete, user-facing message."""

    def __init__(self, file: str | Path | None, field: str, value: Any, reason: str):
        self.file = str(file) if file is not None else "<memory>"
        self.field = field
        self.value = value
        self.reason = reason
        super().__init__(f"{self.file}: field '{field}' = {short_repr(value)}: {reason}")


class DuplicateKeyError(yaml.YAMLError):
    """A mapping of a YAML document names one key twice (raised by :class:`UniqueKeyLoader`)."""

    def __init__(self, key: Any, first: str, where: str):
        self.key, self.first, self.where = key, first, where
        super().__init__(f"duplicate key {key!r} at {where} (first at {first})")


class UniqueKeyLoader(yaml.SafeLoader):
    """PyYAML's SafeLoader, except that a key repeated in one mapping is an error.

    PyYAML (like YAML 1.1 parsers generally) keeps the last of two equal keys silently, so a
    second ``obstacles: []`` in a world file would delete every wall. Keys brought in by a
    merge (``<<: *anchor``) may still be overridden: that is what a merge is for.
    """

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            seen: dict = {}
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue
                key = self.construct_object(key_node, deep=True)
                try:
                    first = seen.get(key)
                except TypeError:       # unhashable key: SafeLoader reports it below
                    continue
                mark = key_node.start_mark
                where = f"line {mark.line + 1}, column {mark.column + 1}"
                if first is not None:
                    raise DuplicateKeyError(key, first, where)
                seen[key] = where
        return super().construct_mapping(node, deep=deep)


# YAML 1.1 (PyYAML) reads ``1e-3`` as the string '1e-3' (its floats need a dot); YAML 1.2,
# rclpy's parameter parser and every user read it as 0.001.
UniqueKeyLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float", re.compile(r"^[-+]?[0-9][0-9_]*[eE][-+]?[0-9]+$"), list("-+0123456789"))


def parse_yaml(text: str, source: str | Path | None = None) -> Any:
    """Parse one YAML document with :class:`UniqueKeyLoader`; every failure is a ConfigError.

    The one YAML parser of the project: file loaders, and any text (a ``-p name:=value``
    override) that is read as YAML.
    """
    try:
        return yaml.load(text, Loader=UniqueKeyLoader)  # noqa: S506 (a SafeLoader subclass)
    except DuplicateKeyError as exc:
        raise ConfigError(source, str(exc.key), None,
                          f"duplicate key at {exc.where} (first at {exc.first}); "
                          "YAML would silently keep only the last") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise ConfigError(source, "<yaml>", None, f"malformed YAML{where}") from None
    except RecursionError:              # thousands of nested brackets
        raise ConfigError(source, "<yaml>", None, "malformed YAML (nested too deeply)") from None


def load_yaml_mapping(path: str | Path) -> dict:
    """Read a YAML file whose top level must be a mapping; every failure is a ConfigError."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(path, "<file>", str(path), "file does not exist") from None
    except OSError as exc:
        raise ConfigError(path, "<file>", str(path), f"cannot be read ({exc.strerror})") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(path, "<file>", str(path),
                          f"is not UTF-8 text (byte {exc.object[exc.start]:#04x} at offset {exc.start})") from None
    data = parse_yaml(text, path)
    if data is None:
        raise ConfigError(path, "<root>", None, "file is empty")
    if not isinstance(data, dict):
        raise ConfigError(path, "<root>", data if not isinstance(data, str) else data[:40],
                          f"top level must be a mapping, got {type(data).__name__}")
    return data


class Fields:
    """Typed, range-checked access to one mapping of a config file.

    Reading a field marks it used; :meth:`finish` rejects any key that was never read,
    so a misspelt key is an error instead of a silently ignored setting.
    """

    def __init__(self, data: Any, file: str | Path | None, prefix: str = ""):
        if not isinstance(data, Mapping):
            raise ConfigError(file, prefix or "<root>", data, "must be a mapping")
        self.data = data
        self.file = file
        self.prefix = prefix
        self._used: set[str] = set()

    def _name(self, key: str) -> str:
        return f"{self.prefix}.{key}" if self.prefix else key

    def has(self, key: str) -> bool:
        return key in self.data

    def raw(self, key: str, default: Any = ...) -> Any:
        self._used.add(key)
        if key not in self.data:
            if default is ...:
                raise ConfigError(self.file, self._name(key), None, "required field is missing")
            return default
        return self.data[key]

    def number(self, key: str, default: Any = ..., *, lo: float | None = None,
               hi: float | None = None, lo_open: bool = False, hi_open: bool = False) -> float:
        value = self.raw(key, default)
        return check_number(value, self.file, self._name(key), lo=lo, hi=hi,
                            lo_open=lo_open, hi_open=hi_open)

    def integer(self, key: str, default: Any = ..., *, lo: int | None = None,
                hi: int | None = None) -> int:
        return check_integer(self.raw(key, default), self.file, self._name(key), lo=lo, hi=hi)

    def string(self, key: str, default: Any = ..., *, choices: Iterable[str] | None = None) -> str:
        return check_string(self.raw(key, default), self.file, self._name(key), choices=choices)

    def vector(self, key: str, n: int, default: Any = ..., *, lo: float | None = None,
               hi: float | None = None) -> tuple[float, ...]:
        value = self.raw(key, default)
        return check_vector(value, n, self.file, self._name(key), lo=lo, hi=hi)

    def sub(self, key: str) -> "Fields":
        return Fields(self.raw(key), self.file, self._name(key))

    def finish(self) -> None:
        unknown = sorted(set(self.data) - self._used, key=str)
        if unknown:
            key = unknown[0]
            label = str(key) if str(key).strip() else f"<empty key {key!r}>"   # '' must still be named
            raise ConfigError(self.file, self._name(label), self.data[key],
                              f"unknown key (known keys: {sorted(self._used)})")


def check_number(value: Any, file: str | Path | None, field: str, *, lo: float | None = None,
                 hi: float | None = None, lo_open: bool = False, hi_open: bool = False) -> float:
    """Return ``value`` as a finite float within the given bounds, or raise ConfigError."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(file, field, value, "must be a number")
    try:
        value = float(value)
    except OverflowError:                # an int of hundreds of digits: beyond any float
        raise ConfigError(file, field, value, "must be finite (too large for a float)") from None
    if not math.isfinite(value):
        raise ConfigError(file, field, value, "must be finite")
    if lo is not None and (value < lo or (lo_open and value == lo)):
        raise ConfigError(file, field, value, f"must be {'>' if lo_open else '>='} {lo}")
    if hi is not None and (value > hi or (hi_open and value == hi)):
        raise ConfigError(file, field, value, f"must be {'<' if hi_open else '<='} {hi}")
    return value


def check_integer(value: Any, file: str | Path | None, field: str, *, lo: float | None = None,
                  hi: float | None = None) -> int:
    """Return ``value`` as an int within [lo, hi] (a bool is not an integer), or raise ConfigError."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigError(file, field, value, "must be an integer")
    # unbounded still means int64: numpy, ROS and MAVLink overflow beyond it
    lo = -INT_BOUND if lo is None else lo
    hi = INT_BOUND if hi is None else hi
    if (lo is not None and value < lo) or (hi is not None and value > hi):
        raise ConfigError(file, field, value, f"must be in [{_bound(lo, '-inf')}, {_bound(hi, 'inf')}]")
    return int(value)


def check_string(value: Any, file: str | Path | None, field: str, *,
                 choices: Iterable[str] | None = None) -> str:
    """Return ``value`` if it is a string (one of ``choices`` when given), or raise ConfigError."""
    if not isinstance(value, str):
        raise ConfigError(file, field, value, "must be a string")
    if choices is not None and value not in tuple(choices):
        raise ConfigError(file, field, value, f"must be one of {sorted(choices)}")
    return value


def _bound(x: float | None, unbounded: str) -> str:
    if x is None:
        return unbounded
    return str(x) if isinstance(x, int) else f"{x:g}"


def check_vector(value: Any, n: int, file: str | Path | None, field: str, *,
                 lo: float | None = None, hi: float | None = None) -> tuple[float, ...]:
    """Return ``value`` as a tuple of ``n`` finite floats, or raise ConfigError."""
    if not isinstance(value, Sequence) or isinstance(value, str) or len(value) != n:
        raise ConfigError(file, field, value, f"must be a list of {n} numbers")
    return tuple(check_number(v, file, f"{field}[{i}]", lo=lo, hi=hi) for i, v in enumerate(value))


#: Largest finite float32 (PX4 stores REAL32 parameters as float32: 1e308 becomes inf).
FLOAT32_MAX = 3.4028234663852886e38
#: MAVLink parameter types of PX4's .params files.
PX4_REAL32, PX4_INT32 = 9, 6


def check_px4_param(file: str | Path | None, lineno: int, name: str, value: Any, ptype: int) -> float | int:
    """One parameter of a QGroundControl ``.params`` file as PX4 would store it, or ConfigError.

    A REAL32 must be finite and fit a float32 (``1e308`` would be stored as inf, ``nan`` as
    NaN: PX4 itself checks neither); an INT32 must fit an int32. The field is named
    ``line N: NAME`` because a .params file has no nesting.
    """
    field = f"line {lineno}: {name}"
    if ptype == PX4_REAL32:
        return check_number(value, file, field, lo=-FLOAT32_MAX, hi=FLOAT32_MAX)
    if ptype == PX4_INT32:
        return check_integer(value, file, field, lo=-2**31, hi=2**31 - 1)
    raise ConfigError(file, field, ptype, f"type must be {PX4_REAL32} (REAL32) or {PX4_INT32} (INT32)")
