"""A node's parameters as it resolves them: its own specs, its parameter file, overrides."""
from __future__ import annotations

from pathlib import Path

import yaml

from morpho_model.config import ConfigError
from morpho_msgs_py.param_spec import ParamSpec, resolve

from .topics import NODES


# --------------------------------------------------------------------------------------------
# node parameters: the node's own specs, its parameter file and overrides, resolved as it does
# --------------------------------------------------------------------------------------------

def node_specs(node: str, vehicle) -> tuple[ParamSpec, ...]:
    """Every parameter ``node`` declares (the specs the node itself declares)."""
    from morpho_control.params import ESTIMATOR_SPECS, VEHICLE_FILE, attitude_specs, position_specs

    if node == "position_controller":
        return (VEHICLE_FILE,) + position_specs(vehicle)
    if node == "attitude_controller":
        return (VEHICLE_FILE,) + attitude_specs(vehicle)
    if node == "state_estimator":
        return ESTIMATOR_SPECS
    if node == "trajectory_generator":
        from morpho_trajectory.generator import generator_specs

        return generator_specs()
    raise ConfigError("<command line>", "--node", node, f"must be one of {list(NODES)}")


def _parameter_sources(node: str, params_file, overrides) -> list[tuple[str, dict]]:
    from morpho_model.config import load_yaml_mapping
    from morpho_model.paths import config_dir

    if params_file is None:
        candidate = config_dir() / "params" / f"{node}.yaml"
        params_file = candidate if candidate.exists() else None
    sources = []
    if params_file is not None:
        data = load_yaml_mapping(params_file)
        for key in ("/**", node, f"/{node}"):
            block = data.get(key)
            if isinstance(block, dict) and isinstance(block.get("ros__parameters"), dict):
                sources.append((str(params_file), _flatten(block["ros__parameters"])))
    if overrides:
        sources.append(("<overrides>", dict(overrides)))
    return sources


def node_parameters(node: str, params_file: str | Path | None = None, overrides: dict | None = None,
                    vehicle=None) -> dict:
    """The parameters the node runs with: its specs' defaults < ``params_file`` < ``overrides``.

    ``params_file`` is a ROS parameter file (``/**:`` or ``<node>:`` -> ``ros__parameters``);
    default: the shipped ``config/params/<node>.yaml`` (what ``morpho run`` uses). A name the
    node does not declare is a ConfigError naming its source (the node refuses it too); a bad
    value a :class:`~morpho_msgs_py.param_spec.ParameterError` naming source and parameter.
    ``vehicle``: the vehicle the gain defaults come from (default: the one ``vehicle_file``
    names).
    """
    return node_setup(node, params_file, overrides, vehicle=vehicle)[1]


def node_setup(node: str, params_file=None, overrides: dict | None = None, vehicle_file=None, vehicle=None):
    """(vehicle, :func:`node_parameters`) of ``node``; the vehicle is ``vehicle``, else the one
    ``vehicle_file`` names, else the one the node's parameters name."""
    from morpho_control.params import VEHICLE_FILE

    sources = _parameter_sources(node, params_file, overrides)
    if vehicle is None:
        from morpho_model.vehicle import load_vehicle

        if not vehicle_file and node != "state_estimator":
            vehicle_file = resolve(node, (VEHICLE_FILE,), *sources)[0][VEHICLE_FILE.name]
        vehicle = load_vehicle(vehicle_file or None)
    values, unknown = resolve(node, node_specs(node, vehicle), *sources)
    for name, (src, value) in unknown.items():
        raise ConfigError(src, name, value, f"not a parameter of {node} (known: {sorted(values)})")
    return vehicle, values


def _flatten(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        name = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flatten(v, name + "."))
        else:
            out[name] = v
    return out


def parse_overrides(items) -> dict:
    """``["gains.xy.kp=5", "controller=fixed"]`` -> {name: YAML-parsed value}."""
    out = {}
    for item in items or ():
        if "=" not in item:
            raise ConfigError("<command line>", "--param", item, "must be NAME=VALUE")
        k, v = item.split("=", 1)
        out[k.strip()] = yaml.safe_load(v)
    return out
