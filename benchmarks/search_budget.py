"""The calibration's search budget: how each (MPC, region) pair's best objective falls with the
number of evaluations, against the weights another run of the calibration chose
(docs/calibration-search-budget.md).

    python benchmarks/search_budget.py --results R --against OTHER/tuning/weights.parquet
                                       [--budget 32] [--pairs A_3 C_5 ...]
                                       [--active-set-iterations N]

For each pair the search of the study's rule tune_pair runs on R's artefacts with the config's
settings but ``--budget`` evaluations. COBYQA's path does not depend on the budget (it only
stops it), so its first n evaluations are those of a run with budget n: the best objective
after n evaluations is what tuning.search.max_evaluations = n gives. The other run's weights
are then scored once under the same loop (a search of one evaluation started at them), which
tells a search that missed them (their score below this search's best) from an objective that
moved with the loop (the same or a better point here, and a different number there).
--active-set-iterations overrides mpc.active_set_iterations (0: OSQP on every constrained step,
the controller before docs/mpc-active-set-step.md).

Printed per pair: the other run's objective, its weights' score here and the best after n
evaluations; then, per budget, the pairs above either. Last line: JSON.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
import time

import yaml

sys.path.insert(0, os.path.dirname(__file__))
from _small_study import ROOT  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--results", required=True, help="a finished study's artefact folder")
    ap.add_argument("--against", required=True, help="another run's tuning/weights.parquet")
    ap.add_argument("--budget", type=int, default=32)
    ap.add_argument("--pairs", nargs="+", default=None, help="e.g. A_3 C_5 (default: all)")
    ap.add_argument("--active-set-iterations", type=int, default=None)
    args = ap.parse_args()

    import numba
    import numpy as np

    import airpath.tuning.pair as pair_mod
    from airpath.control.factory import ControllerConfig
    from airpath.engine.simulate import Numerics
    from airpath.engine.torque import OperatingMaps
    from airpath.engines import engine_from_config
    from airpath.io import read_parquet
    from airpath.regions import RegionTable
    from airpath.tuning.config import SearchSpace, TuningConfig

    numba.set_num_threads(1)
    cfg = yaml.safe_load((ROOT / "config/config.yaml").read_text())
    res = ROOT / args.results
    mpc = {**cfg["mpc"], "dt_s": cfg["numerics"]["dt_control_s"]}
    if args.active_set_iterations is not None:
        mpc["active_set_iterations"] = args.active_set_iterations
    tuning = TuningConfig.from_config(cfg["tuning"])
    cycle = cfg["tuning"]["cycle"]["cycle"]
    inputs = dict(
        params=engine_from_config(cfg["engine"], base_dir=ROOT),
        maps=OperatingMaps(read_parquet(res / "plant/steady_state.parquet")),
        regions=RegionTable.from_regions(read_parquet(res / "tuning/regions.parquet")),
        cycle=read_parquet(res / f"cycles/{cycle}.parquet"),
        numerics=Numerics.from_config(cfg["numerics"]),
        config=ControllerConfig.from_config(mpc),
        cycle_limit=read_parquet(res / "tuning/cycle_limit.parquet"))
    against = read_parquet(args.against)
    weights = read_parquet(res / "tuning/weights.parquet")
    pairs = args.pairs or [f"{m}_{r}" for m, r in weights[["model", "region"]]
                           .itertuples(index=False)]

    # tune_pair returns the table row; the search's history is its TuningResult's
    results = []
    tune_region = pair_mod.tune_region

    def keep(*a, **k):
        results.append(tune_region(*a, **k))
        return results[-1]

    pair_mod.tune_region = keep

    def search(model, region, start_log10, budget):
        space = tuning.need("mpc_space")
        tun = dataclasses.replace(
            tuning, search=dataclasses.replace(tuning.need("search"), max_evaluations=budget),
            mpc_space=SearchSpace(start_log10 or space.start_log10, space.bounds_log10))
        pair_mod.tune_pair(f"mpc_{model}", region, tuning=tun,
                           limits=read_parquet(res / f"tuning/limits/{region}.parquet"),
                           lpv_table=read_parquet(res / f"lpv/model_{model}.parquet"), **inputs)
        return results[-1]

    def best_at(row, n):   # a search that stopped early keeps its best
        return row["best_after_n"][min(n, len(row["best_after_n"])) - 1]

    rows, t0 = [], time.perf_counter()
    for name in pairs:
        model, region = name.split("_")
        region = int(region)
        other = against[(against["model"] == model) & (against["region"] == region)].iloc[0]
        run = search(model, region, None, args.budget)
        best = np.minimum.accumulate([j for _, j in run.history]).tolist()
        scored = search(model, region, {k: math.log10(float(other[k]))
                                        for k in tuning.need("mpc_space").start_log10}, 1)
        rows.append({"pair": name, "against_objective": float(other["objective"]),
                     "against_weights_here": float(scored.objective), "best_after_n": best})
        print(f"{name}: other run {other['objective']:.6g}, its weights here "
              f"{scored.objective:.6g}; best after 20 / {len(best)} evaluations "
              f"{best_at(rows[-1], 20):.6g} / {best[-1]:.6g}", flush=True)
    wall_s = time.perf_counter() - t0

    by_budget = {}
    for n in range(1, args.budget + 1):
        above_run = [r["pair"] for r in rows if best_at(r, n) > r["against_objective"]]
        above_pt = [r["pair"] for r in rows if best_at(r, n) > r["against_weights_here"]]
        by_budget[n] = {"above_other_objective": above_run,
                        "above_other_weights_here": above_pt}
        if n >= 20:
            print(f"budget {n}: above the other run's objective {above_run or 'none'}; "
                  f"above its weights' score here {above_pt or 'none'}")
    smallest = next((n for n, v in by_budget.items() if not v["above_other_weights_here"]), None)
    print(json.dumps({"results": args.results, "against": args.against, "budget": args.budget,
                      "active_set_iterations": mpc.get("active_set_iterations"),
                      "smallest_budget_no_pair_above_other_weights": smallest,
                      "pairs": rows, "by_budget": by_budget, "wall_s": wall_s}))


if __name__ == "__main__":
    main()
