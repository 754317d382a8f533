"""Reference preview of MPC-A over a WHTC window: tracking, travel and step time with and without
preview (docs/mpc-preview.md), on a finished study's artefacts (its cycle, LPV Model A, tuned
weights and regions).

    python benchmarks/mpc_preview.py --results results [--window 600 1200]
        [--runs ff 0:50 0.5:50 1:50 0:100 2:100]

Each run is preview_s:horizon of MPC-A, or ff (feed-forward only, the reference). The default
window is the one neither the calibration (1200-1800 s) nor the evaluation (0-600 s) sees.
Last line: JSON with one entry per run.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--results", default=str(ROOT / "results"))
    ap.add_argument("--config", default=str(ROOT / "config" / "config.yaml"))
    ap.add_argument("--window", type=float, nargs=2, default=(600.0, 1200.0))
    ap.add_argument("--runs", nargs="+", default=["ff", "0:50", "0.5:50", "1:50", "0:100", "2:100"])
    args = ap.parse_args()
    from airpath.closed_loop import run_closed_loop
    from airpath.control.factory import ControllerConfig, controller_from_tables
    from airpath.engine.params import EngineParams
    from airpath.engine.torque import cycle_window
    from airpath.io import read_parquet
    from airpath.metrics import actuator_travel, tracking_errors

    cfg = yaml.safe_load(Path(args.config).read_text())
    res = Path(args.results)
    dt, sub = cfg["numerics"]["dt_control_s"], cfg["numerics"]["substeps"]
    params = EngineParams.from_config(cfg["engine"])
    traj = cycle_window(read_parquet(res / "cycles/whtc.parquet"), list(args.window))
    tables = {"lpv": read_parquet(res / "lpv/model_A.parquet"),
              "weights": read_parquet(res / "tuning/weights.parquet"),
              "regions": read_parquet(res / "tuning/regions.parquet")}
    out = []
    for run in args.runs:
        pv, n = run.split(":") if run != "ff" else ("nan", "0")
        if run == "ff":
            ctl = controller_from_tables("ff_only", config=ControllerConfig(), dt_s=dt)
        else:
            mpc = {**cfg["mpc"], "dt_s": dt, "preview_s": float(pv), "horizon": int(n)}
            name = "mpc_A_preview" if float(pv) > 0 else "mpc_A"
            ctl = controller_from_tables(name, config=ControllerConfig.from_config(mpc), dt_s=dt,
                                             **tables)
        df = run_closed_loop(params, traj, ctl, dt, sub)
        t = df.solve_time_ms.to_numpy()
        inner = getattr(ctl, "mpc", None)
        row = {"run": "ff_only" if run == "ff" else f"mpc_A preview {pv} s, N {n}",
               "preview_s": float(pv), "horizon": int(n), **tracking_errors(df),
               **actuator_travel(df), "step_median_ms": float(np.median(t)),
               "step_p99_ms": float(np.percentile(t, 99)), "step_max_ms": float(t.max()),
               "lqr_exact_fraction": inner.lqr_exact / inner.steps if inner else float("nan"),
               "fallbacks": int(df.fallback.sum())}
        out.append(row)
        print(f"{row['run']}: mean |e| p_im {row['mean_abs_err_p_im_bar']:.5f} bar, "
              f"x_egr {row['mean_abs_err_x_egr']:.5f}; travel EGR "
              f"{row['travel_u_egr_pct_per_s']:.2f}, VGT {row['travel_u_vgt_pct_per_s']:.2f} "
              f"%/s; step median {row['step_median_ms']:.3f}, p99 {row['step_p99_ms']:.3f} "
              f"ms; exact start {row['lqr_exact_fraction']:.3f}; fallbacks {row['fallbacks']}",
              flush=True)
    print(json.dumps({"window_s": list(args.window), "runs": out}))


if __name__ == "__main__":
    main()
