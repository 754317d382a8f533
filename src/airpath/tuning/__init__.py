"""MPC calibration library (study Section IV): desired response G(z), step-response metrics,
the six calibration regions and the automatic per-region weight search.

Pure functions: the closed-loop harness is passed in as a callable to :func:`tune_weights`.
The study's closed-loop experiments on top of it (airpath.calibration) are in ``pair`` (one
controller family in one region) and ``example`` (the tuning example); not imported here.
"""

from airpath.tuning.metrics import (
    OUTPUT_COLUMNS,
    StepMetrics,
    step_metrics,
    step_metrics_from_table,
)
from airpath.tuning.regions import (
    OperatingPoint,
    RegionTable,
    RegionThresholds,
    assign_regions,
    region_at,
    representative_points,
)
from airpath.tuning.response import (
    DesiredResponse,
    continuous_response_time_90,
    continuous_step,
    damping_from_overshoot,
    overshoot_from_damping,
    time_constant_for_response_time,
)
from airpath.tuning.search import (
    OUTPUTS,
    PARAMETER_NAMES,
    Evaluation,
    ObjectiveBreakdown,
    TuningResult,
    TuningSpec,
    flatten_metrics,
    objective,
    tune_weights,
)

__all__ = [
    "OUTPUTS",
    "OUTPUT_COLUMNS",
    "PARAMETER_NAMES",
    "DesiredResponse",
    "Evaluation",
    "ObjectiveBreakdown",
    "OperatingPoint",
    "RegionTable",
    "RegionThresholds",
    "StepMetrics",
    "TuningResult",
    "TuningSpec",
    "assign_regions",
    "continuous_response_time_90",
    "continuous_step",
    "damping_from_overshoot",
    "flatten_metrics",
    "objective",
    "overshoot_from_damping",
    "region_at",
    "representative_points",
    "step_metrics",
    "step_metrics_from_table",
    "time_constant_for_response_time",
    "tune_weights",
]
