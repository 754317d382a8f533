"""One (controller family, region) calibration from loaded inputs to its table row: the
experiment of the tune_pair (MPC of model A, B or C) and tune_pi (the PI baseline) rules.

The search and its fuel-step and cycle experiment are airpath.tuning.experiment.tune_region; here
the candidates are built (through airpath.control.factory.build_controller, with the
candidate's values everywhere: a step may leave the region), the MPC's stability certificate
is set up at every grid node of the region where the model allows offset-free control
(airpath.tuning.stability), and the result becomes one row of tuning/pairs/{model}_{region}
(gathered into tuning/weights.parquet) or tuning/pi/{region}.parquet.
"""

from __future__ import annotations

import logging

import numpy as np
import pandas as pd

from airpath.control.base import Controller
from airpath.control.factory import ControllerConfig
from airpath.engine.params import EngineParams
from airpath.engine.simulate import Numerics
from airpath.engine.torque import OperatingMaps
from airpath.errors import InputError
from airpath.lpv import LPVModel
from airpath.regions import OperatingPoint, RegionTable, region_at, representative_points
from airpath.tuning.config import TuningConfig
from airpath.tuning.experiment import (
    STEP_DIRECTIONS,
    limits_at,
    prepare_cycle_windows,
    search_order,
    tune_region,
    tuning_spec,
)
from airpath.tuning.families import DesignGain, tuned_family
from airpath.tuning.objective import OUTPUTS, Evaluation, objective
from airpath.tuning.search import TuningResult
from airpath.tuning.stability import (
    closed_loop_radius,
    integral_controllable,
    plant_linearizations,
    stability_margin,
)


def single_region_table(regions: RegionTable, region: int) -> RegionTable:
    """The grid of ``regions`` with every node in ``region``: a controller on it uses the one
    region's weights wherever the operating point goes."""
    return RegionTable(regions.speed_grid_rpm, regions.fuel_grid_mm3,
                       np.full(regions.regions.shape, int(region)))


class RegionCandidates:
    """Callable: the search's values {name: linear value} -> the candidate controller.

    MPC families take the parameters of airpath.tuning.experiment.mpc_weights (tuning's
    x_egr_scale, p_im_scale_bar); "pi" takes the gains kp_vgt, ki_vgt, kp_egr, ki_egr
    (airpath.tuning.families). config: the MPC's config (the MPCs) and the loop's bounds;
    lpv: the MPC's design model.
    """

    def __init__(self, family: str, region: int, regions: RegionTable, tuning: TuningConfig,
                 config: ControllerConfig, dt_s: float, lpv: LPVModel | None = None):
        self.family = tuned_family(family, tuning)
        self.region = int(region)
        self.regions = single_region_table(regions, region)   # once, not per candidate
        self.config = config
        self.dt_s = dt_s
        self.lpv = lpv

    def __call__(self, values: dict[str, float]) -> Controller:
        return self.family.controller(values, self.region, self.regions, config=self.config,
                                      dt_s=self.dt_s, lpv=self.lpv)


def certificate_linearizations(params: EngineParams, maps: OperatingMaps, regions: RegionTable,
                               region: int, gain: DesignGain, dt_s: float, substeps: int
                               ) -> tuple[list, list[tuple[float, float]]]:
    """(linearizations, excluded): the plant's linearizations at the region's grid nodes where
    the design gain (the family's ``design_gain``: the MPC's model, or the PI's pairing) is
    integral-controllable, and the (speed [rpm], fuel [mm^3]) nodes where it is not (no
    offset-free loop on it is stable there: left out of the certificate)."""
    frame = regions.to_frame()
    nodes = frame.loc[frame["region"] == region, ["speed_rpm", "fuel_mm3"]]
    lins, excluded = [], []
    for lin in plant_linearizations(params, maps, list(nodes.itertuples(index=False, name=None)),
                                    dt_s, substeps):
        if integral_controllable(lin, gain(lin.speed_rpm, lin.fuel_mm3)):
            lins.append(lin)
        else:
            excluded.append((lin.speed_rpm, lin.fuel_mm3))
    return lins, excluded


