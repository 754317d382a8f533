"""The study's vocabulary in one place: the models with their plant case and inputs, the
controllers, the calibration regions, and their labels and colours. The rules import it for
wildcard constraints and targets; the library and the figures for names and labels."""

from __future__ import annotations

from dataclasses import dataclass

from airpath.errors import InputError


@dataclass(frozen=True)
class ModelSpec:
    """A prediction model of the study (Section II.B): the plant case its data come from and
    the excitation experiment, whose inputs are the model's inputs."""

    name: str        # "A", "B", "C"
    case: str        # "I" (walls at steady state) or "II" (transient walls)
    experiment: str  # "egr_vgt" or "egr_vgt_fuel" (fuel a third input)
    label: str
    color: str

    @property
    def inputs(self) -> tuple[str, ...]:
        return EXPERIMENT_INPUTS[self.experiment]


@dataclass(frozen=True)
class FamilySpec:
    """What the workflow needs of a controller family: the artefacts its controllers are built
    from (of "lpv", "weights", "pi_gains", "regions", in the jobs' input order), the config they
    read ("mpc": the mpc section; "input_bounds": u_min, u_max; "none"), and whether their step
    solves a QP (solve times, the MPC rows of the report)."""

    name: str
    artefacts: tuple[str, ...]
    config: str
    solves_qp: bool


FAMILIES = {
    "mpc": FamilySpec("mpc", ("lpv", "weights", "regions"), "mpc", True),
    "pi": FamilySpec("pi", ("pi_gains", "regions"), "input_bounds", False),
    "ff": FamilySpec("ff", (), "none", False),
}


@dataclass(frozen=True)
class ControllerSpec:
    """A controller of the closed-loop stage: its family ("mpc", "ff", "pi"), the model an MPC
    predicts with, whether Model C's measured fuel term is used, whether it runs in the
    Monte Carlo, and whether it previews the reference (config closed_loop.preview_s; a row of
    its own, never one of the study's MPCs)."""

    name: str
    family: str
    label: str       # figures' legends
    short: str       # the report's text
    color: str
    model: str | None = None
    fuel_disturbance: bool = True
    in_robustness: bool = True
    preview: bool = False

    @property
    def family_spec(self) -> FamilySpec:
        return FAMILIES[self.family]


CASES = ("I", "II")
EXPERIMENT_INPUTS = {"egr_vgt": ("u_egr_pct", "u_vgt_pct"),
                     "egr_vgt_fuel": ("u_egr_pct", "u_vgt_pct", "fuel_mm3")}

MODELS = {
    "A": ModelSpec("A", "I", "egr_vgt", "Model A", "tab:blue"),
    "B": ModelSpec("B", "II", "egr_vgt", "Model B", "tab:orange"),
    "C": ModelSpec("C", "II", "egr_vgt_fuel", "Model C", "tab:green"),
}

CONTROLLERS = {
    "mpc_A": ControllerSpec("mpc_A", "mpc", "MPC-A", "MPC-A", "tab:blue", model="A"),
    "mpc_B": ControllerSpec("mpc_B", "mpc", "MPC-B", "MPC-B", "tab:orange", model="B"),
    "mpc_C": ControllerSpec("mpc_C", "mpc", "MPC-C", "MPC-C", "tab:green", model="C"),
    # Model C without its measured fuel term: answers one question (what the term does), so it
    # runs the cycles only
    "mpc_C_fuel_off": ControllerSpec("mpc_C_fuel_off", "mpc", "MPC-C (no fuel term)",
                                     "MPC-C (no fuel term)", "tab:cyan", model="C",
                                     fuel_disturbance=False, in_robustness=False),
    # MPC-A with reference preview (MATLAB's look-ahead): not causal, so it is a row of the
    # closed-loop table only, outside the study's comparison and findings
    "mpc_A_preview": ControllerSpec("mpc_A_preview", "mpc", "MPC-A (preview)",
                                    "MPC-A (preview)", "tab:brown", model="A",
                                    in_robustness=False, preview=True),
    "ff_only": ControllerSpec("ff_only", "ff", "FF only", "FF only", "tab:gray"),
    "pi": ControllerSpec("pi", "pi", "PI (production-style)", "PI", "tab:purple"),
}
# The cycle limits (airpath.tuning.cycle_limits): what a controller with perfect knowledge of
# the plant could reach over the closed-loop window, without preview (with the calibration's
# x_egr weighting, and with x_egr weighted 100 times less) and with a preview.
CYCLE_LIMITS = ("causal", "causal_p_im", "preview")
# The controllers whose step solves a QP (the MPCs, with their variants).
MPC_CONTROLLERS = tuple(c.name for c in CONTROLLERS.values() if c.family_spec.solves_qp)
# The study's three MPCs (Section V), one per model.
STUDY_MPCS = tuple(n for n in MPC_CONTROLLERS
                   if CONTROLLERS[n].fuel_disturbance and not CONTROLLERS[n].preview)
# The controllers that see future targets (no part of the study's comparison).
PREVIEW_CONTROLLERS = tuple(c.name for c in CONTROLLERS.values() if c.preview)

# The study's calibration regions (Fig. 9): speed x fuel x EGR classes with one weight set
# each; short labels (speed/fuel/EGR class, L = low, H = high) for file names and columns.
REGION_NAMES = {
    1: "low N_e, low w_inj, low x_egr",
    2: "low N_e, low w_inj, high x_egr",
    3: "low N_e, high w_inj, low x_egr",
    4: "high N_e, low w_inj, low x_egr",
    5: "high N_e, low w_inj, high x_egr",
    6: "high N_e, high w_inj, low x_egr",
}
REGION_LABELS = {1: "LLL", 2: "LLH", 3: "LHL", 4: "HLL", 5: "HLH", 6: "HHL"}
REGIONS = tuple(REGION_NAMES)

COLORS = {"plant": "black", "case_I": "tab:blue", "case_II": "tab:red", "target": "black",
          "desired": "tab:olive",
          **{m.name: m.color for m in MODELS.values()},
          **{c.name: c.color for c in CONTROLLERS.values()}}
LABELS = {c.name: c.label for c in CONTROLLERS.values()}


def model_spec(name: str) -> ModelSpec:
    """The model called ``name`` ("A", "B", "C"); InputError otherwise."""
    if name not in MODELS:
        raise InputError("study", "model", f"one of {list(MODELS)}", name)
    return MODELS[name]


def controller_spec(name: str) -> ControllerSpec:
    """The controller called ``name`` (a key of CONTROLLERS); InputError otherwise."""
    if name not in CONTROLLERS:
        raise InputError("closed loop", "controller", f"one of {tuple(CONTROLLERS)}", name)
    return CONTROLLERS[name]


def wildcard_pattern(names) -> str:
    """A regular expression matching exactly one of ``names`` (for wildcard_constraints)."""
    return "|".join(str(n) for n in names)
