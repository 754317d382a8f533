"""Rate-based LPV MPC of the study (Section III, problem "modified MPC") solved with OSQP.

    from airpath.mpc import MPCConfig, MPCWeights, RateBasedMPC
    mpc = RateBasedMPC(lpv, MPCConfig.from_config(mpc_section), MPCWeights(...))
    mpc.reset(x0, u0, u_ff0)
    u_k, diag = mpc.step(x_k, r_k, u_ff_k, speed_rpm, fuel_mm3)
"""

from airpath.mpc.config import DEFAULT_OSQP, MPCConfig, MPCWeights
from airpath.mpc.controller import RateBasedMPC, StepDiagnostics
from airpath.mpc.estimator import EstimatorConfig
from airpath.mpc.layout import RateLayout
from airpath.mpc.model import (
    augmented_model,
    condensed_cost,
    error_model,
    ext_cost,
    extended_weights,
    initial_ext_state,
    lqr_gain,
    terminal_cost_reference,
    terminal_weight_ext,
    unconstrained_moves,
)

__all__ = [
    "DEFAULT_OSQP",
    "EstimatorConfig",
    "MPCConfig",
    "MPCWeights",
    "RateBasedMPC",
    "RateLayout",
    "StepDiagnostics",
    "augmented_model",
    "condensed_cost",
    "error_model",
    "ext_cost",
    "extended_weights",
    "initial_ext_state",
    "lqr_gain",
    "terminal_cost_reference",
    "terminal_weight_ext",
    "unconstrained_moves",
]
