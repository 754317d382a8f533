"""Experiment: how well could any controller track a cycle window on the Case II plant?

    python benchmarks/cycle_limit.py [--results results] [--window 0 600] [--move-weight 3]
                                     [--x-egr-weight 1]

Receding chunks with perfect knowledge of the plant, the cycle and the targets: over each 6 s
chunk the inputs (piecewise constant over 0.2 s blocks, within the hard bounds) minimise the
squared errors of p_im (scaled by 0.1 bar) and x_egr (0.01 / sqrt(x-egr-weight)) plus
move-weight x the squared moves (in units of 100 %), by least squares with batched
finite-difference Jacobians; the first 4 s are applied and the next chunk starts from the
plant state reached. Greedy over chunks and a local optimum in each, so a rough lower bound of
what a controller could reach, not a proof. Prints mean |e_p_im|, mean |e_x_egr| and actuator
travel next to feed-forward only's from the results folder's closed loop
(docs/calibration-objective.md quotes the numbers). About 6 min of CPU for 600 s.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numba
import numpy as np
import pandas as pd
import yaml
from scipy.optimize import least_squares

from airpath.engine.model import OUT
from airpath.engine.params import EngineParams
from airpath.engine.simulate import Plant
from airpath.engine.steady_state import equilibrium
from airpath.engine.torque import cycle_window
from airpath.io import read_parquet
from airpath.metrics import actuator_travel, tracking_errors
from airpath.tuning.limits import _replicate

HORIZON, COMMIT, BLOCK = 300, 200, 10   # samples of 20 ms: 6 s, 4 s, 0.2 s


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--results", default="results")
    ap.add_argument("--config", default="config/config.yaml")
    ap.add_argument("--window", nargs=2, type=float, default=[0.0, 600.0])
    ap.add_argument("--move-weight", type=float, default=3.0)
    ap.add_argument("--x-egr-weight", type=float, default=1.0)
    a = ap.parse_args()
    numba.set_num_threads(1)
    cfg = yaml.safe_load(Path(a.config).read_text())
    params = EngineParams.from_config(cfg["engine"])
    dt = float(cfg["numerics"]["dt_control_s"])
    traj = cycle_window(read_parquet(f"{a.results}/cycles/whtc.parquet"), a.window)
    sp, fu = traj.speed_rpm.to_numpy(), traj.fuel_mm3.to_numpy()
    ref = traj[["p_im_trg_bar", "x_egr_trg"]].to_numpy()
    ff = traj[["u_egr_ff_pct", "u_vgt_ff_pct"]].to_numpy()
    plant = Plant(params, transient=True, dt_s=dt, substeps=int(cfg["numerics"]["substeps"]))
    st = plant.new_state(equilibrium(params, sp[0], fu[0], ff[0, 0], ff[0, 1]).x)
    scale = np.array([0.1, 0.01 / np.sqrt(a.x_egr_weight)])
    n = len(traj)
    y_all, u_all, u_last, k = np.zeros((n, 2)), np.zeros((n, 2)), ff[0].copy(), 0
    t0 = time.process_time()
    while k < n:
        h = min(HORIZON, n - k)
        nb = int(np.ceil(h / BLOCK))
        blk = np.minimum(np.arange(h) // BLOCK, nb - 1)

        def residuals(z, k=k, h=h, nb=nb, blk=blk, u_last=u_last):
            m = z.shape[0]
            ue, uv = 100.0 * z[:, :nb][:, blk], 100.0 * z[:, nb:][:, blk]
            y = plant.simulate(_replicate(st, m), np.broadcast_to(sp[k:k + h], (m, h)),
                               np.broadcast_to(fu[k:k + h], (m, h)), ue, uv)
            ep = (y[:, :, OUT["p_im_pa"]] / 1e5 - ref[k:k + h, 0]) / scale[0]
            ex = (y[:, :, OUT["x_egr"]] - ref[k:k + h, 1]) / scale[1]
            ub = 100.0 * np.stack([z[:, :nb], z[:, nb:]], axis=2)
            du = np.diff(np.concatenate([np.broadcast_to(u_last, (m, 1, 2)), ub], axis=1),
                         axis=1).reshape(m, -1) / 100.0
            r = np.concatenate([ep * np.sqrt(dt), ex * np.sqrt(dt),
                                np.sqrt(a.move_weight) * du], axis=1)
            r[~np.isfinite(r)] = 1e3
            return r

        def jac(zv, residuals=residuals):
            zv = np.clip(zv, 0.0, 1.0)
            step = np.where(zv + 1e-3 <= 1.0, 1e-3, -1e-3)
            z = np.repeat(zv[None], zv.size + 1, axis=0)
            z[1 + np.arange(zv.size), np.arange(zv.size)] += step
            r = residuals(z)
            return ((r[1:] - r[0]) / step[:, None]).T

        z0 = np.concatenate([ff[k:k + h:BLOCK, 0][:nb], ff[k:k + h:BLOCK, 1][:nb]]) / 100.0
        sol = least_squares(lambda zv, residuals=residuals: residuals(
            np.clip(zv, 0.0, 1.0)[None])[0], z0, jac=jac, bounds=(0.0, 1.0), method="trf",
            x_scale="jac", max_nfev=12)
        z = np.clip(sol.x, 0.0, 1.0)
        c = min(COMMIT, h)
        ue, uv = 100.0 * z[:nb][blk][:c], 100.0 * z[nb:][blk][:c]
        y = plant.simulate(st, sp[k:k + c], fu[k:k + c], ue, uv)[0]
        y_all[k:k + c] = np.c_[y[:, OUT["p_im_pa"]] / 1e5, y[:, OUT["x_egr"]]]
        u_all[k:k + c] = np.c_[ue, uv]
        u_last = u_all[k + c - 1].copy()
        k += c
    df = pd.DataFrame({"t_s": traj.t_s, "p_im_bar": y_all[:, 0], "x_egr": y_all[:, 1],
                       "p_im_trg_bar": ref[:, 0], "x_egr_trg": ref[:, 1],
                       "u_egr_pct": u_all[:, 0], "u_vgt_pct": u_all[:, 1]})
    # Feed-forward only's closed loop covers the study's window: compare there only.
    same = [float(v) for v in cfg["closed_loop"]["window_s"]] == list(a.window)
    ff_run = read_parquet(f"{a.results}/closed_loop/whtc/ff_only.parquet") if same else None
    for name, run in (("limit", df), ("ff_only", ff_run)):
        if run is None:
            continue
        e, tr = tracking_errors(run), actuator_travel(run)
        print(f"{name:8s} mean|e_p_im| {e['mean_abs_err_p_im_bar']:.4f} bar, mean|e_x_egr| "
              f"{e['mean_abs_err_x_egr']:.4f}, travel EGR {tr['travel_u_egr_pct_per_s']:.2f} "
              f"VGT {tr['travel_u_vgt_pct_per_s']:.2f} %/s")
    print(f"window {a.window}, move weight {a.move_weight}, x_egr weight {a.x_egr_weight}: "
          f"{time.process_time() - t0:.0f} s CPU")


if __name__ == "__main__":
    main()
