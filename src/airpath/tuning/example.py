"""The tuning example (the study's Fig. 8): one model's MPC on a fuel step at the config's
example point, with the search's start weights and with the point's region's tuned weights."""

from __future__ import annotations

import pandas as pd

from airpath.closed_loop import run_closed_loop
from airpath.control.mpc_controller import weights_by_region
from airpath.engine.params import EngineParams
from airpath.engine.torque import OperatingMaps
from airpath.lpv import LPVModel
from airpath.mpc import MPCConfig
from airpath.regions import OperatingPoint, RegionTable
from airpath.tuning.experiment import StepExperiment, mpc_weights, step_cases
from airpath.tuning.families import region_mpc
from airpath.tuning.pair import single_region_table

RUN_LABELS = ("start weights", "tuned weights")


def example_runs(params: EngineParams, maps: OperatingMaps, regions: RegionTable,
                 lpv_table: pd.DataFrame, weights: pd.DataFrame, tuning_cfg: dict,
                 numerics: dict, mpc: dict, lpv_source: str = "LPV table") -> pd.DataFrame:
    """The closed loops of the example, one after the other: columns run (RUN_LABELS), model,
    region, then airpath.closed_loop.run_closed_loop's (t_s [s] from the step, ...).

    tuning_cfg: the config's tuning section (example_point {speed_rpm, fuel_mm3, model},
    search.start_log10, x_egr_scale, fuel_step_mm3, t_before_s, t_after_s); lpv_table: the
    example model's LPV artefact; weights: the tuned weights table (tuning/weights.parquet).
    """
    tun = tuning_cfg
    ex = tun["example_point"]
    region = regions.lookup(ex["speed_rpm"], ex["fuel_mm3"])
    model = ex["model"]
    cfg = MPCConfig.from_config(dict(mpc), source="config: mpc")
    lpv = LPVModel.from_table(lpv_table, source=lpv_source, structure=cfg.structure)
    tuned = weights_by_region(weights, model)[region]
    # q_p_im at mpc_weights' default p_im_scale_bar, as the figure has always drawn it.
    start = mpc_weights({k: 10.0 ** v for k, v in tun["search"]["start_log10"].items()},
                        tun["x_egr_scale"])
    dt = numerics["dt_control_s"]
    pt = OperatingPoint(region, -1, -1, float(ex["speed_rpm"]), float(ex["fuel_mm3"]), "example")
    exp = StepExperiment(tun["fuel_step_mm3"], tun["t_before_s"], tun["t_after_s"])
    case = step_cases(params, maps, [pt], exp, dt)[0]   # the step up ("rise")
    single = single_region_table(regions, region)
    frames = []
    for label, w in zip(RUN_LABELS, (start, tuned), strict=True):
        ctl = region_mpc(f"mpc_{model}", region, w, single, lpv, cfg)
        df = run_closed_loop(params, case.traj, ctl, dt, numerics["substeps"], x0=case.x0)
        df.insert(0, "region", int(region))
        df.insert(0, "model", str(model))
        df.insert(0, "run", label)
        frames.append(df)
    return pd.concat(frames, ignore_index=True)
