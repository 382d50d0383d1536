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
import re
from dataclasses import dataclass
from typing import Any, Iterable


INT64_MIN, INT64_MAX = -(2 ** 63), 2 ** 63 - 1


class ParameterError(ValueError):
    """A node parameter has an unusable value."""

    def __init__(self, node_name: str, name: str, value: Any, reason: str):
        self.name, self.value = name, value
        super().__init__(f"{node_name}: parameter '{name}' = {_short(value)}: {reason}")


def _short(value: Any, limit: int = 60) -> str:
    """repr(value), shortened past ``limit`` characters (a 400-digit integer stays one line)."""
    text = repr(value)
    if len(text) <= limit:
        return text
    if isinstance(value, int) and not isinstance(value, bool):
        return f"{text[:40]}... ({len(text.lstrip('-'))} digits)"
    return f"{text[:40]}... ({len(text)} characters)"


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
                choices: Iterable | None = None, namespace: str = "/") -> Any:
    """Validate one parameter value against the type of its default, a range or choices.

    A string parameter whose name ends in ``_topic`` must be a topic name the node (named
    ``node_name``, in ``namespace``) can use; '' only where the default is '' (not used)."""
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ParameterError(node_name, name, value, "must be true or false")
    elif isinstance(default, (int, float)):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterError(node_name, name, value, "must be a number")
        if isinstance(value, int) and not INT64_MIN <= value <= INT64_MAX:
            # a ROS integer parameter is 64-bit; a 400-digit one would not even become a float
            raise ParameterError(node_name, name, value, "must fit in 64 bits (a ROS integer parameter)")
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
        if name.endswith("_topic") and (value or default):   # '' = not used, where that is the default
            problem = topic_name_problem(value, node_name if _NODE_NAME.fullmatch(node_name) else "node",
                                         namespace)
            if problem:
                raise ParameterError(node_name, name, value, f"not a ROS topic name: {problem}")
    elif isinstance(default, list):
        if not isinstance(value, (list, tuple)):
            raise ParameterError(node_name, name, value, "must be a list")
        for v in value:
            if isinstance(v, float) and not math.isfinite(v):
                raise ParameterError(node_name, name, value, "must contain finite numbers")
    return value


_NODE_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")

#: rmw's limit on a fully qualified topic name (RMW_TOPIC_MAX_NAME_LENGTH, 255 less the
#: 8 characters of DDS's "rt" prefix): rclpy's validate_full_topic_name says '255U - 8U'
TOPIC_MAX_LENGTH = 255 - 8
_SUBSTITUTIONS = ("node", "ns", "namespace")


def topic_name_problem(name: str, node_name: str = "node", namespace: str = "/") -> str | None:
    """What makes ``name`` no ROS 2 topic name of a node ``node_name`` in ``namespace``, or None.

    rcl's rules (rcl_validate_topic_name, then rcl_expand_topic_name and
    rmw_validate_full_topic_name on the expanded name), written out so that a parameter
    file can be checked without rclpy; test_param_topics.py holds them against rclpy's own
    validators. Checked before rclpy sees the name: rclpy raises InvalidTopicNameException
    from inside the node's constructor, a traceback that names no parameter.
    """
    if not name:
        return "is empty"
    if name.endswith("/"):
        return "must not end with '/'"
    expanded, subst = [], None
    for i, c in enumerate(name):
        if subst is not None:                         # inside {...}
            if c == "}":
                if subst not in _SUBSTITUTIONS:
                    return f"unknown substitution {{{subst}}} (known: {{node}}, {{ns}}, {{namespace}})"
                expanded.append(node_name if subst == "node" else namespace)
                subst = None
            elif c.isascii() and (c.isalnum() or c == "_"):
                if not subst and c.isdigit():
                    return f"substitution at {i} starts with a digit"
                subst += c
            else:
                return f"character {c!r} at {i} inside a {{substitution}} (allowed: letters, digits, '_')"
        elif c == "{":
            subst = ""
        elif c == "}":
            return f"unmatched '}}' at {i}"
        elif c == "~":
            if i != 0:
                return f"'~' at {i}: only as the first character"
            if len(name) > 1 and name[1] != "/":       # rcl lets a 2-character '~a' through; we do not
                return "'~' must be followed by '/' (private name: '~/name')"
            expanded.append(namespace.rstrip("/") + "/" + node_name)
        elif c.isascii() and (c.isalnum() or c in "_/"):
            expanded.append(c)
        else:
            return f"character {c!r} at {i} (allowed: letters, digits, '_', '/', a leading '~', {{substitutions}})"
    if subst is not None:
        return "unmatched '{'"
    full = "".join(expanded)
    if not full.startswith("/"):
        full = namespace.rstrip("/") + "/" + full
    if full.endswith("/"):
        return "must not end with '/' once expanded"
    if "//" in full:
        return f"must not contain '//' once expanded ({full})"
    if any(part[:1].isdigit() for part in full.split("/")):
        return "a name part must not start with a digit" + ("" if full == name else f" once expanded ({full})")
    if len(full) > TOPIC_MAX_LENGTH:
        return f"{len(full)} characters once expanded, more than {TOPIC_MAX_LENGTH}"
    return None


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


def markdown_table(specs: Iterable[ParamSpec]) -> str:
    """The specs as a Markdown table (name, default, range or choices, run-time tunable,
    description): what a package README shows, generated so that it cannot drift."""
    rows = ["| parameter | default | range | tunable | description |", "|---|---|---|---|---|"]
    for sp in specs:
        if sp.choices:
            rng = " \\| ".join(str(c) for c in sp.choices)
        elif sp.lo is not None or sp.hi is not None:
            rng = f"{'' if sp.lo is None else f'{sp.lo:g}'} .. {'' if sp.hi is None else f'{sp.hi:g}'}".strip()
        else:
            rng = ""
        default = f'"{sp.default}"' if isinstance(sp.default, str) else (
            f"{sp.default:g}" if isinstance(sp.default, float) else str(sp.default).lower()
            if isinstance(sp.default, bool) else str(sp.default))
        desc = sp.description.replace("|", "\\|").replace("\n", " ")
        rows.append(f"| `{sp.name}` | {default} | {rng} | {'yes' if sp.tunable else 'no'} | {desc} |")
    return "\n".join(rows) + "\n"

