"""`morpho bag animate`: the top view of a run (a golden bag), its footprint at the recorded
fold angle, and one error naming the option for bad input."""
import math
from pathlib import Path

import numpy as np
import pytest

from morpho_bringup import animate as A
from morpho_bringup.bag_cli import main as bag_main
from morpho_model.footprint import length_m, width_m
from morpho_model.vehicle import load_vehicle

DATA = Path(__file__).resolve().parent / "data"
BAG = DATA / "fold_allocation" / "bag"
WORLD = Path(__file__).resolve().parents[1] / "config" / "worlds" / "gap_course.yaml"
V = load_vehicle()


def test_gif_of_a_run(tmp_path, capsys):
    from PIL import Image

    out = tmp_path / "run.gif"
    assert bag_main(["animate", str(BAG), "--out", str(out), "--fps", "10", "--speed", "1", "--dpi", "30",
                     "--from", "0.5", "--to", "1.5"]) == 0
    text = capsys.readouterr().out
    assert "frame 11/11 (100 %)" in text and f"wrote {out} (11 frames)" in text
    im = Image.open(out)
    assert im.n_frames == 11 and im.size == (288, 162)           # 9.6 x 5.4 in at 30 dpi
    assert im.info["duration"] == 100


def test_png_still_at_the_deepest_fold(tmp_path, capsys):
    from PIL import Image

    out = tmp_path / "fold.png"
    assert bag_main(["animate", str(DATA / "fold_allocation"), "--out", str(out), "--world", str(WORLD)]) == 0
    assert "(1 frame)" in capsys.readouterr().out
    assert Image.open(out).size == (768, 432)


def test_track_alpha_is_the_recorded_fold_state():
    from morpho_bringup.flight_data import load_flight

    f = load_flight(BAG)
    tr = A.track_from_flight(f, V)
    assert len(tr.t) == len(f.odometry) and tr.t[0] == 0.0
    assert tr.alpha_rad.max() == pytest.approx(f.fold_state.values["alpha_rad"].max(), abs=0.02)
    assert tr.alpha_rad.max() > 1.0                                    # the bag folds
    assert A.frame_times(tr, 10.0, 2.0)[1] == pytest.approx(0.2)      # 2 s of flight per second of video


def test_drawn_footprint_is_the_real_one():
    """Level, heading north, folded: the drawn polygon is D wide (east) and 2 l + D long (north)."""
    n = 3
    track = A.Track(np.arange(n) * 0.1, np.zeros((n, 3)), np.repeat(np.eye(3)[None], n, axis=0),
                    np.array([0.0, math.pi / 2, math.pi / 2]), np.zeros((0, 3)), 0.0)
    view = A.TopView(track, V, None, dpi=30)
    try:
        for t, alpha in ((0.0, 0.0), (0.15, math.pi / 2)):
            view.draw(t)
            xy = view.vehicles[0].footprint.get_xy()
            assert np.ptp(xy[:, 0]) == pytest.approx(width_m(alpha, V), abs=1e-9)     # east
            assert np.ptp(xy[:, 1]) == pytest.approx(length_m(alpha, V), abs=1e-9)    # north
            assert f"width {1000 * width_m(alpha, V):3.0f} mm" in view.text.get_text()
    finally:
        view.close()


@pytest.mark.parametrize("args,field", [
    (["--out", "x.avi"], "--out"),
    (["--out", "x.gif", "--fps", "0"], "--fps"),
    (["--out", "x.gif", "--speed", "-1"], "--speed"),
    (["--out", "x.gif", "--dpi", "1000"], "--dpi"),
    (["--out", "/nonexistent/dir/x.gif"], "--out"),
    (["--out", "x.gif", "--from", "50", "--to", "60"], "--from/--to"),
    (["--out", "x.gif", "--from", "nan"], "--from"),
    (["--out", "x.png", "--at", "inf"], "--at"),
])
def test_bad_options_exit_2_naming_the_option(tmp_path, capsys, args, field):
    args = [a if not a.startswith("x.") else str(tmp_path / a) for a in args]
    assert bag_main(["animate", str(BAG), *args]) == 2
    err = capsys.readouterr().err
    assert field in err and err.count("\n") == 1


def test_mp4_without_ffmpeg(tmp_path, capsys, monkeypatch):
    # a machine without ffmpeg, whether or not this one has it: the check runs everywhere
    from morpho_bringup import animate

    monkeypatch.setattr(animate.shutil, "which", lambda name: None)
    assert bag_main(["animate", str(BAG), "--out", str(tmp_path / "x.mp4")]) == 2
    err = capsys.readouterr().err
    assert "ffmpeg" in err and ".gif" in err


def test_bad_bags(tmp_path, capsys):
    assert bag_main(["animate", str(tmp_path / "missing"), "--out", str(tmp_path / "x.gif")]) == 2
    assert "does not exist" in capsys.readouterr().err
    (tmp_path / "junk").mkdir()                              # a directory that is no bag
    assert bag_main(["animate", str(tmp_path / "junk"), "--out", str(tmp_path / "x.gif")]) == 2
    assert "morpho bag animate:" in capsys.readouterr().err
    (tmp_path / "notabag.mcap").write_bytes(b"not an mcap file")      # a file that is no bag
    assert bag_main(["animate", str(tmp_path / "notabag.mcap"), "--out", str(tmp_path / "x.gif")]) == 2
    assert "not a readable rosbag2" in capsys.readouterr().err
    # a bag without odometry: nothing to draw, said as such

    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    with Writer(tmp_path / "empty", version=8) as w:
        c = w.add_connection("/chatter", "std_msgs/msg/String", typestore=ts)
        w.write(c, 1, ts.serialize_cdr(ts.types["std_msgs/msg/String"](data="x"), "std_msgs/msg/String"))
    assert bag_main(["animate", str(tmp_path / "empty"), "--out", str(tmp_path / "x.gif")]) == 2
    err = capsys.readouterr().err
    assert "/morpho/odometry" in err and "nothing to animate" in err
