"""`morpho sim` command line: JSON metrics, CSV log, plots, exit codes."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from morpho_model.paths import config_path
from morpho_sim.cli import main

MORPHO = Path(sys.executable).with_name("morpho")


def test_json_metrics_and_log(tmp_path, capsys):
    log = tmp_path / "hover.csv"
    rc = main(["hover", "--alpha", "1.5708", "--duration", "1.5", "--json", "--log", str(log)])
    out = json.loads(capsys.readouterr().out)
    assert rc == 0
    assert out["scenario"] == "hover" and out["controller"] == "adaptive"
    (m,) = out["runs"]
    for key in ("rmse_xy_m", "rmse_z_m", "max_err_m", "frac_within_0_1m",
                "motor_saturation_frac", "crashed"):
        assert key in m
    assert m["alpha_rad"] == pytest.approx(1.5708, abs=1e-4)
    assert log.read_text().splitlines()[0].startswith("t,x,y,z,x_des")


def test_default_alphas_plots_and_per_alpha_logs(tmp_path, capsys):
    rc = main(["diamond", "--duration", "1.0", "--controller", "allocation", "--seed", "3",
               "--plots", str(tmp_path), "--log", str(tmp_path / "d.csv")])
    text = capsys.readouterr().out
    assert rc == 0
    assert text.count("diamond") >= 3                 # alpha 0, 1, pi/2
    png = tmp_path / "sim_diamond.png"
    assert png.is_file() and 1000 < png.stat().st_size < 200_000
    assert len(list(tmp_path.glob("d_a*.csv"))) == 3


def test_mission_mode(tmp_path, capsys):
    rc = main(["--mission", str(config_path("missions/fold_unfold.yaml")), "--duration", "1.0",
               "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert out["scenario"] == "fold_unfold"


@pytest.mark.parametrize("argv,msg", [
    ([], "exactly one"),
    (["hover", "--mission", "x.yaml"], "exactly one"),
    (["hover", "--duration", "-1"], "--duration"),
    (["hover", "--alpha", "nan"], "--alpha"),
    (["hover", "--alpha", "3.0"], "fold range"),
    (["morph", "--alpha", "1.0"], "own fold schedule"),
    (["--mission", "/no/such/file.yaml"], "does not exist"),
])
def test_bad_input_exits_2_with_one_clear_error(argv, msg, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert msg in err and err.count("error") == 1


def test_bad_mission_file_is_a_config_error(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("waypoints:\n  - {pos: [0, 0]}\n")
    assert main(["--mission", str(bad)]) == 2
    assert "bad.yaml" in capsys.readouterr().err


def test_help_and_the_morpho_entry_point():
    assert main(["--help"]) == 0
    assert MORPHO.exists(), "the morpho console script is missing: the packages are not installed"
    env = dict(os.environ, MPLBACKEND="Agg")
    p = subprocess.run([str(MORPHO), "sim", "hover", "--duration", "0.5", "--json"],
                       capture_output=True, text=True, env=env, timeout=60)
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)["runs"][0]["crashed"] is False
    p = subprocess.run([str(MORPHO), "sim", "nosuch"], capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "invalid choice" in p.stderr


def test_table_subcommand_help_and_bad_seed(capsys):
    assert main(["table", "--help"]) == 0
    assert "docs/simulation.md" in capsys.readouterr().out
    assert main(["table", "--seed", "x"]) == 2
    assert "--seed: invalid integer: 'x'" in capsys.readouterr().err
