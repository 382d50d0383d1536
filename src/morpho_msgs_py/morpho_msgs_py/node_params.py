"""Declaring and validating node parameters (imports rclpy: for node modules only).

``declare(node, name, default, description, lo=..., hi=..., choices=...)`` declares a
parameter with a descriptor (description, range) and returns its validated value. A bad
value raises :class:`ParameterError` naming the parameter; :func:`run_node` turns that
into a fatal log line and exit code 2, so a node never starts with a bad configuration.
"""
from __future__ import annotations

import re
import sys
import warnings
from typing import Any, Callable, Iterable

import rclpy
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node


from .param_spec import ParameterError, ParamSpec, check, check_value  # noqa: F401 (re-exported)


def declare(node: Node, name: str, default: Any, description: str, *, lo=None, hi=None,
            choices: Iterable | None = None, read_only: bool = False) -> Any:
    """Declare ``name`` with a descriptor and return its validated value."""
    desc = ParameterDescriptor(description=description, read_only=read_only)
    if choices is not None:
        desc.additional_constraints = "one of: " + ", ".join(map(str, choices))
    if isinstance(default, float) and not isinstance(default, bool) and lo is not None and hi is not None:
        desc.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]
    elif isinstance(default, int) and not isinstance(default, bool) and lo is not None and hi is not None:
        desc.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=0)]
    try:
        value = node.declare_parameter(name, default, desc).value
    except Exception as exc:  # rclpy rejects out-of-range values or wrong types itself
        given = getattr(node, "_parameter_overrides", {}).get(name)
        given = None if given is None else given.value
        raise ParameterError(node.get_name(), name, given, _rclpy_reason(exc, name, given)) from None
    return check_value(node.get_name(), name, value, default, lo=lo, hi=hi, choices=choices,
                       namespace=node.get_namespace())


def declare_specs(node: Node, specs, on_tune: Callable[[str, Any], None] | None = None) -> dict:
    """Declare every :class:`ParamSpec` of ``specs``; returns {name: validated value}. With
    ``on_tune``, a change of a tunable one is validated like the start value and passed to
    ``on_tune(name, value)`` (a rejected change leaves everything unchanged)."""
    values = {s.name: declare(node, s.name, s.default, s.description, lo=s.lo, hi=s.hi, choices=s.choices)
              for s in specs}
    if on_tune is not None:
        tunable = {s.name: dict(default=s.default, lo=s.lo, hi=s.hi) for s in specs if s.tunable}
        on_set(node, {name: (lambda v, name=name: on_tune(name, v)) for name in tunable}, tunable)
    return values


def on_set(node: Node, handlers: dict[str, Callable[[Any], None]], specs: dict[str, dict]):
    """Run-time tuning: validate changed parameters with ``specs`` and apply ``handlers``.

    ``specs[name]`` holds the keyword arguments of :func:`check_value` plus ``default``.
    A rejected change leaves every parameter unchanged and reports the reason.
    """
    def callback(params):
        try:
            checked = [(p.name, check_value(node.get_name(), p.name, p.value, **specs[p.name]))
                       for p in params if p.name in specs]
        except ParameterError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        for name, value in checked:
            if name in handlers:
                handlers[name](value)
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(callback)


#: Parameters rclpy itself may receive that no node of ours declares.
_BUILTIN_PREFIXES = ("use_sim_time", "start_type_description_service")


def reject_undeclared(node: Node) -> None:
    """A parameter given to the node (file or -p) that it never declared is an error: it
    would otherwise be silently ignored (a misspelt gain flies with the default). That
    includes ``qos_overrides.*``: rclpy declares those only for the topics whose
    subscription enables overrides, and ignores the rest."""
    for name, param in getattr(node, "_parameter_overrides", {}).items():
        if name.startswith(_BUILTIN_PREFIXES) or node.has_parameter(name):
            continue
        if name.startswith("qos_overrides."):
            known = sorted(n for n in node._parameters if n.startswith("qos_overrides."))
            raise ParameterError(node.get_name(), name, param.value,
                                 "no subscription of this node on that topic takes QoS overrides; "
                                 "these do: " + (", ".join(known) or "none"))
        raise ParameterError(node.get_name(), name, param.value,
                             "unknown parameter (misspelt?); known: " + ", ".join(sorted(node._parameters)))


def _node_in_traceback(exc: BaseException) -> Node | None:
    """The node being constructed when ``exc`` was raised (the ``self`` of a frame), if any."""
    tb = exc.__traceback__
    while tb is not None:
        candidate = tb.tb_frame.f_locals.get("self")
        if isinstance(candidate, Node):
            return candidate
        tb = tb.tb_next
    return None


