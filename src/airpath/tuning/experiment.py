"""The study's calibration experiment (its Section IV) on the closed loop: fuel steps up and
down from the nominal fuel at a region's representative points, with the Case II plant, the
MPC of one model and the feed-forward and set-point maps; metrics against the desired G(z).

Any controller with the harness protocol can be calibrated the same way (``make_controller``),
which is how the PI baseline gets the same procedure and specification as the MPC. The
stability certificate of a candidate is airpath.tuning.stability; one (controller family,
region) run from loaded inputs to its table row is airpath.tuning.pair.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pandas as pd

from airpath.closed_loop import run_closed_loop, start_state, step_trajectory
from airpath.control.base import Controller, FeedForwardOnly
from airpath.engine.params import EngineParams
from airpath.engine.steady_state import equilibrium
from airpath.engine.torque import OperatingMaps, cycle_window
from airpath.metrics import StepMetrics, step_metrics_from_table
from airpath.mpc import MPCWeights
from airpath.regions import OperatingPoint
from airpath.tuning.config import StepExperiment, TipInOut, TuningConfig
from airpath.tuning.cycle_score import (
    choose_windows,
    cycle_score,
    limit_runs,
    tracking_activity,
    travel_reference,
    window_stats,
)
from airpath.tuning.objective import OUTPUTS, Evaluation, TuningSpec
from airpath.tuning.response import DesiredResponse
from airpath.tuning.search import TuningResult, tune_weights
from airpath.tuning.stability import UnstableLoop, closed_loop_radius, stability_margin

# The fuel steps up and down (airpath.study.CASES are the plant cases I and II).
STEP_DIRECTIONS = ("rise", "fall")
# The order of the searched values in the optimiser's vector (and of the weights' columns): fixed
# here, never the config's key order, so the same values in any order tune alike.
MPC_SEARCH_NAMES = ("q_p_im", "x_egr_priority", "r_egr", "r_vgt")
# The normalized MPC search: q_p_im fixed at 1 / p_im_scale^2 (the cost is invariant to a common
# factor of its weights but for the slack), the other three relative to it.
MPC_NORMALIZED_NAMES = ("x_egr_priority", "r_egr", "r_vgt")
PI_SEARCH_NAMES = ("kp_vgt", "ki_vgt", "kp_egr", "ki_egr")
LIMIT_T90_FACTOR = 1.25   # "within 25 % of the limit's t90"


def search_order(names) -> tuple[str, ...]:
    """``names`` (e.g. the keys of a start_log10 mapping) in the fixed order of the MPC or PI
    search when they are exactly its names, else sorted."""
    names = tuple(names)
    for known in (MPC_SEARCH_NAMES, MPC_NORMALIZED_NAMES, PI_SEARCH_NAMES):
        if sorted(names) == sorted(known):
            return known
    return tuple(sorted(names))


@dataclass
class StepCase:
    point: OperatingPoint
    case: str
    traj: pd.DataFrame
    x0: np.ndarray


def feedforward_equilibrium(params: EngineParams, maps: OperatingMaps, speed_rpm: float,
                            fuel_mm3: float) -> np.ndarray | None:
    """The plant's state (NX,) at the equilibrium the feed-forward holds at (speed, fuel);
    None for a black-box plant (no state vector: its runs start at that operating point)."""
    if getattr(params, "black_box", False):
        return None
    look = maps.lookup(speed_rpm, fuel_mm3)
    return equilibrium(params, speed_rpm, fuel_mm3, float(look["u_egr_pct"]),
                       float(look["u_vgt_pct"])).x


def tip_in_out_steps(params: EngineParams, maps: OperatingMaps, speed_rpm: float,
                     fuel_low_mm3: float, fuel_high_mm3: float, t_before_s: float,
                     t_after_s: float, dt_s: float
                     ) -> list[tuple[str, float, pd.DataFrame, np.ndarray]]:
    """The tip-in (low -> high fuel) and tip-out (high -> low) at constant speed (config
    closed_loop.tip_in_out): (direction, starting fuel [mm^3], trajectory, starting state)."""
    out = []
    for direction, (f0, f1) in (("tip_in", (fuel_low_mm3, fuel_high_mm3)),
                                ("tip_out", (fuel_high_mm3, fuel_low_mm3))):
        traj = step_trajectory(maps, speed_rpm, f0, f1, t_before_s, t_after_s, dt_s)
        out.append((direction, float(f0), traj,
                    feedforward_equilibrium(params, maps, speed_rpm, f0)))
    return out


def tip_in_out_runs(params: EngineParams, steps, controllers: dict[str, Callable[[], Controller]],
                    dt_s: float, substeps: int, desired: dict[str, DesiredResponse]
                    ) -> tuple[pd.DataFrame, dict]:
    """Closed loops of every controller over every step of ``tip_in_out_steps``:
    ``controllers`` name -> a function building a fresh controller. Returns (runs, metrics):
    runs the closed-loop rows with columns controller and direction first (controller-major
    order), metrics {(name, direction): step_response_metrics}."""
    runs, metrics = [], {}
    for name, make in controllers.items():
        for direction, _, traj, x0 in steps:
            df = run_closed_loop(params, traj, make(), dt_s, substeps, x0=x0)
            metrics[(name, direction)] = step_response_metrics(df, desired)
            df.insert(0, "direction", direction)
            df.insert(0, "controller", name)
            runs.append(df)
    return pd.concat(runs, ignore_index=True), metrics


def tip_in_out_experiment(params: EngineParams, maps: OperatingMaps, tip: TipInOut,
                          desired_cfg: dict, controllers: dict[str, Callable[[], Controller]],
                          dt_s: float, substeps: int) -> tuple[pd.DataFrame, dict]:
    """The tip-in/out of ``tip`` for every controller (name -> a function building a fresh
    one), scored against the desired responses of ``desired_cfg`` ({output: {tau_s,
    overshoot_pct}}): `tip_in_out_runs`' (runs, metrics)."""
    steps = tip_in_out_steps(params, maps, tip.speed_rpm, tip.fuel_low_mm3, tip.fuel_high_mm3,
                             tip.t_before_s, tip.t_after_s, dt_s)
    return tip_in_out_runs(params, steps, controllers, dt_s, substeps,
                           desired_responses(desired_cfg, dt_s))


