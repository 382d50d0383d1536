#!/usr/bin/env python3
"""Regenerate the golden bags in test/data/ with the simulator (the one documented command).

    .venv/bin/python tools/make_golden_bags.py            # all of them (~5 min)
    .venv/bin/python tools/make_golden_bags.py --only fold_fixed gap_course
    .venv/bin/python tools/make_golden_bags.py --replay-only  # just the residual table of test/data
    .venv/bin/python tools/make_golden_bags.py --work W --reuse   # crop the flights kept in W again

For each golden bag this flies ``morpho run`` (the whole node graph over DDS and MAVLink,
simulated PX4 and mocap) with the mission in test/data/missions/, keeps a few seconds of
the recording (every /morpho/* and /mocap/* topic, the CDR bytes as recorded, zstd MCAP
chunks) in ``test/data/<name>/bag``, and writes beside it ``mission.yaml`` (what the
trajectory generator flew), ``replay.yaml`` (what the bag does not say: the attitude law,
the trajectory start, the window kept, the command) and, for the uncropped ``hover_a0``,
the run's own ``metrics.json``. It then replays every node on the new bag and prints the
residual mismatch, per bag and node and as one table over all bags (the figures
docs/rosbags.md quotes). Golden bags are regenerated on purpose, never by the test suite;
commit them with the change that needs them.

``--speed`` is an upper bound (simulated seconds per wall second, default 1): the simulator
runs in lockstep with the stack, so a loaded machine flies slower, not differently.
"""
from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DATA = REPO / "test" / "data"
MISSIONS = DATA / "missions"


@dataclass(frozen=True)
class Golden:
    name: str
    mission: str | None          # test/data/missions/<file>; None = the planned gap course
    controller: str = "adaptive"
    window: tuple | None = None  # seconds after the mission proper starts (after take-off); None = all
    metrics: bool = False        # keep the run's metrics.json (uncropped bags only)
    what: str = ""


GOLDEN = (
    Golden("hover_a0", "hover_a0.yaml", metrics=True,
           what="hover at alpha 0: the whole run (start-up, arming, take-off, 2 s hover, landing)"),
    Golden("shape8_a90", "shape8_a90.yaml", window=(3.0, 7.0),
           what="shape-8 at alpha pi/2: 4 s in the middle of the figure"),
    Golden("fold_adaptive", "fold_unfold.yaml", "adaptive", window=(0.3, 4.3),
           what="in-flight fold 0 -> pi/2, folded hover and the start of the unfold (adaptive law)"),
    Golden("fold_fixed", "fold_unfold.yaml", "fixed", window=(0.3, 3.3),
           what="in-flight fold with the fixed-gain attitude law"),
    Golden("fold_allocation", "fold_unfold.yaml", "allocation", window=(0.3, 3.3),
           what="in-flight fold with the allocation attitude law"),
    Golden("gap_course", None, window=(4.0, 8.0),
           what="the planned gap course (morpho run's default): the fold into and through the first gap"),
)


def run_flight(g: Golden, run_dir: Path, speed: float, seed: int, reuse: bool = False) -> list[str]:
    cmd = [sys.executable, "-m", "morpho_bringup.runner", "--out", str(run_dir), "--speed", str(speed),
           "--seed", str(seed), "--controller", g.controller, "--no-plots", "--quiet"]
    if g.mission:
        cmd += ["--mission", str(MISSIONS / g.mission)]
    if reuse and (run_dir / "bag" / "metadata.yaml").is_file():
        print(f"[{g.name}] reusing the flight in {run_dir}", flush=True)
        return ["morpho", "run"] + cmd[3:]
    print(f"[{g.name}] {' '.join(cmd[2:])}", flush=True)
    t0 = time.monotonic()
    proc = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True)
    print(f"[{g.name}] morpho run exit {proc.returncode} after {time.monotonic() - t0:.0f} s", flush=True)
    if proc.returncode != 0:
        print(proc.stdout[-3000:], proc.stderr[-3000:], sep="\n", file=sys.stderr)
        raise SystemExit(f"[{g.name}] the flight failed; no golden bag written")
    return ["morpho", "run"] + cmd[3:]


def write_bag(src: Path, dst: Path, t0_ns: int | None, t1_ns: int | None) -> int:
    """Copy the messages of ``src`` with bag time in [t0, t1] to ``dst`` (zstd MCAP chunks)."""
    from rosbags.rosbag2 import Reader, StoragePlugin, Writer
    from rosbags.rosbag2.enums import CompressionFormat, CompressionMode

    n = 0
    with Reader(src) as reader:
        writer = Writer(dst, version=8, storage_plugin=StoragePlugin.MCAP)
        writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        writer.open()
        conns = {}
        for c in reader.connections:
            conns[c.id] = writer.add_connection(c.topic, c.msgtype, msgdef=c.msgdef.data, rihs01=c.digest,
                                                offered_qos_profiles=c.ext.offered_qos_profiles)
        for c, t, raw in reader.messages():
            if (t0_ns is None or t >= t0_ns) and (t1_ns is None or t <= t1_ns):
                writer.write(conns[c.id], t, raw)
                n += 1
        writer.close()
    return n