def certificate_columns(candidates: RegionCandidates, values: dict[str, float], lins,
                        excluded, slowest_mode_s: float) -> dict:
    """The certificate's columns of the row: the largest certified spectral radius (NaN
    without linearizations), the margin it must stay below, certified, and the excluded
    (speed/fuel) nodes; for the MPC also the weights q_p_im [1/bar^2] and q_x_egr [1/(-)^2] of
    the search values."""
    radius = closed_loop_radius(candidates(values), lins) if lins else np.nan
    margin = stability_margin(slowest_mode_s, candidates.dt_s)
    # Certified: stable with the margin at every grid point of the region where the design
    # gain allows offset-free control at all.
    out = {"closed_loop_spectral_radius_max": radius, "stability_margin": margin,
           "certified": bool(radius < margin),
           "certificate_excluded": ";".join(f"{s:g}/{f:g}" for s, f in excluded) or "none"}
    return {**candidates.family.certificate_columns(values), **out}


def tune_pair(family: str, region: int, *, params: EngineParams, maps: OperatingMaps,
              regions: RegionTable, cycle: pd.DataFrame, limits: pd.DataFrame,
              tuning: TuningConfig, numerics: Numerics, config: ControllerConfig,
              lpv_table: pd.DataFrame | None = None, lpv_source: str = "LPV table",
              cycle_limit: pd.DataFrame | None = None,
              log: logging.Logger | None = None) -> dict:
    """The row of one (family, region) calibration.

    family: "mpc_A" | "mpc_B" | "mpc_C" (needs lpv_table, the model's LPV artefact) or "pi".
    cycle: the tuning cycle's trajectory; limits: the region's response limits; tuning: the
    family's tuning config (its search space: tuning.search for the MPC, tuning.pi for the
    PI); numerics: the period and RK4 sub-steps; config: the MPC's config (the MPCs) and the
    loop's bounds (the input bounds the PI keeps; the state bounds the windows' violations are
    measured against); cycle_limit: the plant's causal limit over the
    calibration segment (airpath.tuning.cycle_limits), the travel reference of the windows
    (None: feed-forward only's). A region without a grid node keeps the start values
    (empty_region_row).
    """
    log = log or logging.getLogger(__name__)
    tun, dt, substeps = tuning, numerics.dt_control_s, numerics.substeps
    points = representative_points(regions, region, tun.need("points_per_region"))
    fam = tuned_family(family, tun)
    start, search_bounds = fam.search_space(tun)
    if config.bounds is None:
        raise InputError("tune_pair", "controller_config", "the input and state bounds", None)
    x_bounds = config.bounds.state("tune_pair")   # the windows' violations
    lpv = fam.design_model(config, lpv_table, lpv_source)
    candidates = RegionCandidates(family, region, regions, tun, config, dt, lpv)
    model = fam.model
    slowest_mode_s = tun.need("slowest_mode_s")

    if not points:
        log.info("region %d has no grid point: nothing to tune, start values kept", region)
        row = empty_region_row(model, region, {k: 10.0 ** start[k] for k in search_order(start)})
        row.update(limit_columns(None, []))
        row.update(certificate_columns(candidates, row, (), (), slowest_mode_s))
        return row
    log.info("%s, region %d, points %s", family, region,
             [(p.speed_rpm, p.fuel_mm3) for p in points])
    # the certificate is checked at every grid point of the region
    lins, excluded = certificate_linearizations(params, maps, regions, region,
                                                fam.design_gain(lpv), dt, substeps)
    if excluded:
        log.warning("%s is not integral-controllable at %s (the sign of its design gain's "
                    "determinant differs from the plant's): no offset-free loop on it is "
                    "stable there; left out of the certificate", model, excluded)
    log.info("certificate at %d grid points (margin %.6f)", len(lins),
             stability_margin(slowest_mode_s, dt))

    # disjoint from the closed loop's evaluation window: checked in check_config, so that
    # moving that window reruns no calibration
    cycle_cfg = tun.need("cycle")
    region_of_sample = region_at(cycle["speed_rpm"].to_numpy(float),
                                 cycle["fuel_mm3"].to_numpy(float), regions)
    windows = prepare_cycle_windows(params, cycle, region_of_sample, region, cycle_cfg, dt,
                                    substeps, limit=cycle_limit)
    log.info("cycle windows (%s %g-%g s): %s", cycle_cfg.cycle, *cycle_cfg.segment_s,
             [(w.start_s, int(w.in_region.sum())) for w in windows])
    result = tune_region(params, maps, points, candidates, tun, dict(start), dict(search_bounds),
                         dt, substeps, log=log, label=f"{family} region {region}",
                         linearizations=lins, limits=limits, cycle_windows=windows,
                         cycle_cfg=cycle_cfg, x_bounds=x_bounds)
    row = result_row(model, region, result, points, spec=tuning_spec(tun))
    row.update(limit_columns(limits, points))
    row.update(certificate_columns(candidates, result.weights, lins, excluded, slowest_mode_s))
    log.info("result: %s", row)
    return row


