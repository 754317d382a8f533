"""Figures of the calibration stage: the region map and the tuning example (study Figs. 7-8)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from airpath.report.style import COLORS, figure, save
from airpath.tuning.regions import REGION_LABELS, REGION_NAMES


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
