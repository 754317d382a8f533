"""The tuning example (the study's Fig. 8): one model's MPC on a fuel step at the config's
example point, with the search's start weights and with the point's region's tuned weights."""

from __future__ import annotations

import pandas as pd

from airpath.closed_loop import run_closed_loop
from airpath.control.mpc_controller import weights_by_region
from airpath.engine.params import EngineParams
from airpath.engine.simulate import Numerics
from airpath.engine.torque import OperatingMaps
from airpath.lpv import LPVModel
from airpath.mpc import MPCConfig
from airpath.regions import OperatingPoint, RegionTable
from airpath.tuning.config import TuningConfig
from airpath.tuning.experiment import mpc_weights, step_cases
from airpath.tuning.families import region_mpc
from airpath.tuning.pair import single_region_table

RUN_LABELS = ("start weights", "tuned weights")


def example_runs(params: EngineParams, maps: OperatingMaps, regions: RegionTable,
                 lpv_table: pd.DataFrame, weights: pd.DataFrame, tuning: TuningConfig,
                 numerics: Numerics, mpc: MPCConfig, lpv_source: str = "LPV table"
                 ) -> pd.DataFrame:
    """The closed loops of the example, one after the other: columns run (RUN_LABELS), model,
    region, then airpath.closed_loop.run_closed_loop's (t_s [s] from the step, ...).

    tuning: the config's tuning section (its example_point, the MPC search's start, x_egr_scale
    and the fuel step); lpv_table: the
    example model's LPV artefact; weights: the tuned weights table (tuning/weights.parquet);
    numerics: the period and RK4 sub-steps; mpc: the MPC's config.
    """
    ex = tuning.need("example_point")
    region = regions.lookup(ex.speed_rpm, ex.fuel_mm3)
    model = ex.model
    lpv = LPVModel.from_table(lpv_table, source=lpv_source, structure=mpc.structure)
    tuned = weights_by_region(weights, model)[region]
    # q_p_im at mpc_weights' default p_im_scale_bar, as the figure has always drawn it.
    start = mpc_weights({k: 10.0 ** v for k, v in tuning.need("mpc_space").start_log10.items()},
                        tuning.need("x_egr_scale"))
    dt = numerics.dt_control_s
    pt = OperatingPoint(region, -1, -1, ex.speed_rpm, ex.fuel_mm3, "example")
    case = step_cases(params, maps, [pt], tuning.need("step"), dt)[0]   # the step up ("rise")
    single = single_region_table(regions, region)
    frames = []
    for label, w in zip(RUN_LABELS, (start, tuned), strict=True):
        ctl = region_mpc(f"mpc_{model}", region, w, single, lpv, mpc)
        df = run_closed_loop(params, case.traj, ctl, dt, numerics.substeps, x0=case.x0)
        df.insert(0, "region", int(region))
        df.insert(0, "model", str(model))
        df.insert(0, "run", label)
        frames.append(df)
    return pd.concat(frames, ignore_index=True)