def step_cases(params: EngineParams, maps: OperatingMaps, points: list[OperatingPoint],
               exp: StepExperiment, dt_s: float) -> list[StepCase]:
    """The trajectories (and starting equilibria) of every (point, rise/fall) step."""
    f_lo, f_hi = maps.fuel_grid_mm3[0], maps.fuel_grid_mm3[-1]
    out = []
    for pt in points:
        x0 = feedforward_equilibrium(params, maps, pt.speed_rpm, pt.fuel_mm3)
        for case, sign in (("rise", 1.0), ("fall", -1.0)):
            f1 = float(np.clip(pt.fuel_mm3 + sign * exp.fuel_step_mm3, f_lo, f_hi))
            traj = step_trajectory(maps, pt.speed_rpm, pt.fuel_mm3, f1, exp.t_before_s,
                                   exp.t_after_s, dt_s)
            out.append(StepCase(pt, case, traj, x0))
    return out


def step_response_metrics(df: pd.DataFrame, desired: dict[str, DesiredResponse],
                          min_step: dict[str, float] | None = None) -> dict[str, StepMetrics]:
    """Response time, overshoot, steady-state and tracking errors of both outputs. A target
    change smaller than ``min_step[output]`` is a zero step (its metrics are NaN and the search
    skips it): the overshoot of a 0.005 bar step is noise, not a calibration target."""
    min_step = min_step or {}
    return {o: step_metrics_from_table(df, o, desired[o], t_step_s=0.0,
                                       min_step=min_step.get(o)) for o in OUTPUTS}


