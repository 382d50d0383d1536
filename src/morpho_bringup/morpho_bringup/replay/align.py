"""Aligning a replay with the recording: which side inputs each output saw (the controllers),
which fold state and poses (the estimator), when the trajectory started."""
from __future__ import annotations

import copy
import itertools
import math
from dataclasses import dataclass

import numpy as np

from morpho_model.config import ConfigError

from .topics import FOLD_SP, FOLD_STATE, ODOM, TRAJ_SP, TRAJ_STATUS
from .compare import compare_output, ReplayReport, _score
from ..bags import Recorded
from .models import (ControllerModel, EstimatorModel, TrajectoryModel, TrajectoryStart, _decode_fold_sp,
                     _decode_traj_sp)


@dataclass
class _Stream:
    topic: str
    items: list
    stamps: np.ndarray
    pub_lo: np.ndarray        # earliest possible publication time (running max of stamps)
    seqs: np.ndarray          # place in the bag (receive order)
    records: list


def _stream(model: ControllerModel, topic: str, recs: list[Recorded]) -> _Stream:
    stamps = np.array([r.stamp for r in recs], float)
    pub_lo = np.maximum.accumulate(stamps) if len(stamps) else stamps
    seqs = np.array([r.seq for r in recs], np.int64)
    return _Stream(topic, [model.decode_input(topic, r.msg) for r in recs], stamps, pub_lo, seqs, recs)


@dataclass
class Step:
    """One triggering sample the replay fed: its index in the trigger stream, the newest side
    message of each side topic the node held (-1: none yet), the recorded output it is
    compared with (None: the bag has none) and whether the replay produced an output."""

    trigger: int
    used: tuple
    record: Recorded | None
    produced: bool


@dataclass
class ControllerReplay:
    """Result of a controller replay: the checks per compared output and every step fed."""

    checks: list                 # list[list[Check]] per compared output
    steps: list                  # list[Step], in order
    off_default: int
    integral0: np.ndarray | None
    unrecorded: int = 0          # samples without a recorded output, replayed
    dropped: int = 0             # samples without a recorded output the node never had


def _received_before(s: _Stream, seq: int) -> int:
    """How many messages of the stream the recorder had received before bag position ``seq``."""
    return int(np.searchsorted(s.seqs, seq, side="left"))


def _item_key(item):
    """A hashable key equal for identical decoded inputs (to try each distinct one once)."""
    if item is None or isinstance(item, (bool, int, float, str)):
        return item
    if isinstance(item, np.ndarray):
        return item.tobytes()
    if isinstance(item, (tuple, list)):
        return tuple(_item_key(x) for x in item)
    if hasattr(item, "__dict__"):
        return tuple(_item_key(x) for x in vars(item).values())
    return repr(item)


def _options(s: _Stream, held: int, default: int, t: float, window_s: float, lead_s: float) -> list[int]:
    """Candidate newest-message indices of one side topic for a sample stamped ``t``: the one
    held, the default, the one before it and the two after it in receive order, and those stamped in
    [t - window_s, t + lead_s]; never older than the one held. Of identical messages in a
    row only the newest is kept."""
    hi = int(np.searchsorted(s.pub_lo, t + lead_s + 1e-7, side="right"))
    lo = max(held, int(np.searchsorted(s.pub_lo, t - window_s, side="left")))
    # a node that processes the sample late has taken side messages the recorder got after it
    near = {i for i in range(default - 1, default + 3) if held <= i < len(s.items)}
    cands = sorted(set(range(lo, hi)) | {held, default} | near)
    out = []
    for i in cands:
        if i < 0:
            out.append(i)
            continue
        if out and out[-1] >= 0 and out[-1] == i - 1 and _item_key(s.items[i]) == _item_key(s.items[i - 1]) \
                and out[-1] not in (held, default):
            out[-1] = i
        else:
            out.append(i)
    return out


def _try(model: ControllerModel, core, streams, held, chosen, item):
    """A clone of ``core`` given the chosen side messages, then the triggering sample."""
    c = model.clone(core)
    for s, h, i in zip(streams, held, chosen):
        if i != h and i >= 0:
            model.feed(c, s.topic, s.items[i])
    return c, model.step(c, item)


