"""Figures of the identification stage."""

from __future__ import annotations

import numpy as np
import pandas as pd

from airpath.errors import InputError
from airpath.ident.experiments import INPUT_COLUMNS, STATE_COLUMNS
from airpath.ident.metrics import H_STEPS
from airpath.lpv import coefficient_columns, steady_state_columns
from airpath.lti import free_run, rate_predict
from airpath.report.style import figure, save
from airpath.structure import STRUCTURE_NAMES, ModelStructure
from airpath.study import COLORS, MODELS


def point_model(rows: pd.DataFrame, speed_rpm: float, fuel_mm3: float, structure: str,
                source: str = "config: figures"):
    """(structure, A_lags (na, 2, 2), B (2, p), x_ss (2,), u_ss (m,)) of one grid point's row
    of an identification table."""
    r = rows[(rows.speed_rpm == speed_rpm) & (rows.fuel_mm3 == fuel_mm3)
             & (rows.structure == structure)]
    if r.empty:
        raise InputError(source, "speed_rpm/fuel_mm3", f"a node of the grid ({structure})",
                         (speed_rpm, fuel_mm3))
    r = r.iloc[0]
    m = 3 if "u_ss_fuel_mm3" in rows.columns else 2
    st = ModelStructure.from_spec(structure, r.structure_spec, source)
    coef = r[coefficient_columns(m, st)].to_numpy(float)
    ss = r[steady_state_columns(m)].to_numpy(float)
    n_a = 4 * st.na
    return (st, coef[:n_a].reshape(st.na, 2, 2), coef[n_a:].reshape(2, st.n_regressors),
            ss[:2], ss[2:])


def _validation_split(data: pd.DataFrame, name: str, speed_rpm: float, fuel_mm3: float):
    experiment = MODELS[name].experiment
    m = 3 if experiment == "egr_vgt_fuel" else 2
    d = data
    return d[(d.experiment == experiment) & (d.split == "val") & (d.speed_rpm == speed_rpm)
             & (d.fuel_nominal_mm3 == fuel_mm3)], m


def ident_point_figure(data: dict[str, pd.DataFrame], rows: dict[str, pd.DataFrame],
                       speed_rpm: float, fuel_mm3: float, png_path,
                       structure: str = "delayed") -> None:
    """The study's Figs. 4-5: free-run prediction on the validation split at one point."""
    names = sorted(rows)
    fig, ax = figure(3, len(names), width_in=5.0 * len(names), height_in=7.0, sharex=True)
    for j, name in enumerate(names):
        st, A, B, x_ss, u_ss = point_model(rows[name], speed_rpm, fuel_mm3, structure,
                                           "config: figures.ident_point")
        pt, m = _validation_split(data[name], name, speed_rpm, fuel_mm3)
        x = pt[list(STATE_COLUMNS)].to_numpy()
        u = pt[list(INPUT_COLUMNS[:m])].to_numpy()
        h = st.history
        pred = x_ss + free_run(A, B, x[:h] - x_ss, st.lagged_inputs(u - u_ss))
        t = pt.t_s.to_numpy()
        case = MODELS[name].case
        for i, (label, scale) in enumerate((("$p_{im}$ [bar]", 1.0), ("$x_{egr}$ [%]", 100.0))):
            ax[i, j].plot(t, x[:, i] * scale, color=COLORS["plant"], label=f"plant, Case {case}")
            ax[i, j].plot(t, pred[:, i] * scale, color=COLORS[name], ls="--",
                          label=f"Model {name} (free run, {structure})")
            ax[i, j].set_ylabel(label)
            err = np.mean(np.abs(pred[h:, i] - x[h:, i])) * scale
            ax[i, j].set_title(f"Model {name}: mean |error| {err:.4f}"
                               + (" bar" if i == 0 else " %-points"))
            ax[i, j].legend(loc="best")
        ax[2, j].plot(t, u[:, 0], label="EGR [% open]", color="tab:brown")
        ax[2, j].plot(t, u[:, 1], label="VGT [% closed]", color="tab:cyan")
        if m == 3:
            ax[2, j].plot(t, u[:, 2], label="fuel [mm$^3$/stroke]", color="tab:red")
        ax[2, j].set_ylabel("inputs")
        ax[2, j].set_xlabel("time [s]")
        ax[2, j].legend(loc="best")
    fig.suptitle(f"Validation split at {speed_rpm:g} rpm, {fuel_mm3:g} mm$^3$/stroke")
    save(fig, png_path)


