"""The calibration glue: search parameters to MPC weights, rows of the weights table."""

import numpy as np
import pytest

from airpath.tuning.experiment import STEP_DIRECTIONS, mpc_weights
from airpath.tuning.objective import OUTPUTS
from airpath.tuning.pair import empty_region_row


def test_x_egr_weight_follows_the_priority_and_scale():
    w = mpc_weights({"q_p_im": 20.0, "x_egr_priority": 0.5, "r_egr": 0.1, "r_vgt": 0.2}, 10.0)
    assert w.q_p_im == 20.0 and w.r_egr == 0.1 and w.r_vgt == 0.2
    assert w.q_x_egr == pytest.approx(20.0 * 0.5 * 100.0)
    # At priority 1 an x_egr error of 1/scale costs what a 1 bar p_im error costs.
    w1 = mpc_weights({"q_p_im": 3.0, "x_egr_priority": 1.0, "r_egr": 1.0, "r_vgt": 1.0}, 10.0)
    assert w1.q_x_egr * 0.1**2 == pytest.approx(w1.q_p_im * 1.0**2)


def test_an_empty_region_row_has_every_metric_column_as_nan():
    row = empty_region_row("B", 4, {"q_p_im": 10.0, "x_egr_priority": 1.0, "r_egr": 0.1,
                                    "r_vgt": 0.1})
    for o in OUTPUTS:
        for c in STEP_DIRECTIONS:
            assert np.isnan(row[f"t90_{o}_{c}_s"])
    assert row["spec_met"] is False and row["n_evaluations"] == 0 and row["points"] == "none"
