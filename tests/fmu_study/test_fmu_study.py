"""The small study on the reference FMU against the same study on the built-in plant.

Run by .ci/run after both small studies (marked ``artefacts``: not part of the plain `pytest`):

    AIRPATH_FMU_RESULTS=results-fmu AIRPATH_RESULTS=results-ci pytest -m artefacts tests/fmu_study

The reference FMU integrates with the built-in plant's own RK4, so its trajectories agree to
rounding; what differs is what a black box cannot give (airpath.engines.BLACK_BOX_SKIPS): steady
states by simulation to a settled state instead of Newton's exact ones, the feed-forward the
schedule's actuators instead of the inverse steady state, and a calibration without the plant's
limits and certificate, which finds other MPC weights. The tolerances are the issue's: maps
0.5 % (p_im) and 0.005 (x_egr), per-point models and closed-loop mean errors 2 % (the same
controller on both plants).
"""

import os
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

pytestmark = pytest.mark.artefacts
ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def fmu():
    return ROOT / os.environ.get("AIRPATH_FMU_RESULTS", "results-fmu")


@pytest.fixture(scope="module")
def builtin():
    return ROOT / os.environ.get("AIRPATH_RESULTS", "results-ci")


def test_steady_state_maps_agree(fmu, builtin):
    a = pd.read_parquet(fmu / "plant/steady_state.parquet")
    b = pd.read_parquet(builtin / "plant/steady_state.parquet")
    assert a[["speed_rpm", "fuel_mm3"]].equals(b[["speed_rpm", "fuel_mm3"]])
    rel = np.abs(a.p_im_bar / b.p_im_bar - 1.0)
    assert rel.max() <= 0.005, f"p_im maps differ by {rel.max():.2%}"
    d = np.abs(a.x_egr - b.x_egr)
    assert d.max() <= 0.005, f"x_egr maps differ by {d.max():.4f}"
    for c in ("u_egr_pct", "u_vgt_pct"):
        assert np.abs(a[c] - b[c]).max() <= 0.5, c


@pytest.mark.parametrize("model", ["A", "B", "C"])
def test_identified_models_agree(fmu, builtin, model):
    """Each point's model: the same structure, and every coefficient within 2 % of that
    coefficient's largest magnitude over the grid; the steady-state gains within 2 %."""
    from airpath.lpv import LPVModel

    a = pd.read_parquet(fmu / f"ident/model_{model}.parquet")
    b = pd.read_parquet(builtin / f"ident/model_{model}.parquet")
    assert (a.structure_spec.to_numpy() == b.structure_spec.to_numpy()).all()
    coef = [c for c in b.columns if c[:2] in ("A_", "B_", "A2") and b[c].notna().any()]
    for c in coef:
        scale = np.nanmax(np.abs(b[c]))
        diff = np.nanmax(np.abs(a[c] - b[c]))
        assert diff <= 0.02 * scale, f"model {model} {c}: differs by {diff / scale:.2%}"
    for structure in sorted(set(b.structure)):
        la = LPVModel.from_table(pd.read_parquet(fmu / f"lpv/model_{model}.parquet"),
                                 structure=structure)
        lb = LPVModel.from_table(pd.read_parquet(builtin / f"lpv/model_{model}.parquet"),
                                 structure=structure)
        for s, f in zip(b.speed_rpm, b.fuel_mm3, strict=True):
            ga, gb = la.at(s, f).dc_gain(), lb.at(s, f).dc_gain()
            assert np.abs(ga - gb).max() <= 0.02 * np.abs(gb).max(), (model, structure, s, f)


ERRORS = ("mean_abs_err_p_im_bar", "mean_abs_err_x_egr")


def test_closed_loop_mean_errors_of_the_uncalibrated_controllers_agree(fmu, builtin):
    """Feed-forward only and the PI: the same controller on both plants, within 2 %. (The MPC
    rows differ: on a black box the calibration runs without the plant's limits and certificate
    and finds other weights, docs/fmu-plant.md; the next test runs the same MPC on both.)"""
    a = pd.read_csv(fmu / "tables/closed_loop_whtc.csv").set_index("controller")
    b = pd.read_csv(builtin / "tables/closed_loop_whtc.csv").set_index("controller")
    assert sorted(a.index) == sorted(b.index)
    for name in ("ff_only", "pi"):
        for c in ERRORS:
            assert abs(a.loc[name, c] / b.loc[name, c] - 1.0) <= 0.02, (name, c)


def test_the_same_mpc_on_the_fmu_tracks_as_on_the_builtin_plant(fmu, builtin):
    """The built-in study's MPC-A (its LPV model and calibrated weights) closed around the
    reference FMU over the study's window: mean errors within 2 % of its built-in run."""
    import yaml
    from snakemake.utils import update_config

    from airpath.closed_loop import run_closed_loop
    from airpath.control.factory import ControllerConfig, controller_from_tables
    from airpath.engine.torque import cycle_window
    from airpath.engines import engine_from_config
    from airpath.metrics import tracking_errors

    cfg = yaml.safe_load((ROOT / "config/config.yaml").read_text())
    update_config(cfg, yaml.safe_load((ROOT / "config/ci.yaml").read_text()))
    fmu_cfg = yaml.safe_load((ROOT / "config/fmu_example.yaml").read_text())["plant"]
    engine = engine_from_config({}, fmu_cfg, ROOT)
    dt = cfg["numerics"]["dt_control_s"]
    tables = {k: pd.read_parquet(builtin / p) for k, p in (
        ("regions", "tuning/regions.parquet"), ("lpv", "lpv/model_A.parquet"),
        ("weights", "tuning/weights.parquet"))}
    ctl = controller_from_tables(
        "mpc_A", config=ControllerConfig.from_config({**cfg["mpc"], "dt_s": dt}), dt_s=dt,
        **tables)
    traj = cycle_window(pd.read_parquet(builtin / "cycles/whtc.parquet"),
                        cfg["closed_loop"]["window_s"])
    got = tracking_errors(run_closed_loop(engine, traj, ctl, dt, cfg["numerics"]["substeps"]))
    want = pd.read_csv(builtin / "tables/closed_loop_whtc.csv").set_index("controller")
    for c in ERRORS:
        assert abs(got[c] / want.loc["mpc_A", c] - 1.0) <= 0.02, (c, got[c])


def test_the_report_names_the_plant(fmu, builtin):
    assert "FMU plant" in (fmu / "report.html").read_text()
    assert "built-in mean-value engine" in (builtin / "report.html").read_text()
