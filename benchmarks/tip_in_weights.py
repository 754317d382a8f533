"""Why the study's MPCs are slow on the tip-in: the weights of the region the step ends in.

    python benchmarks/tip_in_weights.py [--results results] [--config config/config.yaml]
                                        [--model A]

On a finished study's artefacts (steady-state maps, regions, LPV table, tuned weights):
1. the tip-in/out of closed_loop.tip_in_out with the study's per-region weights, then with one
   weight set everywhere over a grid (x_egr priority x r_egr x r_vgt, the tuning's
   normalisation, airpath.tuning.experiment.mpc_weights): t90 [s], overshoot and steady-state
   error at the end [%] of both outputs;
2. the calibration's rise step at the centroid of the region the tip-in ends in, with the
   study's weights of that region and with the stiff set that is fastest on the tip-in: the
   overshoot the calibration sees there.
The last line printed is JSON. docs/tip-in-weights.md has the finding.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import pandas as pd
import yaml

from airpath.closed_loop import run_closed_loop
from airpath.control.mpc_controller import RegionScheduledMPC, weights_by_region
from airpath.engine.torque import OperatingMaps
from airpath.engines import engine_from_config
from airpath.io import read_parquet
from airpath.lpv import LPVModel
from airpath.mpc import MPCConfig
from airpath.regions import RegionTable, representative_points
from airpath.tuning.experiment import (
    StepExperiment,
    desired_responses,
    mpc_weights,
    step_cases,
    step_response_metrics,
    tip_in_out_runs,
    tip_in_out_steps,
)

GRID = [(p, re, rv) for p in (0.01, 0.03, 0.1, 0.3) for re in (0.3, 1.0, 3.0, 10.0, 31.6)
        for rv in (0.3, 1.0, 3.0, 10.0)]


def metric_row(metrics: dict) -> dict:
    row = {}
    for (_, direction), by_output in metrics.items():
        for o, m in by_output.items():
            row[f"{direction}_{o}_t90_s"] = m.t90_s
            row[f"{direction}_{o}_overshoot_pct"] = m.overshoot_pct
            row[f"{direction}_{o}_sse_pct"] = m.steady_state_error_pct
    return row


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--results", default="results")
    ap.add_argument("--config", default="config/config.yaml")
    ap.add_argument("--model", default="A")
    args = ap.parse_args(argv)
    res = Path(args.results)
    cfg = yaml.safe_load(Path(args.config).read_text())
    params = engine_from_config(cfg["engine"], cfg.get("plant"))   # paths from the repo root
    maps = OperatingMaps(read_parquet(res / "plant/steady_state.parquet"))
    regions = RegionTable.from_regions(read_parquet(res / "tuning/regions.parquet"))
    table = read_parquet(res / "tuning/weights.parquet")
    mcfg = MPCConfig.from_config(dict(cfg["mpc"]), source="config: mpc")
    dt, sub = cfg["numerics"]["dt_control_s"], cfg["numerics"]["substeps"]
    tun = cfg["tuning"]
    desired = desired_responses(tun["desired"], dt)
    tip = cfg["closed_loop"]["tip_in_out"]
    steps = tip_in_out_steps(params, maps, tip["speed_rpm"], tip["fuel_low_mm3"],
                             tip["fuel_high_mm3"], tip["t_before_s"], tip["t_after_s"], dt)
    lpv = LPVModel.from_table(read_parquet(res / f"lpv/model_{args.model}.parquet"),
                              source="lpv", structure=mcfg.structure)

    def uniform(w):
        weights = mpc_weights(dict(zip(("x_egr_priority", "r_egr", "r_vgt"), w, strict=True)),
                              tun["x_egr_scale"], tun["p_im_scale_bar"])
        return lambda: RegionScheduledMPC("mpc", lpv, mcfg, {0: weights})

    study_w = weights_by_region(table, args.model)
    study = lambda: RegionScheduledMPC("mpc", lpv, mcfg, study_w, regions)  # noqa: E731
    rows = [{"weights": "study (per region)", **metric_row(
        tip_in_out_runs(params, steps, {"m": study}, dt, sub, desired)[1])}]
    for w in GRID:
        rows.append({"weights": "/".join(f"{v:g}" for v in w), **metric_row(
            tip_in_out_runs(params, steps, {"m": uniform(w)}, dt, sub, desired)[1])})
        print(rows[-1], file=sys.stderr, flush=True)
    out = pd.DataFrame(rows)
    pd.set_option("display.width", 250)
    print(out.round(2).to_string(index=False))

    # the calibration's rise step at the centroid of the region the tip-in ends in
    end_region = int(regions.lookup(tip["speed_rpm"], tip["fuel_high_mm3"]))
    point = representative_points(regions, end_region, 1)[0]
    case = [c for c in step_cases(params, maps, [point], StepExperiment(
        tun["fuel_step_mm3"], tun["t_before_s"], tun["t_after_s"]), dt) if c.case == "rise"][0]
    tip_ok = out.iloc[1:][(out.iloc[1:].tip_in_p_im_overshoot_pct < 5)
                          & (out.iloc[1:].tip_in_x_egr_overshoot_pct < 5)]
    fastest = tip_ok.sort_values("tip_in_p_im_t90_s").iloc[0]["weights"]
    w_fast = tuple(float(v) for v in fastest.split("/"))
    calib = {}
    for label, make in (("study", lambda: RegionScheduledMPC("m", lpv, mcfg,
                                                             {0: study_w[end_region]})),
                        (fastest, uniform(w_fast))):
        df = run_closed_loop(params, case.traj, make(), dt, sub, x0=case.x0)
        m = step_response_metrics(df, desired, tun.get("min_step"))
        calib[label] = {o: {"t90_s": m[o].t90_s, "overshoot_pct": m[o].overshoot_pct}
                        for o in m}
        calib[label]["u_vgt_max_pct"] = float(df["u_vgt_pct"].max())
    print(f"calibration rise step {point.speed_rpm:g}/{point.fuel_mm3:g} (region {end_region}):",
          calib)
    result = {"model": args.model, "end_region": end_region,
              "study": rows[0], "fastest_without_overshoot": fastest,
              "fastest_row": tip_ok.sort_values("tip_in_p_im_t90_s").iloc[0].to_dict(),
              "calibration_step": calib}
    print(json.dumps(result, default=float))
    return result


if __name__ == "__main__":
    main()
