"""Loading and validating vehicle files: every bad field is one clear error."""
import math
from pathlib import Path

import pytest
import yaml

from morpho_model.config import ConfigError
from morpho_model.paths import default_vehicle_path
from morpho_model.vehicle import load_vehicle


def _write(tmp_path: Path, data) -> Path:
    p = tmp_path / "vehicle.yaml"
    p.write_text(yaml.safe_dump(data) if not isinstance(data, str) else data)
    return p


@pytest.fixture
def base():
    return yaml.safe_load(default_vehicle_path().read_text())


def test_shipped_vehicle_has_the_paper_values():
    v = load_vehicle()
    assert v.mass_kg == 1.8
    assert v.geometry.arm_length_m == pytest.approx(0.21821)
    assert math.degrees(v.geometry.motor_tilt_rad) == pytest.approx(25.0)
    assert (v.inertia.I_ux, v.inertia.I_uy, v.inertia.I_lx, v.inertia.I_ly) == pytest.approx(
        (1.80e-3, 11.72e-3, 2.42e-3, 14.29e-3))
    assert v.rotors.moment_coefficient_m == 0.055
    assert v.paper_gains["xy"] == (1.4, 1.4, 0.2)


@pytest.mark.parametrize("path, value, words", [
    (("mass_kg",), None, "required field is missing"),
    (("mass_kg",), "heavy", "must be a number"),
    (("mass_kg",), float("nan"), "must be finite"),
    (("mass_kg",), -1.0, ">= 0.05"),
    (("geometry", "motor_tilt_deg"), float("inf"), "must be finite"),
    (("inertia", "I_ux_kgm2"), 0.0, "> 1e-06"),
    (("rotors", "spin"), [1, 1, 1, 1], "spin alike"),
    (("rotors", "thrust_max_n"), 4.0, "cannot hover"),
    (("fold", "alpha_max_rad"), 2.5, "<= 1.57"),
    (("linkage", "d_m"), 0.04248, "swings the arm only 88.38 deg"),
    (("gains", "position_xy"), {"kp": 1.4, "ki": 1.4, "kv": 0.2}, "Routh-Hurwitz"),
])
def test_bad_field_names_file_field_and_value(tmp_path, base, path, value, words):
    node = base
    for key in path[:-1]:
        node = node[key]
    if value is None:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    f = _write(tmp_path, base)
    with pytest.raises(ConfigError) as err:
        load_vehicle(f)
    msg = str(err.value)
    assert str(f) in msg and ".".join(path) in msg and words in msg


def test_unknown_key_is_rejected(tmp_path, base):
    base["geometry"]["arm_lenght_m"] = 0.2
    with pytest.raises(ConfigError, match=r"geometry\.arm_lenght_m.*unknown key"):
        load_vehicle(_write(tmp_path, base))


@pytest.mark.parametrize("text, words", [("", "file is empty"), ("a: [1, 2", "malformed YAML"),
                                         ("- 1\n- 2\n", "top level must be a mapping")])
def test_unparseable_files(tmp_path, text, words):
    with pytest.raises(ConfigError, match=words):
        load_vehicle(_write(tmp_path, text))


def test_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        load_vehicle(tmp_path / "nope.yaml")
