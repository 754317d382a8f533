"""Semantic checks of a study configuration, beyond what the JSON schema can say.

The workflow first calls ``check_finite`` (no NaN or infinity anywhere: YAML writes them
``.nan`` / ``.inf`` and JSON Schema's numeric keywords let NaN through every range and infinity
through every open-ended one), then validates the config against
``workflow/schemas/config.schema.yaml`` (types, ranges, unknown keys) and then calls
``check_config``: the relations between fields, then every spec the jobs build from the config
(``config_specs``), so a bad value stops the run before any job starts, with a message naming
the field as its dotted config path (``tests/test_config_fields.py`` feeds each field a bad
value).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from airpath.errors import InputError


def _increasing(values, source: str, field: str) -> None:
    a = np.asarray(values, dtype=float)
    bad = np.nonzero(np.diff(a) <= 0)[0]
    if bad.size:
        i = int(bad[0]) + 1
        raise InputError(source, f"{field}[{i}]", f"strictly increasing values "
                         f"(after {a[i - 1]:g})", float(a[i]))


def non_finite_fields(value, path: str = "") -> list[tuple[str, float]]:
    """(field, value) of every NaN or infinite number in a config value, at any depth; fields as
    dotted paths with list indices (``grid.speed_rpm[2]``, ``step_comparison.schedule[0].t_s``)."""
    if isinstance(value, bool):
        return []
    if isinstance(value, float):
        return [] if math.isfinite(value) else [(path or "<top>", value)]
    if isinstance(value, dict):
        return [f for k, v in value.items()
                for f in non_finite_fields(v, f"{path}.{k}" if path else str(k))]
    if isinstance(value, (list, tuple)):
        return [f for i, v in enumerate(value) for f in non_finite_fields(v, f"{path}[{i}]")]
    return []


def check_finite(config: dict, source: str = "config") -> None:
    """Raise InputError naming the first field (in file order) that holds NaN or +-infinity:
    every number of the study's config must be finite, including those the schema leaves free
    (weights in log10, deltas, solver settings)."""
    bad = non_finite_fields(config)
    if bad:
        field, value = bad[0]
        more = f" ({len(bad) - 1} more non-finite field(s) after it)" if len(bad) > 1 else ""
        raise InputError(source, field, f"a finite number{more}", value)


def check_config(config: dict, source: str = "config", base_dir: str | Path = ".") -> dict:
    """Raise InputError on the first inconsistent value (field named as a dotted path), then
    build every spec the jobs build from the config (``config_specs``) and return them."""
    check_finite(config, source)
    base = Path(base_dir)
    grid = config["grid"]
    _increasing(grid["speed_rpm"], source, "grid.speed_rpm")
    _increasing(grid["fuel_mm3"], source, "grid.fuel_mm3")
    s_lo, s_hi = grid["speed_rpm"][0], grid["speed_rpm"][-1]
    f_lo, f_hi = grid["fuel_mm3"][0], grid["fuel_mm3"][-1]
    eng = config["engine"]
    if not s_lo <= eng["idle_speed_rpm"] < s_hi:
        raise InputError(source, "engine.idle_speed_rpm",
                         f"a speed inside grid.speed_rpm [{s_lo:g}, {s_hi:g})",
                         eng["idle_speed_rpm"])
    if eng["governor_cutoff_rpm"] <= s_hi:
        raise InputError(source, "engine.governor_cutoff_rpm",
                         f"a speed above the grid's highest speed {s_hi:g}",
                         eng["governor_cutoff_rpm"])
    if not (base / eng["parameters_file"]).is_file():
        raise InputError(source, "engine.parameters_file", "an existing file",
                         eng["parameters_file"])
    sp = config["setpoints"]
    for lo, hi in (("egr_min_pct", "egr_max_pct"), ("vgt_min_pct", "vgt_max_pct")):
        if lo in sp and hi in sp and sp[lo] >= sp[hi]:
            raise InputError(source, f"setpoints.{lo}", f"a value below setpoints.{hi} "
                             f"({sp[hi]:g})", sp[lo])
    step = config["step_comparison"]
    if not (s_lo <= step["speed_rpm"] <= s_hi and f_lo <= step["fuel_mm3"] <= f_hi):
        raise InputError(source, "step_comparison.speed_rpm/fuel_mm3",
                         "an operating point inside the grid", (step["speed_rpm"],
                                                                step["fuel_mm3"]))
    times = [e["t_s"] for e in step["schedule"]]
    _increasing(times, source, "step_comparison.schedule.t_s")
    if times and times[-1] >= step["duration_s"]:
        raise InputError(source, "step_comparison.schedule.t_s",
                         f"times before duration_s ({step['duration_s']:g})", times[-1])
    exc = config["excitation"]
    if exc["hold_min_s"] > exc["hold_max_s"]:
        raise InputError(source, "excitation.hold_min_s", "a value <= excitation.hold_max_s",
                         exc["hold_min_s"])
    if exc["seed_train"] == exc["seed_val"]:
        raise InputError(source, "excitation.seed_val", "a seed different from seed_train",
                         exc["seed_val"])
    w = config["validation"]["window_s"]
    if w[0] >= w[1]:
        raise InputError(source, "validation.window_s", "[start, end] with start < end", w)
    fig = config["figures"]
    for field, pt in [("figures.ident_point", fig["ident_point"])] + [
            (f"figures.ahead_points[{i}]", p) for i, p in enumerate(fig["ahead_points"])]:
        if pt["speed_rpm"] not in grid["speed_rpm"] or pt["fuel_mm3"] not in grid["fuel_mm3"]:
            raise InputError(source, field, "a node of the grid", pt)
    lams = config["ident"].get("ridge_lambdas", [0.0])
    if lams[0] != 0:
        raise InputError(source, "ident.ridge_lambdas[0]", "0 (plain least squares first)",
                         lams[0])
    mpc = config["mpc"]
    for lo, hi in (("x_min", "x_max"), ("u_min", "u_max")):
        for i in range(2):
            if mpc[lo][i] >= mpc[hi][i]:
                raise InputError(source, f"mpc.{lo}[{i}]", f"a value below mpc.{hi}[{i}] "
                                 f"({mpc[hi][i]:g})", mpc[lo][i])
    for key in ("search", "pi"):
        search = config["tuning"][key]
        if set(search["bounds_log10"]) != set(search["start_log10"]):
            raise InputError(source, f"tuning.{key}.bounds_log10",
                             f"the names of start_log10 ({sorted(search['start_log10'])})",
                             sorted(search["bounds_log10"]))
        for name, (lo, hi) in search["bounds_log10"].items():
            if lo >= hi:
                raise InputError(source, f"tuning.{key}.bounds_log10.{name}",
                                 "[lo, hi] with lo < hi", [lo, hi])
            if not lo <= search["start_log10"][name] <= hi:
                raise InputError(source, f"tuning.{key}.start_log10.{name}",
                                 f"a value inside bounds_log10 [{lo:g}, {hi:g}]",
                                 search["start_log10"][name])
    ex = config["tuning"]["example_point"]
    if not (s_lo <= ex["speed_rpm"] <= s_hi and f_lo <= ex["fuel_mm3"] <= f_hi):
        raise InputError(source, "tuning.example_point", "an operating point inside the grid",
                         ex)
    cl = config["closed_loop"]
    if cl["window_s"][0] >= cl["window_s"][1]:
        raise InputError(source, "closed_loop.window_s", "[start, end] with start < end",
                         cl["window_s"])
    if mpc.get("preview_s", 0) != 0:
        raise InputError(source, "mpc.preview_s", "0: the study's MPCs are causal (the preview "
                         "row mpc_A_preview takes closed_loop.preview_s)", mpc["preview_s"])
    tip = cl["tip_in_out"]
    if not f_lo <= tip["fuel_low_mm3"] < tip["fuel_high_mm3"] <= f_hi:
        raise InputError(source, "closed_loop.tip_in_out.fuel_low_mm3/fuel_high_mm3",
                         f"fuel_low < fuel_high inside the grid's [{f_lo:g}, {f_hi:g}] mm^3",
                         (tip["fuel_low_mm3"], tip["fuel_high_mm3"]))
    tc = config["tuning"]["cycle"]
    if tc["cycle"] not in config["cycles"]:
        raise InputError(source, "tuning.cycle.cycle", f"the name of a configured cycle "
                         f"({sorted(config['cycles'])})", tc["cycle"])
    plant = config.get("plant") or {}
    if plant.get("kind", "builtin") == "fmu":
        if "fmu" not in plant:
            raise InputError(source, "plant.fmu", "the FMU section (files, variables) for "
                             "plant.kind fmu")
        from airpath.fmu.spec import check_fmu_spec, spec_from_config

        # every FMU's modelDescription.xml read before any job (InputError names file, variable)
        check_fmu_spec(spec_from_config(plant["fmu"], base, source=f"{source}: plant.fmu"))
    for cyc_name in config["robustness"]["cycles"]:
        if cyc_name not in config["cycles"]:
            raise InputError(source, "robustness.cycles", f"names of configured cycles "
                             f"({sorted(config['cycles'])})", cyc_name)
    rw = config["robustness"].get("window_s")
    if rw is not None and rw[0] >= rw[1]:
        raise InputError(source, "robustness.window_s", "[start, end] with start < end", rw)
    for name, cyc in config["cycles"].items():
        if not (base / cyc["file"]).is_file():
            raise InputError(source, f"cycles.{name}.file", "an existing cycle table",
                             cyc["file"])
    return config_specs(config, source, base)


# EngineParams fields -> the config field they are built from (airpath.engine.params.build_params);
# the others are the published set's own values (engine.parameters_file).
_ENGINE_FIELDS = {
    "UA_e": "engine.thermal.UA_e_W_per_K", "UA_o": "engine.thermal.UA_o_W_per_K",
    "C_e": "engine.thermal.C_e_J_per_K", "T_cool": "engine.thermal.T_cool_K",
    "beta_cyl": "engine.thermal.beta", "R_cyl": "engine.thermal.R_cyl_K_per_W",
    "g_cyl": "engine.thermal.g_cyl", "tau_cyl": "engine.thermal.tau_cyl_s",
    "fuel_density": "engine.fuel_density_mg_per_mm3", "n_cyl": "engine.n_cyl",
    **dict.fromkeys(("V_im", "V_em", "V_d"), "engine.displacement_l"),
    "piston_speed_scale": "engine.displacement_l/engine.n_cyl",
    **dict.fromkeys(("A_egrmax", "A_vgtmax", "R_t", "R_c", "W_copt", "J_t", "c_m_band", "w_tlin"),
                    "engine.displacement_l/engine.rated_speed_rpm"),
    "displacement_l/rated_speed_rpm/n_cyl":
        "engine.displacement_l/engine.rated_speed_rpm/engine.n_cyl",
    "turbine_efficiency": "engine.turbine_efficiency",
}


def _dotted(prefix: str, field: str) -> str:
    """``prefix.field``; a spec's joint field ``a/b`` becomes ``prefix.a/prefix.b``."""
    return "/".join(f"{prefix}.{f}" for f in field.split("/"))


