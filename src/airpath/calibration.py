"""The study's calibration experiment (its Section IV) on the closed loop: fuel steps up and
down from the nominal fuel at a region's representative points, with the Case II plant, the
MPC of one model and the feed-forward and set-point maps; metrics against the desired G(z).

Any controller with the harness protocol can be calibrated the same way (``make_controller``),
which is how the PI baseline gets the same procedure and specification as the MPC.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pandas as pd

from airpath.closed_loop import Controller, run_closed_loop, step_trajectory
from airpath.engine.params import EngineParams
from airpath.engine.steady_state import equilibrium
from airpath.engine.torque import OperatingMaps
from airpath.errors import InputError
from airpath.tuning.metrics import StepMetrics, step_metrics_from_table
from airpath.tuning.regions import OperatingPoint
from airpath.tuning.response import DesiredResponse
from airpath.tuning.search import TuningResult

CASES = ("rise", "fall")
OUTPUT_NAMES = ("p_im", "x_egr")
# The order of the searched values in the optimiser's vector (and of the weights' columns): fixed
# here, never the config's key order, so the same values in any order tune alike.
MPC_SEARCH_NAMES = ("q_p_im", "x_egr_priority", "r_egr", "r_vgt")
PI_SEARCH_NAMES = ("kp_vgt", "ki_vgt", "kp_egr", "ki_egr")


def search_order(names) -> tuple[str, ...]:
    """``names`` (e.g. the keys of a start_log10 mapping) in the fixed order of the MPC or PI
    search when they are exactly its names, else sorted."""
    names = tuple(names)
    for known in (MPC_SEARCH_NAMES, PI_SEARCH_NAMES):
        if sorted(names) == sorted(known):
            return known
    return tuple(sorted(names))


@dataclass(frozen=True)
class StepExperiment:
    """Fuel steps of ``fuel_step_mm3`` up ('rise') and down ('fall') from the nominal fuel,
    clamped to the grid; ``t_before_s`` of steady operation, ``t_after_s`` of response."""

    fuel_step_mm3: float = 10.0
    t_before_s: float = 0.5
    t_after_s: float = 3.0

    def __post_init__(self):
        if not self.fuel_step_mm3 > 0:
            raise InputError("config: tuning", "fuel_step_mm3", "a positive step",
                             self.fuel_step_mm3)
        if not (self.t_before_s > 0 and self.t_after_s > 0):
            raise InputError("config: tuning", "t_before_s/t_after_s", "positive durations")


@dataclass
class StepCase:
    point: OperatingPoint
    case: str
    traj: pd.DataFrame
    x0: np.ndarray


def step_cases(params: EngineParams, maps: OperatingMaps, points: list[OperatingPoint],
               exp: StepExperiment, dt_s: float) -> list[StepCase]:
    """The trajectories (and starting equilibria) of every (point, rise/fall) step."""
    f_lo, f_hi = maps.fuel_grid_mm3[0], maps.fuel_grid_mm3[-1]
    out = []
    for pt in points:
        look = maps.lookup(pt.speed_rpm, pt.fuel_mm3)
        x0 = equilibrium(params, pt.speed_rpm, pt.fuel_mm3, float(look["u_egr_pct"]),
                         float(look["u_vgt_pct"])).x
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
                                       min_step=min_step.get(o)) for o in OUTPUT_NAMES}


class UnstableLoop(RuntimeError):
    """The stability certificate rejected a weight set; ``excess`` = radius - margin (the
    search penalises it in proportion)."""

    def __init__(self, message: str, excess: float):
        super().__init__(message)
        self.excess = float(excess)


def plant_linearizations(params: EngineParams, maps: OperatingMaps, points, dt_s: float,
                         substeps: int) -> list:
    """The Case II plant's own discrete-time linearization (airpath.engine.linearize) at the
    feed-forward equilibrium of each point ((speed [rpm], fuel [mm^3]) pairs or
    OperatingPoints)."""
    from airpath.engine.linearize import discrete_linearization
    from airpath.engine.simulate import Plant

    plant = Plant(params, transient=True, dt_s=dt_s, substeps=substeps)
    out = []
    for pt in points:
        s, f = (pt.speed_rpm, pt.fuel_mm3) if hasattr(pt, "speed_rpm") else pt
        look = maps.lookup(s, f)
        ue, uv = float(look["u_egr_pct"]), float(look["u_vgt_pct"])
        x_ss = equilibrium(params, s, f, ue, uv).x
        out.append(discrete_linearization(plant, x_ss, s, f, ue, uv))
    return out


def closed_loop_radius(controller: Controller, linearizations) -> float:
    """The largest spectral radius of the MPC's unconstrained feedback (estimator included,
    `RateBasedMPC.linear_feedback`) closed around each plant linearization; NaN for a
    controller without an MPC."""
    from airpath.control.certificate import closed_loop_spectral_radius

    mpc = getattr(controller, "mpc", None)
    if mpc is None or not linearizations:
        return float("nan")
    return max(closed_loop_spectral_radius(lin.F, lin.G, lin.C,
                                           *mpc.linear_feedback(lin.speed_rpm, lin.fuel_mm3))
               for lin in linearizations)


def stability_margin(slowest_mode_s: float, dt_s: float) -> float:
    """The spectral radius a loop must stay below: a mode of time constant slowest_mode_s."""
    return float(np.exp(-dt_s / slowest_mode_s))


def make_evaluate(params: EngineParams, cases: list[StepCase],
                  make_controller: Callable[[dict[str, float]], Controller],
                  desired: dict[str, DesiredResponse], dt_s: float, substeps: int,
                  min_step: dict[str, float] | None = None, linearizations=(),
                  radius_margin: float = 1.0):
    """evaluate(weights) for airpath.tuning.tune_weights: one closed-loop run per case; returns
    [{output: {case: StepMetrics}} per point], the layout the search expects. With plant
    linearizations, weights whose certified radius is >= radius_margin raise UnstableLoop
    before any simulation (the search penalises them)."""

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
                                        {o: {} for o in OUTPUT_NAMES})
            for o in OUTPUT_NAMES:
                slot[o][c.case] = m[o]
        return list(per_point.values())

    return evaluate


def result_row(model: str, region: int, result: TuningResult,
               points: list[OperatingPoint]) -> dict:
    """One row of results/tuning/weights.parquet: weights, achieved worst-case response times
    and overshoots over the representative points, spec_met and search statistics."""
    row = {"model": model, "region": int(region)}
    row.update(result.weights)
    for o in OUTPUT_NAMES:
        for case in CASES:
            ms = [p[o][case] for p in result.metrics if case in p[o]] if isinstance(
                result.metrics, list) else []
            valid = [m for m in ms if m.valid]
            row[f"t90_{o}_{case}_s"] = max((m.t90_s for m in valid), default=np.nan)
            row[f"overshoot_{o}_{case}_pct"] = max((m.overshoot_pct for m in valid),
                                                   default=np.nan)
            row[f"sse_{o}_{case}_pct"] = max((abs(m.steady_state_error_pct) for m in valid),
                                             default=np.nan)
    row.update(spec_met=bool(result.spec_met), objective=float(result.objective),
               tracking_error=float(result.tracking_error), violation=float(result.violation),
               start_objective=float(result.start_objective),
               start_spec_met=bool(result.start_spec_met),
               n_evaluations=int(result.n_evaluations), method=result.method,
               points=";".join(f"{p.speed_rpm:g}/{p.fuel_mm3:g}" for p in points))
    return row


def mpc_weights(search_values: dict[str, float], x_egr_scale: float):
    """MPCWeights from the calibration's search parameters: q_p_im [1/bar^2], the EGR-rate
    priority (q_x_egr relative to q_p_im after scaling: 1 means an x_egr error of 1/x_egr_scale
    weighs like a p_im error of 1 bar... i.e. q_x_egr = q_p_im * priority * x_egr_scale^2), and
    the move weights r_egr, r_vgt [1/%^2]. Searching the priority within bounds, rather than
    q_x_egr freely, keeps both outputs in the cost: left free, the search would switch EGR-rate
    tracking off in regions where the fuel steps barely move the EGR-rate target."""
    from airpath.mpc import MPCWeights

    q = float(search_values["q_p_im"])
    return MPCWeights(q_p_im=q, q_x_egr=q * float(search_values["x_egr_priority"])
                      * float(x_egr_scale) ** 2, r_egr=float(search_values["r_egr"]),
                      r_vgt=float(search_values["r_vgt"]))


def empty_region_row(model: str, region: int, start: dict[str, float]) -> dict:
    """The weights.parquet row of a region without any grid point: the start values, NaN
    metrics, not tuned (same columns and types as result_row)."""
    row = {"model": model, "region": int(region), **start}
    for o in OUTPUT_NAMES:
        for case in CASES:
            for key in (f"t90_{o}_{case}_s", f"overshoot_{o}_{case}_pct", f"sse_{o}_{case}_pct"):
                row[key] = np.nan
    row.update(spec_met=False, objective=np.nan, tracking_error=np.nan, violation=np.nan,
               start_objective=np.nan, start_spec_met=False, n_evaluations=0, method="none",
               points="none")
    return row


def desired_responses(desired_cfg: dict, dt_s: float) -> dict[str, DesiredResponse]:
    """G(z) of each output from the config's {output: {tau_s, overshoot_pct}}."""
    return {o: DesiredResponse(v["tau_s"], v["overshoot_pct"], dt_s)
            for o, v in desired_cfg.items()}


