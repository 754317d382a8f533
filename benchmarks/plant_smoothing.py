"""Before/after of issue 12 part 4: the turbine efficiency's c_m near c_m2 and the piston-speed
scale, on the grid of config/config.yaml (docs/turbine-efficiency-smoothing.md has the numbers).

    python benchmarks/plant_smoothing.py [--config config/config.yaml] [--json out.json] [--sweep]

Plant variants (everything else as the config's engine):
    before       the plant before the change: published c_m with c_m1 not rescaled (a jump at
                 w_tlin) and the piston-speed scale k_v^(1/3)
    fixes        published c_m, c_m1 s^(-c_m3) (continuous) and the per-cylinder piston scale
    after        smooth c_m, both fixes (the default now)
    after_old_piston  as after, but the piston-speed scale k_v^(1/3) (isolates its effect)

Map algorithms: "old" polishes every equilibrium of a grid point from one state settled at
mid EGR (the algorithm before the change), "new" from the nearest solved or settled state
(airpath.engine.maps now). The library's solver has no fallback any more; here a point where
Newton fails is counted and then solved by the former long-settling fallback (re-implemented
below), so the old plant can be measured at all.

Measured per variant: the grid points that needed the fallback (maps and VGT-gain map), the
steady states, the VGT-to-p_im gain map (central difference +-1 % closed, EGR held) and its
roughness and isolated dips, and a fine fuel line at 1000 rpm across c_m2 (each point settled
on its own). --sweep: the same for band half-widths of 5..30 % of c_m2 (the band choice).
Last line: JSON.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, os.path.dirname(__file__))


def variants(params, published):
    from dataclasses import replace

    from airpath.engine.smoothing import with_mode

    k_v = params.V_d / float(published["V_d"])
    s = params.c_m2 / float(published["c_mVec"][1])
    old_piston = k_v ** (1.0 / 3.0)
    old_c_m1 = float(published["c_mVec"][0])
    return {
        "before": replace(with_mode(params, "published"), c_m1=old_c_m1,
                          piston_speed_scale=old_piston),
        "fixes": with_mode(params, "published"),
        "after": with_mode(params, "smooth"),
        "after_old_piston": replace(with_mode(params, "smooth"), piston_speed_scale=old_piston),
    }, {"k_v": k_v, "s": s, "old_piston_scale": old_piston,
        "new_piston_scale": params.piston_speed_scale}


class CountingSolver:
    """airpath's equilibrium, counting the points where it fails and then solving them with the
    former long-settling fallback (settle 100 s, polish; settle 100 s more; accept 1e-4)."""

    def __init__(self, legacy_guesses=None):
        self.failed: set[tuple[float, float]] = set()
        self.calls = 0
        self.legacy_guesses = legacy_guesses  # (speed, fuel) -> gas state settled at mid EGR

    def __call__(self, params, speed, fuel, egr, vgt, z_guess=None):
        from airpath.engine import steady_state as st

        self.calls += 1
        if self.legacy_guesses is not None and z_guess is not None:
            z_guess = self.legacy_guesses[(float(speed), float(fuel))]
        try:
            return st.equilibrium(params, speed, fuel, egr, vgt, z_guess=z_guess)
        except st.SteadyStateError:
            self.failed.add((float(speed), float(fuel)))
        from airpath.engine.model import NY
        from airpath.units import vgt_closed_to_open_pct

        u_open = float(vgt_closed_to_open_pct(vgt))
        u_delta = fuel * params.fuel_density
        z0 = z_guess if z_guess is not None else st.DEFAULT_GUESS
        z = st.settle_batch(params, [speed], fuel, egr, vgt, duration_s=4 * st.SETTLE_S, z0=z0)[0]
        z, resid, _ = st._polish(params, z, float(speed), u_delta, float(egr), u_open)
        if not resid <= st.RESIDUAL_TOL:
            z = st.settle_batch(params, [speed], fuel, egr, vgt, duration_s=4 * st.SETTLE_S,
                                z0=z)[0]
            resid = float(np.max(np.abs(st._scaled_residual(
                z, float(speed), u_delta, float(egr), u_open, params.to_vector(),
                np.empty(NY)))))
        if not resid <= 1e-4:
            raise st.SteadyStateError(f"legacy fallback failed at {speed} rpm, {fuel} mm^3")
        return st._complete(params, z, float(speed), float(fuel), float(egr), u_open, resid)


def run_variant(params, grid, spec, algorithm):
    """Maps and gains of one plant with one map algorithm; returns (table, gains, counts)."""
    from airpath.engine import maps, smoothing
    from airpath.engine.maps import build_setpoint_maps, vgt_schedule
    from airpath.engine.smoothing import vgt_gain_map
    from airpath.engine.steady_state import settle_batch

    speeds = np.asarray(grid["speed_rpm"], float)
    fuels = np.asarray(grid["fuel_mm3"], float)
    legacy = None
    if algorithm == "old":
        S, F = (a.ravel() for a in np.meshgrid(speeds, fuels, indexing="ij"))
        vgt = vgt_schedule(spec, S, F, speeds, fuels)
        z = settle_batch(params, S, F, 0.5 * (spec.egr_min_pct + spec.egr_max_pct), vgt)
        legacy = {(float(a), float(b)): z[i] for i, (a, b) in enumerate(zip(S, F, strict=True))}
    map_solver, gain_solver = CountingSolver(legacy), CountingSolver()
    saved = maps.equilibrium, smoothing.equilibrium
    maps.equilibrium, smoothing.equilibrium = map_solver, gain_solver
    try:
        t0 = time.perf_counter()
        table = build_setpoint_maps(params, speeds, fuels, spec)
        t_maps = time.perf_counter() - t0
        gains = vgt_gain_map(params, table).reshape(speeds.size, fuels.size)
    finally:
        maps.equilibrium, smoothing.equilibrium = saved
    return table, gains, {"maps_fallback_points": sorted(map_solver.failed),
                          "gain_fallback_points": sorted(gain_solver.failed),
                          "maps_equilibria": map_solver.calls, "maps_wall_s": t_maps}


def fine_line_failures(params, speed, fuels, egr, vgt):
    """Strict equilibria (settled, then polished) along a fine fuel line: failures, p_im and
    gain (NaN where the strict solver fails)."""
    from airpath.engine.smoothing import fine_line
    from airpath.engine.steady_state import SteadyStateError

    rows, failed = [], []
    for f in fuels:
        try:
            rows.append(fine_line(params, speed, [f], egr, vgt).iloc[0].to_dict())
        except SteadyStateError:
            failed.append(float(f))
            rows.append({"fuel_mm3": f, "p_im_bar": math.nan, "turbo_speed_rad_s": math.nan,
                         "dp_im_du_vgt_bar_per_pct": math.nan})
    return rows, failed


def band_sweep(params, grid, spec, fractions, fuels):
    """The band choice: for each half-width (fraction of c_m2) the grid's gain dips, the largest
    p_im change against the published fit, and the largest gain step along the fine line (at
    the published plant's 1000 rpm / 50 mm3 actuators, so every band sees the same line)."""
    from dataclasses import replace

    from airpath.engine.maps import build_setpoint_maps
    from airpath.engine.smoothing import GAIN_COLUMN, fine_line, gain_dips, vgt_gain_map, with_mode

    shape = (len(grid["speed_rpm"]), len(grid["fuel_mm3"]))
    pub = with_mode(params, "published")
    t_pub = build_setpoint_maps(pub, grid["speed_rpm"], grid["fuel_mm3"], spec)
    r = t_pub[(t_pub.speed_rpm == 1000) & (t_pub.fuel_mm3 == 50)].iloc[0]
    rows = [{"fraction": 0.0, "gain_dips": gain_dips(vgt_gain_map(pub, t_pub).reshape(shape)),
             "p_im_change_max_bar": 0.0,
             "fine_step_max_bar_per_pct": float(np.max(np.abs(np.diff(fine_line(
                 pub, 1000.0, fuels, r.u_egr_pct, r.u_vgt_pct)[GAIN_COLUMN]))))}]
    for f in fractions:
        pm = replace(with_mode(params, "smooth"), c_m_band=f * params.c_m2)
        t = build_setpoint_maps(pm, grid["speed_rpm"], grid["fuel_mm3"], spec)
        line = fine_line(pm, 1000.0, fuels, r.u_egr_pct, r.u_vgt_pct)
        rows.append({"fraction": f,
                     "gain_dips": gain_dips(vgt_gain_map(pm, t).reshape(shape)),
                     "p_im_change_max_bar": float(np.max(np.abs(t.p_im_bar - t_pub.p_im_bar))),
                     "fine_step_max_bar_per_pct": float(np.max(np.abs(np.diff(
                         line[GAIN_COLUMN]))))})
        print(f"band {100 * f:4.0f} % of c_m2 ({f * params.c_m2:4.0f} rad/s): gain dips "
              f"{rows[-1]['gain_dips']}, p_im change up to {rows[-1]['p_im_change_max_bar']:.4f}"
              f" bar, fine-line gain step up to "
              f"{1e3 * rows[-1]['fine_step_max_bar_per_pct']:.2f} mbar/%")
    return rows


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--config", default=str(ROOT / "config" / "config.yaml"))
    ap.add_argument("--json", default=None, help="also write the summary here")
    ap.add_argument("--sweep", action="store_true",
                    help="also sweep the band's half-width (how it was chosen; ~30 s more)")
    args = ap.parse_args()
    from airpath.engine.maps import SetpointSpec
    from airpath.engine.params import EngineParams, read_published_parameters
    from airpath.engine.smoothing import GAIN_COLUMN, band, gain_dips, roughness
    from airpath.engine.steady_state import equilibrium

    cfg = yaml.safe_load(Path(args.config).read_text())
    params = EngineParams.from_config(cfg["engine"], base_dir=ROOT)
    published = read_published_parameters(ROOT / cfg["engine"]["parameters_file"])
    plants, scales = variants(params, published)
    grid, spec = cfg["grid"], SetpointSpec.from_config(cfg["setpoints"])
    equilibrium(params, 1600.0, 40.0, 30.0, 65.0)  # compile / load the kernels
    shape = (len(grid["speed_rpm"]), len(grid["fuel_mm3"]))
    summary = {"scales": scales, "c_m2_rad_s": params.c_m2, "w_tlin_rad_s": params.w_tlin,
               "c_m_band_rad_s": params.c_m_band, "band_rad_s": band(params), "variants": {}}
    tables, gains = {}, {}
    for name, pm in plants.items():
        for algorithm in ("old", "new"):
            table, gain, counts = run_variant(pm, grid, spec, algorithm)
            key = f"{name}/{algorithm}"
            tables[key], gains[key] = table, gain
            w = table["turbo_speed_rad_s"].to_numpy(float)
            summary["variants"][key] = {
                **counts,
                "points_on_published_ramp": int(((w >= pm.c_m2) & (w <= pm.w_tlin)).sum()),
                "points_in_band": int(((w >= band(pm)[0]) & (w <= band(pm)[1])).sum()),
                "max_solver_residual": float(table["solver_residual"].max()),
                "p_im_bar_range": [float(table.p_im_bar.min()), float(table.p_im_bar.max())],
                "gain_min_bar_per_pct": float(gain.min()),
                "gain_max_bar_per_pct": float(gain.max()),
                "gain_roughness": roughness(gain),
                "gain_dips": gain_dips(gain),
            }
            print(f"{key:24s} fallback points: maps {len(counts['maps_fallback_points'])} "
                  f"{counts['maps_fallback_points']}, gains {len(counts['gain_fallback_points'])}"
                  f"; maps {counts['maps_wall_s']:.1f} s; gain {gain.min():.4f}..{gain.max():.4f}"
                  f" bar/%, roughness {roughness(gain):.3f}, dips {gain_dips(gain)}")

    # steady states: after vs before, and the piston-speed scale alone
    def at(key, i):
        r = tables[key].iloc[i]
        return f"{r.speed_rpm:g} rpm, {r.fuel_mm3:g} mm3"

    for a, b, what in (("after/new", "after_old_piston/new", "piston_scale"),
                       ("after/new", "before/new", "after_vs_before")):
        m_a, m_b = tables[a].torque_nm.to_numpy(float), tables[b].torque_nm.to_numpy(float)
        big = m_b > 100.0  # a relative change of a torque near zero says nothing
        d = np.where(big, (m_a - m_b) / np.where(big, m_b, 1.0), np.inf)
        dp = tables[a].p_im_bar.to_numpy() - tables[b].p_im_bar.to_numpy()
        i, j, k = int(np.argmin(d)), int(np.argmax(np.abs(dp))), int(np.argmin(m_a - m_b))
        summary[what] = {"torque_change_min_pct": 100 * float(d.min()), "at": at(a, i),
                         "torque_change_max_pct": 100 * float(d[big].max()),
                         "torque_change_min_nm": float((m_a - m_b)[k]), "nm_at": at(a, k),
                         "p_im_change_max_abs_bar": float(dp[j]), "p_im_at": at(a, j)}
        print(f"{what}: torque {100 * d.min():+.1f} % at {at(a, i)} (relative where it was "
              f"> 100 N m; {100 * d[big].max():+.1f} % at most), {(m_a - m_b)[k]:+.1f} N m at "
              f"{at(a, k)}; p_im change up to {dp[j]:+.3f} bar at {at(a, j)}")
    for key in ("before/new", "fixes/new", "after/new"):
        print(f"\n{key}: VGT-to-p_im gain [mbar per % closed], rows speed, columns fuel")
        print("       " + " ".join(f"{f:6g}" for f in grid["fuel_mm3"]))
        for s, row in zip(grid["speed_rpm"], gains[key], strict=True):
            print(f"{s:6g} " + " ".join(f"{1e3 * g:6.2f}" for g in row))
        t = tables[key].turbo_speed_rad_s.to_numpy().reshape(shape)
        print(f"{key}: turbo speed [rad/s] at 800..1400 rpm")
        for s, row in zip(grid["speed_rpm"][:4], t[:4], strict=True):
            print(f"{s:6g} " + " ".join(f"{w:6.0f}" for w in row))

    # fine fuel line through the band at 1000 rpm, actuators held at the 1000 rpm / 50 mm3 point
    ref = tables["after/new"]
    r = ref[(ref.speed_rpm == 1000) & (ref.fuel_mm3 == 50)].iloc[0]
    fuels = np.arange(30.0, 90.01, 1.0)
    summary["fine_line"] = {"speed_rpm": 1000.0, "u_egr_pct": float(r.u_egr_pct),
                            "u_vgt_pct": float(r.u_vgt_pct)}
    for name in ("before", "fixes", "after"):
        rows, failed = fine_line_failures(plants[name], 1000.0, fuels, float(r.u_egr_pct),
                                          float(r.u_vgt_pct))
        g = np.array([q[GAIN_COLUMN] for q in rows])
        ok = np.isfinite(g)
        jump = float(np.nanmax(np.abs(np.diff(g)))) if ok.sum() > 1 else math.nan
        summary["fine_line"][name] = {"strict_failures": len(failed), "failed_fuel_mm3": failed,
                                      "gain_min_bar_per_pct": float(np.nanmin(g)),
                                      "gain_max_bar_per_pct": float(np.nanmax(g)),
                                      "gain_max_step_bar_per_pct": jump}
        print(f"fine line 1000 rpm, {fuels[0]:g}..{fuels[-1]:g} mm3 (EGR {r.u_egr_pct:.1f} %, "
              f"VGT {r.u_vgt_pct:.1f} %), {name}: {len(failed)} strict failures {failed}; gain "
              f"{1e3 * np.nanmin(g):.2f}..{1e3 * np.nanmax(g):.2f} mbar/%, largest step between "
              f"1 mm3 neighbours {1e3 * jump:.2f} mbar/%")
    if args.sweep:
        summary["band_sweep"] = band_sweep(params, grid, spec,
                                           (0.05, 0.1, 0.15, 0.2, 0.25, 0.3), fuels)
    y = tables["after/new"]
    summary["after_lambda_min"] = float(y["lambda"].min())
    summary["after_turbo_speed_range_rad_s"] = [float(y.turbo_speed_rad_s.min()),
                                                float(y.turbo_speed_rad_s.max())]
    if args.json:
        Path(args.json).write_text(json.dumps(summary, indent=1))
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