class _Pairing:
    """Which recorded output answers which triggering sample: the output of the same stamp;
    of several samples sharing a stamp, in order (when the bag lacks some of their outputs,
    a sample takes the next one only if it reproduces it, or if there are as many outputs
    left as samples)."""

    def __init__(self, trigger: _Stream, outputs: list[Recorded], i0: int, i1: int):
        from collections import Counter, deque

        self.outs: dict[int, deque] = {}
        for r in outputs:
            self.outs.setdefault(r.stamp_ns, deque()).append(r)
        self.left = Counter(trigger.records[i].stamp_ns for i in range(i0, i1 + 1))

    def candidate(self, stamp_ns: int) -> tuple[Recorded | None, bool]:
        """(the next output of this stamp or None, whether the sample must take it)."""
        q = self.outs.get(stamp_ns)
        n = self.left[stamp_ns]
        self.left[stamp_ns] -= 1
        if not q:
            return None, False
        return q[0], len(q) >= n

    def take(self, stamp_ns: int) -> None:
        self.outs[stamp_ns].popleft()


def _trigger_range(trigger: _Stream, outputs: list[Recorded]) -> tuple[int, int] | None:
    """Indices of the first and last triggering samples whose stamp one of ``outputs`` has."""
    stamps = {r.stamp_ns for r in outputs}
    idx = [i for i, r in enumerate(trigger.records) if r.stamp_ns in stamps]
    return (idx[0], idx[-1]) if idx else None


def _search(model: ControllerModel, core, held, streams, trig: Recorded, item, rec: Recorded, tolerances,
            good: float):
    """The side-input alignment that best reproduces ``rec`` for the sample ``trig``, from the
    state (``core``, ``held``): (score, state after, checks, chosen indices, output, default)."""
    default = [max(_received_before(s, trig.seq) - 1, h) for s, h in zip(streams, held)]
    expected = model.decode_output(rec.msg)
    best_c, got = _try(model, core, streams, held, default, item)
    best_chk = compare_output(model.output_topic, rec.stamp, expected, got, tolerances)
    best_sc, best = _score(best_chk), list(default)
    if best_sc > good:
        options = [_options(s, h, d, trig.stamp, model.window_s, model.lead_s)
                   for s, h, d in zip(streams, held, default)]
        trials = sorted(itertools.product(*options),
                        key=lambda c: (sum(abs(a - b) for a, b in zip(c, default)), sum(c)))
        for trial in trials:
            if list(trial) == best:
                continue
            c, g = _try(model, core, streams, held, trial, item)
            chk = compare_output(model.output_topic, rec.stamp, expected, g, tolerances)
            sc = _score(chk)
            if sc < best_sc - 1e-9:
                best_sc, best_c, best_chk, best, got = sc, c, chk, list(trial), g
                if sc <= 1e-6:
                    break
    return best_sc, best_c, best_chk, best, got, default


def _run_controller(model: ControllerModel, trigger: _Stream, streams: list[_Stream], outputs: list[Recorded],
                    tolerances: dict, *, integral0=None, good: float = 0.05) -> ControllerReplay:
    """Replay every triggering sample from the first compared output's to the last one's,
    searching the side-input alignment of each output (module docstring).

    Per side topic the default is the newest message the recorder had received before the
    sample; when it reproduces the output within ``good`` of the tolerance it is taken.
    Otherwise every combination of the candidates (:func:`_options`) is tried, nearest the
    default first, and the best kept. Samples without a recorded output get the default;
    at the next recorded output, the harness also tries the hypothesis that the node never
    received them (its queue overflowed while it was busy, e.g. starting up) and keeps the
    one that reproduces the output better.
    """
    core = model.make()
    if integral0 is not None:
        model.set_integral(core, integral0)
    result = ControllerReplay([], [], 0, integral0)
    rng = _trigger_range(trigger, outputs)
    if rng is None:
        return result
    pairing = _Pairing(trigger, outputs, *rng)
    held = [-1] * len(streams)
    gap = None          # (state, held, steps so far) before the current run of samples without output
    for i in range(rng[0], rng[1] + 1):
        trig, item = trigger.records[i], trigger.items[i]
        rec, must = pairing.candidate(trig.stamp_ns)
        if item is None:               # non-finite: the node rejects it, nothing changes
            continue
        if rec is not None:
            best = _search(model, core, held, streams, trig, item, rec, tolerances, good) + (None,)
            if gap is not None:        # ... or the node never had the samples since the gap began
                alt = _search(model, gap[0], gap[1], streams, trig, item, rec, tolerances, good) + (gap,)
                if alt[0] < 0.9 * best[0] - 1e-6:      # clearly better: not numerical noise
                    best = alt
            sc, c, chk, chosen, got, default, skipped = best
            if must or sc <= 1.0:
                if skipped is not None:
                    result.dropped += len(result.steps) - skipped[2]
                    result.unrecorded -= len(result.steps) - skipped[2]
                    del result.steps[skipped[2]:]
                gap = None
                pairing.take(trig.stamp_ns)
                result.checks.append(chk)
                result.off_default += int(chosen != default)
                core, held = c, chosen         # the node's state after the sample
                result.steps.append(Step(i, tuple(chosen), rec, got is not None))
                continue
            # else: a sample sharing its stamp with the one whose output this is
        if gap is None:
            gap = (model.clone(core), list(held), len(result.steps))
        default = [max(_received_before(s, trig.seq) - 1, h) for s, h in zip(streams, held)]
        for s, h, d in zip(streams, held, default):
            if d != h and d >= 0:
                model.feed(core, s.topic, s.items[d])
        got = model.step(core, item)
        held = default
        result.unrecorded += 1
        result.steps.append(Step(i, tuple(default), None, got is not None))
    return result


