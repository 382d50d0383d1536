"""`morpho sim campaign`: a robustness campaign of randomized flights (issue 14 item 5).

N flights over the gap course and the paper's evaluations, each with a model mismatch
drawn from its seed (:mod:`morpho_sim.mismatch`), run on all local cores
(``concurrent.futures.ProcessPoolExecutor``) or on a Dask distributed cluster
(``--scheduler tcp://HOST:8786``); then the pass rate, the clearance distribution and the
worst flights, each reproducible by its seed (``--reproduce SEED``).

A flight is a pure function :func:`fly_one` of a :class:`FlightSpec` (course, seed,
ranges, duration, world, controller) to a small dict of plain numbers, so the same spec
gives the same numbers on any executor (tested: local pool and a Dask LocalCluster agree
bit for bit).

Pass criteria, per course (:data:`COURSES`):

* ``gap`` -- the narrow-gap course (config/missions/gap_course.yaml through
  config/worlds/gap_course.yaml, paper IV-E): the flight completes (no crash: no rotor
  disc inside a wall, no hard ground impact, no tilt beyond the plant's crash tilt) and
  its minimum rotor-disc-to-wall clearance stays > 0.
* ``hover`` -- paper IV-A, Fig. "hover RMSE histogram": P(xy error <= 0.1 m) is 0.90
  unfolded and 0.82 folded, so a flight passes with no crash and >= 0.82 of its samples
  within 0.1 m (the folded figure, the weaker of the two).
* ``perturbation`` -- paper IV-B: "mostly within 0.2 m" of the hover point in the fan and
  rod pushes; passes with no crash and more than half its samples within 0.2 m.
* ``figure8``, ``diamond``, ``morph`` -- the paper shows these tracks without a number; they
  are held to the hover criterion (no crash, >= 0.82 within 0.1 m).

Fixed-alpha scenarios fly one of their default fold angles, picked by the seed
(``alphas[seed % len(alphas)]``).
"""
from __future__ import annotations

import argparse
import csv
import functools
import json
import math
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from morpho_model.cli_args import int_in

from .mismatch import FACTORS, Ranges, draw, ranges_from_fields

#: Largest seed a campaign flies: numpy seeds are >= 0, and int32 keeps every derived seed exact.
MAX_SEED = 2**31 - 1

__all__ = ["Course", "COURSES", "FlightSpec", "CampaignConfig", "fly_one", "fly", "run_flights",
           "summarize", "format_table", "wilson_interval", "load_campaign_config",
           "write_outputs", "reproduce_command", "main", "build_parser"]

#: The paper's hover figure (IV-A): P(xy error <= 0.1 m) = 0.82 with the arms folded.
HOVER_FRAC_WITHIN_0_1M = 0.82
#: The paper's perturbation test (IV-B): "mostly" (a majority of samples) within 0.2 m.
PERTURBATION_FRAC_WITHIN_0_2M = 0.5
#: The margin config/missions/gap_course.yaml was planned with (`morpho plan --margin 0.06`):
#: a flight that keeps its planned clearance has a normalised margin of 1.
GAP_PLANNED_MARGIN_M = 0.06
#: Each flight first hovers this long at its start point, as the take-off and the hover
#: before the mission give a real flight (and `morpho run`): the integrators have trimmed the
#: drawn mismatch before the measured part begins.
WARMUP_S = 5.0


@dataclass(frozen=True)
class Course:
    name: str
    scenario: str              # morpho_sim.scenarios.SCENARIOS key
    criterion: str             # the pass criterion, for the report

    def judge(self, m: dict) -> tuple[bool, str, float]:
        """(passed, reason, margin) of a flight's metrics; margin > 0 passes, the
        smaller the closer to failing (m for the gap course, a fraction otherwise)."""
        if self.name == "gap":
            margin = float(m["min_clearance_m"])
            if m["crashed"]:
                return False, str(m["crash_reason"]), min(margin, 0.0)
            return (margin > 0.0, "ok" if margin > 0.0 else "touched a wall", margin)
        if self.name == "perturbation":
            key, need = "frac_within_0_2m", PERTURBATION_FRAC_WITHIN_0_2M
        else:
            key, need = "frac_within_0_1m", HOVER_FRAC_WITHIN_0_1M
        margin = float(m[key]) - need
        if m["crashed"]:
            return False, str(m["crash_reason"]), min(margin, -need)
        if margin < 0.0:
            return False, f"{key} {m[key]:.3f} < {need}", margin
        return True, "ok", margin


    def margin_scale(self) -> float:
        """What a margin of 1 means: the planned clearance (gap) or a perfect score (the
        fraction criteria: 1 - the fraction needed), so courses compare in one unit."""
        if self.name == "gap":
            return GAP_PLANNED_MARGIN_M
        return 1.0 - (PERTURBATION_FRAC_WITHIN_0_2M if self.name == "perturbation"
                      else HOVER_FRAC_WITHIN_0_1M)