def make_evaluate(params: EngineParams, cases: list[StepCase],
                  make_controller: Callable[[dict[str, float]], Controller],
                  desired: dict[str, DesiredResponse], dt_s: float, substeps: int,
                  min_step: dict[str, float] | None = None, linearizations=(),
                  radius_margin: float = 1.0, cycle_windows=(), cycle_cfg=None,
                  x_bounds=(None, None)):
    """evaluate(weights) for airpath.tuning.tune_weights: one closed-loop run per case; returns
    [{output: {case: StepMetrics}} per point], the layout the search expects, or with cycle
    windows (airpath.tuning.cycle_score, their ``reference`` run of feed-forward only set) an
    airpath.tuning.Evaluation with the windows' CycleScore. With plant linearizations, weights
    whose certified radius is >= radius_margin raise UnstableLoop before any simulation (the
    search penalises them)."""

    ff_stats = travel_ref = None
    if cycle_windows:
        ff_stats = window_stats([w.reference for w in cycle_windows], list(cycle_windows),
                                *x_bounds, dt_s=dt_s)
        travel_ref = travel_reference(list(cycle_windows), ff_stats, dt_s)

    def evaluate(weights: dict[str, float]):
        if linearizations:
            rho = closed_loop_radius(make_controller(weights), linearizations)
            if not rho < radius_margin:
                raise UnstableLoop(f"closed-loop spectral radius {rho:.5f} >= {radius_margin}",
                                   rho - radius_margin if np.isfinite(rho) else 1.0)
        per_point: dict[tuple, dict] = {}
        for c in cases:
            df = run_closed_loop(params, c.traj, make_controller(weights), dt_s, substeps,
                                 x0=c.x0)
            m = step_response_metrics(df, desired, min_step)
            slot = per_point.setdefault((c.point.i_speed, c.point.j_fuel),
                                        {o: {} for o in OUTPUTS})
            for o in OUTPUTS:
                slot[o][c.case] = m[o]
        steps = list(per_point.values())
        if not cycle_windows:
            return steps
        runs = [run_closed_loop(params, w.traj, make_controller(weights), dt_s, substeps,
                                x0=w.x0) for w in cycle_windows]
        stats = window_stats(runs, list(cycle_windows), *x_bounds, dt_s=dt_s)
        return Evaluation(steps, cycle_score(stats, ff_stats, cycle_cfg, travel_ref))

    return evaluate


def prepare_cycle_windows(params: EngineParams, traj: pd.DataFrame, region_of_sample,
                          region: int, cycle_cfg, dt_s: float, substeps: int,
                          limit: pd.DataFrame | None = None) -> list:
    """The region's windows of the cycle segment (airpath.tuning.cycle_score.choose_windows),
    each with feed-forward only's run over it as its reference and, given the causal limit's
    trajectory over the segment (``limit``), that limit's rows as its travel reference."""

    # Feed-forward only over the segment (cheap): the windows go where it tracks worst.
    seg = cycle_window(traj, cycle_cfg.segment_s)
    ff = run_closed_loop(params, seg, FeedForwardOnly(), dt_s, substeps)
    activity = np.zeros(len(traj))
    i0 = int(np.searchsorted(traj["t_s"].to_numpy(float), float(seg["t_s"].iloc[0]) - 1e-9))
    activity[i0:i0 + len(seg)] = tracking_activity(ff)
    windows = choose_windows(traj, region_of_sample, region, cycle_cfg, activity=activity)
    for w in windows:
        w.x0 = start_state(params, w.traj)   # once: each candidate's run starts there
        w.reference = run_closed_loop(params, w.traj, FeedForwardOnly(), dt_s, substeps,
                                      x0=w.x0)
    if limit is not None:
        limit_runs(windows, limit)
    return windows


def limits_at(limits: pd.DataFrame, speed_rpm: float, fuel_mm3: float) -> pd.DataFrame:
    """The rows of a response-limits table (speed_rpm, fuel_mm3, ...) at one operating point."""
    return limits[np.isclose(limits["speed_rpm"], speed_rpm)
                  & np.isclose(limits["fuel_mm3"], fuel_mm3)]


def limit_t90_targets(limits: pd.DataFrame | None, points: list[OperatingPoint],
                      t90_max_s: dict[str, float], factor: float = LIMIT_T90_FACTOR
                      ) -> dict[tuple[str, str, int], float]:
    """The t90 target of each step where the plant's response limit (the response_limits
    table: speed_rpm, fuel_mm3, case, output, t90_eff_s) shows the spec's cannot be reached:
    {(output, case, point index): factor * the limit's effective t90} where that exceeds the
    spec's t90_max_s[output]. The effective t90 grades a response that never settles beyond
    90 % by how far it got (airpath.tuning.search), so a limit that does not reach 90 % still
    gives a finite target."""
    out: dict[tuple[str, str, int], float] = {}
    if limits is None or limits.empty:
        return out
    for p_i, pt in enumerate(points):
        for r in limits_at(limits, pt.speed_rpm, pt.fuel_mm3).itertuples():
            t_lim = float(r.t90_eff_s)
            if np.isfinite(t_lim) and factor * t_lim > float(t90_max_s[r.output]):
                out[(str(r.output), str(r.case), p_i)] = factor * t_lim
    return out


