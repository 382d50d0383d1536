"""Node parameters as data, without rclpy: one definition used by the node, the ROS-free
closed loop and the rosbag replay harness.

A :class:`ParamSpec` holds a parameter's name, default, description, range or choices and
whether it can be tuned at run time. :func:`check_value` validates a value against it (the
nodes through :mod:`morpho_msgs_py.node_params`, the replay for parameter files and
overrides); :func:`resolve` merges defaults, parameter-file blocks and overrides into the
values a node would run with.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Iterable


class ParameterError(ValueError):
    """A node parameter has an unusable value."""

    def __init__(self, node_name: str, name: str, value: Any, reason: str):
        self.name, self.value = name, value
        super().__init__(f"{node_name}: parameter '{name}' = {value!r}: {reason}")


@dataclass(frozen=True)
class ParamSpec:
    name: str
    default: Any
    description: str
    lo: float | None = None
    hi: float | None = None
    choices: tuple | None = None
    tunable: bool = False


def check_value(node_name: str, name: str, value: Any, default: Any, *, lo=None, hi=None,
                choices: Iterable | None = None) -> Any:
    """Validate one parameter value against the type of its default, a range or choices."""
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ParameterError(node_name, name, value, "must be true or false")
    elif isinstance(default, (int, float)):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterError(node_name, name, value, "must be a number")
        if isinstance(default, float):
            value = float(value)
        if isinstance(value, float) and not math.isfinite(value):
            raise ParameterError(node_name, name, value, "must be finite")
        if (lo is not None and value < lo) or (hi is not None and value > hi):
            raise ParameterError(node_name, name, value, f"must be in [{lo}, {hi}]")
    elif isinstance(default, str):
        if not isinstance(value, str):
            raise ParameterError(node_name, name, value, "must be a string")
        if choices is not None and value not in tuple(choices):
            raise ParameterError(node_name, name, value, f"must be one of {list(choices)}")
    elif isinstance(default, list):
        if not isinstance(value, (list, tuple)):
            raise ParameterError(node_name, name, value, "must be a list")
        for v in value:
            if isinstance(v, float) and not math.isfinite(v):
                raise ParameterError(node_name, name, value, "must contain finite numbers")
    return value


def check(node_name: str, spec: ParamSpec, value: Any) -> Any:
    return check_value(node_name, spec.name, value, spec.default, lo=spec.lo, hi=spec.hi, choices=spec.choices)


def defaults(specs: Iterable[ParamSpec]) -> dict:
    return {s.name: s.default for s in specs}


def resolve(node_name: str, specs: Iterable[ParamSpec], *sources: tuple[str, dict],
            ignore: Iterable[str] = ("use_sim_time",)) -> tuple[dict, dict]:
    """Defaults < each ``(source_name, values)`` in order. Returns (values, unknown): a name
    no spec has is collected in ``unknown`` ({name: (source, value)}) for the caller to
    refuse or pass on; a bad value raises :class:`ParameterError` naming the source."""
    by_name = {s.name: s for s in specs}
    values = {name: s.default for name, s in by_name.items()}
    unknown = {}
    for source, given in sources:
        for name, value in given.items():
            if name in ignore:
                continue
            spec = by_name.get(name)
            if spec is None:
                unknown[name] = (source, value)
                continue
            try:
                values[name] = check(node_name, spec, value)
            except ParameterError as exc:
                raise ParameterError(f"{source}: {node_name}", name, value, str(exc).split(": ", 2)[-1]) from None
    return values, unknown
