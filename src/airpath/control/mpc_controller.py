"""The study's feedback controller in the harness: rate-based LPV MPC with the weights of the
operating point's calibration region (looked up every step, switched in place), on the static
feed-forward or on the model loop's dynamic one (airpath.mpc.feedforward)."""

from __future__ import annotations

import time

import numpy as np
import pandas as pd

from airpath.control.base import StepInfo
from airpath.errors import InputError
from airpath.lpv import LPVModel
from airpath.mpc import MPCConfig, MPCWeights, RateBasedMPC
from airpath.mpc.feedforward import ModelFeedforward
from airpath.regions import RegionTable

WEIGHT_COLUMNS = ("q_p_im", "q_x_egr", "r_egr", "r_vgt")


class RegionScheduledMPC:
    """Controller protocol of airpath.closed_loop around RateBasedMPC.

    weights: {region: MPCWeights}; regions: the grid's RegionTable (None: one weight set, the
    only entry of ``weights``). With cfg.feedforward.kind "model" the feedback builds on the
    model loop's feed-forward and reference (two degrees of freedom); its step time is part of
    the step's solve time.
    """

    def __init__(self, name: str, lpv: LPVModel, cfg: MPCConfig,
                 weights: dict[int, MPCWeights], regions: RegionTable | None = None):
        if not weights:
            raise InputError(name, "weights", "at least one weight set")
        if regions is None and len(weights) != 1:
            raise InputError(name, "regions", "a region table when weights differ by region")
        self.name = name
        self.weights = dict(weights)
        self.regions = regions
        first = next(iter(self.weights.values()))
        self.mpc = RateBasedMPC(lpv, cfg, first)
        self.feedforward = (ModelFeedforward(lpv, cfg.feedforward, cfg.u_min, cfg.u_max)
                            if cfg.feedforward.kind == "model" else None)
        self.preview_steps = self.mpc.preview_steps   # future targets per step (cfg.preview_s)
        self._region = None

    def _weights_at(self, speed_rpm: float, fuel_mm3: float) -> MPCWeights | None:
        if self.regions is None:
            return None
        region = int(self.regions.lookup(speed_rpm, fuel_mm3))
        if region == self._region:
            return None
        if region not in self.weights:
            raise InputError(self.name, "weights", f"a weight set for region {region}")
        self._region = region
        return self.weights[region]

    def reset(self, x0, u0, u_ff0) -> None:
        self._region = None
        self.mpc.reset(x0, u0, u_ff0)
        if self.feedforward is not None:
            self.feedforward.reset(x0, u_ff0)

    def step(self, x_k, r_k, u_ff_k, speed_rpm, fuel_mm3, preview=None):
        t0 = time.perf_counter()
        if self.feedforward is not None:
            r_fb, u_ff_k = self.feedforward.step(r_k, u_ff_k, speed_rpm, fuel_mm3)
            if preview is not None:   # the model loop's offset of the reference, held
                preview = np.asarray(preview, float) + (r_fb - np.asarray(r_k, float))
            r_k = r_fb
        t_ff_ms = (time.perf_counter() - t0) * 1e3
        u, d = self.mpc.step(x_k, r_k, u_ff_k, speed_rpm, fuel_mm3,
                             weights=self._weights_at(speed_rpm, fuel_mm3), preview=preview)
        a, b = abs(float(d.slack[0])), abs(float(d.slack[1]))   # np.max's NaN rule, no ufunc
        return u, StepInfo(solve_time_ms=d.solve_time_ms + t_ff_ms, iterations=int(d.iterations),
                           status=str(d.status), slack=a if (a >= b or a != a) else b,
                           fallback=bool(d.fallback),
                           active_input_bounds=int(d.n_active_input_bounds),
                           active_state_bounds=int(d.n_active_state_bounds))


def weights_by_region(table: pd.DataFrame, model: str, source: str = "weights table"
                      ) -> dict[int, MPCWeights]:
    """{region: MPCWeights} of one model from the tuning table (model, region, q_p_im, ...)."""
    sub = table[table["model"] == model]
    if sub.empty:
        raise InputError(source, "model", f"rows for model {model}", "none")
    return {int(r.region): MPCWeights(**{c: float(getattr(r, c)) for c in WEIGHT_COLUMNS})
            for r in sub.itertuples()}
