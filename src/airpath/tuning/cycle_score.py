"""Cycle data in the calibration objective: windows of a cycle segment that the evaluation never
sees, chosen per region, and the score of a closed loop over them against feed-forward only.

A window is ``warm_up_s`` of unscored running (the loop starts at the first sample's equilibrium
and the estimate settles) followed by ``window_s`` scored seconds. Only samples whose operating
point lies in the region being tuned are scored for tracking (the others belong to another
region's weights); actuator travel and constraint violations are scored over every scored
sample, since the same weights drive the whole window.
"""

from __future__ import annotations

from dataclasses import MISSING, dataclass, fields

import numpy as np
import pandas as pd

from airpath.errors import InputError

# (statistic name with its unit, measured column, target column) and (travel name, column)
OUTPUT_COLUMNS = (("p_im_bar", "p_im_bar", "p_im_trg_bar"), ("x_egr", "x_egr", "x_egr_trg"))
ACTUATORS = (("egr_pct_per_s", "u_egr_pct"), ("vgt_pct_per_s", "u_vgt_pct"))
TRAVEL_FLOOR_PCT_PER_S = 0.5   # feed-forward travel below this counts as this (no 0 division)


@dataclass(frozen=True)
class CycleObjectiveConfig:
    """The config's ``tuning.cycle``: cycle name, the segment [s] the calibration may see, the
    scored window length and warm-up [s], windows per region, the weight of the error ratio,
    the travel penalty per unit of travel ratio above the reference's, the travel constraint
    (ratio to the reference's, per actuator), the weight of soft-bound violations and the
    largest error ratio against feed-forward only allowed for either output (a constraint: the
    feedback may trade one output for the other only down to feed-forward only's level). The
    travel reference is the plant's causal limit over the same windows where the calibration
    has it (what the engine needs), else feed-forward only's."""

    cycle: str
    segment_s: tuple[float, float]
    window_s: float
    warm_up_s: float
    n_windows: int
    weight: float = 1.0
    travel_weight: float = 0.5
    travel_max_ratio: float = 1.25
    violation_weight: float = 10.0
    norm_p: float = 1.0
    error_max_ratio: float = 1.0

    @classmethod
    def from_config(cls, section: dict, evaluation_window_s=None,
                    source: str = "config: tuning.cycle") -> CycleObjectiveConfig:
        seg = tuple(float(v) for v in section["segment_s"])
        if len(seg) != 2 or not seg[0] < seg[1]:
            raise InputError(source, "segment_s", "[start, end] with start < end",
                             section["segment_s"])
        if evaluation_window_s is not None:
            a, b = (float(v) for v in evaluation_window_s)
            if seg[0] < b and a < seg[1]:
                raise InputError(source, "segment_s", f"a segment disjoint from the evaluation "
                                 f"window closed_loop.window_s [{a:g}, {b:g}] s", list(seg))
        # The optional weights default to the dataclass's own values.
        optional = {f.name: float(section[f.name]) for f in fields(cls)
                    if f.default is not MISSING and f.name in section}
        out = cls(cycle=str(section["cycle"]), segment_s=seg, window_s=float(section["window_s"]),
                  warm_up_s=float(section["warm_up_s"]), n_windows=int(section["n_windows"]),
                  **optional)
        if not out.norm_p >= 1:
            raise InputError(source, "norm_p", "a number >= 1", out.norm_p)
        if not out.error_max_ratio > 0:
            raise InputError(source, "error_max_ratio", "a number > 0", out.error_max_ratio)
        if not (out.window_s > 0 and out.warm_up_s >= 0 and out.n_windows >= 0):
            raise InputError(source, "window_s/warm_up_s/n_windows",
                             "window_s > 0, warm_up_s >= 0, n_windows >= 0")
        if out.window_s + out.warm_up_s > seg[1] - seg[0]:
            raise InputError(source, "window_s", "warm-up plus window inside the segment",
                             out.window_s + out.warm_up_s)
        return out


@dataclass
class CycleWindow:
    """One window: its trajectory rows (warm-up included), the mask of scored samples and of
    scored samples inside the region, feed-forward only's run over it (the reference of the
    errors) and the causal limit's trajectory over the same samples (of the travel; None:
    feed-forward only's); the plant state every run over it starts from."""

    start_s: float
    traj: pd.DataFrame
    scored: np.ndarray      # (n,) bool
    in_region: np.ndarray   # (n,) bool, a subset of scored
    reference: pd.DataFrame | None = None
    limit: pd.DataFrame | None = None
    x0: np.ndarray | None = None   # (NX,) the plant's start (None: the plant starts itself)