def _estimate_integral(model: ControllerModel, trigger: _Stream, streams: list[_Stream],
                       outputs: list[Recorded], *, n: int):
    """Integral state at the first output, one estimate per output of the first ``n``.

    Replays from a zero integral with the default alignment; at each output the integral
    that would reproduce the recorded output, minus what the replay itself has integrated
    since the first output, estimates the initial one.
    """
    core = model.make()
    implied = []
    rng = _trigger_range(trigger, outputs)
    if rng is None:
        return implied
    pairing = _Pairing(trigger, outputs, *rng)
    held = [-1] * len(streams)
    for i in range(rng[0], rng[1] + 1):
        trig, item = trigger.records[i], trigger.items[i]
        rec, _ = pairing.candidate(trig.stamp_ns)
        if item is None:
            continue
        for j, s in enumerate(streams):
            k = _received_before(s, trig.seq) - 1
            if k > held[j]:
                model.feed(core, s.topic, s.items[k])
                held[j] = k
        if rec is not None:
            pairing.take(trig.stamp_ns)
            est = _implied_integral(model, core, item, model.decode_output(rec.msg))
            if est is not None:
                implied.append(est - model.get_integral(core))
        model.step(core, item)
        if len(implied) >= n:
            break
    return implied


def _implied_integral(model: ControllerModel, core, item, expected: dict):
    """The integral state (before this sample) that makes the output match ``expected``.

    The output field ``model.integral_field`` is affine in the integral (until a limit
    clips): three probes give the Jacobian, a least-squares solve the state.
    """
    f = model.integral_field
    base = model.clone(core)
    model.set_integral(base, np.zeros(3))
    y0 = model.step(base, item)
    if y0 is None:
        return None
    y0 = np.asarray(y0[f], float)
    delta = 1e-3 * model.integral_limit()
    J = np.zeros((3, 3))
    for i in range(3):
        probe = model.clone(core)
        e = np.zeros(3)
        e[i] = delta
        model.set_integral(probe, e)
        yi = model.step(probe, item)
        if yi is None:
            return None
        J[:, i] = (np.asarray(yi[f], float) - y0) / delta
    if np.linalg.matrix_rank(J, tol=1e-9) < 3:
        return None
    x, *_ = np.linalg.lstsq(J, np.asarray(expected[f], float) - y0, rcond=None)
    lim = model.integral_limit()
    return np.clip(x, -lim, lim)