def _build(source: str, build, path):
    """``build()``; its InputError re-raised with ``source`` and the field as the dotted config
    path ``path(exc)`` (a prefix string: ``prefix.field``)."""
    try:
        return build()
    except InputError as exc:
        field = _dotted(path, exc.field) if isinstance(path, str) else path(exc)
        raise InputError(source, field, exc.expected, exc.got) from None


def _mpc_path(preview_field: str):
    """The config path of an MPCConfig field (its preview_s is ``preview_field``)."""
    def path(exc: InputError) -> str:
        if exc.field == "dt_s":
            return "numerics.dt_control_s"
        if exc.field == "preview_s":
            return preview_field
        for sub in ("estimator", "feedforward"):
            if exc.source.endswith(f"mpc.{sub}"):
                return _dotted(f"mpc.{sub}", exc.field)
        return _dotted("mpc", exc.field)
    return path


def _engine_path(exc: InputError) -> str:
    """The config path of a field of EngineParams.from_config's InputError."""
    if exc.source.endswith(".overrides"):
        return f"engine.overrides.{exc.field}"
    return _ENGINE_FIELDS.get(exc.field, f"engine.parameters_file ({exc.field})")


def _powers(source: str, where: str, log10: dict) -> dict:
    """{name: 10 ** value} of a search's log10 values; InputError (field ``where`` formatted
    with the name) where that is not a finite number > 0."""
    out = {}
    for name, v in log10.items():
        try:
            out[name] = 10.0 ** v
        except OverflowError:
            out[name] = math.inf
        if not 0 < out[name] < math.inf:
            raise InputError(source, where.format(name), "a log10 value whose power of ten is a "
                             "finite number > 0", v)
    return out