COURSES = {
    "gap": Course("gap", "gap", "no crash and min rotor-to-wall clearance > 0 (IV-E)"),
    "hover": Course("hover", "hover", f"no crash, >= {HOVER_FRAC_WITHIN_0_1M} within 0.1 m (IV-A)"),
    "perturbation": Course("perturbation", "perturbation",
                           f"no crash, > {PERTURBATION_FRAC_WITHIN_0_2M} within 0.2 m (IV-B)"),
    "figure8": Course("figure8", "figure8", f"no crash, >= {HOVER_FRAC_WITHIN_0_1M} within 0.1 m"),
    "diamond": Course("diamond", "diamond", f"no crash, >= {HOVER_FRAC_WITHIN_0_1M} within 0.1 m"),
    "morph": Course("morph", "morph", f"no crash, >= {HOVER_FRAC_WITHIN_0_1M} within 0.1 m"),
}
#: ``--course evaluations``: the paper's section IV evaluations other than the gap.
EVALUATIONS = ("hover", "perturbation", "figure8", "diamond", "morph")


@dataclass(frozen=True)
class FlightSpec:
    """Everything one flight depends on (picklable; the flight is a pure function of it)."""

    course: str
    seed: int
    ranges: Ranges = Ranges()
    duration_s: float | None = None      # None: the mission's own duration
    world_path: str | None = None        # None: the course's own world
    controller: str = "adaptive"
    realistic: bool = False              # the mismatch on top of the paper's lab conditions


@dataclass(frozen=True)
class CampaignConfig:
    ranges: Ranges
    description: str = ""
    source: str = "<defaults>"


DEFAULT_CONFIG = "campaign/default.yaml"


def load_campaign_config(path) -> CampaignConfig:
    """A campaign file: ``description`` (optional) and ``ranges`` (see
    :mod:`morpho_sim.mismatch`; missing keys keep the issue's ranges). Every problem is one
    ConfigError naming file, field and value."""
    from morpho_model.config import Fields, load_yaml_mapping

    data = load_yaml_mapping(path)
    f = Fields(data, path)
    desc = f.string("description", "")
    if f.has("ranges"):
        ranges = ranges_from_fields(f.sub("ranges"))
    else:
        f.raw("ranges", None)            # still a known key: a typo's message must list it
        ranges = Ranges()
    f.finish()
    return CampaignConfig(ranges, desc, str(path))


# -- one flight ------------------------------------------------------------------------------

@functools.lru_cache(maxsize=1)
def _vehicle():
    from morpho_model.vehicle import load_vehicle

    return load_vehicle()


def fly(spec: FlightSpec):
    """Fly one randomized flight: (result dict, ScenarioRun or None on an error)."""
    from .scenarios import SCENARIOS, run_scenario

    if spec.course not in COURSES:
        raise ValueError(f"unknown course {spec.course!r}; known: {', '.join(COURSES)}")
    course = COURSES[spec.course]
    sc = SCENARIOS[course.scenario]
    mm = draw(spec.seed, spec.ranges)
    kw = mm.to_kwargs()
    alpha = float(sc.alphas[spec.seed % len(sc.alphas)]) if sc.alphas else None
    extra = {"world_path": spec.world_path} if spec.world_path is not None else {}
    if not spec.realistic:        # the lab conditions bring their own (10 s)
        extra["warmup_s"] = WARMUP_S
    out = {"course": spec.course, "seed": int(spec.seed), "alpha_rad": alpha,
           "controller": spec.controller, "realistic": bool(spec.realistic),
           "duration_arg_s": spec.duration_s,
           "world_path": spec.world_path, "mismatch": mm.to_dict(),
           "factors": mm.factors(spec.ranges)}
    t0 = time.thread_time()
    try:
        run = run_scenario(course.scenario, alpha, spec.controller, spec.seed, spec.duration_s,
                           vehicle=_vehicle(), plant_kwargs=kw["plant_kwargs"],
                           mocap_kwargs=kw["mocap_kwargs"], disturbances=kw["disturbances"],
                           realistic=bool(spec.realistic), **extra)
    except Exception as exc:          # a flight that cannot be flown is a failed flight, kept
        out.update(passed=False, crashed=False, reason=f"error: {type(exc).__name__}: {exc}",
                   margin=-math.inf, margin_norm=-math.inf, min_clearance_m=None,
                   cpu_s=time.thread_time() - t0)
        return out, None
    m = run.metrics()
    passed, reason, margin = course.judge({**m, "min_clearance_m": m.get("min_clearance_m", math.inf)})
    out.update(passed=bool(passed), crashed=bool(m["crashed"]), reason=reason, margin=float(margin),
               margin_norm=float(margin) / course.margin_scale(),
               min_clearance_m=m.get("min_clearance_m"),
               **{k: m[k] for k in ("rmse_xy_m", "rmse_z_m", "max_err_m", "frac_within_0_1m",
                                    "frac_within_0_2m", "max_tilt_deg", "motor_saturation_frac",
                                    "duration_s", "crash_time_s")},
               cpu_s=time.thread_time() - t0)
    return out, run