def replay_controller(model: ControllerModel, messages: dict[str, list[Recorded]], tolerances: dict,
                      *, t_range=None, warm_start: bool = True, warm_start_ticks: int = 20,
                      report: ReplayReport) -> ControllerReplay:
    """Replay a position or attitude controller; fills ``report``; returns the steps fed."""
    trigger = _stream(model, model.trigger_topic, messages.get(model.trigger_topic, []))
    streams = [_stream(model, t, messages.get(t, [])) for t in model.side_topics]
    recs = messages.get(model.output_topic, [])
    by_topic = {s.topic: s for s in [trigger] + streams}
    # outputs computed from inputs the bag does not have (a recorder that subscribed late, a
    # recording started mid-flight) cannot be replayed: start once every input has appeared
    req = [by_topic[t] for t in model.required_inputs]
    t_inputs = (max(s.stamps[0] for s in req) + model.window_s) if all(len(s.stamps) for s in req) else math.inf
    outputs = [r for r in recs if r.stamp >= t_inputs and (t_range is None or t_range[0] <= r.stamp <= t_range[1])]
    if len(outputs) < len(recs) and t_inputs > (recs[0].stamp if recs else 0.0):
        report.notes.append(f"outputs before t = {t_inputs:.3f} s ({1e3 * model.window_s:.0f} ms after the first "
                            f"message of {', '.join(model.required_inputs)}) are not compared")
    integral0 = None
    if warm_start and outputs:
        implied = _estimate_integral(model, trigger, streams, outputs, n=warm_start_ticks)
        if implied:
            integral0 = np.median(np.array(implied), axis=0)
            report.notes.append("warm start: integral state at the first output inferred as "
                                + np.array2string(integral0, precision=4) + f" from {len(implied)} outputs")
    result = _run_controller(model, trigger, streams, outputs, tolerances, integral0=integral0)
    compared = len(result.checks)
    report.outputs[model.output_topic] = {"recorded": len(recs), "compared": compared,
                                          "skipped": len(recs) - compared, "missing": 0}
    if compared < len(outputs):
        report.notes.append(f"{len(outputs) - compared} outputs have no triggering sample of their stamp in the "
                            f"bag ({model.trigger_topic}): not compared")
    for chk in result.checks:
        report.add(chk)
    report.alignment = {"ticks": compared, "off_default": result.off_default, "unrecorded": result.unrecorded,
                        "dropped": result.dropped}
    return result


def _adopt_state(est, msg, pose_dt_s: float) -> None:
    """Give the filter the state a recorded odometry shows (the estimate at its pose's stamp):
    position, velocity, attitude, rates and the two variances; the position-velocity
    covariance, which the message does not carry, at the filter's steady-state correlation
    for samples ``pose_dt_s`` apart."""
    from morpho_model.frames import quat_xyzw_to_R
    from morpho_msgs_py import convert

    o = convert.odometry_from_msg(msg)
    P = np.array([[est.params.pos_noise_m ** 2, 0.0], [0.0, 1.0]])
    r2 = est.params.pos_noise_m ** 2
    for _ in range(200):                  # the covariance recursion of MocapEstimator.on_pose
        est.P = P
        Pp = est._predict_cov(pose_dt_s)
        k0, k1 = Pp[0, 0] / (Pp[0, 0] + r2), Pp[0, 1] / (Pp[0, 0] + r2)
        P = np.array([[(1 - k0) * Pp[0, 0], (1 - k0) * Pp[0, 1]], [(1 - k0) * Pp[0, 1], Pp[1, 1] - k1 * Pp[0, 1]]])
    rho = P[0, 1] / math.sqrt(P[0, 0] * P[1, 1])
    pv, vv = float(msg.pose.covariance[0]), float(msg.twist.covariance[0])
    est.P = np.array([[pv, rho * math.sqrt(pv * vv)], [rho * math.sqrt(pv * vv), vv]])
    est.pos, est.vel, est.omega = o.pos_ned.copy(), o.vel_ned.copy(), o.omega_frd.copy()
    est.R_body = quat_xyzw_to_R(o.quat_xyzw)


