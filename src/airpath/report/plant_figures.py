"""Figures of the plant stage: the thermal step comparison and the set-point maps."""

from __future__ import annotations

import numpy as np
import pandas as pd

from airpath.report.style import COLORS, figure, save


def step_comparison_figure(df: pd.DataFrame, png_path) -> None:
    """The study's Figs. 2-3: inputs (EGR, VGT; fuel, speed) and p_im, x_egr of both cases."""
    fig, ax = figure(4, 1, width_in=7.0, height_in=8.0, sharex=True)
    one = df[df["case"] == "I"]
    ax[0, 0].plot(one["t_s"], one["u_egr_pct"], label="EGR [% open]", color="tab:brown")
    ax[0, 0].plot(one["t_s"], one["u_vgt_pct"], label="VGT [% closed]", color="tab:cyan")
    ax[0, 0].set_ylabel("actuator [%]")
    ax[0, 0].legend(loc="best")
    a2 = ax[1, 0]
    a2.plot(one["t_s"], one["fuel_mm3"], color="tab:brown")
    a2.set_ylabel("fuel [mm$^3$/stroke]")
    a3 = a2.twinx()
    a3.plot(one["t_s"], one["speed_rpm"], color="tab:cyan")
    a3.set_ylabel("speed [rpm]", color="tab:cyan")
    for case, label in (("I", "Case I (walls at steady state)"),
                        ("II", "Case II (transient walls)")):
        d = df[df["case"] == case]
        c = COLORS[f"case_{case}"]
        ax[2, 0].plot(d["t_s"], d["p_im_bar"], color=c, label=label)
        ax[3, 0].plot(d["t_s"], d["x_egr"] * 100, color=c, label=label)
    ax[2, 0].set_ylabel("$p_{im}$ [bar]")
    ax[3, 0].set_ylabel("$x_{egr}$ [%]")
    ax[2, 0].legend(loc="best")
    ax[3, 0].set_xlabel("time [s]")
    ax[0, 0].set_title("Step comparison: same inputs, steady-state vs transient wall temperatures")
    save(fig, png_path)


def setpoint_maps_figure(table: pd.DataFrame, png_path) -> None:
    """Contour maps of the set-points and feed-forward over (speed, fuel)."""
    t = table.sort_values(["speed_rpm", "fuel_mm3"])
    s = np.unique(t["speed_rpm"])
    f = np.unique(t["fuel_mm3"])
    panels = [("p_im_bar", "$p_{im}$ target [bar]", 1.0), ("x_egr", "$x_{egr}$ target [%]", 100.0),
              ("u_egr_pct", "EGR feed-forward [% open]", 1.0),
              ("u_vgt_pct", "VGT feed-forward [% closed]", 1.0),
              ("lambda", "$\\lambda_O$ [-]", 1.0), ("torque_nm", "torque [N m]", 1.0)]
    fig, ax = figure(2, 3, width_in=10.0, height_in=5.6)
    for k, (col, label, scale) in enumerate(panels):
        a = ax[k // 3, k % 3]
        z = t[col].to_numpy(float).reshape(s.size, f.size).T * scale
        if col == "lambda":
            z = np.minimum(z, 4.0)
            label += " (shown up to 4)"
        cs = a.contourf(s, f, z, levels=14, cmap="viridis")
        a.plot(*np.meshgrid(s, f), "k.", ms=2)
        fig.colorbar(cs, ax=a)
        a.set_title(label)
        a.set_xlabel("speed [rpm]")
        a.set_ylabel("fuel [mm$^3$/stroke]")
    save(fig, png_path)
