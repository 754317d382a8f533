"""The cycle limits' method (airpath.tuning.cycle_limits) against the finite-difference
least-squares baseline, and the DAG setting against a finer one (docs/cycle-limits.md).

    python benchmarks/cycle_limits.py [--results results] [--config config/config.yaml]
        [--part method|crosscheck|all] [--window 360 380] [--problems 20] [--nfev 12 30]
        [--receding 360 364] [--crosscheck-window 340 400] [--finer-blocks]

method: the causal limit's re-solve problems along --window (the busiest 20 s of WHTC 0-600 s;
every n-th of a run with the DAG's setting), each solved in this process by the DAG's
Gauss-Newton (config closed_loop.cycle_limits.iterations) and by bounded least squares with
batched finite-difference Jacobians (max_nfev each of --nfev; benchmarks/cycle_limit.py used
12): median CPU per re-solve, engine-periods simulated, and J of each; then the receding horizon
over --receding by both (J of the applied trajectory, CPU).
crosscheck: the causal limit over --crosscheck-window with the DAG's setting and with a finer
one, the same problem solved closer to its optimum (10 linearisations per re-solve, the plant
linearised at every sample; with --finer-blocks also 0.1 s blocks over the whole horizon, a
different problem): tracking errors, travel, J and CPU of each.

Last line: JSON with the numbers.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from dataclasses import replace
from pathlib import Path

import numba
import yaml

ROOT = Path(__file__).resolve().parents[1]


def setup(args):
    from airpath.engine.params import EngineParams
    from airpath.engine.torque import cycle_window
    from airpath.io import read_parquet
    from airpath.tuning.cycle_limits import CycleLimitSettings, limit_spec

    cfg = yaml.safe_load((ROOT / args.config).read_text())
    params = EngineParams.from_config(cfg["engine"], base_dir=ROOT)
    traj = read_parquet(Path(args.results) / "cycles" / "whtc.parquet")
    settings = CycleLimitSettings.from_config(cfg["closed_loop"]["cycle_limits"])
    spec = limit_spec("causal", settings, cfg["tuning"]["p_im_scale_bar"],
                      cfg["tuning"]["x_egr_scale"])
    num = cfg["numerics"]
    run = dict(dt_s=num["dt_control_s"], substeps=num["substeps"], u_min=cfg["mpc"]["u_min"],
               u_max=cfg["mpc"]["u_max"])
    return params, traj, settings, spec, run, cycle_window


def summary(df, info) -> dict:
    from airpath.metrics import actuator_travel, tracking_errors

    return {**{k: round(v, 5) for k, v in {**tracking_errors(df), **actuator_travel(df)}.items()},
            "objective_s": round(info["objective_s"], 4),
            "iterations_mean": round(info["iterations_mean"], 2),
            "periods": info["periods"], "cpu_s": round(info["cpu_s"], 1)}


def method(args, params, traj, settings, spec, run, cycle_window) -> dict:
    from airpath.tuning.cycle_limits import cycle_limit, solve_gauss_newton, solve_least_squares

    problems = []
    win = cycle_window(traj, args.window)
    n_solves = len(win) // round(settings.resolve_s / run["dt_s"])
    every = max(1, n_solves // args.problems)
    count = [0]

    def keep(prob, z0):
        if count[0] % every == 0:
            problems.append((prob, z0))
        count[0] += 1

    cycle_limit(params, win, spec, settings, run["dt_s"], run["substeps"], run["u_min"],
                run["u_max"], on_solve=keep)
    rows = {"gauss_newton": [], **{f"least_squares_{n}": [] for n in args.nfev}}
    for prob, z0 in problems:
        for name in rows:
            prob.periods = 0
            t0 = time.process_time()
            if name == "gauss_newton":
                _, info = solve_gauss_newton(prob, z0, spec.iterations)
            else:
                _, info = solve_least_squares(prob, z0, int(name.rsplit("_", 1)[1]))
            rows[name].append((time.process_time() - t0, info["J"], prob.periods))
    out = {"problems": len(problems), "window_s": args.window}
    for name, r in rows.items():
        out[name] = {"cpu_ms_median": round(1e3 * statistics.median(v[0] for v in r), 2),
                     "periods_median": statistics.median(v[2] for v in r),
                     "J_median": round(statistics.median(v[1] for v in r), 5)}
    base = rows[f"least_squares_{max(args.nfev)}"]
    ratio = [g[1] / b[1] for g, b in zip(rows["gauss_newton"], base, strict=True)]
    out["J_ratio_gn_to_ls_median"] = round(statistics.median(ratio), 5)
    out["J_ratio_gn_to_ls_max"] = round(max(ratio), 5)
    out["speedup_median"] = round(statistics.median(b[0] for b in base)
                                  / statistics.median(g[0] for g in rows["gauss_newton"]), 1)
    rec = cycle_window(traj, args.receding)
    out["receding_window_s"] = args.receding
    for name, kw in (("gauss_newton", {}),
                     ("least_squares", {"solver": "least_squares", "max_nfev": max(args.nfev)})):
        df, info = cycle_limit(params, rec, spec, settings, run["dt_s"], run["substeps"],
                               run["u_min"], run["u_max"], **kw)
        out[f"receding_{name}"] = summary(df, info)
    return out


def crosscheck(args, params, traj, settings, spec, run, cycle_window) -> dict:
    from airpath.tuning.cycle_limits import cycle_limit, limit_spec

    win = cycle_window(traj, args.crosscheck_window)
    finer = replace(settings, iterations=10)
    if args.finer_blocks:
        finer = replace(finer, fine_s=settings.horizon_s)
    out = {"window_s": args.crosscheck_window}
    for name, s, kw in (("dag", settings, {}), ("finer", finer, {"lin_every": 1})):
        sp = limit_spec("causal", s, spec.p_im_scale_bar, spec.x_egr_scale)
        df, info = cycle_limit(params, win, sp, s, run["dt_s"], run["substeps"], run["u_min"],
                               run["u_max"], **kw)
        out[name] = summary(df, info)
    d, f = out["dag"], out["finer"]
    out["finer_lower_pct"] = {k: round(100 * (d[k] - f[k]) / d[k], 2) for k in (
        "objective_s", "mean_abs_err_p_im_bar", "mean_abs_err_x_egr")}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--results", default="results")
    ap.add_argument("--config", default="config/config.yaml")
    ap.add_argument("--part", choices=("method", "crosscheck", "all"), default="all")
    ap.add_argument("--window", nargs=2, type=float, default=[360.0, 380.0])
    ap.add_argument("--problems", type=int, default=20)
    ap.add_argument("--nfev", nargs="+", type=int, default=[12, 30])
    ap.add_argument("--receding", nargs=2, type=float, default=[360.0, 364.0])
    ap.add_argument("--crosscheck-window", nargs=2, type=float, default=[340.0, 400.0])
    ap.add_argument("--finer-blocks", action="store_true")
    args = ap.parse_args()
    numba.set_num_threads(1)
    ctx = setup(args)
    out = {}
    if args.part in ("method", "all"):
        out["method"] = method(args, *ctx)
        print(json.dumps(out["method"], indent=1), flush=True)
    if args.part in ("crosscheck", "all"):
        out["crosscheck"] = crosscheck(args, *ctx)
        print(json.dumps(out["crosscheck"], indent=1), flush=True)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