def mpc_weights(search_values: dict[str, float], x_egr_scale: float,
                p_im_scale_bar: float = 0.1):
    """MPCWeights from the calibration's search parameters: q_p_im [1/bar^2] (searched, or
    fixed at 1 / p_im_scale_bar^2 in the normalized search), the EGR-rate priority (q_x_egr =
    q_p_im * priority * x_egr_scale^2: at priority 1 an x_egr error of 1/x_egr_scale weighs
    like 1 bar of p_im) and the move weights r_egr, r_vgt [1/%^2]. With q_p_im fixed, r is the
    move weight relative to a p_im error of p_im_scale_bar: a move of 1 % per sample costs like
    r times that error. Searching the priority within bounds, rather than q_x_egr freely, keeps
    both outputs in the cost."""

    q = float(search_values.get("q_p_im", 1.0 / float(p_im_scale_bar) ** 2))
    return MPCWeights(q_p_im=q, q_x_egr=q * float(search_values["x_egr_priority"])
                      * float(x_egr_scale) ** 2, r_egr=float(search_values["r_egr"]),
                      r_vgt=float(search_values["r_vgt"]))


def desired_responses(desired_cfg: dict, dt_s: float) -> dict[str, DesiredResponse]:
    """G(z) of each output from the config's {output: {tau_s, overshoot_pct}}."""
    return {o: DesiredResponse(v["tau_s"], v["overshoot_pct"], dt_s)
            for o, v in desired_cfg.items()}


def tuning_spec(tuning: TuningConfig, t90_max_by_step=None):
    """The TuningSpec of the config's tuning.spec (optionally with per-step t90 targets)."""

    return TuningSpec(t90_max_s=dict(tuning.need("t90_max_s")),
                      overshoot_max_pct=dict(tuning.need("overshoot_max_pct")),
                      t90_max_by_step=t90_max_by_step or None,
                      step_violation_weight=tuning.step_violation_weight)


def tune_region(params: EngineParams, maps: OperatingMaps, points: list[OperatingPoint],
                make_controller: Callable[[dict[str, float]], Controller],
                tuning: TuningConfig, start_log10: dict[str, float],
                bounds_log10: dict[str, tuple[float, float]], dt_s: float, substeps: int,
                log=None, label: str = "", linearizations=(), limits: pd.DataFrame | None = None,
                cycle_windows=(), cycle_cfg=None, x_bounds=(None, None)) -> TuningResult:
    """The study's calibration at one region's representative points, automated: fuel steps up
    and down, metrics against G(z), the specification of tuning.spec (its t90 relaxed to
    1.25 x the plant's response limit where ``limits`` shows 2 s cannot be reached), cycle
    windows scored against feed-forward only (`prepare_cycle_windows`,
    airpath.tuning.cycle_score) and the search of airpath.tuning.tune_weights over the
    parameters named in ``start_log10``. With plant linearizations (`plant_linearizations`,
    e.g. at every grid point of the region), weights whose loop around any of them has a
    spectral radius at or above ``stability_margin(tuning.slowest_mode_s)`` are rejected."""

    desired = desired_responses(tuning.need("desired"), dt_s)
    spec = tuning_spec(tuning, limit_t90_targets(limits, points, tuning.need("t90_max_s")))
    cases = step_cases(params, maps, points, tuning.need("step"), dt_s)
    margin = 1.0
    if linearizations:
        margin = stability_margin(tuning.need("slowest_mode_s"), dt_s)
    evaluate = make_evaluate(params, cases, make_controller, desired, dt_s, substeps,
                             min_step=tuning.min_step, linearizations=linearizations,
                             radius_margin=margin, cycle_windows=cycle_windows,
                             cycle_cfg=cycle_cfg, x_bounds=x_bounds)
    search = tuning.need("search")
    names = search_order(start_log10)
    return tune_weights(evaluate, spec, start_log10, {k: tuple(v) for k, v in bounds_log10.items()},
                        max_evaluations=search.max_evaluations, seed=search.seed,
                        method=search.method, log=log, label=label, names=names,
                        on_error="penalise")
