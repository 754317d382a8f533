"""MPC calibration library (study Section IV): desired response G(z), the six calibration
regions and the automatic per-region weight search. The step-response metrics it scores are
:mod:`airpath.metrics`; the analytic G(s) helpers are in :mod:`airpath.tuning.response`.

Pure functions: the closed-loop harness is passed in as a callable to :func:`tune_weights`.
The study's closed-loop experiments on top of it (airpath.calibration) are in ``pair`` (one
controller family in one region) and ``example`` (the tuning example); not imported here.
"""

from airpath.tuning.objective import (
    OUTPUTS,
    PARAMETER_NAMES,
    Evaluation,
    ObjectiveBreakdown,
    TuningSpec,
    flatten_metrics,
    objective,
)
from airpath.tuning.regions import (
    OperatingPoint,
    RegionTable,
    RegionThresholds,
    assign_regions,
    region_at,
    representative_points,
)
from airpath.tuning.response import DesiredResponse
from airpath.tuning.search import TuningResult, tune_weights

__all__ = [
    "OUTPUTS",
    "PARAMETER_NAMES",
    "DesiredResponse",
    "Evaluation",
    "ObjectiveBreakdown",
    "OperatingPoint",
    "RegionTable",
    "RegionThresholds",
    "TuningResult",
    "TuningSpec",
    "assign_regions",
    "flatten_metrics",
    "objective",
    "region_at",
    "representative_points",
    "tune_weights",
]