def make(g: Golden, work: Path, speed: float, seed: int, reuse: bool = False) -> None:
    from morpho_bringup import replay as R
    from morpho_model.vehicle import load_vehicle
    from morpho_trajectory.mission import load_mission

    run_dir = work / g.name
    if run_dir.exists() and not reuse:
        shutil.rmtree(run_dir)
    command = run_flight(g, run_dir, speed, seed, reuse)
    vehicle = load_vehicle()
    params = R.node_parameters("trajectory_generator", vehicle=vehicle)
    model = R.TrajectoryModel(vehicle, load_mission(run_dir / "mission.yaml"), params)
    messages = R.read_topics(run_dir / "bag", [R.TRAJ_SP, R.FOLD_SP, R.TRAJ_STATUS, R.ODOM])
    start = R.infer_trajectory_start(model, messages)
    if start is None:
        raise SystemExit(f"[{g.name}] no trajectory start in the recording")
    mission_t0 = start.t_s + model.takeoff_duration(start.pos_ned)
    window = None if g.window is None else (mission_t0 + g.window[0], mission_t0 + g.window[1])
    out = DATA / g.name
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    n = write_bag(run_dir / "bag", out / "bag", None if window is None else int(window[0] * 1e9),
                  None if window is None else int(window[1] * 1e9))
    if window is not None:       # the trajectory time the node's clock had lost to stalls by then
        ticks = [r.stamp for t in (R.TRAJ_SP, R.FOLD_SP) for r in R.read_topics(out / "bag", [t])[t]]
        if ticks:
            start = R.TrajectoryStart(start.t_s, start.pos_ned,
                                      R.trajectory_paused_s(model, messages, start, min(ticks)))
    shutil.copy(run_dir / "mission.yaml", out / "mission.yaml")
    if g.metrics:
        shutil.copy(run_dir / "metrics.json", out / "metrics.json")
    side = {
        "description": g.what,
        "command": " ".join(command),
        "controller": g.controller,
        "mission": "mission.yaml",
        "trajectory_start": start.to_dict(),
        "mission_start_s": round(mission_t0, 6),
        "window_s": None if window is None else [round(window[0], 6), round(window[1], 6)],
        "recorded": time.strftime("%Y-%m-%d"),
    }
    import yaml

    (out / "replay.yaml").write_text("# Written by tools/make_golden_bags.py: how the nodes were configured when\n"
                                     "# this bag was recorded (read by morpho bag replay).\n"
                                     + yaml.safe_dump(side, sort_keys=False))
    size = sum(p.stat().st_size for p in (out / "bag").iterdir())
    print(f"[{g.name}] {n} messages, {size / 1e6:.2f} MB -> {out.relative_to(REPO)}", flush=True)


def replay_all(names) -> int:
    """Replay every node on each golden bag; print each report and the residual table
    (largest error of each field over all bags, worst per-bag RMS). Returns 1 if any diverged."""
    from morpho_bringup import replay as R

    worst: dict = {}
    diverged = 0
    for name in names:
        for node in R.NODES:
            rep = R.replay_bag(DATA / name / "bag", node)
            print(f"[{name}] " + rep.summary(), flush=True)
            diverged += not rep.ok
            for (topic, fld), st in rep.fields.items():
                w = worst.setdefault((topic, fld), [0.0, "", 0.0, "", st.allowed_min])
                if st.max_error >= w[0]:
                    w[0], w[1] = st.max_error, name
                if st.rms >= w[2]:
                    w[2], w[3] = st.rms, name
    print(f"\nresidual over {len(names)} golden bags: {'field':40s} {'allowed':>9s} {'largest':>10s} (bag)"
          f"{'worst rms':>12s} (bag)")
    for (topic, fld), (mx, mx_bag, rms, rms_bag, allowed) in worst.items():
        print(f"  {topic + ' ' + fld:64s} {allowed:9.3g} {mx:10.3g} ({mx_bag}) {rms:10.3g} ({rms_bag})")
    return 1 if diverged else 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--only", nargs="+", choices=[g.name for g in GOLDEN], help="regenerate only these")
    ap.add_argument("--speed", type=float, default=1.0, help="upper bound on simulated seconds per wall second")
    ap.add_argument("--replay-only", action="store_true", help="fly nothing: replay the golden bags in test/data "
                    "and print the residuals")
    ap.add_argument("--seed", type=int, default=0, help="simulator noise seed")
    ap.add_argument("--work", type=Path, help="keep the full runs here (default: a temporary directory)")
    ap.add_argument("--reuse", action="store_true", help="with --work: crop the flights already there instead "
                    "of flying again (e.g. after a change of the cropping or of the side files)")
    args = ap.parse_args(argv)
    names = [g.name for g in GOLDEN if not args.only or g.name in args.only]
    if not args.replay_only:
        work = args.work or Path(tempfile.mkdtemp(prefix="morpho_golden_"))
        work.mkdir(parents=True, exist_ok=True)
        for g in GOLDEN:
            if g.name in names:
                make(g, work, args.speed, args.seed, args.reuse and args.work is not None)
        total = sum(p.stat().st_size for p in DATA.rglob("*") if p.is_file())
        print(f"test/data: {total / 1e6:.2f} MB in total")
        if args.work is None:
            shutil.rmtree(work, ignore_errors=True)
    return replay_all(names)


if __name__ == "__main__":
    sys.exit(main())
