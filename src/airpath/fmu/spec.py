"""The FMU plant's spec (config ``plant.fmu``) and its check against each FMU's modelDescription.

Every mapped variable is looked up in the FMU's modelDescription.xml before any job runs: FMI
2.0, co-simulation, the variable present, of type Real (signals) with the causality its role
needs, and finite start values. A violation raises InputError naming the FMU file, the variable
and what was expected.

Mapping convention: a study signal s and the FMU variable v it maps to are related by
``s = v * scale + offset`` (outputs read that way, inputs written the inverse way).
"""

from __future__ import annotations

import math
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

from airpath.errors import InputError
from airpath.study import CASES  # the plant's cases, one FMU (or one case parameter) each
from airpath.units import PA_PER_BAR

INPUT_SIGNALS = ("speed_rpm", "fuel_mm3", "u_egr_pct", "u_vgt_pct")
# study output signal -> (model output, factor from the study's unit to the model's SI unit)
OUTPUT_SIGNALS = {
    "p_im_bar": ("p_im_pa", PA_PER_BAR),
    "x_egr": ("x_egr", 1.0),
    "p_em_bar": ("p_em_pa", PA_PER_BAR),
    "t_em_k": ("t_em_k", 1.0),
    "maf_kg_s": ("w_c_kg_s", 1.0),
    "w_egr_kg_s": ("w_egr_kg_s", 1.0),
    "torque_nm": ("torque_nm", 1.0),
    "lambda": ("lambda", 1.0),
    "turbo_speed_rad_s": ("turbo_speed_rad_s", 1.0),
    "t_we_k": ("t_we_k", 1.0),
    "t_wc_k": ("t_wc_k", 1.0),
    "u_egr_act_pct": ("u_egr_act_pct", 1.0),
    "u_vgt_act_pct": ("u_vgt_open_act_pct", 1.0),  # % closed, converted to % open
}
# what the stages read: the controlled outputs, the maps' lambda, torque and air flow
REQUIRED_OUTPUTS = ("p_im_bar", "x_egr", "lambda", "torque_nm", "maf_kg_s")
START_SIGNALS = INPUT_SIGNALS


@dataclass(frozen=True)
class Variable:
    """One mapped FMU variable: study value = FMU value * scale + offset."""

    name: str
    scale: float = 1.0
    offset: float = 0.0


@dataclass(frozen=True)
class SettleSpec:
    """When a simulation counts as settled: over the last ``window_s`` [s], p_im moved by less
    than ``p_im_rel`` (relative) and x_egr by less than ``x_egr_abs``; give up after ``max_s``."""

    window_s: float = 1.0
    max_s: float = 60.0
    p_im_rel: float = 1e-4
    x_egr_abs: float = 1e-4


@dataclass(frozen=True)
class FmuSpec:
    """An FMI 2.0 co-simulation engine model per thermal case.

    files: {'I': path, 'II': path} (the same file twice with ``case_parameter`` setting the
    case); variables: study signal -> Variable (INPUT_SIGNALS and at least REQUIRED_OUTPUTS);
    case_parameter: FMU parameter and its value per case ({'name': ..., 'I': ..., 'II': ...});
    start: study start signal -> FMU parameter that starts the model at that operating point;
    parameters: other FMU parameters and their values; step_size_s: communication step [s];
    min_real_time_factor: a model slower than this (after the first second) stops the job.
    """

    files: dict[str, Path]
    variables: dict[str, Variable]
    step_size_s: float = 0.02
    case_parameter: dict | None = None
    start: dict[str, Variable] = field(default_factory=dict)
    parameters: dict[str, float] = field(default_factory=dict)
    tolerance: float | None = None
    settle: SettleSpec = SettleSpec()
    min_real_time_factor: float = 1.0
    source: str = "plant.fmu"

    def file(self, transient: bool) -> Path:
        return self.files["II" if transient else "I"]

    @property
    def outputs(self) -> tuple[str, ...]:
        return tuple(s for s in OUTPUT_SIGNALS if s in self.variables)

    def case_value(self, transient: bool):
        if self.case_parameter is None:
            return None
        return self.case_parameter["II" if transient else "I"]


def _variable(v, where: str) -> Variable:
    if isinstance(v, str):
        return Variable(v)
    if not isinstance(v, dict) or "name" not in v:
        raise InputError(where, "name", "a variable name or {name, scale, offset}", v)
    for k in ("scale", "offset"):
        if k in v and not (isinstance(v[k], int | float) and math.isfinite(v[k])):
            raise InputError(where, k, "a finite number", v[k])
    if float(v.get("scale", 1.0)) == 0.0:
        raise InputError(where, "scale", "a non-zero number", 0)
    return Variable(str(v["name"]), float(v.get("scale", 1.0)), float(v.get("offset", 0.0)))


