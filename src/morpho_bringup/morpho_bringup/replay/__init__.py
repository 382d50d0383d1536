"""Rosbag replay regression tests: a node's recorded inputs through its logic, compared with
the outputs recorded in the same bag (docs/rosbags.md, "How it works").

* :func:`replay_bag` (``context``): the recorded inputs go, through the node's own message
  converters, into the pure core the node runs (``models``: the nodes' loops, builders and
  trajectory generator); ``align`` finds which side inputs each output saw, the
  estimator's poses and fold states, and the trajectory's start; ``compare`` holds the
  tolerances and the :class:`ReplayReport`.
* :func:`replay_dds` (``dds``): the real node as a process, fed the recorded inputs one
  triggering sample at a time. The package imports rclpy only there.
* ``params``: a node's parameters as it resolves them (its own specs < parameter file <
  overrides); ``topics``: the topics replayed. Bags are read with :mod:`morpho_bringup.bags`.
"""
from __future__ import annotations

from .topics import (  # noqa: F401
    ANGLE_FIELDS,
    ATT_SP,
    AXES,
    FOLD_SP,
    FOLD_STATE,
    IMU,
    MOCAP,
    MODULES,
    NODES,
    NODE_TOPICS,
    ODOM,
    PX4_STATUS,
    ROTATION_FIELDS,
    TRAJ_SP,
    TRAJ_STATUS,
    WRENCH,
)
from .compare import (  # noqa: F401
    Check,
    DEFAULT_TOLERANCES,
    FieldStats,
    ReplayReport,
    Tolerance,
    compare_output,
)
from ..bags import (  # noqa: F401
    Recorded,
    read_topics,
)
from .params import (  # noqa: F401
    node_parameters,
    node_setup,
    node_specs,
    parse_overrides,
)
from .models import (  # noqa: F401
    AttitudeModel,
    ControllerModel,
    EstimatorModel,
    PositionModel,
    TrajectoryModel,
    TrajectoryStart,
    controller_model,
)
from .align import (  # noqa: F401
    ControllerReplay,
    Step,
    infer_trajectory_start,
    replay_controller,
    replay_estimator,
    replay_trajectory,
    trajectory_paused_s,
)
from .context import (  # noqa: F401
    BagContext,
    replay_bag,
)
from .dds import (  # noqa: F401
    CLOCK_STEP_S,
    MAX_SILENT_STEPS,
    replay_dds,
)
