"""Synthetic LPV models with realistic air-path magnitudes, for tests and benchmarks.

Not identified from any engine: stable, coupled 2x2 systems whose gains and time constants vary
smoothly over (speed, fuel), with signs as in a diesel air path (EGR opening lowers p_im and
raises x_egr; VGT closing raises p_im).
"""

from __future__ import annotations

import numpy as np

from airpath.lpv import LPVModel


def synthetic_lpv(n_speed: int = 3, n_fuel: int = 3, n_inputs: int = 2, seed: int = 0,
                  speed_range_rpm=(1000.0, 3000.0), fuel_range_mm3=(10.0, 90.0),
                  name: str = "synthetic") -> LPVModel:
    """An LPVModel on an n_speed x n_fuel grid; n_inputs 2 (EGR, VGT) or 3 (+ fuel).

    A diagonals 0.82..0.97 (p_im) and 0.75..0.93 (x_egr) with off-diagonal coupling, B entries
    1e-4..1e-2 per % (and per mm^3 for fuel); small seeded perturbations per node.
    """
    rng = np.random.default_rng(seed)
    s = np.linspace(*speed_range_rpm, n_speed)
    f = np.linspace(*fuel_range_mm3, n_fuel)
    ts = (s - s[0]) / (s[-1] - s[0])
    tf = (f - f[0]) / (f[-1] - f[0])
    S, F = np.meshgrid(ts, tf, indexing="ij")
    A = np.zeros((n_speed, n_fuel, 2, 2))
    B = np.zeros((n_speed, n_fuel, 2, n_inputs))
    # Faster air path at high speed and load.
    A[..., 0, 0] = 0.97 - 0.12 * S - 0.03 * F
    A[..., 1, 1] = 0.93 - 0.15 * S - 0.03 * F
    A[..., 0, 1] = -0.15 + 0.05 * S
    A[..., 1, 0] = 0.012 + 0.008 * F
    B[..., 0, 0] = -(1.0 + 1.5 * F) * 1e-3
    B[..., 0, 1] = (1.5 + 3.0 * S + 2.0 * F) * 1e-3
    B[..., 1, 0] = (0.6 + 0.5 * S) * 1e-3
    B[..., 1, 1] = (0.15 + 0.2 * F) * 1e-3
    if n_inputs == 3:
        B[..., 0, 2] = (3.0 + 2.0 * S) * 1e-3
        B[..., 1, 2] = -(0.5 + 0.5 * F) * 1e-3
    A *= 1.0 + 0.01 * rng.standard_normal(A.shape)
    B *= 1.0 + 0.03 * rng.standard_normal(B.shape)
    x_ss = np.stack([1.1 + 1.2 * S + 0.9 * F, 0.30 - 0.12 * S - 0.1 * F], axis=-1)
    u_ss = [40.0 - 10.0 * F, 45.0 + 20.0 * S]
    if n_inputs == 3:
        u_ss.append(f[None, :] + 0.0 * S)
    u_ss = np.stack(u_ss, axis=-1)
    return LPVModel(s, f, A, B, x_ss, u_ss, name=name)
