"""Experiment: the static look-up-table feed-forward against the model loop (mpc.feedforward)
under the same feedback MPC, on a cycle window the evaluation never sees and on the tip-in/out.

    python benchmarks/feedforward.py [--results results] [--model B] [--window 600 1200]
                                     [--weights 0.1,3,10 0.3,1,3]

One weight set everywhere (no region scheduling), so the comparison is the feed-forward's
alone. Weights are (x_egr priority, r_egr, r_vgt) of the calibration's normalized search
(q_p_im = 1/0.1 bar^2, q_x_egr = q_p_im * priority * 10^2). Prints per row mean |e_p_im| [bar],
mean |e_x_egr|, actuator travel [%/s] and, on the tip-in/out of config closed_loop.tip_in_out,
t90 [s] / overshoot [%] of both outputs. docs/mpc-dynamic-feedforward.md quotes its numbers.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

sys.path.insert(0, os.path.dirname(__file__))
from _small_study import ROOT, study_artefacts  # noqa: E402

VARIANTS = {
    "static": {"kind": "static"},
    "model loop": {"kind": "model", "q_p_im": 10000.0, "q_x_egr": 1000.0, "r_egr": 1.0,
                   "r_vgt": 0.01, "reference": []},
    "model loop, p_im reference": {"kind": "model", "q_p_im": 3000.0, "q_x_egr": 1000.0,
                                   "r_egr": 0.01, "r_vgt": 0.01, "reference": ["p_im"]},
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--results", default="results")
    ap.add_argument("--model", default="B")
    ap.add_argument("--window", nargs=2, type=float, default=[600.0, 1200.0])
    ap.add_argument("--weights", nargs="+", default=["0.1,3,10", "0.3,1,3"])
    ap.add_argument("--variants", default=None, help="JSON {name: feedforward section}")
    a = ap.parse_args()
    from airpath.closed_loop import run_closed_loop
    from airpath.control.base import FeedForwardOnly
    from airpath.control.mpc_controller import RegionScheduledMPC
    from airpath.engine.torque import cycle_window
    from airpath.io import read_parquet
    from airpath.lpv import LPVModel
    from airpath.metrics import actuator_travel, tracking_errors
    from airpath.mpc import MPCConfig
    from airpath.tuning.experiment import (
        desired_responses,
        mpc_weights,
        step_response_metrics,
        tip_in_out_steps,
    )

    params, cfg, maps = study_artefacts(a.results)
    res = Path(a.results)
    traj = cycle_window(read_parquet(res / "cycles/whtc.parquet"), a.window)
    mpc_cfg = {**cfg["mpc"], "dt_s": cfg["numerics"]["dt_control_s"]}
    lpv = LPVModel.from_table(read_parquet(res / f"lpv/model_{a.model}.parquet"),
                              structure=mpc_cfg["structure"])
    tip = cfg["closed_loop"]["tip_in_out"]
    dt = cfg["numerics"]["dt_control_s"]
    steps = tip_in_out_steps(params, maps, tip["speed_rpm"], tip["fuel_low_mm3"],
                             tip["fuel_high_mm3"], tip["t_before_s"], tip["t_after_s"], dt)
    desired = desired_responses(cfg["tuning"]["desired"], dt)
    variants = json.loads(a.variants) if a.variants else VARIANTS

    def row(label, ctl_factory):
        df = run_closed_loop(params, traj, ctl_factory(), dt, cfg["numerics"]["substeps"])
        e, tr = tracking_errors(df), actuator_travel(df)
        tips = []
        for direction, _, t, x0 in steps:
            m = step_response_metrics(run_closed_loop(params, t, ctl_factory(), dt,
                                                      cfg["numerics"]["substeps"], x0=x0),
                                      desired)
            tips.append(f"{direction} p_im {m['p_im'].t90_s:.2f}/{m['p_im'].overshoot_pct:.0f}"
                        f" x_egr {m['x_egr'].t90_s:.2f}/{m['x_egr'].overshoot_pct:.0f}")
        print(f"{label:42s} {e['mean_abs_err_p_im_bar']:.4f} {e['mean_abs_err_x_egr']:.4f} "
              f"{tr['travel_u_egr_pct_per_s']:5.2f}/{tr['travel_u_vgt_pct_per_s']:5.2f}  "
              + "; ".join(tips), flush=True)

    print(f"WHTC {a.window[0]:g}-{a.window[1]:g} s, Model {a.model} ({ROOT.name}): "
          "mean|e_p_im| mean|e_x_egr| travel EGR/VGT %/s; tip-in/out t90 s/overshoot %")
    row("feed-forward only", FeedForwardOnly)
    for spec in a.weights:
        prio, r_egr, r_vgt = (float(v) for v in spec.split(","))
        w = mpc_weights({"x_egr_priority": prio, "r_egr": r_egr, "r_vgt": r_vgt},
                        cfg["tuning"]["x_egr_scale"], cfg["tuning"]["p_im_scale_bar"])
        for name, ff in variants.items():
            c = MPCConfig.from_config({**mpc_cfg, "feedforward": ff})
            row(f"{name}, weights {spec}",
                lambda c=c, w=w: RegionScheduledMPC("mpc", lpv, c, {1: w}))


if __name__ == "__main__":
    main()
