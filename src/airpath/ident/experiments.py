"""Plant experiments for identification: random-step excitation at every grid point (one
vectorized batch run per case and split), and per-point identification of Models A, B, C.

Models and their data (the study's Section II.B):
    A: Case I plant (walls at steady state), inputs EGR and VGT excited;
    B: Case II plant (transient walls), inputs EGR and VGT excited;
    C: Case II plant, EGR, VGT and fuel excited, fuel a third model input.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pandas as pd

from airpath.engine.params import EngineParams
from airpath.engine.plant import make_plant
from airpath.engine.simulate import p_im_bar_x_egr
from airpath.errors import InputError
from airpath.ident.arx import fit_arx_lstsq
from airpath.ident.excitation import random_step_inputs
from airpath.ident.point import IdentConfig, identify_point
from airpath.ident.select import PointData, neighbour_prior, select_structure
from airpath.lpv import fill_absent_coefficients
from airpath.structure import ModelStructure
from airpath.study import EXPERIMENT_INPUTS, model_spec

# inputs excited per experiment (its seed offset follows this order)
EXPERIMENTS = {name: len(inputs) for name, inputs in EXPERIMENT_INPUTS.items()}
INPUT_COLUMNS = ("u_egr_pct", "u_vgt_pct", "fuel_mm3")
STATE_COLUMNS = ("p_im_bar", "x_egr")


@dataclass(frozen=True)
class ExcitationSpec:
    """Random-step excitation (config section ``excitation``)."""

    duration_s: float = 60.0  # per point and split
    step_fraction: float = 0.1  # step amplitude / steady-state magnitude
    min_abs_step_egr_pct: float = 2.0  # floor so a nearly closed valve is still excited
    min_abs_step_vgt_pct: float = 2.0
    min_abs_step_fuel_mm3: float = 1.0
    hold_min_s: float = 0.4
    hold_max_s: float = 3.0
    distribution: str = "sign"  # 'sign': +-step_fraction; 'uniform': in [-1, 1] x step
    seed_train: int = 1
    seed_val: int = 2

    @classmethod
    def from_config(cls, section: dict) -> ExcitationSpec:
        """From its config section (the keys are the fields)."""
        return cls(**section)

    def __post_init__(self):
        if self.seed_train == self.seed_val:
            raise InputError("config: excitation", "seed_val",
                             "a seed different from seed_train (independent splits)",
                             self.seed_val)
        if not 0 < self.hold_min_s <= self.hold_max_s:
            raise InputError("config: excitation", "hold_min_s/hold_max_s",
                             "0 < hold_min_s <= hold_max_s")


def excitation_inputs(spec: ExcitationSpec, u_ss: np.ndarray, n_samples: int, dt_s: float,
                      seed: int, point: int, with_fuel: bool) -> np.ndarray:
    """Input series (n, 3) [EGR % open, VGT % closed, fuel mm^3] for one point and split;
    fuel held at its steady value unless ``with_fuel``. The generator is seeded by
    (seed, point) so each point's signal is reproducible on its own."""
    m = 3 if with_fuel else 2
    rng = np.random.default_rng([seed, point])
    steps = random_step_inputs(
        n_samples, dt_s, u_ss[:m], spec.step_fraction, spec.hold_min_s, spec.hold_max_s, rng,
        lower=np.array([0.0, 0.0, 0.0])[:m], upper=np.array([100.0, 100.0, np.inf])[:m],
        min_abs_step=np.array([spec.min_abs_step_egr_pct, spec.min_abs_step_vgt_pct,
                               spec.min_abs_step_fuel_mm3])[:m],
        distribution=spec.distribution)
    u = np.repeat(u_ss[None, :], n_samples, axis=0)
    u[:, :m] = steps
    return u