def choose_windows(traj: pd.DataFrame, region_of_sample: np.ndarray, region: int,
                   cfg: CycleObjectiveConfig, activity: np.ndarray | None = None,
                   step_s: float = 1.0) -> list[CycleWindow]:
    """The cfg.n_windows non-overlapping windows of cfg.segment_s (seconds from the cycle's
    first sample) whose scored part has the most ``activity`` (per sample, e.g. feed-forward
    only's normalized tracking error; default 1) on samples in ``region``; windows without any
    such sample are not chosen. Deterministic (ties: the earlier window)."""
    t = traj["t_s"].to_numpy(float)
    t = t - t[0]
    region_of_sample = np.asarray(region_of_sample)
    if region_of_sample.shape != t.shape:
        raise InputError("cycle windows", "region_of_sample", f"one region per sample {t.shape}",
                         region_of_sample.shape)
    seg0, seg1 = cfg.segment_s
    end = t[-1] + (t[1] - t[0] if t.size > 1 else 0.0)   # the last sample covers one period
    if end < seg1 - 1e-9:
        raise InputError("config: tuning.cycle", "segment_s",
                         f"a segment inside the cycle's {end:.0f} s", list(cfg.segment_s))
    length = cfg.warm_up_s + cfg.window_s
    starts = np.arange(seg0, seg1 - length + 1e-9, step_s)
    inside = (region_of_sample == region).astype(float)
    if activity is not None:
        inside = inside * (1e-6 + np.nan_to_num(np.asarray(activity, float)))
    csum = np.concatenate([[0.0], np.cumsum(inside)])

    def idx(time_s):
        return int(np.searchsorted(t, time_s - 1e-9))

    counts = np.array([csum[idx(s + length)] - csum[idx(s + cfg.warm_up_s)] for s in starts])
    counts[counts < 1e-3] = 0.0   # no sample in the region
    chosen: list[float] = []
    for i in np.argsort(-counts, kind="stable"):
        if len(chosen) >= cfg.n_windows or counts[i] <= 0:
            break
        s = float(starts[i])
        if all(abs(s - c) >= length for c in chosen):
            chosen.append(s)
    out = []
    for s in sorted(chosen):
        i0, i1 = idx(s), idx(s + length)
        rows = traj.iloc[i0:i1].reset_index(drop=True)
        tt = t[i0:i1]
        scored = tt >= s + cfg.warm_up_s - 1e-9
        out.append(CycleWindow(s, rows, scored, scored & (region_of_sample[i0:i1] == region)))
    return out


def tracking_activity(df: pd.DataFrame) -> np.ndarray:
    """|p_im error| / 0.1 bar + |x_egr error| / 0.01 per sample of a closed-loop run: where
    the feed-forward leaves something for the feedback to do."""
    return (np.abs(df["p_im_bar"] - df["p_im_trg_bar"]).to_numpy(float) / 0.1
            + np.abs(df["x_egr"] - df["x_egr_trg"]).to_numpy(float) / 0.01)


def window_stats(runs: list[pd.DataFrame], windows: list[CycleWindow],
                 x_min=None, x_max=None, dt_s: float = 0.02) -> dict[str, float]:
    """Pooled over the windows: mean |error| of each output over the in-region samples
    (``e_p_im_bar``, ``e_x_egr``; NaN without any), actuator travel over the scored samples
    (``travel_egr_pct_per_s``, ``travel_vgt_pct_per_s``), mean soft-bound violation of the
    true outputs (``violation``, in units of 0.1 bar / 0.01 x_egr) and the count of QP
    fallbacks."""
    err = {o: [] for o, _, _ in OUTPUT_COLUMNS}
    moves = {a: 0.0 for a, _ in ACTUATORS}
    n_scored, viol, fallbacks = 0, 0.0, 0
    scale = np.array([0.1, 0.01])
    for df, w in zip(runs, windows, strict=True):
        for o, col, trg in OUTPUT_COLUMNS:
            e = (df[col].to_numpy(float) - df[trg].to_numpy(float))[w.in_region]
            err[o].append(np.abs(e))
        sc = w.scored
        for a, col in ACTUATORS:
            u = df[col].to_numpy(float)
            first = int(np.argmax(sc))
            moves[a] += float(np.abs(np.diff(u[max(first - 1, 0):][: sc.sum() + 1])).sum())
        n_scored += int(sc.sum())
        y = df[["p_im_bar", "x_egr"]].to_numpy(float)[sc]
        if x_min is not None:
            viol += float((np.maximum(np.asarray(x_min) - y, 0.0) / scale).sum())
        if x_max is not None:
            viol += float((np.maximum(y - np.asarray(x_max), 0.0) / scale).sum())
        if "fallback" in df:
            fallbacks += int(df["fallback"].to_numpy(bool)[sc].sum())
    out = {}
    for o, _, _ in OUTPUT_COLUMNS:
        e = np.concatenate(err[o]) if err[o] else np.empty(0)
        out[f"e_{o}"] = float(e.mean()) if e.size else float("nan")
    duration = max(n_scored * dt_s, dt_s)
    for a, _ in ACTUATORS:
        out[f"travel_{a}"] = moves[a] / duration
    out["violation"] = viol / max(n_scored, 1)
    out["fallbacks"] = float(fallbacks)
    out["n_in_region"] = float(sum(int(w.in_region.sum()) for w in windows))
    return out


