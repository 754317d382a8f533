"""Unit conversions at the library's edges (SI inside; bar, rpm, mm^3, % outside)."""

from __future__ import annotations

import numpy as np

PA_PER_BAR = 1.0e5
RAD_S_PER_RPM = 2.0 * np.pi / 60.0


def bar_to_pa(p_bar):
    return np.asarray(p_bar, dtype=float) * PA_PER_BAR


def pa_to_bar(p_pa):
    return np.asarray(p_pa, dtype=float) / PA_PER_BAR


def fuel_mm3_to_mg(fuel_mm3, density_mg_per_mm3: float):
    """Injected volume per cylinder and cycle [mm^3] to mass [mg]."""
    return np.asarray(fuel_mm3, dtype=float) * density_mg_per_mm3


def fuel_mg_to_mm3(fuel_mg, density_mg_per_mm3: float):
    return np.asarray(fuel_mg, dtype=float) / density_mg_per_mm3


# VGT: the Wahlstrom-Eriksson model uses % OPEN in [20, 100]; the study (and every name outside
# the plant's right-hand side) uses % CLOSED in [0, 100], mapped linearly: 100 % open -> 0 %
# closed, 20 % open (mechanical stop) -> 100 % closed.
VGT_OPEN_MIN_PCT = 20.0


def vgt_closed_to_open_pct(u_vgt_closed_pct):
    # the closed loop's scalar stays a scalar: no array per step
    c = (u_vgt_closed_pct if isinstance(u_vgt_closed_pct, float)
         else np.asarray(u_vgt_closed_pct, dtype=float))
    return 100.0 - c * (100.0 - VGT_OPEN_MIN_PCT) / 100.0


def vgt_open_to_closed_pct(u_vgt_open_pct):
    o = np.asarray(u_vgt_open_pct, dtype=float)
    return (100.0 - o) * 100.0 / (100.0 - VGT_OPEN_MIN_PCT)
