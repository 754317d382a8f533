"""MPC calibration (study Section IV): desired response G(z), the objective and the automatic
per-region weight search. The step-response metrics it scores are :mod:`airpath.metrics`, the
regions :mod:`airpath.regions`; the analytic G(s) helpers are in :mod:`airpath.tuning.response`.

Pure functions: the closed-loop harness is passed in as a callable to :func:`tune_weights`.
The study's closed-loop experiments on top of it are ``experiment`` (fuel steps and cycle
windows, one region's tuning), ``pair`` (one controller family in one region), ``families``
(what the calibration needs of each family, behind one protocol), ``stability`` (the
certificate), ``limits`` (the plant's response limit) and ``example`` (the tuning example);
not imported here.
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
from airpath.tuning.response import DesiredResponse
from airpath.tuning.search import TuningResult, tune_weights

__all__ = [
    "OUTPUTS",
    "PARAMETER_NAMES",
    "DesiredResponse",
    "Evaluation",
    "ObjectiveBreakdown",
    "TuningResult",
    "TuningSpec",
    "flatten_metrics",
    "objective",
    "tune_weights",
]
