"""Fuzzing the files the stack reads, as files (issue 26, items 3, 4 and 7).

Every loader gets a shipped file with one field made hostile -- a 400-digit integer,
+-1e308, 1e-300, NaN, inf, an underscored or full-width number in a string, a deep list, a
mapping where a number belongs -- written out as YAML and read back from disk, and a copy
of the file with one of its keys repeated. The promise checked:

* the loader returns a result or raises :class:`ConfigError` naming the file (nothing else
  escapes: no OverflowError, TypeError, RecursionError ...);
* a result holds no NaN or infinity anywhere (a value the loader let through is usable);
* a repeated key is always a ConfigError saying so with both lines (YAML alone would keep
  the last one silently: a second ``obstacles: []`` dropped every wall).

Loaders: vehicle, mission, world, fault file, campaign file, scenario file, and a node's
ROS parameter file as the replay harness resolves it. QGroundControl .params files (the
simulated PX4's airframe file) are read by their own parser: the last test.

Bounded in time: a few hundred examples per loader (``MAX_EXAMPLES``), no sockets, no ROS.
"""
from __future__ import annotations

import dataclasses
import functools
import math
import re
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from morpho_model.config import ConfigError
from morpho_model.paths import config_dir

CFG = config_dir()
MAX_EXAMPLES = 120
SETTINGS = settings(max_examples=MAX_EXAMPLES, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])


def _node_params(path):
    """A node's parameter file as the replay harness resolves it; its contract is a
    ParameterError (bad value) or a ConfigError (unknown name), both naming the file."""
    from morpho_bringup.replay.params import node_parameters
    from morpho_msgs_py.param_spec import ParameterError

    try:
        return node_parameters("state_estimator", path)
    except ParameterError as exc:
        assert str(exc).startswith(f"{path}: "), str(exc)
        raise ConfigError(path, exc.name, exc.value, str(exc)) from None


def _loaders():
    from morpho_model.vehicle import load_vehicle
    from morpho_sim.campaign import load_campaign_config
    from morpho_sim.faults import load_fault_file
    from morpho_sim.scenarios import load_scenario
    from morpho_trajectory.mission import load_mission
    from morpho_trajectory.world import load_world

    return {
        "vehicle": (CFG / "vehicles" / "morphocopter_4_2.yaml", load_vehicle),
        "mission": (CFG / "missions" / "fold_unfold.yaml", load_mission),
        "world": (CFG / "worlds" / "gap_course.yaml", load_world),
        "faults": (CFG / "faults" / "motor_loss.yaml", load_fault_file),
        "campaign": (CFG / "campaign" / "default.yaml", load_campaign_config),
        "scenario": (CFG / "scenarios" / "gap.yaml", load_scenario),
        "node_params": (CFG / "params" / "state_estimator.yaml", _node_params),
    }


LOADERS = _loaders()

# --------------------------------------------------------------------------- hostile values

BIG = int("9" * 400)
hostile_scalars = st.one_of(
    st.sampled_from([BIG, -BIG, 10**20, -(2**63), 2**64, 1e308, -1e308, 1e-300, -1e-300, 0, -0.0, -1,
                     math.nan, math.inf, -math.inf, True, False, None, "", "1_0", "\uff11\uff10", "inf",
                     "nan", "1e999", "0x10", "  ", "a: b", "- x", "\u0000", "\U0001f4a5" * 3]),
    st.integers(), st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=12))
hostile = st.one_of(
    hostile_scalars,
    st.lists(hostile_scalars, max_size=5),
    st.dictionaries(st.text(max_size=6), hostile_scalars, max_size=3),
    st.integers(1, 200).map(lambda depth: _nested(depth)))


def _nested(depth: int):
    node: list = [1.0]
    for _ in range(depth):
        node = [node]
    return node


