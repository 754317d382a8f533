"""Figures of the closed-loop stage: cycle tracking (study Figs. 11-12) and tip-in/out (Fig. 10)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from airpath.report.style import figure, save
from airpath.study import COLORS, LABELS


def hardest_window(df: pd.DataFrame, width_s: float = 20.0) -> tuple[float, float]:
    """The window of ``width_s`` where the p_im target moves most (sum of |changes|)."""
    t = df.t_s.to_numpy()
    move = np.abs(np.diff(df.p_im_trg_bar.to_numpy(), prepend=df.p_im_trg_bar.iloc[0]))
    dt = t[1] - t[0]
    n = max(1, int(round(width_s / dt)))
    if n >= t.size:
        return float(t[0]), float(t[-1])
    c = np.convolve(move, np.ones(n), mode="valid")
    k = int(np.argmax(c))
    return float(t[k]), float(t[k] + width_s)


def closed_loop_figure(runs: dict[str, pd.DataFrame], cycle: str, png_path) -> None:
    """p_im and x_egr tracking of every controller over the window, and a zoom."""
    first = next(iter(runs.values()))
    z0, z1 = hardest_window(first)
    fig, ax = figure(2, 2, width_in=11.0, height_in=6.5, width_ratios=[2.2, 1.0])
    for i, (col, trg, label, scale) in enumerate((("p_im_bar", "p_im_trg_bar", "$p_{im}$ [bar]", 1),
                                                 ("x_egr", "x_egr_trg", "$x_{egr}$ [%]", 100))):
        for j, sel in enumerate((slice(None), (first.t_s >= z0) & (first.t_s <= z1))):
            a = ax[i, j]
            d0 = first[sel]
            a.plot(d0.t_s, d0[trg] * scale, color=COLORS["target"], lw=1.0, label="target")
            for name, df in runs.items():
                d = df[sel]
                a.plot(d.t_s, d[col] * scale, color=COLORS.get(name), lw=0.8,
                       label=LABELS.get(name, name))
            a.set_ylabel(label)
            a.set_xlabel(f"{cycle.upper()} time [s]")
        ax[i, 0].axvspan(z0, z1, color="0.85", zorder=0)
    ax[0, 0].legend(loc="upper left", ncol=3)
    ax[0, 0].set_title(f"Tracking over the {cycle.upper()} window (shaded: zoom)")
    ax[0, 1].set_title(f"zoom on the hardest transient, {z0:.0f}-{z1:.0f} s")
    save(fig, png_path)


def tip_in_out_figure(df: pd.DataFrame, png_path) -> None:
    """p_im and x_egr of the three MPCs after a fuel tip-in (left) and tip-out (right)."""
    fig, ax = figure(2, 2, width_in=9.0, height_in=6.0, sharex=True)
    for j, direction in enumerate(("tip_in", "tip_out")):
        d = df[df.direction == direction]
        for i, (col, trg, label, scale) in enumerate(
                (("p_im_bar", "p_im_trg_bar", "$p_{im}$ [bar]", 1),
                 ("x_egr", "x_egr_trg", "$x_{egr}$ [%]", 100))):
            a = ax[i, j]
            one = d[d.controller == d.controller.iloc[0]]
            a.plot(one.t_s, one[trg] * scale, color=COLORS["target"], lw=1.0, label="target")
            for name, g in d.groupby("controller"):
                a.plot(g.t_s, g[col] * scale, color=COLORS.get(name), label=LABELS.get(name, name))
            a.set_ylabel(label)
            a.set_xlabel("time after the fuel step [s]")
        ax[0, j].set_title(direction.replace("_", "-"))
    ax[0, 0].legend(loc="best")
    save(fig, png_path)


def robustness_figure(samples: pd.DataFrame, cycle: str, png_path) -> None:
    """Distributions over the Monte Carlo samples of each controller's mean |error|."""
    names = list(dict.fromkeys(samples.controller))
    fig, ax = figure(1, 2, width_in=9.0, height_in=3.8)
    panels = (("mean_abs_err_p_im_bar", "mean $|e_{p_{im}}|$ [bar]", 1),
              ("mean_abs_err_x_egr", "mean $|e_{x_{egr}}|$ [%]", 100))
    for j, (col, label, scale) in enumerate(panels):
        a = ax[0, j]
        data = [samples.loc[samples.controller == n, col].to_numpy() * scale for n in names]
        box = a.boxplot(data, tick_labels=[LABELS.get(n, n) for n in names], patch_artist=True)
        for patch, n in zip(box["boxes"], names, strict=True):
            patch.set_facecolor(COLORS.get(n, "white"))
            patch.set_alpha(0.5)
        a.set_ylabel(label)
        a.tick_params(axis="x", rotation=30)
    n = samples["sample"].nunique()
    fig.suptitle(f"Robustness over the {cycle.upper()}: {n} plant and sensor perturbations")
    save(fig, png_path)


def solve_time_figure(runs: dict[str, pd.DataFrame], cycle: str, period_ms: float,
                      png_path) -> None:
    """Controller step times: histogram and CDF against the control period, and iterations."""
    fig, ax = figure(1, 3, width_in=12.0, height_in=3.8)
    for name, df in runs.items():
        t = np.sort(df.solve_time_ms.to_numpy())
        c = COLORS.get(name)
        ax[0, 0].hist(t, bins=np.logspace(np.log10(max(t.min(), 1e-3)), np.log10(period_ms), 60),
                      histtype="step", color=c, label=LABELS.get(name, name))
        ax[0, 1].plot(t, np.arange(1, t.size + 1) / t.size, color=c, label=LABELS.get(name, name))
        ax[0, 2].hist(df.iterations, bins=40, histtype="step", color=c,
                      label=LABELS.get(name, name))
    for a in ax[0, :2]:
        a.set_xscale("log")
        a.axvline(period_ms, color="k", ls="--", lw=1.0, label=f"period {period_ms:g} ms")
        a.set_xlabel("controller step time [ms]")
    ax[0, 0].set_ylabel("steps")
    ax[0, 1].set_ylabel("fraction of steps")
    ax[0, 2].set_xlabel("OSQP iterations")
    ax[0, 2].set_ylabel("steps")
    ax[0, 0].legend(loc="best")
    ax[0, 1].set_title(f"{cycle.upper()}: step times on this machine (an ECU is 10-50x slower)")
    save(fig, png_path)
