"""Figures of the plant stage: the thermal step comparison, the set-point maps and the turbine
efficiency's smoothing."""

from __future__ import annotations

import numpy as np
import pandas as pd

from airpath.report.style import figure, save
from airpath.study import COLORS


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


def plant_smoothing_figure(table: pd.DataFrame, curve, band_rad_s, png_path,
                           speeds_rpm=(800.0, 1000.0, 1200.0, 1400.0)) -> None:
    """Published vs smooth turbine efficiency: c_m(w_t) with its band, and along fuel at low
    speeds the set-point turbo speed, p_im and the VGT-to-p_im gain (published dashed).

    table: rows of ``compare_turbine_efficiency``; curve: dict of arrays w_t_rad_s, published,
    smooth; band_rad_s: (lo, hi) outside which both c_m agree."""
    lo, hi = band_rad_s
    fig, ax = figure(2, 2, width_in=10.0, height_in=7.0)
    a = ax[0, 0]
    a.axvspan(lo, hi, color="0.9", label="smoothing band")
    a.plot(curve["w_t_rad_s"], curve["published"], "k--", label="published fit")
    a.plot(curve["w_t_rad_s"], curve["smooth"], color="tab:blue", label="smooth")
    grid_w = table.loc[table.turbine_efficiency == "smooth", "turbo_speed_rad_s"]
    grid_w = grid_w[(grid_w > curve["w_t_rad_s"][0]) & (grid_w < curve["w_t_rad_s"][-1])]
    a.plot(grid_w, np.full(grid_w.size, -0.08), "|", color="tab:blue", ms=8,
           label="grid points' $w_t$ (smooth)")
    a.set_xlabel("turbo speed $w_t$ [rad/s]")
    a.set_ylabel("$c_m$ [-]")
    a.set_title("$\\eta_t = \\eta_{tm,max} - c_m (BSR - BSR_{opt})^2$")
    a.legend(loc="lower right")
    speeds = [v for v in speeds_rpm if np.isclose(table.speed_rpm, v).any()]
    colors = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown")
    panels = ((ax[0, 1], "turbo_speed_rad_s", 1.0, "set-point turbo speed [rad/s]"),
              (ax[1, 0], "p_im_bar", 1.0, "$p_{im}$ set-point [bar]"),
              (ax[1, 1], "dp_im_du_vgt_bar_per_pct", 1e3,
               "$\\partial p_{im} / \\partial u_{vgt}$ [mbar per % closed]"))
    for a, col, scale, label in panels:
        for k, v in enumerate(speeds):
            for mode, style in (("published", "--"), ("smooth", "-")):
                d = table[(table.turbine_efficiency == mode) & np.isclose(table.speed_rpm, v)]
                d = d.sort_values("fuel_mm3")
                a.plot(d.fuel_mm3, d[col] * scale, style, marker=".", color=colors[k % 6],
                       label=f"{v:g} rpm" if mode == "smooth" else None)
        a.set_xlabel("fuel [mm$^3$/stroke]")
        a.set_ylabel(label)
    ax[0, 1].axhspan(lo, hi, color="0.9")
    ax[0, 1].legend(loc="upper left", title="solid smooth, dashed published")
    ax[1, 1].set_title("VGT-to-$p_{im}$ steady-state gain, EGR held")
    save(fig, png_path)