def spec_from_config(section: dict, base_dir: str | Path = ".",
                     source: str = "plant.fmu") -> FmuSpec:
    """The FmuSpec of config ``plant.fmu`` (paths relative to ``base_dir``); checks the shape
    only (see check_fmu_spec for the FMUs themselves)."""
    base = Path(base_dir)
    files = section.get("files")
    if isinstance(files, str):
        files = {c: files for c in CASES}
    if not isinstance(files, dict) or set(files) != set(CASES):
        raise InputError(source, "files", "a path, or {I: path, II: path}", files)
    variables = {k: _variable(v, f"{source}.variables.{k}")
                 for k, v in (section.get("variables") or {}).items()}
    for k in variables:
        if k not in INPUT_SIGNALS and k not in OUTPUT_SIGNALS:
            raise InputError(source, f"variables.{k}",
                             f"one of the study's signals {[*INPUT_SIGNALS, *OUTPUT_SIGNALS]}")
    for k in (*INPUT_SIGNALS, *REQUIRED_OUTPUTS):
        if k not in variables:
            raise InputError(source, f"variables.{k}", "a mapped FMU variable (required)")
    start = {k: _variable(v, f"{source}.start.{k}")
             for k, v in (section.get("start") or {}).items()}
    for k in start:
        if k not in START_SIGNALS:
            raise InputError(source, f"start.{k}", f"one of {list(START_SIGNALS)}")
    case = section.get("case_parameter")
    same = len({str(files[c]) for c in CASES}) == 1
    if same and case is None:
        raise InputError(source, "case_parameter",
                         "the parameter that sets Case I / II when both cases share one file")
    if case is not None and (not isinstance(case, dict) or {"name", *CASES} - set(case)):
        raise InputError(source, "case_parameter", "{name, I: value, II: value}", case)
    params = dict(section.get("parameters") or {})
    for k, v in params.items():
        if not isinstance(v, bool | int | float) or not math.isfinite(float(v)):
            raise InputError(source, f"parameters.{k}", "a finite start value", v)
    step = float(section.get("step_size_s", 0.02))
    settle = SettleSpec(**(section.get("settle") or {}))
    return FmuSpec(files={c: (base / str(files[c])) for c in CASES}, variables=variables,
                   step_size_s=step, case_parameter=case, start=start, parameters=params,
                   tolerance=section.get("tolerance"), settle=settle,
                   min_real_time_factor=float(section.get("min_real_time_factor", 1.0)),
                   source=source)


def read_description(path: Path):
    """fmpy's model description of the FMU at ``path``; InputError if it is not an FMU."""
    from fmpy import read_model_description

    if not path.is_file():
        raise InputError(str(path), "file", "an FMU file (build the reference FMU with "
                         "`python -m airpath.fmu.reference` or point plant.fmu.files at yours)")
    try:
        with zipfile.ZipFile(path) as z:
            if "modelDescription.xml" not in z.namelist():
                raise InputError(str(path), "modelDescription.xml", "an FMU (a zip file with "
                                 "modelDescription.xml)")
        return read_model_description(str(path), validate=False)
    except zipfile.BadZipFile as e:
        raise InputError(str(path), "file", "an FMU (a zip file)", str(e)) from None
    except InputError:
        raise
    except Exception as e:  # fmpy raises plain exceptions on malformed XML
        raise InputError(str(path), "modelDescription.xml", "a readable FMI model description",
                         str(e)) from None


def _finite_start(var, path: Path) -> None:
    start = getattr(var, "start", None)
    if start is None or var.type not in ("Real", "Integer"):
        return
    try:
        value = float(start)
    except (TypeError, ValueError):
        raise InputError(str(path), var.name, "a numeric start value", start) from None
    if not math.isfinite(value):
        raise InputError(str(path), var.name, "a finite start value", start)


def check_description(spec: FmuSpec, case: str, md) -> None:
    """Every check of one case's FMU against its model description (InputError on the first
    violation, naming the file and the variable)."""
    path = spec.files[case]
    if str(md.fmiVersion) != "2.0":
        raise InputError(str(path), "fmiVersion", "FMI 2.0", md.fmiVersion)
    if md.coSimulation is None:
        kinds = "model exchange only" if md.modelExchange is not None else "no interface"
        raise InputError(str(path), "CoSimulation", "an FMI 2.0 co-simulation FMU", kinds)
    by_name = {v.name: v for v in md.modelVariables}

    def need(var_name: str, role: str, causalities: tuple[str, ...], types=("Real",)):
        v = by_name.get(var_name)
        if v is None:
            raise InputError(str(path), var_name, f"a variable of the FMU ({role})",
                             "not in modelDescription.xml")
        if v.causality not in causalities:
            raise InputError(str(path), var_name,
                             f"causality {' or '.join(causalities)} ({role})", v.causality)
        if v.type not in types:
            raise InputError(str(path), var_name, f"type {' or '.join(types)} ({role})", v.type)
        _finite_start(v, path)
        return v

    for s, var in spec.variables.items():
        if s in INPUT_SIGNALS:
            need(var.name, f"input {s}", ("input",))
        else:
            need(var.name, f"output {s}", ("output",))
    for s, var in spec.start.items():
        need(var.name, f"start {s}", ("parameter", "input"))
    params = ("parameter",)
    if spec.case_parameter is not None:
        need(spec.case_parameter["name"], "case parameter", params,
             ("Boolean", "Integer", "Real", "Enumeration"))
    for name in spec.parameters:
        need(name, "parameter", params, ("Boolean", "Integer", "Real", "Enumeration"))


def check_fmu_spec(spec: FmuSpec) -> dict:
    """Read and check every case's FMU; returns {case: model description}."""
    out = {}
    for case in CASES:
        md = read_description(spec.files[case])
        check_description(spec, case, md)
        out[case] = md
    return out