def replay_estimator(model: EstimatorModel, messages: dict[str, list[Recorded]], tolerances: dict, *,
                     t_range=None, warmup_s: float = 0.5, adopt_first: bool = True, lead_s: float = 0.03,
                     window_s: float = 0.06, report: ReplayReport) -> None:
    """Replay the state estimator: each odometry is the estimate at an accepted pose's stamp
    (or a watchdog prediction at its own stamp); the fold angle's alignment is searched
    among the fold states published in [t - ``window_s``, t + ``lead_s``] (a pose arrives
    after its stamp: the mocap latency). The filter starts at the pose of the first recorded
    odometry and, with ``adopt_first``, takes that odometry's state (:func:`_adopt_state`:
    the node had usually been filtering for a while before the bag shows it)."""
    mocap_topic = model.input_topics[0]
    poses = [(r.stamp, model.decode_pose(r.msg)) for r in messages.get(mocap_topic, [])]
    pose_ns = np.array([round(p[0] * 1e9) for p in poses], dtype=np.int64)
    folds = messages.get(FOLD_STATE, [])
    fold_items = [model.decode_fold(r.msg) for r in folds]
    fold_pub = np.maximum.accumulate(np.array([r.stamp for r in folds], float)) if folds else np.zeros(0)
    fold_seq = np.array([r.seq for r in folds], np.int64)
    recs = messages.get(ODOM, [])
    est = model.make()
    pp = pf = 0
    # start at the pose of the first recorded odometry: a node started during the recording
    # initialised its filter there (outputs in the warm-up cover one that ran before)
    t_first = recs[0].stamp if recs else math.inf
    if recs:
        first_ns = round(recs[0].stamp * 1e9)
        hits = np.nonzero(pose_ns == first_ns)[0]
        pp = int(hits[0]) if len(hits) else int(np.searchsorted(pose_ns, first_ns, side="right"))
    counts = {"recorded": len(recs), "compared": 0, "skipped": 0, "missing": 0}
    report.outputs[ODOM] = counts
    ticks = 0
    for r in recs:
        t = r.stamp
        expected = model.decode_output(r.msg)
        t_ns = round(t * 1e9)
        j = None
        hi_p = int(np.searchsorted(pose_ns, t_ns, side="right"))
        for cand in range(hi_p - 1, pp - 1, -1):
            if pose_ns[cand] == t_ns:
                j = cand
                break
        compare = t >= t_first + warmup_s and (t_range is None or t_range[0] <= t <= t_range[1])
        # Hypotheses, most natural first; a later one replaces the best only if it is better
        # by a margin (numerical noise must not steer the alignment). A watchdog tick can
        # coincide with a pose stamp, so the prediction is scored too; poses between the
        # last matched one and j were either rejected by the node (fed) or never reached it
        # (a full subscription queue after a burst: skipped); the fold state is the newest
        # the recorder had received before the pose, or one published around it.
        hyps = []
        if j is not None:
            hi_f = max(int(np.searchsorted(fold_pub, t + lead_s + 1e-7, side="right")), pf)
            lo_f = max(pf, int(np.searchsorted(fold_pub, t - window_s, side="left")))
            arrival = messages[mocap_topic][j].seq       # the recorder's receive order
            d_nf = min(max(int(np.searchsorted(fold_seq, arrival, side="left")), lo_f), hi_f)
            feeds = [range(pp, j + 1)] + ([range(j, j + 1)] if j > pp else [])
            for nf in sorted(range(lo_f, hi_f + 1), key=lambda n: (abs(n - d_nf), n)):
                hyps += [(nf, feed) for feed in feeds]
        hyps.insert(0 if (j is None or j != pp) else len(hyps), (None, None))
        warm = not compare and j is not None and not (adopt_first and ticks)
        if warm:
            # a filter not started from a recorded state: in the warm-up its transient dominates
            # the position and rate errors: a pose event with all poses fed, the fold state
            # chosen by the attitude alone
            hyps = [h for h in hyps if h[0] is not None and h[1] is feeds[0]]
        best = None
        for nf, feed in hyps:
            if nf is None:
                e = est.on_watchdog(r.clock_s)[0]
                got, c = (None if e is None else model.out_of(e)), est
            else:
                c = copy.deepcopy(est)
                for i in range(pf, nf):
                    if fold_items[i] is not None:
                        c.on_fold_state(fold_items[i])
                ok = False
                for i in feed:
                    if poses[i][1] is None:
                        c.on_non_finite()
                        continue
                    ok, _ = c.est.on_pose(*poses[i][1])
                got = model.out_of(c.est.estimate(t)) if ok else None
            chk = compare_output(ODOM, t, expected, got, tolerances)
            sc = _score([x for x in chk if x.field.startswith(("attitude", "<"))] if warm else chk)
            if best is None or sc < 0.999 * best[0] - 1e-3:
                best = (sc, nf, c, chk)
        _, nf, est, chk = best
        if nf is not None:
            if ticks == 0 and adopt_first:
                _adopt_state(est.est, r.msg, float(np.median(np.diff(pose_ns))) * 1e-9 if len(pose_ns) > 1 else 0.01)
                chk = compare_output(ODOM, t, expected, model.out_of(est.est.estimate(t)), tolerances)
            ticks += 1
            pp, pf = j + 1, nf
        if compare:
            report.add(chk)
            counts["compared"] += 1
        else:
            counts["skipped"] += 1
    report.alignment = {"ticks": ticks}
    if warmup_s > 0:
        report.notes.append(f"estimator warm-up: outputs in the first {warmup_s:.2f} s after the first odometry "
                            "are not compared (the filter forgets its initial state)")




