"""Figures of the identification stage."""

from __future__ import annotations

import numpy as np
import pandas as pd

from airpath.errors import InputError
from airpath.ident.experiments import INPUT_COLUMNS, MODELS, STATE_COLUMNS
from airpath.ident.simulate import free_run
from airpath.lpv import coefficient_columns, steady_state_columns
from airpath.report.style import COLORS, figure, save


def _point_model(rows: pd.DataFrame, speed_rpm: float, fuel_mm3: float):
    r = rows[(rows.speed_rpm == speed_rpm) & (rows.fuel_mm3 == fuel_mm3)]
    if r.empty:
        raise InputError("config: figures.ident_point", "speed_rpm/fuel_mm3",
                         "a node of the grid", (speed_rpm, fuel_mm3))
    r = r.iloc[0]
    m = 3 if "B_13" in rows.columns else 2
    coef = r[coefficient_columns(m)].to_numpy(float)
    ss = r[steady_state_columns(m)].to_numpy(float)
    return coef[:4].reshape(2, 2), coef[4:].reshape(2, m), ss[:2], ss[2:]


def ident_point_figure(data: dict[str, pd.DataFrame], rows: dict[str, pd.DataFrame],
                       speed_rpm: float, fuel_mm3: float, png_path) -> None:
    """The study's Figs. 4-5: free-run prediction on the validation split at one point."""
    names = sorted(rows)
    fig, ax = figure(3, len(names), width_in=5.0 * len(names), height_in=7.0, sharex=True)
    for j, name in enumerate(names):
        A, B, x_ss, u_ss = _point_model(rows[name], speed_rpm, fuel_mm3)
        m = B.shape[1]
        _, experiment = MODELS[name]
        d = data[name]
        pt = d[(d.experiment == experiment) & (d.split == "val") & (d.speed_rpm == speed_rpm)
               & (d.fuel_nominal_mm3 == fuel_mm3)]
        x = pt[list(STATE_COLUMNS)].to_numpy()
        u = pt[list(INPUT_COLUMNS[:m])].to_numpy()
        pred = x_ss + free_run(A, B, x[0] - x_ss, u - u_ss)
        t = pt.t_s.to_numpy()
        case = MODELS[name][0]
        for i, (label, scale) in enumerate((("$p_{im}$ [bar]", 1.0), ("$x_{egr}$ [%]", 100.0))):
            ax[i, j].plot(t, x[:, i] * scale, color=COLORS["plant"], label=f"plant, Case {case}")
            ax[i, j].plot(t, pred[:, i] * scale, color=COLORS[name], ls="--",
                          label=f"Model {name} (free run)")
            ax[i, j].set_ylabel(label)
            err = np.mean(np.abs(pred[1:, i] - x[1:, i])) * scale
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


def cycle_validation_figure(res: pd.DataFrame, cycle: str, png_path) -> None:
    """The study's Fig. 6: LPV Models A, B, C against the plant (Case II) over the cycle."""
    models = sorted(c.removeprefix("p_im_bar_") for c in res.columns
                    if c.startswith("p_im_bar_"))
    fig, ax = figure(3, 1, width_in=8.0, height_in=7.0, sharex=True)
    t = res.t_s.to_numpy()
    for i, (col, label, scale) in enumerate((("p_im_bar", "$p_{im}$ [bar]", 1.0),
                                             ("x_egr", "$x_{egr}$ [%]", 100.0))):
        ax[i, 0].plot(t, res[col] * scale, color=COLORS["plant"], lw=1.0, label="plant (Case II)")
        for m in models:
            ax[i, 0].plot(t, res[f"{col}_{m}"] * scale, color=COLORS[m], lw=0.8,
                          label=f"LPV Model {m}")
        ax[i, 0].set_ylabel(label)
        ax[i, 0].legend(loc="upper right", ncol=4)
    ax[2, 0].plot(t, res.speed_rpm, color="tab:cyan")
    ax[2, 0].set_ylabel("speed [rpm]")
    a2 = ax[2, 0].twinx()
    a2.plot(t, res.fuel_mm3, color="tab:brown", lw=0.8)
    a2.set_ylabel("fuel [mm$^3$/stroke]", color="tab:brown")
    ax[2, 0].set_xlabel(f"{cycle.upper()} time [s]")
    ax[0, 0].set_title(f"Open-loop validation over the {cycle.upper()}: feed-forward +-5 % "
                       "perturbations")
    save(fig, png_path)