def fly_one(spec: FlightSpec) -> dict:
    """One flight's result dict (see :func:`fly`); what the executors run."""
    return fly(spec)[0]


#: result keys that depend on the machine (timing), left out of reproducibility checks
NON_DETERMINISTIC_KEYS = ("cpu_s",)


# -- executors -------------------------------------------------------------------------------

def run_flights(specs, *, workers: int | None = None, scheduler: str | None = None, client=None,
                progress: bool = True, on_result=None) -> list[dict]:
    """Fly every spec; results sorted by (course, seed).

    ``client`` (a distributed.Client) or ``scheduler`` (its address) runs them on a Dask
    cluster; otherwise ``workers`` local processes (default: all cores; 1: in this process).
    The progress bar is one tqdm line on stderr. ``on_result(result)`` is called as each
    flight lands (in completion order), e.g. to stream results to disk.
    """
    from tqdm import tqdm

    specs = list(specs)
    results = []
    bar = tqdm(total=len(specs), unit="flight", file=sys.stderr, disable=not progress,
               desc="campaign", dynamic_ncols=True)

    def done(r):
        results.append(r)
        if on_result is not None:
            on_result(r)
        bar.update(1)
        bar.set_postfix_str(f"failed {sum(not x['passed'] for x in results)}", refresh=False)

    try:
        if client is not None or scheduler is not None:
            from distributed import Client, as_completed

            own = client is None
            cl = Client(scheduler) if own else client
            try:
                futures = cl.map(fly_one, specs, key=[f"flight-{s.course}-{s.seed}" for s in specs],
                                 pure=False)
                for fut in as_completed(futures):
                    done(fut.result())
            finally:
                if own:
                    cl.close()
        else:
            n = workers if workers is not None else (os.cpu_count() or 1)
            if n <= 1:
                for s in specs:
                    done(fly_one(s))
            else:
                from concurrent.futures import ProcessPoolExecutor, as_completed

                with ProcessPoolExecutor(max_workers=min(n, len(specs)) or 1) as pool:
                    for fut in as_completed([pool.submit(fly_one, s) for s in specs]):
                        done(fut.result())
    finally:
        bar.close()
    return sorted(results, key=lambda r: (r["course"], r["seed"]))


# -- aggregation -----------------------------------------------------------------------------

