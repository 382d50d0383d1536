"""Footprint, tilt design and the `morpho design` report reproduce the paper's figures."""
import json
import math

import pytest

from morpho_model.design_cli import main as design_main
from morpho_model.footprint import NoFoldFits, alpha_for_width, length_m, width_m, width_summary
from morpho_model.tilt import tilt_design, tilt_for_roll_fraction
from morpho_model.vehicle import load_vehicle

V = load_vehicle()


def test_width_447_to_138_mm():
    s = width_summary(V)
    assert s.alpha0_mm == pytest.approx(447.0, abs=0.5)
    assert s.folded_mm == pytest.approx(138.0, abs=0.5)
    assert s.reduction_pct == pytest.approx(69.13, abs=0.1)   # Table I
    assert length_m(math.pi / 2, V) > width_m(0.0, V)          # folded is long


def test_alpha_for_width_is_the_least_fold_that_fits():
    a = alpha_for_width(0.330, V, margin_m=0.02)
    assert width_m(a, V) + 0.04 == pytest.approx(0.330, abs=1e-9)
    assert width_m(a - 1e-3, V) + 0.04 > 0.330
    assert alpha_for_width(0.6, V) == 0.0
    with pytest.raises(NoFoldFits) as err:
        alpha_for_width(0.15, V, margin_m=0.01)
    assert err.value.needed_gap_m == pytest.approx(0.1584)
    assert "158.4 mm" in str(err.value)
    with pytest.raises(ValueError):
        alpha_for_width(float("nan"), V)


def test_tilt_design_reproduces_section_II_D():
    full, half = tilt_design(1.0, V), tilt_design(0.5, V)
    assert full.delta_deg == pytest.approx(44.30, abs=0.005)
    assert 100 * full.upward_thrust_fraction == pytest.approx(71.57, abs=0.005)
    assert half.delta_deg == pytest.approx(23.49, abs=0.005)
    assert 100 * half.upward_thrust_fraction == pytest.approx(91.72, abs=0.005)
    with pytest.raises(ValueError):
        tilt_for_roll_fraction(-1.0, V)


def test_design_json_has_the_documented_fields(capsys, tmp_path):
    assert design_main(["--json", "--plots", str(tmp_path)]) == 0
    r = json.loads(capsys.readouterr().out)
    assert [t["roll_fraction"] for t in r["tilt_design"]] == [1.0, 0.5]
    alphas = [a["alpha_rad"] for a in r["adaptation"]]
    assert 0.0 in alphas and 0.78 in alphas and math.pi / 2 in alphas
    assert set(r["width"]) >= {"alpha0_mm", "folded_mm", "reduction_pct"}
    syn = r["linkage"]["synthesis"]
    assert syn["b_mm"] == pytest.approx(35.69, abs=0.01)     # the paper's b
    assert syn["d_mm"] == pytest.approx(45.81, abs=0.01)     # not the paper's 42.48
    built = r["linkage"]["as_built"]
    assert built["output_swing_deg"] == pytest.approx(88.38, abs=0.01)
    assert built["input_range_deg"] == pytest.approx(172.14, abs=0.01)
    assert all(e["rank"] == 4 for e in r["effectiveness"])
    assert {p.name for p in tmp_path.iterdir()} == {"adaptation.png", "width.png", "linkage.png"}
    assert all(p.stat().st_size > 10_000 for p in tmp_path.iterdir())


def test_design_cli_bad_file_exits_2(tmp_path, capsys):
    bad = tmp_path / "v.yaml"
    bad.write_text("name: x\nmass_kg: .nan\n")
    assert design_main(["--config", str(bad)]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "mass_kg" in err
