"""Figures of the calibration stage: the region map (study Fig. 9), the tuning example (Fig. 8)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from airpath.report.style import figure, save
from airpath.study import COLORS, REGION_LABELS, REGION_NAMES


def regions_figure(table: pd.DataFrame, png_path) -> None:
    """The six regions over (speed, fuel): one marker colour per region."""
    fig, ax = figure(1, 1, width_in=6.5, height_in=4.5)
    a = ax[0, 0]
    cmap = {1: "tab:blue", 2: "tab:cyan", 3: "tab:green", 4: "tab:red", 5: "tab:orange",
            6: "tab:purple"}
    for r in sorted(REGION_NAMES):
        d = table[table.region == r]
        a.scatter(d.speed_rpm, d.fuel_mm3, s=90, marker="s", color=cmap[r],
                  label=f"{r} {REGION_LABELS[r]}: {REGION_NAMES[r]} ({len(d)})")
    a.set_xlabel("speed [rpm]")
    a.set_ylabel("fuel [mm$^3$/stroke]")
    a.set_title("Calibration regions (speed / fuel / EGR rate, L = low, H = high)")
    a.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7)
    save(fig, png_path)


def tuning_example_figure(runs: dict[str, pd.DataFrame], desired: dict, title: str,
                          png_path) -> None:
    """p_im and x_egr after a fuel step: target, desired G(z) response, and the closed loop with
    each weight set in ``runs`` (e.g. 'start weights', 'tuned weights')."""
    fig, ax = figure(2, 1, width_in=6.5, height_in=5.5, sharex=True)
    first = next(iter(runs.values()))
    t = first.t_s.to_numpy()
    styles = ["--", "-"]
    for i, (col, trg, label, scale, key) in enumerate(
            (("p_im_bar", "p_im_trg_bar", "$p_{im}$ [bar]", 1.0, "p_im"),
             ("x_egr", "x_egr_trg", "$x_{egr}$ [%]", 100.0, "x_egr"))):
        a = ax[i, 0]
        target = first[trg].to_numpy()
        a.plot(t, target * scale, color=COLORS["target"], lw=0.8, label="target")
        y0 = target[t < 0][-1] if np.any(t < 0) else target[0]
        want = desired[key].step(t, y0, target[-1], 0.0)
        a.plot(t, want * scale, color=COLORS["desired"], ls=":", lw=1.5,
               label="desired $G(z)$ response")
        for k, (name, df) in enumerate(runs.items()):
            a.plot(t, df[col] * scale, ls=styles[k % 2], label=name)
        a.set_ylabel(label)
        a.legend(loc="best")
    ax[1, 0].set_xlabel("time after the fuel step [s]")
    ax[0, 0].set_title(title)
    save(fig, png_path)


def response_limits_figure(table: pd.DataFrame, series: pd.DataFrame, png_path) -> None:
    """The plant's response limit: top, the limit's t90 of p_im and x_egr per calibration step
    (point and rise/fall; 'not reached' at the top of the axis, zero-size steps left out);
    bottom, the optimal p_im and x_egr of the tip-in/out against their targets."""
    fig, ax = figure(2, 2, width_in=10.0, height_in=7.0)
    cal = table[table.case.isin(["rise", "fall"])]
    labels = list(dict.fromkeys(cal.point))
    for j, (out, name) in enumerate((("p_im", "$p_{im}$"), ("x_egr", "$x_{egr}$"))):
        a = ax[0, j]
        d = cal[cal.output == out]
        finite = d.t90_s[np.isfinite(d.t90_s)]
        top = 1.15 * float(finite.max()) if len(finite) else 1.0
        for case, marker, color in (("rise", "^", "tab:red"), ("fall", "v", "tab:blue")):
            g = d[d.case == case]
            x = np.array([labels.index(p) for p in g.point], float)
            t90 = g.t90_s.to_numpy(float)
            ok = np.isfinite(t90)
            a.scatter(x[ok], t90[ok], marker=marker, color=color, label=f"{case}")
            miss = np.isinf(t90)
            if miss.any():
                a.scatter(x[miss], np.full(miss.sum(), top), marker="x", color=color,
                          label=f"{case}: 90 % not held in the window")
        a.set_ylim(0.0, top * 1.05)
        a.set_xticks(range(len(labels)), labels, rotation=60, fontsize=7)
        a.set_xlabel("point [rpm/mm$^3$]")
        a.set_ylabel("t90 [s]")
        a.set_title(f"{name}: best t90 on the plant (perfect knowledge)")
        a.legend(loc="best", fontsize=7)
    tip = series[series.case.isin(["tip_in", "tip_out"])]
    for j, (col, trg, label, scale) in enumerate((("p_im_bar", "p_im_trg_bar", "$p_{im}$ [bar]", 1),
                                                 ("x_egr", "x_egr_trg", "$x_{egr}$ [%]", 100))):
        a = ax[1, j]
        for case, color in (("tip_in", "tab:red"), ("tip_out", "tab:blue")):
            g = tip[tip.case == case]
            if g.empty:
                continue
            a.plot(g.t_s, g[trg] * scale, color=color, lw=0.8, ls="--",
                   label=f"{case.replace('_', '-')} target")
            a.plot(g.t_s, g[col] * scale, color=color, label=f"{case.replace('_', '-')} limit")
        a.set_xlabel("time after the fuel step [s]")
        a.set_ylabel(label)
        a.legend(loc="best", fontsize=7)
    ax[1, 0].set_title("tip-in/out: the optimal response")
    save(fig, png_path)