def infer_trajectory_start(model: TrajectoryModel, messages: dict[str, list[Recorded]]) -> TrajectoryStart | None:
    """The start (time, odometry position) of the recorded trajectory, from the bag.

    The node starts in a callback (no tick), at ``t_start = status stamp - t_s`` of its first
    ``running`` status (t_s has 1 ms resolution); the take-off starts at the newest odometry
    it had then. The status gives the clock's time at the node's last tick before it, so the
    start lies up to one period before. Of the three odometry messages published from 0.5 s
    before to 20 ms after nearest to the first setpoint (the take-off starts at rest), the
    one whose trajectory matches the first 3 s of recorded setpoints best is taken, with
    t_start scanned in 1 ms steps over that range and refined
    by a bounded scalar fit (trajectory times from the node's MissionClock over the recorded
    ticks: a stall in the first seconds is flown late).
    None when the bag does not contain the start.
    """
    from scipy.optimize import minimize_scalar

    from morpho_msgs_py import convert
    from morpho_msgs_py.diagnostics import status_values

    sps = messages.get(TRAJ_SP, [])
    if not sps:
        return None
    t0 = None
    for r in messages.get(TRAJ_STATUS, []):
        v = status_values(r.msg)
        if v.get("state") == "running" and "t_s" in v:
            t0 = r.stamp - float(v["t_s"])
            break
    first = sps[0].stamp
    period = model.period_s
    if t0 is None or t0 > first + 1e-9:
        t0 = first - 0.5 * period
    if first - t0 > 2.0 * period + 0.05:
        return None                     # the bag starts after the trajectory did
    odo = messages.get(ODOM, [])
    pub = np.maximum.accumulate(np.array([r.stamp for r in odo], float)) if odo else np.zeros(0)
    hi = int(np.searchsorted(pub, t0 + 0.02, side="right"))
    lo = int(np.searchsorted(pub, t0 - 0.5, side="left"))
    if hi == 0:
        return None
    # the take-off starts at rest from the odometry position: the nearest to the first
    # setpoint are the candidates (the node can take long to plan: its odometry is older)
    p_first = _decode_traj_sp(sps[0].msg)["pos_ned"]
    cands = []
    for i in range(min(lo, hi - 1), hi):
        try:
            p = convert.odometry_from_msg(odo[i].msg).pos_ned
        except convert.NonFiniteMessage:
            continue
        cands.append((float(np.linalg.norm(p - p_first)), i, p))
    fit = [r for r in sps if r.stamp <= first + 3.0]
    ts = np.array([r.clock_s for r in fit])
    exp_p = np.array([_decode_traj_sp(r.msg)["pos_ned"] for r in fit])
    exp_v = np.array([_decode_traj_sp(r.msg)["vel_ned"] for r in fit])
    best = None
    # the status reports the clock's time at the node's last tick before it: t0 is the start
    # or up to one period after it (1 ms resolution)
    lo_b, hi_b = max(t0 - period - 0.002, first - 2.0 * period), min(t0 + 0.002, first)
    lo_b = min(lo_b, hi_b - period)      # a first setpoint up to 50 ms late: still a range to scan
    grid = np.linspace(lo_b, hi_b, max(3, int(round((hi_b - lo_b) / 0.001)) + 1))
    step = grid[1] - grid[0]
    for _, i, p in sorted(cands, key=lambda c: c[:2])[:3]:
        try:
            table = model.table(model.trajectory(p))
        except (ValueError, ConfigError):
            continue

        def cost(ts0, table=table):
            s = model.setpoints(table, model.mission_times(TrajectoryStart(ts0, tuple(p)), ts, True)[0])
            return float(np.sum((s["pos_ned"] - exp_p) ** 2) + 1e-2 * np.sum((s["vel_ned"] - exp_v) ** 2))

        costs = [cost(g) for g in grid]         # a scan (the cost has several minima), then a fit
        k = int(np.argmin(costs))
        res = minimize_scalar(cost, bounds=(max(lo_b, grid[k] - step), min(hi_b, grid[k] + step)),
                              method="bounded", options={"xatol": 1e-7})
        x, fun = (float(res.x), float(res.fun)) if res.fun < costs[k] else (float(grid[k]), costs[k])
        if best is None or fun < best[0]:
            best = (fun, TrajectoryStart(x, tuple(float(v) for v in p)))
    return None if best is None else best[1]