def _node_name(node: Node | None, factory) -> str:
    if node is not None:
        try:
            return node.get_name()
        except Exception:      # the handle may not exist yet (Node.__init__ itself failed)
            pass
    module = getattr(factory, "__module__", "") or ""
    return getattr(sys.modules.get(module), "NODE", None) or module.rsplit(".", 1)[-1].removesuffix("_node") or "node"


_TYPE_WORDS = {"BOOL": "must be true or false", "INTEGER": "must be an integer", "DOUBLE": "must be a number",
               "STRING": "must be a string"}
_TYPE_MESSAGE = re.compile(r"Trying to set parameter '(.+?)' to '(.*)' of type '(?:Type\.)?(\w+)', "
                           r"expecting type '(?:Type\.)?(\w+)'", re.S)


_RANGE_MESSAGE = re.compile(r"out of range\.? Min: ([^,]+), Max: ([^,]+), value")


def _type_reason(expected: str, name: str, given) -> str:
    """The words for a value of the wrong type; a number or boolean for a string parameter
    gets the quoting that makes it one (``-p px4_version:=1.15`` is a double to ROS)."""
    reason = _TYPE_WORDS.get(expected, f"must be of type {expected.lower()}")
    if expected == "STRING" and isinstance(given, (bool, int, float)):
        text = str(given).lower() if isinstance(given, bool) else str(given)
        kind = "a boolean" if isinstance(given, bool) else "an integer" if isinstance(given, int) else "a double"
        reason += f" (ROS reads {text} as {kind}: quote it, -p {name}:=\"'{text}'\")"
    return reason


def _rclpy_reason(exc: Exception, name: str, given) -> str:
    """rclpy's refusal of a declared parameter's value in our words (type), else its own text."""
    m = _TYPE_MESSAGE.match(str(exc))
    if m:
        return _type_reason(m.group(4), name, given)
    m = _RANGE_MESSAGE.search(str(exc))       # the descriptor's range (declare() sets it from lo, hi)
    if m:
        return f"must be in [{m.group(1)}, {m.group(2)}]"
    return str(exc)


def startup_parameter_error(exc: Exception, factory=None) -> ParameterError | None:
    """rclpy's own refusal of a parameter override, raised from inside a node's constructor
    (before any of our declare() calls can check it), as the one-line ParameterError naming
    the parameter; None for an exception that is not about a parameter.

    Covered: a value of the wrong type for a declared parameter (``use_sim_time:=maybe``,
    checked by rclpy in Node.__init__), a value a descriptor rejects, a topic name rclpy
    rejects, a QoS override rclpy cannot map (``reliability:=sometimes``) or our QoS check
    refuses (``depth:=-1``)."""
    from rclpy.exceptions import (InvalidParameterTypeException, InvalidParameterValueException,
                                  NameValidationException)
    from rclpy.qos_overriding_options import InvalidQosOverridesError

    node = _node_in_traceback(exc)
    name = _node_name(node, factory)
    overrides = {}
    if node is not None:
        overrides = {k: p.value for k, p in getattr(node, "_parameter_overrides", {}).items()}
    text = str(exc)
    if isinstance(exc, InvalidParameterTypeException):
        m = _TYPE_MESSAGE.match(text)
        if m:
            param, expected = m.group(1), m.group(4)
            given = overrides.get(param, m.group(2))
            return ParameterError(name, param, given, _type_reason(expected, param, given))
        return ParameterError(name, text.rsplit(": ", 1)[-1], None, text)
    if isinstance(exc, InvalidParameterValueException):
        param = text.rsplit(": ", 1)[-1]
        return ParameterError(name, param, overrides.get(param), text.rsplit(": ", 1)[0])
    if isinstance(exc, NameValidationException):
        # a topic name our declare() did not check (not a *_topic parameter): rclpy's message
        # quotes the name on its second line; name the parameter that gave it, if one did
        lines = text.splitlines()
        quoted = lines[1].strip().strip("'") if len(lines) > 1 else ""
        given = [k for k, v in overrides.items() if isinstance(v, str) and v == quoted]
        return ParameterError(name, given[0] if given else "(a topic name)", quoted if quoted else None,
                              lines[0].rstrip(":"))
    if isinstance(exc, InvalidQosOverridesError):
        # "Provided QoS overrides for subscription `/t` with id `None`, are not valid: depth = -1: why"
        m = re.search(r"for (publisher|subscription) `([^`]*)`.*are not valid: (\w+) = [^:]*: (.*)", text, re.S)
        if not m:
            return ParameterError(name, "qos_overrides", None, text)
        entity, topic, policy, why = m.groups()
        param = f"qos_overrides.{topic}.{entity}.{policy}"
        return ParameterError(name, param, overrides.get(param), why)
    m = re.match(r"Unexpected QoS override for policy `(\w+)`: `(.*)`", text)
    if isinstance(exc, RuntimeError) and m:
        policy, value = m.groups()
        params = [k for k, v in overrides.items()
                  if k.startswith("qos_overrides.") and k.endswith(f".{policy}") and str(v) == value]
        choices = {"reliability": "reliable, best_effort, best_available, system_default",
                   "durability": "volatile, transient_local, best_available, system_default",
                   "history": "keep_last, keep_all, system_default"}.get(policy, "")
        return ParameterError(name, params[0] if params else f"qos_overrides.*.{policy}", value,
                              f"not a QoS {policy} policy" + (f" (one of: {choices})" if choices else ""))
    return None


