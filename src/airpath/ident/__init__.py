"""LPV identification library: excitation signals, per-point ARX / free-run fits, metrics.

The fitting modules are plant-free and take arrays; ``experiments`` (excitation of the plant on
the grid, identification per point) and ``validation`` (open loop over a cycle) drive the plant.
Nothing here reads files or configs.
"""

from airpath.ident.arx import (
    IdentificationError,
    check_excitation,
    fit_arx_lstsq,
    fit_arx_sysidentpy,
)
from airpath.ident.excitation import hold_bounds_samples, random_step_inputs
from airpath.ident.metrics import TABLE_COLUMNS, error_table, point_errors
from airpath.ident.point import (
    IdentConfig,
    PointResult,
    identify_point,
    point_row_columns,
    spectral_radius,
)
from airpath.ident.refine import RefineResult, refine_free_run, state_scales
from airpath.lti import free_run, free_run_sensitivity, one_step

__all__ = [
    "TABLE_COLUMNS",
    "IdentConfig",
    "IdentificationError",
    "PointResult",
    "RefineResult",
    "check_excitation",
    "error_table",
    "fit_arx_lstsq",
    "fit_arx_sysidentpy",
    "free_run",
    "free_run_sensitivity",
    "hold_bounds_samples",
    "identify_point",
    "one_step",
    "point_errors",
    "point_row_columns",
    "random_step_inputs",
    "refine_free_run",
    "spectral_radius",
    "state_scales",
]