def tune_region(params: EngineParams, maps: OperatingMaps, points: list[OperatingPoint],
                make_controller: Callable[[dict[str, float]], Controller], tuning_cfg: dict,
                start_log10: dict[str, float], bounds_log10: dict[str, tuple[float, float]],
                dt_s: float, substeps: int, log=None, label: str = "",
                linearizations=()) -> TuningResult:
    """The study's calibration at one region's representative points, automated: fuel steps up
    and down, metrics against G(z), the specification of ``tuning_cfg['spec']``, and the search
    of airpath.tuning.tune_weights over the parameters named in ``start_log10``. With plant
    linearizations (`plant_linearizations`, e.g. at every grid point of the region), weights
    whose loop around any of them has a spectral radius at or above
    ``stability_margin(tuning_cfg['certificate']['slowest_mode_s'])`` are rejected."""
    from airpath.tuning import TuningSpec, tune_weights

    desired = desired_responses(tuning_cfg["desired"], dt_s)
    spec = TuningSpec(t90_max_s=dict(tuning_cfg["spec"]["t90_max_s"]),
                      overshoot_max_pct=dict(tuning_cfg["spec"]["overshoot_max_pct"]))
    exp = StepExperiment(tuning_cfg["fuel_step_mm3"], tuning_cfg["t_before_s"],
                         tuning_cfg["t_after_s"])
    cases = step_cases(params, maps, points, exp, dt_s)
    margin = 1.0
    if linearizations:
        margin = stability_margin(tuning_cfg["certificate"]["slowest_mode_s"], dt_s)
    evaluate = make_evaluate(params, cases, make_controller, desired, dt_s, substeps,
                             min_step=tuning_cfg.get("min_step"), linearizations=linearizations,
                             radius_margin=margin)
    search = tuning_cfg["search"]
    names = search_order(start_log10)
    return tune_weights(evaluate, spec, start_log10, {k: tuple(v) for k, v in bounds_log10.items()},
                        max_evaluations=search["max_evaluations"], seed=search["seed"],
                        method=search["method"], log=log, label=label, names=names,
                        on_error="penalise")