def wilson_interval(k: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """Wilson score interval (Wilson 1927) of a pass rate k/n, 95 % by default: whether
    a campaign's pass rate supports the >= 99 % goal, not just its point estimate."""
    if n <= 0:
        return (0.0, 1.0)
    p = k / n
    den = 1.0 + z * z / n
    c = (p + z * z / (2 * n)) / den
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (max(0.0, c - h), min(1.0, c + h))


def _worst_key(r: dict):
    # failures first (crashes and errors before criterion misses), then the smallest
    # margin, normalised so that courses with different criteria compare
    return (bool(r["passed"]), not (r["crashed"] or r["reason"].startswith("error")), r["margin_norm"])


def summarize(results, *, goal: float = 0.99, n_worst: int = 5, reproduce=None) -> dict:
    """Pass rate (with its Wilson 95 % interval), per course, clearance percentiles, failure
    reasons, the biggest-factor correlations and the worst ``n_worst`` flights."""
    results = list(results)
    n = len(results)
    k = sum(bool(r["passed"]) for r in results)
    lo, hi = wilson_interval(k, n)
    by_course = {}
    for r in results:
        c = by_course.setdefault(r["course"], {"flights": 0, "passed": 0})
        c["flights"] += 1
        c["passed"] += bool(r["passed"])
    for c in by_course.values():
        c["pass_rate"] = c["passed"] / c["flights"]
    clear = np.array([r["min_clearance_m"] for r in results if r.get("min_clearance_m") is not None],
                     dtype=float)
    clear = clear[np.isfinite(clear)]
    pct = ({f"p{q:g}": float(np.percentile(clear, q)) for q in (0, 1, 5, 50, 95)}
           if clear.size else {})
    reasons = {}
    for r in results:
        if not r["passed"]:
            reasons[r["reason"]] = reasons.get(r["reason"], 0) + 1
    worst = sorted(results, key=_worst_key)[:n_worst]
    return {
        "flights": n, "passed": k, "pass_rate": k / n if n else 0.0, "pass_rate_wilson95": [lo, hi],
        "goal": goal, "goal_met": bool(n and k / n >= goal), "by_course": by_course,
        "min_clearance_m": pct, "failure_reasons": reasons,
        "factor_correlation": factor_correlation(results),
        "cpu_s_total": float(sum(r.get("cpu_s", 0.0) for r in results)),
        "worst": [{"course": r["course"], "seed": r["seed"], "passed": r["passed"],
                   "reason": r["reason"], "margin": r["margin"], "margin_norm": r["margin_norm"],
                   "min_clearance_m": r.get("min_clearance_m"), "max_err_m": r.get("max_err_m"),
                   "mismatch": r["mismatch"],
                   "reproduce": reproduce(r) if reproduce else None} for r in worst],
    }


def factor_correlation(results) -> dict:
    """Pearson correlation of each mismatch factor (fraction of its range) with the
    normalised margin, over the flights with a finite margin: which factors eat the margin
    most (negative r: the bigger the factor, the smaller the margin)."""
    rs = [r for r in results if math.isfinite(r["margin_norm"])]
    if len({r["seed"] for r in rs}) < 10:     # fewer distinct draws say nothing about a factor
        return {}
    y = np.array([r["margin_norm"] for r in rs])
    out = {}
    for f in FACTORS:
        x = np.array([r["factors"][f] for r in rs])
        out[f] = (float(np.corrcoef(x, y)[0, 1]) if np.std(x) > 0 and np.std(y) > 0 else 0.0)
    return dict(sorted(out.items(), key=lambda kv: -abs(kv[1])))


def _mismatch_short(m: dict) -> str:
    return (f"m x{m['mass_scale']:.3f} J x{m['inertia_scale']:.3f} "
            f"com {1000 * m['arm_com_offsets_m'][0]:+.0f}/{1000 * m['arm_com_offsets_m'][1]:+.0f} mm "
            f"kf {min(m['motor_constant_scale']):.2f}-{max(m['motor_constant_scale']):.2f} "
            f"tau {1000 * max(m['motor_time_constants_s']):.0f} ms "
            f"wind {math.hypot(m['wind_ned'][0], m['wind_ned'][1]):.1f} m/s "
            f"lat {1000 * m['mocap_latency_s']:.0f} ms")


def format_table(summary: dict) -> str:
    """The campaign's printed table."""
    lo, hi = summary["pass_rate_wilson95"]
    lines = [f"flights {summary['flights']}  passed {summary['passed']}  "
             f"pass rate {100 * summary['pass_rate']:.1f} % (95 % CI {100 * lo:.1f}-{100 * hi:.1f} %)  "
             f"goal {100 * summary['goal']:.0f} %: {'met' if summary['goal_met'] else 'NOT met'}"]
    lines.append(f"{'course':<13}{'flights':>8}{'passed':>8}{'rate':>9}   criterion")
    for name, c in summary["by_course"].items():
        lines.append(f"{name:<13}{c['flights']:>8}{c['passed']:>8}{100 * c['pass_rate']:>8.1f}%"
                     f"   {COURSES[name].criterion}")
    if summary["min_clearance_m"]:
        p = summary["min_clearance_m"]
        lines.append("min clearance (mm): " + "  ".join(f"{k} {1000 * v:.1f}" for k, v in p.items()))
    if summary["failure_reasons"]:
        lines.append("failures: " + "; ".join(f"{v} x {k}" for k, v in summary["failure_reasons"].items()))
    if summary["factor_correlation"]:
        lines.append("margin vs factor (Pearson r): " + "  ".join(
            f"{k} {v:+.2f}" for k, v in summary["factor_correlation"].items()))
    lines.append(f"worst {len(summary['worst'])}:")
    lines.append(f"  {'course':<13}{'seed':>6}  {'pass':<5}{'margin':>9}  reason / mismatch / reproduce")
    for w in summary["worst"]:
        unit = "mm" if w["course"] == "gap" else ""
        mg = (f"{1000 * w['margin']:.1f}{unit}" if unit and math.isfinite(w["margin"])
              else f"{w['margin']:.3f}")
        lines.append(f"  {w['course']:<13}{w['seed']:>6}  {'yes' if w['passed'] else 'NO':<5}{mg:>9}  "
                     f"{w['reason']}")
        lines.append(f"  {'':<34}{_mismatch_short(w['mismatch'])}")
        if w.get("reproduce"):
            lines.append(f"  {'':<34}{w['reproduce']}")
    return "\n".join(lines)


# -- outputs ---------------------------------------------------------------------------------

def _flat(r: dict) -> dict:
    m = r["mismatch"]
    keys = ("course", "seed", "alpha_rad", "controller", "realistic", "passed", "crashed", "reason",
            "margin", "margin_norm", "min_clearance_m", "rmse_xy_m", "rmse_z_m", "max_err_m",
            "frac_within_0_1m", "frac_within_0_2m", "max_tilt_deg", "motor_saturation_frac", "cpu_s")
    row = {k: r.get(k) for k in keys}
    row.update(mass_scale=m["mass_scale"], inertia_scale=m["inertia_scale"],
               com_upper_m=m["arm_com_offsets_m"][0], com_lower_m=m["arm_com_offsets_m"][1],
               **{f"kf{i}": v for i, v in enumerate(m["motor_constant_scale"])},
               **{f"tau{i}_s": v for i, v in enumerate(m["motor_time_constants_s"])},
               wind_n_mps=m["wind_ned"][0], wind_e_mps=m["wind_ned"][1],
               mocap_latency_s=m["mocap_latency_s"])
    return row


def _json_safe(x):
    if isinstance(x, float) and not math.isfinite(x):
        return None if math.isnan(x) else (1e300 if x > 0 else -1e300)
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_safe(v) for v in x]
    return x