def run_excitation(params: EngineParams, steady: pd.DataFrame, spec: ExcitationSpec,
                   transient: bool, experiments: tuple[str, ...], dt_s: float, substeps: int,
                   progress: Callable[[int, int], None] | None = None) -> pd.DataFrame:
    """Excite every grid point of ``steady`` (the steady-state table) from its equilibrium.

    Returns the long table: point, speed_rpm, fuel_nominal_mm3, experiment, split, t_s,
    u_egr_pct, u_vgt_pct, fuel_mm3, p_im_bar, x_egr (outputs at each sample, inputs applied
    over the following period).
    """
    pts = steady.reset_index(drop=True)
    n_pts = len(pts)
    u_ss = pts[["u_egr_pct", "u_vgt_pct", "fuel_mm3"]].to_numpy(float)
    n = int(round(spec.duration_s / dt_s))
    plant = make_plant(params, transient=transient, dt_s=dt_s, substeps=substeps)
    frames = []
    jobs = [(e, s, seed) for e in experiments
            for s, seed in (("train", spec.seed_train), ("val", spec.seed_val))]
    for j, (experiment, split, seed) in enumerate(jobs):
        if experiment not in EXPERIMENTS:
            raise InputError("excitation", "experiment", f"one of {list(EXPERIMENTS)}", experiment)
        # Different seeds per experiment too, so Model C's data is not Model B's plus fuel.
        seed_e = seed + 1000 * list(EXPERIMENTS).index(experiment)
        u = np.stack([excitation_inputs(spec, u_ss[i], n, dt_s, seed_e, i,
                                        experiment == "egr_vgt_fuel") for i in range(n_pts)])
        speed = np.repeat(pts["speed_rpm"].to_numpy(float)[:, None], n, axis=1)
        state = plant.start(pts["speed_rpm"], pts["fuel_mm3"], pts["u_egr_pct"],
                            pts["u_vgt_pct"])
        out = plant.simulate(state, speed, u[:, :, 2], u[:, :, 0], u[:, :, 1],
                             signals=("p_im_bar", "x_egr"))
        plant.release(state)
        p_im, x_egr = p_im_bar_x_egr(out)
        frames.append(pd.DataFrame({
            "point": np.repeat(np.arange(n_pts), n),
            "speed_rpm": speed.ravel(),
            "fuel_nominal_mm3": np.repeat(u_ss[:, 2], n),
            "experiment": experiment,
            "split": split,
            "t_s": np.tile(dt_s * np.arange(n), n_pts),
            "u_egr_pct": u[:, :, 0].ravel(),
            "u_vgt_pct": u[:, :, 1].ravel(),
            "fuel_mm3": u[:, :, 2].ravel(),
            "p_im_bar": p_im.ravel(),
            "x_egr": x_egr.ravel(),
        }))
        if progress is not None:
            progress(j + 1, len(jobs))
    df = pd.concat(frames, ignore_index=True)
    df["experiment"] = df["experiment"].astype("category")
    df["split"] = df["split"].astype("category")
    return df


def identify_grid(data: pd.DataFrame, steady: pd.DataFrame, model: str, config: IdentConfig,
                  progress: Callable[[int, int], None] | None = None,
                  log: Callable[[str], None] | None = None) -> pd.DataFrame:
    """Identify ``model`` ('A' | 'B' | 'C') at every point of the excitation ``data`` (of the
    model's case), in both structures: the study's first order, and the delayed structure
    chosen on the validation splits (``select.select_structure``). Each point's fit is pulled
    toward its grid neighbours' least-squares estimate where that lowers its validation error
    (``identify_point``'s ridge). Returns one row per point and structure (first order first;
    see airpath.ident.point.point_row_columns; coefficient columns of the other structure
    are NaN)."""
    experiment = model_spec(model).experiment
    m = EXPERIMENTS[experiment]
    sub = data[data["experiment"] == experiment]
    if sub.empty:
        raise InputError("excitation data", "experiment", f"rows of experiment '{experiment}'",
                         "none")
    pts = steady.reset_index(drop=True)
    groups = {key: g for key, g in sub.groupby(["point", "split"], observed=True)}
    speeds = np.unique(pts["speed_rpm"].to_numpy(float))
    fuels = np.unique(pts["fuel_mm3"].to_numpy(float))
    cols_u = list(INPUT_COLUMNS[:m])
    series, point_data, nodes = [], [], []
    for i, r in enumerate(pts.itertuples()):
        try:
            tr, va = groups[(i, "train")], groups[(i, "val")]
        except KeyError as exc:
            raise InputError("excitation data", "point/split",
                             f"train and val rows for point {i}", "missing") from exc
        x_ss = np.array([r.p_im_bar, r.x_egr])
        u_ss = np.array([r.u_egr_pct, r.u_vgt_pct, r.fuel_mm3])[:m]
        xt, ut = tr[list(STATE_COLUMNS)].to_numpy(), tr[cols_u].to_numpy()
        xv, uv = va[list(STATE_COLUMNS)].to_numpy(), va[cols_u].to_numpy()
        series.append((r, xt, ut, xv, uv, x_ss, u_ss))
        point_data.append(PointData(xt - x_ss, ut - u_ss, xv - x_ss, uv - u_ss))
        nodes.append((int(np.searchsorted(speeds, r.speed_rpm)),
                      int(np.searchsorted(fuels, r.fuel_mm3))))

    delayed, scores = select_structure(point_data, m, config.max_delay_samples, config.max_taps,
                                       config.max_state_lags, log=log)
    first = ModelStructure.first_order(m)
    if log is not None:
        log(f"model {model}: delayed structure {delayed.spec} (validation score "
            f"{scores[delayed.spec]:.4g}; first order {scores[first.spec]:.4g})")
    rows = []
    n_total = 2 * len(series)
    for st in (first, delayed):
        ls_rows = {}
        for node, p in zip(nodes, point_data, strict=True):
            A, B = fit_arx_lstsq(p.dx_train, p.du_train, st)
            ls_rows[node] = np.hstack(list(A) + [B])
        prior = neighbour_prior(ls_rows, st.na)
        for node, (r, xt, ut, xv, uv, x_ss, u_ss) in zip(nodes, series, strict=True):
            res = identify_point(xt, ut, xv, uv, x_ss, u_ss, speed_rpm=r.speed_rpm,
                                 fuel_mm3=r.fuel_mm3, config=config, label=model, structure=st,
                                 prior=prior[node])
            rows.append(res.row())
            if progress is not None:
                progress(len(rows), n_total)
    return fill_absent_coefficients(pd.DataFrame(rows))