def result_row(model: str, region: int, result: TuningResult,
               points: list[OperatingPoint], spec=None) -> dict:
    """One row of results/tuning/weights.parquet: weights, achieved worst-case response times
    and overshoots over the representative points, spec_met (every scored step within the
    plain ``spec``: t90 and overshoot), meets_spec_or_limit (within the search's spec, whose t90
    targets are relaxed where the plant's response limit cannot reach the spec), the cycle
    windows' statistics and search statistics."""
    row = {"model": model, "region": int(region)}
    row.update(result.weights)
    metrics = result.metrics
    cycle = None
    if isinstance(metrics, Evaluation):
        metrics, cycle = metrics.steps, metrics.cycle
    for o in OUTPUTS:
        for case in STEP_DIRECTIONS:
            ms = [p[o][case] for p in metrics if case in p[o]] if isinstance(
                metrics, list) else []
            valid = [m for m in ms if m.valid]
            row[f"t90_{o}_{case}_s"] = max((m.t90_s for m in valid), default=np.nan)
            row[f"overshoot_{o}_{case}_pct"] = max((m.overshoot_pct for m in valid),
                                                   default=np.nan)
            row[f"sse_{o}_{case}_pct"] = max((abs(m.steady_state_error_pct) for m in valid),
                                             default=np.nan)
    responded = isinstance(metrics, list)
    spec_met = bool(result.spec_met)
    if spec is not None and responded:
        spec_met = bool(objective(metrics, spec).spec_met)
    row.update(spec_met=spec_met, meets_spec_or_limit=bool(result.spec_met and responded),
               objective=float(result.objective),
               tracking_error=float(result.tracking_error), violation=float(result.violation),
               cycle_cost=float(result.breakdown.cycle_cost),
               start_objective=float(result.start_objective),
               start_spec_met=bool(result.start_spec_met),
               n_evaluations=int(result.n_evaluations), method=result.method,
               points=";".join(f"{p.speed_rpm:g}/{p.fuel_mm3:g}" for p in points))
    row.update(cycle_row(cycle.stats if cycle is not None else None))
    return row


def limit_columns(limits: pd.DataFrame | None, points: list[OperatingPoint]) -> dict:
    """The response limit beside the controller's worst case: ``t90_limit_{o}_{case}_s``, the
    largest limit t90 over the representative points (NaN without a step there)."""
    row = {}
    for o in OUTPUTS:
        for case in STEP_DIRECTIONS:
            vals = []
            if limits is not None and not limits.empty:
                for pt in points:
                    at = limits_at(limits, pt.speed_rpm, pt.fuel_mm3)
                    sel = at[(at["output"] == o) & (at["case"] == case)]
                    vals += [float(v) for v in sel["t90_s"] if not np.isnan(v)]
            row[f"t90_limit_{o}_{case}_s"] = max(vals) if vals else np.nan
    return row


CYCLE_COLUMNS = ("e_p_im_bar", "e_x_egr", "travel_egr_pct_per_s", "travel_vgt_pct_per_s",
                 "ff_e_p_im_bar", "ff_e_x_egr", "ff_travel_egr_pct_per_s",
                 "ff_travel_vgt_pct_per_s", "limit_travel_egr_pct_per_s",
                 "limit_travel_vgt_pct_per_s", "n_in_region")


def cycle_row(stats: dict | None) -> dict:
    """The cycle windows' statistics as weights-table columns (``cycle_`` prefix; NaN without
    windows or without a response)."""
    return {f"cycle_{k}": float(stats[k]) if stats else np.nan for k in CYCLE_COLUMNS}


def empty_region_row(model: str, region: int, start: dict[str, float]) -> dict:
    """The weights.parquet row of a region without any grid point: the start values, NaN
    metrics, not tuned (same columns and types as result_row)."""
    row = {"model": model, "region": int(region), **start}
    for o in OUTPUTS:
        for case in STEP_DIRECTIONS:
            for key in (f"t90_{o}_{case}_s", f"overshoot_{o}_{case}_pct", f"sse_{o}_{case}_pct"):
                row[key] = np.nan
    row.update(spec_met=False, meets_spec_or_limit=False, objective=np.nan,
               tracking_error=np.nan, violation=np.nan, cycle_cost=np.nan,
               start_objective=np.nan, start_spec_met=False, n_evaluations=0, method="none",
               points="none")
    row.update(cycle_row(None))
    return row
