"""morpho_control/README.md's parameter tables are the nodes' specs (they had drifted: the README
said the position controller's rate_hz was 100 and the estimator's watchdog 100; the specs say
120 and 50)."""
from pathlib import Path

from morpho_control.params import readme_tables
from morpho_model.vehicle import load_vehicle

README = Path(__file__).resolve().parents[1] / "src" / "morpho_control" / "README.md"


def test_the_control_readme_tables_are_the_specs():
    assert readme_tables(load_vehicle()) in README.read_text(encoding="utf-8"), \
        "regenerate with: python -m morpho_control.params"


def test_the_control_params_files_hold_the_specs_defaults():
    """config/params/<node>.yaml: every value is the spec's default (vehicle_file is declared by
    the node itself, '' = the shipped vehicle), so the file a user copies starts where the node does."""
    import yaml

    from morpho_control.params import ESTIMATOR_SPECS, attitude_specs, position_specs
    from morpho_msgs_py.param_spec import defaults

    vehicle = load_vehicle()
    cfg = README.parents[2] / "config" / "params"
    for node, specs in (("state_estimator", ESTIMATOR_SPECS), ("position_controller", position_specs(vehicle)),
                        ("attitude_controller", attitude_specs(vehicle))):
        d = defaults(specs)
        values = yaml.safe_load((cfg / f"{node}.yaml").read_text())["/**"]["ros__parameters"]
        assert values.pop("vehicle_file", "") == "", node
        for k, v in values.items():
            assert k in d, f"{node}.yaml: {k} is no parameter of the node"
            assert v == d[k], f"{node}.yaml: {k} = {v!r}, the node's default is {d[k]!r}"
