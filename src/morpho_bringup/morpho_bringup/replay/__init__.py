"""Rosbag replay regression tests: a node's recorded inputs through its logic, compared with
the outputs recorded in the same bag.

Two drivers share one comparison (:func:`compare_output`, per-topic and per-field
:class:`Tolerance`, a :class:`ReplayReport` with the first divergence and a summary):

* **pure core** (:func:`replay_bag`): the recorded inputs go into the functional core the node
  runs -- :class:`~morpho_control.loops.PositionLoop` and :class:`~morpho_control.loops.AttitudeLoop`
  (adaptive | fixed | allocation) built by the nodes' own builders
  (:mod:`morpho_control.params`), :class:`~morpho_control.estimator.MocapEstimator`, the
  trajectory generator's take-off, :class:`~morpho_trajectory.table.SetpointTable` and
  :class:`~morpho_trajectory.takeoff.MissionClock` -- through the node's own message
  converters (:mod:`morpho_msgs_py.convert`, which read the rosbags-deserialised messages as
  they read rclpy's);
* **DDS** (:func:`replay_dds`): the real node runs as a process. It computes on arrival, so
  the harness publishes, per triggering sample, the side inputs the pure replay matched to
  it, waits until the node has acknowledged them, publishes the sample and waits for the
  answer (the bag's CDR bytes, never re-encoded). ``/clock`` only drives the node's
  watchdog timers. This module does not import rclpy at load time; only :func:`replay_dds` does.

**Parameters** (:func:`node_parameters`): defaults, ranges and choices come from the node's
own parameter specs (:mod:`morpho_control.params`, :mod:`morpho_trajectory.generator`) and
are resolved and validated by
:func:`morpho_msgs_py.param_spec.resolve`: defaults < parameter file < overrides.

**Matching outputs to inputs.** The position and attitude controllers answer every sample of
their trigger topic (odometry, IMU) with one output stamped with the sample's stamp, so each
recorded output is paired with the recorded sample of the same stamp (samples that share a
stamp are paired in order). What is not recorded is which *side* inputs (trajectory or
attitude setpoint, fold state, PX4 armed status) the node held when the sample came. The
default guess is the newest of each that the recorder had received before the sample (the
bag's order: recorder and node subscribe to the same publishers); unless that reproduces
the output (within 5 % of the tolerance), the harness searches the side messages stamped in
[t - ``window_s``, t + ``lead_s``] around the sample's stamp t and the default's neighbours in
receive order (a node that answers a sample late holds newer ones), never older than the one
already held. Side inputs are fed with their header stamps, as the nodes do. A sample whose
output the bag lacks is replayed with the default guess and not compared (the recorder
missed the output: the sample advanced the node's integrators all the same), unless the
next output is reproduced better by the node never having had it (its queue overflowed
while it was busy, e.g. starting up). A behaviour change (a gain, a law, a limit) changes
the output for every candidate, so it still diverges; what the search absorbs is only
*which* recorded message the node had seen. The estimator's outputs are paired with the
pose of the same stamp or taken as watchdog predictions (:func:`replay_estimator`); the
trajectory generator's with its timer ticks (the stamps), its clock replayed tick by tick.

**Unknown initial state.** A bag that starts mid-flight does not show the integrators'
values. With ``warm_start`` (default) the harness infers the integral state of the position
and attitude loops from the first ``warm_start_ticks`` outputs (the output is affine in the
integral: a numeric Jacobian and a median over the outputs) and then replays everything from
the first output with it -- predicting, not tracking. The estimator starts from the state
its first recorded odometry shows (position, velocity, attitude, rates, variances); outputs
in its first 0.5 s are not compared (what the bag cannot show, e.g. outlier counts).
The trajectory generator needs its start (time and odometry position at the start, which
shape the take-off segment, and the trajectory time lost to stalls before the bag begins):
inferred from the bag when it contains the start, else given (:class:`TrajectoryStart`, e.g.
from a golden bag's ``replay.yaml``).

The package, by job: ``topics``, ``compare``, ``bags``, ``params``, ``models``, ``align``, ``context``, ``dds``.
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