def ahead_prediction_figure(data: pd.DataFrame, rows: pd.DataFrame, model: str,
                            points: list[tuple[float, float]], png_path,
                            horizon: int = H_STEPS) -> None:
    """Measured response to the validation inputs against each structure's prediction
    ``horizon`` steps (1 s) ahead, as the MPC predicts (rate form, from the measured state at
    t - 1 s), at a few grid points (columns): what the MPC sees of each structure."""
    fig, ax = figure(2, len(points), width_in=5.0 * len(points), height_in=5.5, sharex=True)
    styles = {"first_order": ("tab:gray", "--"), "delayed": ("tab:blue", "-")}
    for j, (speed_rpm, fuel_mm3) in enumerate(points):
        pt, m = _validation_split(data, model, speed_rpm, fuel_mm3)
        x = pt[list(STATE_COLUMNS)].to_numpy()
        u = pt[list(INPUT_COLUMNS[:m])].to_numpy()
        t = pt.t_s.to_numpy()
        for i, scale in enumerate((1.0, 100.0)):
            ax[i, j].plot(t, x[:, i] * scale, color=COLORS["plant"], lw=1.2, label="plant")
        for structure in STRUCTURE_NAMES:
            st, A, B, x_ss, u_ss = point_model(rows, speed_rpm, fuel_mm3, structure,
                                               "config: figures.ahead_points")
            starts = np.arange(st.history, x.shape[0] - horizon)
            pred = rate_predict(A, B, x, st.lagged_inputs(u), starts, horizon)
            color, ls = styles[structure]
            for i, scale in enumerate((1.0, 100.0)):
                err = np.mean(np.abs(pred[:, i] - x[starts + horizon, i])) * scale
                ax[i, j].plot(t[starts + horizon], pred[:, i] * scale, color=color, ls=ls,
                              lw=0.8, label=f"{structure} ({st.spec}): mean |e| {err:.4f}")
        for i in range(2):
            ax[i, j].legend(loc="best", fontsize=7)
        ax[0, j].set_title(f"Model {model}, {speed_rpm:g} rpm, {fuel_mm3:g} mm$^3$")
        ax[1, j].set_xlabel("time [s]")
    ax[0, 0].set_ylabel("$p_{im}$ [bar]")
    ax[1, 0].set_ylabel("$x_{egr}$ [%]")
    fig.suptitle(f"Validation split: {horizon}-step-ahead (1 s) predictions, rate form as in "
                 "the MPC")
    save(fig, png_path)


def cycle_validation_figure(res: pd.DataFrame, cycle: str, png_path,
                            structure: str = "delayed") -> None:
    """The study's Fig. 6: LPV Models A, B, C (of one structure) against the plant (Case II)
    over the cycle; model columns are ``p_im_bar_<model>_<structure>``."""
    suffix = f"_{structure}"
    models = sorted(c.removeprefix("p_im_bar_").removesuffix(suffix) for c in res.columns
                    if c.startswith("p_im_bar_") and c.endswith(suffix))
    fig, ax = figure(3, 1, width_in=8.0, height_in=7.0, sharex=True)
    t = res.t_s.to_numpy()
    for i, (col, label, scale) in enumerate((("p_im_bar", "$p_{im}$ [bar]", 1.0),
                                             ("x_egr", "$x_{egr}$ [%]", 100.0))):
        ax[i, 0].plot(t, res[col] * scale, color=COLORS["plant"], lw=1.0, label="plant (Case II)")
        for m in models:
            ax[i, 0].plot(t, res[f"{col}_{m}{suffix}"] * scale, color=COLORS[m], lw=0.8,
                          label=f"LPV Model {m}")
        ax[i, 0].set_ylabel(label)
        ax[i, 0].legend(loc="upper right", ncol=4)
    ax[2, 0].plot(t, res.speed_rpm, color="tab:cyan")
    ax[2, 0].set_ylabel("speed [rpm]")
    a2 = ax[2, 0].twinx()
    a2.plot(t, res.fuel_mm3, color="tab:brown", lw=0.8)
    a2.set_ylabel("fuel [mm$^3$/stroke]", color="tab:brown")
    ax[2, 0].set_xlabel(f"{cycle.upper()} time [s]")
    ax[0, 0].set_title(f"Open-loop validation over the {cycle.upper()} ({structure} "
                       "structure): feed-forward +-5 % perturbations")
    save(fig, png_path)
