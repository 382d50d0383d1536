"""Validation helpers shared by every file format of the stack (vehicle, mission, world).

Every problem is reported as one :class:`ConfigError` that names the file, the field
(a dotted path such as ``waypoints[3].pos``) and the offending value, so a user can fix
the file without reading code. Nothing here imports rclpy.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import yaml


class ConfigError(ValueError):
    """A configuration file is unusable. ``str(err)`` is a complete, user-facing message."""

    def __init__(self, file: str | Path | None, field: str, value: Any, reason: str):
        self.file = str(file) if file is not None else "<memory>"
        self.field = field
        self.value = value
        self.reason = reason
        super().__init__(f"{self.file}: field '{field}' = {value!r}: {reason}")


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
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise ConfigError(path, "<yaml>", None, f"malformed YAML{where}") from None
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
    value = float(value)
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
    return unbounded if x is None else f"{x:g}"


def check_vector(value: Any, n: int, file: str | Path | None, field: str, *,
                 lo: float | None = None, hi: float | None = None) -> tuple[float, ...]:
    """Return ``value`` as a tuple of ``n`` finite floats, or raise ConfigError."""
    if not isinstance(value, Sequence) or isinstance(value, str) or len(value) != n:
        raise ConfigError(file, field, value, f"must be a list of {n} numbers")
    return tuple(check_number(v, file, f"{field}[{i}]", lo=lo, hi=hi) for i, v in enumerate(value))