def write_outputs(results, summary: dict, out_dir) -> dict:
    """results.jsonl, results.csv, summary.json and campaign.png into ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"jsonl": out / "results.jsonl", "csv": out / "results.csv",
             "summary": out / "summary.json", "plot": out / "campaign.png"}
    with open(paths["jsonl"], "w", encoding="utf-8") as fh:
        for r in results:
            fh.write(json.dumps(_json_safe(r)) + "\n")
    rows = [_flat(r) for r in results]
    with open(paths["csv"], "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]) if rows else ["course"])
        w.writeheader()
        w.writerows(rows)
    paths["summary"].write_text(json.dumps(_json_safe(summary), indent=2) + "\n", encoding="utf-8")
    plot_campaign(results, summary, paths["plot"])
    return {k: str(v) for k, v in paths.items()}


def plot_campaign(results, summary: dict, path) -> None:
    """Clearance (or margin) histogram, then the margin against each mismatch factor, the
    factors most correlated with the margin first; passes green, failures red."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fin = [r for r in results if math.isfinite(r["margin_norm"])]
    gap_only = bool(fin) and all(r["course"] == "gap" for r in fin)   # margins in m: plot mm
    fig, axes = plt.subplots(2, 4, figsize=(16, 7.5))
    axes = axes.ravel()
    clear = [r["min_clearance_m"] for r in results
             if r.get("min_clearance_m") is not None and math.isfinite(r["min_clearance_m"])]
    ax = axes[0]
    if clear:
        ax.hist(1000 * np.asarray(clear), bins=min(40, max(5, len(clear) // 4)), color="tab:blue")
        ax.axvline(0.0, color="tab:red", lw=1)
        ax.set_xlabel("min rotor-to-wall clearance (mm)")
    else:
        ax.hist([r["margin_norm"] for r in fin], bins=20)
        ax.set_xlabel("normalised margin to the pass criterion")
    ax.set_ylabel("flights")
    lo, hi = summary["pass_rate_wilson95"]
    ax.set_title(f"pass {summary['passed']}/{summary['flights']} "
                 f"({100 * summary['pass_rate']:.1f} %, CI {100 * lo:.1f}-{100 * hi:.1f})")
    order = list(summary["factor_correlation"]) or list(FACTORS)

    def y_of(r):
        return 1000 * r["margin"] if gap_only else r["margin_norm"]

    for ax, fname in zip(axes[1:], order):
        for ok, color in ((True, "tab:green"), (False, "tab:red")):
            sel = [r for r in fin if bool(r["passed"]) == ok]
            ax.scatter([r["factors"][fname] for r in sel], [y_of(r) for r in sel], s=10, c=color,
                       label="pass" if ok else "fail")
        rr = summary["factor_correlation"].get(fname)
        ax.set_title(f"{fname}" + (f"  r={rr:+.2f}" if rr is not None else ""))
        ax.set_xlabel("fraction of its range")
        ax.set_xlim(-0.02, 1.02)
    axes[1].set_ylabel("min clearance (mm)" if gap_only else "margin / its scale (1 = planned)")
    axes[1].legend(loc="best", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def reproduce_command(r: dict, config: str | None = None) -> str:
    """The exact command that flies this flight again (its duration and world from the
    result, the campaign file as given)."""
    duration_s, world = r.get("duration_arg_s"), r.get("world_path")
    cmd = f"morpho sim campaign --reproduce {r['seed']} --course {r['course']}"
    if r.get("controller", "adaptive") != "adaptive":
        cmd += f" --controller {r['controller']}"
    if r.get("realistic"):
        cmd += " --realistic"
    if config:
        cmd += f" --config {config}"
    if duration_s is not None:
        cmd += f" --duration {duration_s:g}"
    if world:
        cmd += f" --world {world}"
    return cmd


# -- CLI -------------------------------------------------------------------------------------

EPILOG = f"""courses and pass criteria:
{chr(10).join(f"  {c.name:<13} {c.criterion}" for c in COURSES.values())}
  evaluations   = {", ".join(EVALUATIONS)};  all = gap + evaluations

mismatch drawn per flight from its seed (config/campaign/default.yaml): mass +-10 %,
each arm's C.O.M. up to 2 cm, inertia +-20 %, motor constant +-10 % and time constant
20-60 ms per motor, gusts up to 3 m/s (Dryden, mean + 3 sigma), mocap latency 5-30 ms.

examples:
  morpho sim campaign -n 200 --out runs/campaign           # gap course on all cores
  morpho sim campaign -n 50 --course evaluations --workers 2
  morpho sim campaign -n 10000 --scheduler tcp://10.0.0.5:8786 --out runs/big
  morpho sim campaign --reproduce 137 --course gap --log seed137.csv

exit codes: 0 pass rate >= --goal (or the reproduced flight passed), 1 below it
(or it failed), 2 bad input.
"""


def build_parser() -> argparse.ArgumentParser:
    from morpho_control.attitude import CONTROLLERS

    p = argparse.ArgumentParser(
        prog="morpho sim campaign", formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Fly N randomized flights (model mismatch drawn from each flight's seed) over "
                    "the gap course and the paper's evaluations, locally or on a Dask cluster, "
                    "and report the pass rate, the clearance distribution and the worst flights.",
        epilog=EPILOG)
    p.add_argument("-n", "--flights", type=int_in(), default=100, metavar="N",
                   help="flights per course (default 100)")
    p.add_argument("--course", default="gap", metavar="NAME[,NAME]",
                   help=f"course(s): {', '.join(COURSES)}, evaluations or all (default gap)")
    p.add_argument("--first-seed", type=int_in(0, MAX_SEED), default=0, metavar="S",
                   help="seeds S .. S+N-1 are flown (default 0)")
    p.add_argument("--config", metavar="FILE",
                   help=f"campaign file with the mismatch ranges (default config/{DEFAULT_CONFIG})")
    p.add_argument("--controller", choices=CONTROLLERS, default="adaptive",
                   help="attitude law (default adaptive)")
    p.add_argument("--duration", type=float, metavar="S",
                   help="simulated seconds per flight (default: each mission's duration)")
    p.add_argument("--realistic", action="store_true",
                   help="draw the mismatch on top of the paper's lab conditions (morpho sim "
                        "--realistic: room turbulence, battery sag, rotor gyro, folded-prop wake, "
                        "10 s warm-up); the drawn knobs override the lab's; default: ideal vehicle")
    p.add_argument("--world", metavar="FILE", help="fly the gap course through this world file instead")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--workers", type=int_in(), metavar="N",
                   help=f"local worker processes (default all cores: {os.cpu_count()})")
    g.add_argument("--scheduler", metavar="ADDRESS",
                   help="run on a Dask distributed cluster, e.g. tcp://host:8786 (start one with "
                        "`dask scheduler` and `dask worker tcp://host:8786` on each machine)")
    p.add_argument("--out", metavar="DIR",
                   help="write results.jsonl, results.csv, summary.json and campaign.png into DIR")
    p.add_argument("--goal", type=float, default=0.99,
                   help="pass rate the campaign must reach for exit 0 (default 0.99)")
    p.add_argument("--worst", type=int_in(0, 10_000), default=5, metavar="K", help="worst flights listed (default 5)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON instead of the table")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--reproduce", type=int_in(0, MAX_SEED), metavar="SEED",
                   help="fly this one seed of --course in this process and print its result")
    p.add_argument("--log", metavar="OUT.csv", help="with --reproduce: write the flight's time series")
    p.add_argument("--summarize", metavar="RESULTS.jsonl", action="append", default=[],
                   help="fly nothing: aggregate results files of earlier campaigns (repeatable, "
                        "e.g. one per machine, or an interrupted run's results.partial.jsonl)")
    return p


def _fail(msg: str) -> int:
    print(f"morpho sim campaign: error: {msg}", file=sys.stderr)
    return 2


def _courses(text: str) -> list[str]:
    out = []
    for part in text.split(","):
        part = part.strip()
        names = (["gap", *EVALUATIONS] if part == "all" else list(EVALUATIONS) if part == "evaluations"
                 else [part])
        for nm in names:
            if nm not in COURSES:
                raise ValueError(f"--course {part!r}: unknown; known: {', '.join(COURSES)}, evaluations, all")
            if nm not in out:
                out.append(nm)
    return out


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:             # --help (0) or a usage error (2)
        return int(exc.code or 0)
    from morpho_model.config import ConfigError
    from morpho_model.paths import config_path

    try:
        courses = _courses(args.course)
    except ValueError as exc:
        return _fail(str(exc))
    if args.reproduce is None and not 1 <= args.flights <= 10_000_000:
        return _fail(f"--flights must be in [1, 10000000], got {args.flights}")
    if args.first_seed < 0 or (args.reproduce is not None and args.reproduce < 0):
        return _fail("seeds must be >= 0")
    if args.workers is not None and args.workers < 1:
        return _fail(f"--workers must be >= 1, got {args.workers}")
    if not (math.isfinite(args.goal) and 0.0 <= args.goal <= 1.0):
        return _fail(f"--goal must be in [0, 1], got {args.goal}")
    if args.duration is not None and not (math.isfinite(args.duration) and 0 < args.duration <= 3600):
        return _fail(f"--duration must be in (0, 3600] s, got {args.duration}")
    if args.log and args.reproduce is None:
        return _fail("--log needs --reproduce SEED")
    if args.first_seed + (args.flights if args.reproduce is None else 0) > MAX_SEED:
        return _fail(f"seeds must be <= {MAX_SEED}")
    from morpho_model.cli_args import check_output_dir, check_output_file

    try:                                  # before any flight: a bad --out failed after the campaign
        if args.out:
            check_output_dir(args.out, "--out")
        if args.log:
            check_output_file(args.log, "--log")
    except ConfigError as exc:
        return _fail(str(exc))
    cfg_path = args.config if args.config is not None else config_path(DEFAULT_CONFIG)
    try:
        cfg = load_campaign_config(cfg_path)
        if args.world is not None:
            if courses != ["gap"]:
                return _fail("--world applies to the gap course only (--course gap)")
            from .scenarios import load_world

            load_world(args.world)        # a bad world is one error here, not N failed flights
    except ConfigError as exc:
        return _fail(str(exc))
    except Exception as exc:
        if type(exc).__name__ in ("WorldError",):
            return _fail(str(exc))
        raise
    common = {"ranges": cfg.ranges, "duration_s": args.duration, "world_path": args.world,
              "controller": args.controller, "realistic": args.realistic}

    if args.summarize:
        try:
            results = _read_results(args.summarize)
        except ValueError as exc:
            return _fail(str(exc))
        return _report(args, cfg, results, wall=None, driver_cpu=None, executor="(summarized)")

    if args.reproduce is not None:
        if len(courses) != 1:
            return _fail("--reproduce flies one course: give exactly one --course")
        r, run = fly(FlightSpec(courses[0], args.reproduce, **common))
        if args.log and run is not None:
            Path(args.log).parent.mkdir(parents=True, exist_ok=True)
            run.result.to_csv(args.log)
        print(json.dumps(_json_safe(r), indent=2))
        return 0 if r["passed"] else 1

    specs = [FlightSpec(c, s, **common) for c in courses
             for s in range(args.first_seed, args.first_seed + args.flights)]
    t0, c0 = time.perf_counter(), time.process_time()
    stream = None
    if args.out:
        # each flight is appended as it lands, so an interrupted campaign keeps what it flew;
        # results.jsonl is rewritten sorted at the end
        Path(args.out).mkdir(parents=True, exist_ok=True)
        stream = open(Path(args.out) / "results.partial.jsonl", "w", encoding="utf-8")

    def on_result(r):
        if stream is not None:
            stream.write(json.dumps(_json_safe(r)) + "\n")
            stream.flush()

    try:
        results = run_flights(specs, workers=args.workers, scheduler=args.scheduler,
                              progress=not args.no_progress, on_result=on_result)
    except OSError as exc:                # e.g. no scheduler at that address
        return _fail(f"--scheduler {args.scheduler}: {exc}")
    finally:
        if stream is not None:
            stream.close()
    rc = _report(args, cfg, results, wall=time.perf_counter() - t0, driver_cpu=time.process_time() - c0,
                 executor=(f"dask {args.scheduler}" if args.scheduler else
                           f"local x{args.workers or os.cpu_count()}"))
    if args.out:
        (Path(args.out) / "results.partial.jsonl").unlink(missing_ok=True)
    return rc


def _read_results(paths) -> list[dict]:
    """Result lines of results files; the last line of a file may be cut (an interrupted
    run) and is skipped; a repeated (course, seed) keeps its first result."""
    seen, out = set(), []
    need = ("course", "seed", "passed", "crashed", "reason", "margin", "margin_norm", "mismatch", "factors")
    for path in paths:
        try:
            lines = Path(path).read_text(encoding="utf-8").splitlines()
        except OSError as exc:
            raise ValueError(f"--summarize {path}: cannot be read ({exc.strerror})") from None
        for i, line in enumerate(lines):
            try:
                r = json.loads(line)
            except json.JSONDecodeError:
                if i == len(lines) - 1:
                    continue
                raise ValueError(f"--summarize {path}: line {i + 1} is not JSON") from None
            missing = [k for k in need if not isinstance(r, dict) or k not in r]
            if missing:
                raise ValueError(f"--summarize {path}: line {i + 1} is no campaign result "
                                 f"(lacks {missing[0]!r})")
            if r["course"] not in COURSES:
                raise ValueError(f"--summarize {path}: line {i + 1}: unknown course {r['course']!r}")
            for k in ("margin", "margin_norm"):      # JSON has no infinity: _json_safe's stand-ins
                if r[k] is not None and abs(r[k]) >= 1e300:
                    r[k] = math.copysign(math.inf, r[k])
            key = (r["course"], r["seed"])
            if key not in seen:
                seen.add(key)
                out.append(r)
    if not out:
        raise ValueError(f"--summarize: no results in {', '.join(map(str, paths))}")
    return sorted(out, key=lambda r: (r["course"], r["seed"]))


def _report(args, cfg, results, *, wall, driver_cpu, executor) -> int:
    config_arg = args.config

    def rep(r):
        return reproduce_command(r, config_arg)

    summary = summarize(results, goal=args.goal, n_worst=args.worst, reproduce=rep)
    summary.update(wall_s=wall, driver_cpu_s=driver_cpu, executor=executor,
                   ranges=cfg.ranges.to_dict(), config=cfg.source)
    if args.out:
        summary["outputs"] = write_outputs(results, summary, args.out)
    if args.json:
        print(json.dumps(_json_safe(summary), indent=2))
    else:
        print(format_table(summary))
        if wall is not None:
            print(f"wall {wall:.1f} s, flight CPU {summary['cpu_s_total']:.1f} s ({executor})")
        else:
            print(f"flight CPU {summary['cpu_s_total']:.1f} s "
                  f"(summarized from {len(args.summarize)} file(s))")
        if args.out:
            print(f"outputs: {args.out}/ (results.jsonl, results.csv, summary.json, campaign.png)")
    return 0 if summary["goal_met"] else 1