def _leaf_paths(node, path=()):
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _leaf_paths(v, path + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _leaf_paths(v, path + (i,))
    if path:
        yield path


def _dump(data) -> str:
    # yaml.safe_dump writes NaN/inf as .nan/.inf and big ints as digits, as a user would
    return yaml.safe_dump(data, sort_keys=False, allow_unicode=True, width=4096)


# --------------------------------------------------------------------------- the promise

def _floats(obj, name="", seen=None):
    """(field name, value) of every float (and numpy float) reachable in a loader's result."""
    seen = set() if seen is None else seen
    if id(obj) in seen:
        return
    seen.add(id(obj))
    if isinstance(obj, bool) or obj is None or isinstance(obj, (str, bytes, Path)):
        return
    if isinstance(obj, (float, np.floating)):
        yield name, float(obj)
    elif isinstance(obj, np.ndarray):
        if obj.dtype.kind == "f":
            yield from ((name, float(x)) for x in obj.ravel())
    elif dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        for f in dataclasses.fields(obj):
            yield from _floats(getattr(obj, f.name), f.name, seen)
    elif isinstance(obj, dict):
        for k, v in obj.items():
            yield from _floats(v, str(k), seen)
    elif isinstance(obj, (list, tuple, set, frozenset)):
        for v in obj:
            yield from _floats(v, name, seen)
    elif hasattr(obj, "__dict__") and type(obj).__module__.startswith("morpho"):
        for k, v in vars(obj).items():
            yield from _floats(v, k, seen)


@functools.lru_cache(maxsize=None)
def _unbounded_fields(kind) -> frozenset:
    """Fields that are +inf in the shipped file's result: the loader's own 'no limit' (e.g. a
    fault without a duration lasts to the end), the only place an infinity may appear."""
    src, load = LOADERS[kind]
    return frozenset(n for n, x in _floats(load(src)) if x == math.inf)


def _load_or_config_error(load, path: Path, unbounded=frozenset()):
    """The loader's result, or None after a ConfigError that names ``path``; anything else fails."""
    try:
        result = load(path)
    except ConfigError as exc:
        assert exc.file == str(path), str(exc)
        assert "\n" not in str(exc).strip(), str(exc)
        return None
    bad = [(n, x) for n, x in _floats(result) if math.isnan(x) or (math.isinf(x) and n not in unbounded)]
    assert not bad, f"{path.name}: the loader accepted non-finite values {bad[:3]}"
    return result


# --------------------------------------------------------------------------- tests

@pytest.mark.parametrize("kind", sorted(LOADERS))
def test_the_shipped_files_load(kind):
    """The fuzzing starts from these; each loads as it is."""
    src, load = LOADERS[kind]
    assert _load_or_config_error(load, src, _unbounded_fields(kind)) is not None


@pytest.mark.parametrize("kind", sorted(LOADERS))
@SETTINGS
@given(data=st.data())
@example(data=None)          # the 400-digit integer in the first numeric field, always tried
def test_one_hostile_field_gives_a_result_or_one_config_error(tmp_path, kind, data):
    src, load = LOADERS[kind]
    doc = yaml.safe_load(src.read_text())
    paths = list(_leaf_paths(doc))
    if data is None:
        path = next(p for p in paths if isinstance(_get(doc, p), (int, float)) and not isinstance(_get(doc, p), bool))
        value = BIG
    else:
        path = data.draw(st.sampled_from(paths), label="path")
        value = data.draw(hostile, label="value")
    _set(doc, path, value)
    target = tmp_path / src.name
    target.write_text(_dump(doc), encoding="utf-8")
    _load_or_config_error(load, target, _unbounded_fields(kind))


def _get(doc, path):
    for key in path:
        doc = doc[key]
    return doc


def _set(doc, path, value):
    _get(doc, path[:-1])[path[-1]] = value


_KEY_LINE = re.compile(r"^(\s*)([A-Za-z_][\w./*-]*):(\s|$)")


@pytest.mark.parametrize("kind", sorted(LOADERS))
@SETTINGS
@given(data=st.data())
def test_a_repeated_key_is_an_error_naming_both_lines(tmp_path, kind, data):
    src, load = LOADERS[kind]
    lines = src.read_text().splitlines()
    keyed = [i for i, ln in enumerate(lines) if _KEY_LINE.match(ln)]
    i = data.draw(st.sampled_from(keyed), label="line")
    key = _KEY_LINE.match(lines[i]).group(2)
    # the same key again right after its line, at its indentation: the same mapping. A key
    # with a block under it gets an empty value the second time round (still a duplicate).
    copy = lines[i] if not lines[i].rstrip().endswith(":") else lines[i] + " null"
    bad = lines[:i + 1] + [copy] + lines[i + 1:]
    if lines[i].rstrip().endswith(":"):
        bad = lines[:i] + [copy] + lines[i:]          # the empty one first, then the real block
    target = tmp_path / src.name
    target.write_text("\n".join(bad) + "\n", encoding="utf-8")
    with pytest.raises(ConfigError) as err:
        load(target)
    text = str(err.value)
    assert err.value.file == str(target) and "duplicate key" in text and key in text, text
    first, second = (i + 1, i + 2)
    assert f"line {second}" in text and f"line {first}" in text, text


# --------------------------------------------------------------------------- PX4 .params files

AIRFRAME = CFG / "px4" / "morphocopter_4_2.params"
VEHICLE = None


@pytest.fixture(scope="module", autouse=True)
def _vehicle():
    global VEHICLE
    from morpho_model.vehicle import load_vehicle

    VEHICLE = load_vehicle()
number_texts = st.one_of(
    st.sampled_from(["nan", "NaN", "inf", "-inf", "1e308", "-1e308", "1e39", "3.5e38", "1e-300", "9" * 400,
                     "0x10", "1_0", "", "--1"]),
    st.floats(allow_nan=True, allow_infinity=True).map(repr), st.integers().map(str))


@settings(max_examples=60, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
@example(data=None)
def test_a_params_file_value_is_taken_finite_or_refused_naming_the_line(tmp_path, data):
    """The simulated PX4 loads the airframe file with one REAL32 value replaced: it keeps a
    finite float32, or refuses with a ValueError naming the file and the line (the sim node
    turns that into one line, exit 2)."""
    from morpho_sim.px4_params import store_for

    lines = AIRFRAME.read_text().splitlines()
    real = [i for i, ln in enumerate(lines) if not ln.startswith("#") and ln.strip() and ln.split()[-1] == "9"]
    if data is None:
        i, text = real[0], "nan"
    else:
        i = data.draw(st.sampled_from(real), label="line")
        text = data.draw(number_texts, label="value")
    cols = lines[i].split("\t")
    name = cols[2]
    cols[3] = text
    lines[i] = "\t".join(cols)
    target = tmp_path / "airframe.params"
    target.write_text("\n".join(lines) + "\n")
    try:
        store, _ = store_for("1.15", VEHICLE, airframe_file=str(target))
    except ValueError as exc:
        assert f"{target}:{i + 1}" in str(exc), str(exc)
        return
    value = store[name]
    assert math.isfinite(value), f"{name} = {value} taken from {text!r}"
