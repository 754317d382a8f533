"""The study's vocabulary (airpath.study): consistent with the config schema, the identification
experiments and the figures, and the wildcard patterns the rules constrain with."""

import re
from pathlib import Path

import pytest
import yaml

from airpath import study
from airpath.errors import InputError
from airpath.ident.experiments import EXPERIMENTS, INPUT_COLUMNS

SCHEMA = Path(__file__).resolve().parents[1] / "workflow" / "schemas" / "config.schema.yaml"


def schema():
    return yaml.safe_load(SCHEMA.read_text())["properties"]


def test_schema_enums_are_the_study_names():
    props = schema()
    assert props["closed_loop"]["properties"]["controllers"]["items"]["enum"] == \
        list(study.CONTROLLERS)
    assert props["figures"]["properties"]["ahead_model"]["enum"] == list(study.MODELS)
    assert props["tuning"]["properties"]["example_point"]["properties"]["model"]["enum"] == \
        list(study.MODELS)


def test_models_match_the_paper_and_the_experiments():
    # Section II.B: A from Case I, B and C from Case II, fuel a third input of C only
    assert [(m.name, m.case, len(m.inputs)) for m in study.MODELS.values()] == \
        [("A", "I", 2), ("B", "II", 2), ("C", "II", 3)]
    for m in study.MODELS.values():
        assert m.case in study.CASES
        assert EXPERIMENTS[m.experiment] == len(m.inputs)
        assert set(m.inputs) <= set(INPUT_COLUMNS)


def test_controllers_name_their_model_and_family():
    for c in study.CONTROLLERS.values():
        assert c.family in ("mpc", "ff", "pi")
        assert (c.model is not None) == (c.family == "mpc")
        assert c.model is None or c.model in study.MODELS
    assert [c.name for c in study.CONTROLLERS.values() if not c.in_robustness] == \
        ["mpc_C_fuel_off", "mpc_A_preview"]
    assert not study.CONTROLLERS["mpc_C_fuel_off"].fuel_disturbance


def test_each_family_says_what_its_controllers_are_built_from():
    """A controller with a model is built from its LPV table (and only such a one), a QP
    family's controllers are the MPCs, and every family's artefacts are ones the workflow
    knows (common.smk artefacts_of)."""
    for c in study.CONTROLLERS.values():
        fam = c.family_spec
        assert ("lpv" in fam.artefacts) == (c.model is not None) == fam.solves_qp
        assert set(fam.artefacts) <= {"lpv", "weights", "pi_gains", "regions"}
        assert fam.config in ("mpc", "input_bounds", "none")
    assert study.MPC_CONTROLLERS == ("mpc_A", "mpc_B", "mpc_C", "mpc_C_fuel_off",
                                     "mpc_A_preview")
    assert set(study.STUDY_MPCS) < set(study.MPC_CONTROLLERS)
    assert study.FAMILIES["ff"].artefacts == ()


def test_the_preview_mpc_is_no_study_mpc():
    """MPC-A with preview (not causal) is a row of its own: not one of the study's MPCs (the
    findings, the tip-in/out, the tuning), not in the Monte Carlo."""
    pv = study.controller_spec("mpc_A_preview")
    assert (pv.family, pv.model, pv.preview, pv.in_robustness) == ("mpc", "A", True, False)
    assert study.STUDY_MPCS == ("mpc_A", "mpc_B", "mpc_C")
    assert study.PREVIEW_CONTROLLERS == ("mpc_A_preview",)
    assert study.LABELS["mpc_A_preview"] == "MPC-A (preview)"


def test_labels_and_colours_cover_every_name_and_are_distinct():
    labels = list(study.LABELS.values())
    assert len(set(labels)) == len(labels) == len(study.CONTROLLERS)
    for name in [*study.MODELS, *study.CONTROLLERS]:
        assert name in study.COLORS
    colours = [study.COLORS[c] for c in study.CONTROLLERS]
    assert len(set(colours)) == len(colours)
    assert set(study.REGION_NAMES) == set(study.REGION_LABELS) == set(study.REGIONS)


@pytest.mark.parametrize("names", [study.MODELS, study.CONTROLLERS, study.REGIONS, study.CASES])
def test_wildcard_pattern_matches_exactly_the_names(names):
    pattern = study.wildcard_pattern(names)
    for n in names:
        assert re.fullmatch(pattern, str(n))
    for bad in ("D", "mpc_A_x", "7", "III", ""):
        assert not re.fullmatch(pattern, bad)


def test_unknown_names_name_the_field():
    with pytest.raises(InputError, match="model"):
        study.model_spec("D")
    with pytest.raises(InputError, match="controller"):
        study.controller_spec("lqr")
