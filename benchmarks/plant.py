"""Plant speed: one engine over 600 s and the 99-point batch over 60 s, against the same
right-hand side interpreted by Python (numba's py_func), run in the same process.

    python benchmarks/plant.py [--repeats 5]

Last line: JSON with single_realtime_factor (simulated s per wall s, one engine, 600 s),
batch_realtime_factor (engine-seconds per wall second, 99 points x 60 s together), and the
baseline's numbers; speedup_vs_baseline is the median over the repeats of one engine's ratio to
the interpreted right-hand side timed right after it (2 s simulated). Targets: >= 200 and
>= 500 on the 2-core machine.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time

import numpy as np

from airpath.engine.model import OUTPUT_NAMES
from airpath.units import vgt_closed_to_open_pct

sys.path.insert(0, os.path.dirname(__file__))
from _small_study import engine  # noqa: E402

BASELINE_STEPS = 100  # controller periods (2 s simulated) per repeat


def interpreted_rk4_s(py_rhs, params, plant, x0, steps: int) -> float:
    """Wall seconds of ``steps`` controller periods of the plant's RK4 with the right-hand side
    interpreted by Python (numba's py_func), from state x0 at 1600 rpm, 40 mm^3."""
    p = params.to_vector()
    x = x0.copy()
    k = np.empty((4, x.size))
    y = np.empty(len(OUTPUT_NAMES))
    h = plant.h
    fuel_mg = 40.0 * params.fuel_density
    u_vgt_open = vgt_closed_to_open_pct(65.0)
    t0 = time.perf_counter()
    for _ in range(steps):
        for _ in range(plant.substeps):
            py_rhs(x, 1600.0, fuel_mg, 30.0, u_vgt_open, p, True, k[0], y)
            py_rhs(x + 0.5 * h * k[0], 1600.0, fuel_mg, 30.0, u_vgt_open, p, True, k[1], y)
            py_rhs(x + 0.5 * h * k[1], 1600.0, fuel_mg, 30.0, u_vgt_open, p, True, k[2], y)
            py_rhs(x + h * k[2], 1600.0, fuel_mg, 30.0, u_vgt_open, p, True, k[3], y)
            x = x + h / 6 * (k[0] + 2 * k[1] + 2 * k[2] + k[3])
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    from airpath.engine.model import rhs
    from airpath.engine.simulate import Plant
    from airpath.engine.steady_state import equilibria, equilibrium

    params, cfg = engine()
    plant = Plant(params, transient=True)
    ss = equilibrium(params, 1600.0, 40.0, 30.0, 65.0)
    n = 30000  # 600 s at 20 ms
    rng = np.random.default_rng(0)
    egr = np.clip(30.0 + np.cumsum(rng.normal(0, 0.3, n)), 5, 60)
    vgt = np.clip(65.0 + np.cumsum(rng.normal(0, 0.3, n)), 20, 90)
    plant.simulate(plant.new_state(ss.x), np.full(10, 1600.0), 40.0, 30.0, 65.0)  # compile/load
    # The machine's speed drifts within seconds: each repeat times the compiled engine and the
    # interpreted baseline back to back, and the ratio is the median of those pairs' ratios.
    single, baseline = [], []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        plant.simulate(plant.new_state(ss.x), np.full(n, 1600.0), 40.0, egr, vgt)
        single.append(time.perf_counter() - t0)
        baseline.append(interpreted_rk4_s(rhs.py_func, params, plant, ss.x, BASELINE_STEPS))
    single_rtf = 600.0 / statistics.median(single)
    py_rtf = BASELINE_STEPS * plant.dt_s / statistics.median(baseline)
    # wall per simulated second, interpreted / compiled, for each back-to-back pair
    ratio = statistics.median((b / (BASELINE_STEPS * plant.dt_s)) / (s / 600.0)
                              for s, b in zip(single, baseline, strict=True))

    g = cfg["grid"]
    S, F = np.meshgrid(g["speed_rpm"], g["fuel_mm3"], indexing="ij")
    pts = equilibria(params, S.ravel(), F.ravel(), 30.0, 65.0)
    x0 = np.array([p.x for p in pts])
    nb = 3000  # 60 s
    speed = np.repeat(S.ravel()[:, None], nb, axis=1)
    fuel = np.repeat(F.ravel()[:, None], nb, axis=1)
    batch = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        plant.simulate(plant.new_state(x0), speed, fuel, 30.0, 65.0)
        batch.append(time.perf_counter() - t0)
    batch_rtf = x0.shape[0] * 60.0 / statistics.median(batch)

    print(f"single engine, 600 s: median {statistics.median(single):.3f} s wall "
          f"-> {single_rtf:.0f}x real time (target >= 200)")
    print(f"batch of {x0.shape[0]} points, 60 s: median {statistics.median(batch):.3f} s wall "
          f"-> {batch_rtf:.0f} engine-s per s (target >= 500)")
    print(f"baseline python_rhs (same RK4, interpreted right-hand side): {py_rtf:.1f}x real time; "
          f"one engine {ratio:.0f}x the baseline (median of {args.repeats} back-to-back pairs)")
    print(json.dumps({
        "single_realtime_factor": single_rtf, "batch_realtime_factor": batch_rtf,
        "baseline": "python_rhs", "baseline_realtime_factor": py_rtf,
        "speedup_vs_baseline": ratio, "repeats": args.repeats,
        "single_wall_s": single, "baseline_wall_s": baseline, "batch_wall_s": batch,
    }))


if __name__ == "__main__":
    main()