def clock_ready(node: Node) -> bool:
    """False while a use_sim_time node has not received /clock yet (its time is still 0)."""
    return node.get_clock().now().nanoseconds > 0


#: The executors a node can be spun with (``MORPHO_EXECUTOR``; default :data:`DEFAULT_EXECUTOR`).
EXECUTORS = ("events", "single")
DEFAULT_EXECUTOR = "events"


def make_executor(context=None):
    """The executor our nodes spin with: rclpy's EventsExecutor by default (measured in
    bench/bench_executors.py: about half the CPU of the SingleThreadedExecutor per message
    on these machines); ``MORPHO_EXECUTOR=single`` for the SingleThreadedExecutor."""
    import os

    kind = os.environ.get("MORPHO_EXECUTOR", DEFAULT_EXECUTOR)
    if kind not in EXECUTORS:
        raise ParameterError("(process)", "MORPHO_EXECUTOR", kind, f"must be one of {list(EXECUTORS)}")
    if kind == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor(context=context)
    return SingleThreadedExecutor(context=context)


def run_node(factory: Callable[[], Node], args=None, spin: Callable | None = None) -> int:
    """Create a node with ``factory`` and spin it; clean exit on Ctrl-C or SIGTERM.

    ``spin(node, executor)``, if given, runs instead of the executor's spin loop (a node with
    a loop of its own, e.g. the simulator waiting on its socket).

    Returns the process exit code: 0 normal shutdown, 2 bad parameter (a bad value, a
    parameter the node does not know, an unreadable parameter file, or a node's own
    ``exit_code`` 2: a configuration found unusable at run time), 1 other failure.
    """
    return run_nodes([factory], args, spin)


def run_nodes(factories: list[Callable[[], Node]], args=None, spin: Callable | None = None) -> int:
    """:func:`run_node` for several nodes in one process, one executor (a component
    container): each node is created by its factory, checked, added to the executor;
    at the end each is shut down and destroyed, in reverse order."""
    try:
        rclpy.init(args=args)
    except Exception as exc:  # RCLError: malformed --ros-args or parameter file
        print(f"[FATAL] cannot start: {exc}", file=sys.stderr, flush=True)
        return 2
    nodes: list[Node] = []
    code = 0
    try:
        executor = make_executor()
        for factory in factories:
            try:
                with warnings.catch_warnings():
                    # rclpy warns (two lines of stderr) as a qos override sets depth 0 with
                    # keep_last; our override check then refuses it in one line
                    warnings.filterwarnings("ignore", message="A zero depth with KEEP_LAST")
                    node = factory()
            except ParameterError:
                raise
            except Exception as exc:       # rclpy refusing an override inside the constructor
                converted = startup_parameter_error(exc, factory)
                if converted is None:
                    raise
                raise converted from None
            nodes.append(node)
            reject_undeclared(node)
            executor.add_node(node)
        if spin is not None:
            spin(nodes[0], executor)
        elif isinstance(executor, SingleThreadedExecutor):
            executor.spin()
        else:
            # rclpy 7.1.6's EventsExecutor.spin() delivers no subscription callbacks here
            # (measured: 0 of 500 messages) and ignores SIGTERM; spin_once in a loop works
            while rclpy.ok(context=nodes[0].context):
                executor.spin_once(timeout_sec=0.5)
    except ParameterError as exc:
        print(f"[FATAL] {exc}", file=sys.stderr, flush=True)
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        code = 0
    except RuntimeError:
        # SIGINT / SIGTERM shut the context down under a spin or a publish: the EventsExecutor
        # raises ("Unable to convert call argument"), a publish RCLError ("publisher's context
        # is invalid"). That is the stop, not a failure; anything while the context is up is real
        if not nodes or rclpy.ok(context=nodes[0].context):
            raise
        code = 0
    finally:
        # a node that found its configuration unusable at run time (e.g. a setpoint mode the
        # connected PX4 lacks) sets ``exit_code`` and shuts the context down
        code = max([code] + [int(getattr(n, "exit_code", 0) or 0) for n in nodes])
        for node in reversed(nodes):
            try:
                shutdown = getattr(node, "on_shutdown", None)
                if shutdown is not None:
                    shutdown()
            finally:
                node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return code
