"""What a bag does not say (which mission, which controller) and the front door, replay_bag."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from morpho_model.config import ConfigError

from .topics import NODE_TOPICS, NODES, TRAJ_STATUS
from .compare import DEFAULT_TOLERANCES, ReplayReport
from ..bags import read_topics
from .params import node_setup
from .models import controller_model, EstimatorModel, TrajectoryModel, TrajectoryStart
from .align import replay_controller, replay_estimator, replay_trajectory


# --------------------------------------------------------------------------------------------
# the run context of a bag (which mission, which controller) and the front door
# --------------------------------------------------------------------------------------------

@dataclass
class BagContext:
    """What the bag does not say: how the nodes were configured when it was recorded.

    Read from ``replay.yaml`` next to the bag (golden bags) or from a ``morpho run``
    directory (``metrics.json`` + ``mission.yaml``); every field may be overridden.
    """

    mission_file: Path | None = None
    controller: str | None = None
    trajectory_start: TrajectoryStart | None = None
    window_s: tuple | None = None
    source: str = ""

    @classmethod
    def for_bag(cls, bag: str | Path) -> "BagContext":
        bag = Path(bag)
        run_dir = bag.parent
        side = run_dir / "replay.yaml"
        if side.is_file():
            from morpho_model.config import load_yaml_mapping

            d = load_yaml_mapping(side)
            st = d.get("trajectory_start")
            return cls(mission_file=(run_dir / d["mission"]) if d.get("mission") else None,
                       controller=d.get("controller"),
                       trajectory_start=TrajectoryStart(float(st["t_s"]), tuple(st["pos_ned"]),
                                                        float(st.get("paused_s", 0.0))) if st else None,
                       window_s=tuple(d["window_s"]) if d.get("window_s") else None, source=str(side))
        ctx = cls(source="")
        if (run_dir / "mission.yaml").is_file():
            ctx.mission_file = run_dir / "mission.yaml"
            ctx.source = str(run_dir)
        if (run_dir / "metrics.json").is_file():
            import json

            try:
                ctx.controller = json.loads((run_dir / "metrics.json").read_text()).get("controller")
            except ValueError:
                pass
        return ctx


def replay_bag(bag: str | Path, node: str, *, params_file=None, overrides: dict | None = None,
               mission_file=None, trajectory_start: TrajectoryStart | None = None,
               tolerances: dict | None = None, t_range=None, warm_start: bool = True,
               vehicle_file=None) -> ReplayReport:
    """Replay ``node``'s pure core on ``bag`` and compare; see the module docstring.

    ``overrides`` are node parameters (e.g. ``{"controller": "fixed", "gains.xy.kp": 5.0}``);
    without a ``controller`` override the attitude controller uses the bag's context.
    """
    if node not in NODES:
        raise ConfigError("<command line>", "--node", node, f"must be one of {list(NODES)}")
    ctx = BagContext.for_bag(bag)
    overrides = dict(overrides or {})
    if node == "attitude_controller" and "controller" not in overrides and ctx.controller:
        overrides["controller"] = ctx.controller
    vehicle, params = node_setup(node, params_file, overrides, vehicle_file)
    tol = dict(DEFAULT_TOLERANCES)
    tol.update(tolerances or {})
    report = ReplayReport(node, str(bag), "core")
    inputs, outputs = NODE_TOPICS[node]
    topics = set(inputs) | set(outputs)
    if node == "state_estimator":
        topics.add(params["mocap_topic"])
    if node == "trajectory_generator":
        topics.add(TRAJ_STATUS)
    messages = read_topics(bag, sorted(topics))
    if node in ("position_controller", "attitude_controller"):
        if node == "attitude_controller":
            report.notes.append(f"attitude law: {params['controller']}")
        replay_controller(controller_model(node, vehicle, params), messages, tol, t_range=t_range,
                          warm_start=warm_start, report=report)
    elif node == "state_estimator":
        replay_estimator(EstimatorModel(params), messages, tol, t_range=t_range,
                         warmup_s=0.5 if warm_start else 0.0, adopt_first=warm_start, report=report)
    else:
        from morpho_trajectory.mission import load_mission

        mfile = mission_file or params.get("mission_file") or ctx.mission_file
        if not mfile:
            raise ConfigError("<command line>", "--mission", None,
                              "the trajectory generator replay needs the mission file it flew "
                              "(not in the bag; a morpho run directory has mission.yaml)")
        model = TrajectoryModel(vehicle, load_mission(mfile), params)
        replay_trajectory(model, messages, tol, start=trajectory_start or ctx.trajectory_start,
                          t_range=t_range, report=report)
    return report
