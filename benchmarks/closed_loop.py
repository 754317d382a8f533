"""Closed-loop speed: one 600 s WHTC run (Case II plant + MPC every 20 ms), against the plant
driven by the feed-forward alone (no controller cost) in the same process.

    python benchmarks/closed_loop.py [--results results] [--model B] [--repeats 3]

The MPC is configured as the study runs it: config.yaml's `mpc` section (structure, estimator,
model refresh tolerance, OSQP settings). With --results and a finished calibration
(tuning/weights.parquet, tuning/regions.parquet) it is the study's MPC of --model with its
per-region weights; otherwise one fixed weight set. Last line: JSON with realtime_factor
(simulated s per wall s; issue 26's target >= 150x), the baseline's and the controller's share
of the time, and run_digest (the MPC run's columns but the measured times: the same digest
before and after a change that should only make it faster, docs/mpc-step-kernels.md).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time

import yaml

sys.path.insert(0, os.path.dirname(__file__))
from _small_study import ROOT, maps_and_lpv  # noqa: E402


def run_digest(df) -> str:
    """SHA-1 of a closed-loop run's columns other than the measured times: equal digests
    before and after a speed change mean the same run to the last bit."""
    import hashlib

    import pandas as pd

    cols = [c for c in df.columns if "time" not in c and not c.endswith("_ms")]
    return hashlib.sha1(pd.util.hash_pandas_object(df[cols], index=False).to_numpy()
                        .tobytes()).hexdigest()


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--results", default=None, help="artefact folder with plant/ and lpv/")
    ap.add_argument("--model", default="B")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    import pandas as pd

    from airpath.closed_loop import run_closed_loop
    from airpath.control.base import FeedForwardOnly
    from airpath.control.mpc_controller import RegionScheduledMPC, weights_by_region
    from airpath.cycles.trajectory import cycle_trajectory
    from airpath.mpc import MPCConfig, MPCWeights
    from airpath.regions import RegionTable

    cfg = MPCConfig.from_config(dict(yaml.safe_load((ROOT / "config/config.yaml").read_text())
                                   ["mpc"]), source="config.yaml: mpc")
    params, maps, lpv, _ = maps_and_lpv(args.results, args.model)
    tuned = args.results and (ROOT / args.results / "tuning/weights.parquet").exists()
    if tuned:
        tun = ROOT / args.results / "tuning"
        weights = weights_by_region(pd.read_parquet(tun / "weights.parquet"), args.model)
        regions = RegionTable.from_regions(pd.read_parquet(tun / "regions.parquet"))
    else:
        weights, regions = {1: MPCWeights(q_p_im=10.0, q_x_egr=100.0, r_egr=0.1, r_vgt=0.1)}, None
    traj = cycle_trajectory(ROOT / "resources/cycles/whtc.csv", "whtc", maps,
                            idle_speed_rpm=800.0, governor_cutoff_rpm=3000.0, dt_s=0.02,
                            t_start_s=1, t_end_s=601).table
    run_closed_loop(params, traj.iloc[:100], FeedForwardOnly())  # compile / load caches
    times = {"mpc": [], "ff_only": []}
    for _ in range(args.repeats):
        for name in times:
            ctl = (RegionScheduledMPC(f"mpc_{args.model}", lpv, cfg, weights, regions)
                   if name == "mpc" else FeedForwardOnly())
            t0 = time.perf_counter()
            df = run_closed_loop(params, traj, ctl)
            times[name].append(time.perf_counter() - t0)
            if name == "mpc":
                fallbacks = int(df.fallback.sum())
                step_ms = df.solve_time_ms.median()
                digest = run_digest(df)
    sim_s = len(traj) * 0.02
    mpc_s, ff_s = statistics.median(times["mpc"]), statistics.median(times["ff_only"])
    print(f"600 s WHTC, plant + MPC: median {mpc_s:.2f} s wall -> {sim_s / mpc_s:.0f}x real time "
          f"(target >= 150x); controller step median {step_ms:.3f} ms, {fallbacks} fallbacks")
    print(f"baseline plant + feed-forward only: {ff_s:.2f} s -> {sim_s / ff_s:.0f}x real time")
    print(json.dumps({"realtime_factor": sim_s / mpc_s, "wall_s": mpc_s,
                      "baseline": "plant_with_feedforward_only",
                      "baseline_realtime_factor": sim_s / ff_s,
                      "controller_share_of_time": (mpc_s - ff_s) / mpc_s,
                      "lpv": args.results or "in-process 3x3 study", "model": args.model,
                      "weights": "study's per region" if tuned else "fixed",
                      "run_digest": digest,
                      "repeats": args.repeats}))


if __name__ == "__main__":
    main()