def engine_spec(config: dict, source: str = "config", base_dir: str | Path = "."):
    """The built-in engine (EngineParams) of the config's ``engine`` section, its parameter
    file read from ``base_dir``; InputError(source, dotted config path, ...)."""
    from airpath.engine.params import EngineParams

    if not isinstance(config, dict) or not isinstance(config.get("engine"), dict):
        raise InputError(source, "engine", "a mapping (the engine section)",
                         type(config.get("engine") if isinstance(config, dict) else config)
                         .__name__)
    return _build(source, lambda: EngineParams.from_config(config["engine"], base_dir),
                  _engine_path)


def config_specs(config: dict, source: str = "config", base_dir: str | Path = ".") -> dict:
    """Every spec the jobs build from the (schema-valid) config, by name, built as the jobs
    build them; a value a spec rejects raises InputError(source, dotted config path, ...)."""
    from airpath.bounds import FIELDS as BOUND_FIELDS
    from airpath.bounds import ControlBounds
    from airpath.control.pi import PIGains
    from airpath.engine.maps import SetpointSpec
    from airpath.engine.simulate import Numerics
    from airpath.ident.experiments import ExcitationSpec
    from airpath.ident.point import IdentConfig
    from airpath.mpc import MPCConfig
    from airpath.regions import RegionThresholds
    from airpath.robustness import RobustnessSpec
    from airpath.study import CONTROLLERS, CYCLE_LIMITS, MPC_CONTROLLERS
    from airpath.tuning.config import LimitSettings, TuningConfig
    from airpath.tuning.cycle_limits import CycleLimitSettings, limit_spec
    from airpath.tuning.cycle_score import CycleObjectiveConfig
    from airpath.tuning.experiment import (
        StepExperiment,
        desired_responses,
        mpc_weights,
        tuning_spec,
    )

    tun, cl, num = config["tuning"], config["closed_loop"], config["numerics"]
    dt = num["dt_control_s"]
    specs: dict = {}
    if (config.get("plant") or {}).get("kind", "builtin") == "builtin":
        # an FMU plant's jobs never build the built-in engine (airpath.engines)
        specs["engine"] = engine_spec(config, source, base_dir)
    specs["numerics"] = _build(source, lambda: Numerics.from_config(num), "numerics")
    bound_keys = {k: config["mpc"][k] for k in BOUND_FIELDS if k in config["mpc"]}
    specs["bounds"] = _build(source, lambda: ControlBounds.from_config(bound_keys), "mpc")
    specs["setpoints"] = _build(source, lambda: SetpointSpec.from_config(config["setpoints"]),
                                "setpoints")
    specs["excitation"] = _build(source, lambda: ExcitationSpec.from_config(config["excitation"]),
                                 "excitation")
    specs["ident"] = _build(source, lambda: IdentConfig.from_config(config["ident"]), "ident")
    # the MPC of every controller, as common.smk's mpc_params gives it to the jobs
    for name in MPC_CONTROLLERS:
        ctl = CONTROLLERS[name]
        d = {**config["mpc"], "dt_s": dt}
        if not ctl.fuel_disturbance:
            d["fuel_disturbance"] = False
        if ctl.preview:
            d["preview_s"] = cl["preview_s"]
        preview_field = "closed_loop.preview_s" if ctl.preview else "mpc.preview_s"
        specs[f"mpc:{name}"] = _build(source, lambda d=d: MPCConfig.from_config(d),
                                      _mpc_path(preview_field))
    specs["regions"] = _build(source, lambda: RegionThresholds.from_config(tun["regions"]),
                              "tuning.regions")
    desired = {}
    for out, resp in tun["desired"].items():
        desired.update(_build(source, lambda o=out, r=resp: desired_responses({o: r}, dt),
                              lambda exc, o=out: ("numerics.dt_control_s" if exc.field == "dt_s"
                                                  else f"tuning.desired.{o}.{exc.field}")))
    specs["desired"] = desired
    def spec_only():   # tuning.spec alone (the cycle's fields are checked below)
        return TuningConfig(t90_max_s=dict(tun["spec"]["t90_max_s"]),
                            overshoot_max_pct=dict(tun["spec"]["overshoot_max_pct"]),
                            step_violation_weight=(tun.get("cycle") or {}).get(
                                "step_violation_weight"))

    specs["tuning_spec"] = _build(source, lambda: tuning_spec(spec_only()),
                                  lambda exc: ("tuning.spec" if exc.field == "outputs"
                                               else _dotted("tuning.spec", exc.field)))
    specs["step_experiment"] = _build(
        source, lambda: StepExperiment(tun["fuel_step_mm3"], tun["t_before_s"],
                                       tun["t_after_s"]), "tuning")
    specs["response_limits"] = _build(source, lambda: LimitSettings.from_config(tun["limits"]),
                                      "tuning.limits")
    # the calibration's candidates at the searches' start values and their bounds' corners
    for key, make in (("search", lambda v: mpc_weights(v, tun["x_egr_scale"],
                                                       tun["p_im_scale_bar"])),
                      ("pi", lambda v: PIGains(**v))):
        start, bounds = tun[key]["start_log10"], tun[key]["bounds_log10"]
        corners = [(f"tuning.{key}.start_log10.{{}}", start)] + [
            (f"tuning.{key}.bounds_log10.{{}}[{j}]", {n: b[j] for n, b in bounds.items()})
            for j in (0, 1)]
        for i, (where, log10) in enumerate(corners):
            values = _powers(source, where, log10)
            built = _build(source, lambda m=make, v=values: m(v),
                           # q_x_egr = q_p_im * x_egr_priority * x_egr_scale^2
                           lambda exc, w=where: w.format(
                               {"q_x_egr": "x_egr_priority"}.get(exc.field, exc.field)))
            if i == 0:
                specs[f"start_weights:{key}"] = built
    limits = _build(source, lambda: CycleLimitSettings.from_config(cl["cycle_limits"]),
                    "closed_loop.cycle_limits")
    _build(source, lambda: limits.check_period(dt), "closed_loop.cycle_limits")
    specs["cycle_limits"] = limits
    for name in CYCLE_LIMITS:
        specs[f"cycle_limit:{name}"] = _build(
            source, lambda n=name: limit_spec(n, limits, tun["p_im_scale_bar"],
                                              tun["x_egr_scale"]), "tuning")
    # raises if the calibration's segment overlaps the evaluation window; its window_s is
    # the relation warm-up plus window inside the segment
    specs["cycle_objective"] = _build(
        source, lambda: CycleObjectiveConfig.from_config(tun["cycle"], cl["window_s"]),
        lambda exc: _dotted("tuning.cycle", {"window_s": "window_s/warm_up_s"}.get(
            exc.field, exc.field)))
    specs["robustness"] = _build(source, lambda: RobustnessSpec.from_config(config["robustness"]),
                                 "robustness")
    # the calibration's whole spec, as its jobs build it from their part of the section (each
    # of its parts is checked above, naming the field)
    specs["tuning"] = _build(source, lambda: TuningConfig.from_config(tun), "tuning")
    return specs