@dataclass(frozen=True)
class CycleScore:
    """What the cycle adds to the search: ``cost`` (dimensionless, added to the tracking error
    E), ``margins`` (signed constraint margins, <= 0 met: travel per actuator within
    travel_max_ratio x feed-forward's, no QP fallback) and ``stats`` (window_stats of the
    controller and of feed-forward only, prefixed ``ff_``)."""

    cost: float
    margins: tuple[float, ...]
    stats: dict


def limit_runs(windows: list[CycleWindow], limit: pd.DataFrame) -> None:
    """Attach to each window the rows of ``limit`` (a cycle-limit trajectory over the segment,
    airpath.tuning.cycle_limits, same t_s grid) with the window's times: its travel reference.
    A window the limit does not cover keeps None."""
    t_lim = np.round(limit["t_s"].to_numpy(float), 6)
    for w in windows:
        t = np.round(w.traj["t_s"].to_numpy(float), 6)
        idx = np.searchsorted(t_lim, t)
        ok = idx.size and idx.max() < t_lim.size and np.array_equal(t_lim[idx], t)
        w.limit = limit.iloc[idx].reset_index(drop=True) if ok else None


def travel_reference(windows: list[CycleWindow], ff_stats: dict, dt_s: float = 0.02) -> dict:
    """The travel the score compares with: the causal limit's over the windows' scored samples
    when every window has it (``limit_runs``), else feed-forward only's (``ff_stats``)."""
    if windows and all(w.limit is not None for w in windows):
        return window_stats([w.limit for w in windows], windows, dt_s=dt_s)
    return ff_stats


def cycle_score(stats: dict, ff_stats: dict, cfg: CycleObjectiveConfig,
                travel_ref: dict | None = None) -> CycleScore:
    """cost = weight * (mean over outputs of (e_o / e_o(ff only))^p)^(1/p)   (p = norm_p: 1 the
              mean, larger p leans on the worse output)
            + travel_weight * sum over actuators of max(0, travel / travel(ref) - 1)
            + violation_weight * violation;
    margins = (travel / (travel_max_ratio * travel(ref)) - 1 per actuator, fallbacks,
               e_o / (error_max_ratio * e_o(ff only)) - 1 per output with a finite ratio);
    ref: ``travel_ref`` (the causal limit's window stats, `travel_reference`) or ff only's."""
    ratios = []
    for o, _, _ in OUTPUT_COLUMNS:
        e, e_ff = stats[f"e_{o}"], ff_stats[f"e_{o}"]
        if np.isfinite(e) and np.isfinite(e_ff):
            ratios.append(e / max(e_ff, 1e-6))
    p = cfg.norm_p
    cost = cfg.weight * (float(np.mean(np.asarray(ratios) ** p)) ** (1.0 / p) if ratios else 0.0)
    margins = []
    travel_ref = ff_stats if travel_ref is None else travel_ref
    for a, _ in ACTUATORS:
        ref = max(travel_ref[f"travel_{a}"], TRAVEL_FLOOR_PCT_PER_S)
        ratio = stats[f"travel_{a}"] / ref
        cost += cfg.travel_weight * max(0.0, ratio - 1.0)
        margins.append(ratio / cfg.travel_max_ratio - 1.0)
    cost += cfg.violation_weight * stats["violation"]
    margins.append(stats["fallbacks"])
    margins += [r / cfg.error_max_ratio - 1.0 for r in ratios]
    if not np.isfinite(cost):
        cost = 100.0
    both = dict(stats)
    both.update({f"ff_{k}": v for k, v in ff_stats.items()})
    both.update({f"limit_{k}": travel_ref[k] for k in ("travel_egr_pct_per_s",
                                                       "travel_vgt_pct_per_s")})
    return CycleScore(float(cost), tuple(float(m) for m in margins), both)