def _running_ticks(model: TrajectoryModel, messages, start: TrajectoryStart):
    """Stamps (ns -> s) of the ticks after the start: every tick that published a trajectory
    setpoint, and every fold setpoint tick from half a period after the start on."""
    traj_ns = {r.stamp_ns for r in messages.get(TRAJ_SP, [])}
    ticks = {}
    for topic in (TRAJ_SP, FOLD_SP):
        for r in messages.get(topic, []):
            if (r.stamp_ns in traj_ns and r.stamp >= start.t_s - 0.5 * model.period_s) \
                    or r.stamp >= start.t_s + 0.5 * model.period_s:
                ticks[r.stamp_ns] = r.clock_s          # the node's now, bit for bit
    return dict(sorted(ticks.items()))


def trajectory_paused_s(model: TrajectoryModel, messages, start: TrajectoryStart, t_first: float) -> float:
    """The trajectory time the node's clock had given up to stalls before ``t_first``, from a
    recording that contains the start (what a bag cropped at ``t_first`` needs to be told)."""
    ticks = [t for t in _running_ticks(model, messages, start).values() if t < t_first]
    if not ticks:
        return 0.0
    c = model.clock(start, ticks[0], True)
    for now in ticks:
        c.update(now)
    return c.paused_s


def replay_trajectory(model: TrajectoryModel, messages: dict[str, list[Recorded]], tolerances: dict, *,
                      start: TrajectoryStart | None, t_range=None, report: ReplayReport) -> TrajectoryStart | None:
    """Replay the trajectory generator's setpoint and fold setpoint streams."""
    if start is None:
        start = infer_trajectory_start(model, messages)
    if start is None:
        report.notes.append("the trajectory start is neither in the bag nor given: only the fold "
                            "setpoint before the start can be compared")
        tau_of, table = {}, None
    else:
        report.notes.append(f"trajectory start t = {start.t_s:.4f} s from pos_ned "
                            + np.array2string(np.asarray(start.pos_ned), precision=4)
                            + (f", {start.paused_s:.3f} s paused before the bag" if start.paused_s else ""))
        table = model.table(model.trajectory(start.pos_ned))
        ticks = _running_ticks(model, messages, start)
        all_stamps = [r.stamp for t in (TRAJ_SP, FOLD_SP) for r in messages.get(t, [])]
        contains_start = bool(all_stamps) and min(all_stamps) < start.t_s - 0.5 * model.period_s
        taus, jumps = model.mission_times(start, list(ticks.values()), contains_start)
        tau_of = dict(zip(ticks, taus))
        if jumps:
            report.notes.append(f"the node's clock jumped beyond max_clock_step_s {len(jumps)} times (first "
                                f"{jumps[0][1]:.3f} s at t = {jumps[0][0]:.3f} s): the trajectory paused, as the node's")
    for topic, decode in ((TRAJ_SP, _decode_traj_sp), (FOLD_SP, _decode_fold_sp)):
        recs = messages.get(topic, [])
        counts = {"recorded": len(recs), "compared": 0, "skipped": 0, "missing": 0}
        report.outputs[topic] = counts
        sel = [r for r in recs if t_range is None or t_range[0] <= r.stamp <= t_range[1]]
        counts["skipped"] = len(recs) - len(sel)
        running = [r for r in sel if r.stamp_ns in tau_of]
        pred = model.setpoints(table, [tau_of[r.stamp_ns] for r in running]) if running else None
        index = {id(r): n for n, r in enumerate(running)}
        for r in sel:
            expected = decode(r.msg)
            n = index.get(id(r))
            if n is not None:
                got = {k: pred[k][n] for k in expected}
            elif topic == TRAJ_SP:
                got = None                    # no setpoints before the start
            else:
                got = {"alpha_rad": model.alpha0, "alpha_rate_rad_s": 0.0}
            report.add(compare_output(topic, r.stamp, expected, got, tolerances))
            counts["compared"] += 1
    return start
