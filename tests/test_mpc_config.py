"""MPCConfig / MPCWeights: defaults, from_config (MPCWeights.from_dict), and rejection of bad
values naming the field."""

import math

import pytest

from airpath.errors import InputError
from airpath.mpc import DEFAULT_OSQP, MPCConfig, MPCWeights


def test_the_schema_and_the_spec_hold_the_same_fields():
    """Every field of the config schema's `mpc` section is an MPCConfig field (and its
    estimator's and feed-forward's of theirs) and vice versa: the period dt_s comes from
    numerics.dt_control_s (workflow common.smk mpc_params), never from the section."""
    from dataclasses import fields
    from pathlib import Path

    import yaml

    from airpath.mpc.estimator import EstimatorConfig
    from airpath.mpc.feedforward import FeedforwardConfig

    schema = yaml.safe_load((Path(__file__).parents[1] / "workflow" / "schemas"
                             / "config.schema.yaml").read_text())["properties"]["mpc"]
    props = schema["properties"]
    assert set(props) == {f.name for f in fields(MPCConfig)} - {"dt_s"}
    assert "default" not in str(schema)   # the defaults live in the dataclasses only
    for key, spec in (("estimator", EstimatorConfig), ("feedforward", FeedforwardConfig)):
        assert set(props[key]["properties"]) == {f.name for f in fields(spec)}


def test_the_defaults_are_the_study_config():
    """MPCConfig's defaults (with its estimator's and feed-forward's) are config.yaml's `mpc`
    section: a default lives in the dataclass, and the study's config does not drift from it
    (it had: x_max 3.6 against 3.5, model_refresh_tol 0 against 0.1)."""
    from dataclasses import fields
    from pathlib import Path

    import yaml

    section = yaml.safe_load((Path(__file__).parents[1] / "config" / "config.yaml")
                             .read_text())["mpc"]
    study, default = MPCConfig.from_config(dict(section), source="config.yaml: mpc"), MPCConfig()
    differ = [f.name for f in fields(MPCConfig) if getattr(study, f.name) != getattr(default,
                                                                                     f.name)]
    assert differ == []


def test_defaults_are_the_study_horizon_and_period():
    cfg = MPCConfig()
    assert cfg.horizon == 50
    assert cfg.dt_s == pytest.approx(0.02)
    assert cfg.osqp_settings == DEFAULT_OSQP


def test_from_config_round_trip_and_osqp_merge():
    d = {"horizon": 30, "dt_s": 0.02, "x_min": [1.0, 0.0], "x_max": [3.0, None],
         "u_min": [0, 0], "u_max": [100, 100], "slack_weight": [1e3, 1e5],
         "osqp": {"eps_abs": 1e-4, "max_iter": 100}, "model_refresh_tol": 0.2,
         "weights": {"q_p_im": 2.0}}
    cfg = MPCConfig.from_config(d)
    assert cfg.horizon == 30
    assert cfg.x_max == (3.0, math.inf)
    assert cfg.slack_weight == (1e3, 1e5)
    assert cfg.osqp_settings["eps_abs"] == 1e-4
    assert cfg.osqp_settings["max_iter"] == 100
    assert cfg.osqp_settings["eps_rel"] == DEFAULT_OSQP["eps_rel"]
    assert MPCWeights.from_dict(d["weights"]).q_p_im == 2.0


@pytest.mark.parametrize(
    "patch, field",
    [
        ({"horizon": -5}, "horizon"),
        ({"horizon": 0}, "horizon"),
        ({"horizon": 2.5}, "horizon"),
        ({"horizon": "50"}, "horizon"),
        ({"dt_s": 0.0}, "dt_s"),
        ({"x_min": [3.0, 0.0], "x_max": [1.0, 0.5]}, "x_max"),
        ({"x_min": [1.0, 0.5], "x_max": [3.0, 0.5]}, "x_max"),
        ({"u_min": [0.0, 50.0], "u_max": [100.0, 50.0]}, "u_max"),
        ({"u_min": [0.0, None]}, "u_min"),
        ({"x_min": [1.0]}, "x_min"),
        ({"x_max": [3.0, "high"]}, "x_max"),
        ({"x_max": [3.0, float("nan")]}, "x_max"),
        ({"slack_weight": 0.0}, "slack_weight"),
        ({"slack_weight": -1.0}, "slack_weight"),
        ({"slack_linear_weight": -1.0}, "slack_linear_weight"),
        ({"model_refresh_tol": -0.1}, "model_refresh_tol"),
        ({"warm_start": "sometimes"}, "warm_start"),
        ({"osqp": {"eps_abs": -1.0}}, "osqp.eps_abs"),
        ({"osqp": {"max_iter": 0}}, "osqp.max_iter"),
        ({"osqp": {"max_iterations": 10}}, "osqp.max_iterations"),
        ({"osqp": "fast"}, "osqp"),
        ({"horizn": 50}, "horizn"),
    ],
)
def test_from_config_rejects_bad_values_naming_the_field(patch, field):
    with pytest.raises(InputError) as exc:
        MPCConfig.from_config(patch)
    assert exc.value.field == field
    assert field in str(exc.value)


@pytest.mark.parametrize("kw, field", [({"r_egr": 0.0}, "r_egr"), ({"q_p_im": -1.0}, "q_p_im"),
                                       ({"r_vgt": float("inf")}, "r_vgt"),
                                       ({"q_x_egr": "x"}, "q_x_egr")])
def test_weights_reject_bad_values(kw, field):
    with pytest.raises(InputError) as exc:
        MPCWeights(**kw)
    assert exc.value.field == field


def test_weights_from_dict_rejects_unknown_key():
    with pytest.raises(InputError) as exc:
        MPCWeights.from_dict({"q_pim": 1.0})
    assert exc.value.field == "q_pim"
