"""Every config field is validated before any job: for each leaf field of the schema that
config/config.yaml sets, bad values (chosen from the schema: out of range, outside the enum, of
the wrong type, too many or too few items; and values the schema accepts but a relation or a
spec rejects) fail the Snakefile's checks (check_finite, the schema, check_config) with a
message naming the field."""

from __future__ import annotations

import copy
import re

import jsonschema
import pytest
from test_config_validation import FULL, SCHEMA, validation_error

VALIDATOR = jsonschema.Draft202012Validator(SCHEMA)
DELETE = object()   # a "value" that removes the key


def _resolve(node: dict) -> dict:
    while "$ref" in node:
        target = SCHEMA
        for part in node["$ref"][2:].split("/"):
            target = target[part]
        node = {**target, **{k: v for k, v in node.items() if k != "$ref"}}
    return node


def leaves(node: dict = SCHEMA, value=FULL, path: tuple = ()) -> list[tuple[tuple, dict]]:
    """(path, schema node) of every leaf the config sets: numbers, strings, booleans, arrays
    of scalars and empty mappings (free settings); arrays of mappings by item."""
    node = _resolve(node)
    if isinstance(value, dict) and value:
        extra = node.get("additionalProperties")
        return [leaf for k, v in value.items()
                for leaf in leaves(node.get("properties", {}).get(k, extra), v, (*path, k))]
    if isinstance(value, list) and value and isinstance(value[0], dict):
        return [leaf for i, v in enumerate(value) for leaf in leaves(node["items"], v, (*path, i))]
    return [(path, node)]


def dotted(path: tuple) -> str:
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else p)
    return out


def get(config: dict, path: tuple):
    for p in path:
        config = config[p]
    return config


def with_value(config: dict, path: tuple, value) -> dict:
    cfg = copy.deepcopy(config)
    parent = get(cfg, path[:-1])
    if value is DELETE:
        del parent[path[-1]]
    else:
        parent[path[-1]] = value
    return cfg


def _scalar_bad(node: dict, value) -> list[tuple[str, object]]:
    """(label, value) of the bad scalars of a schema node, from its keywords."""
    node = _resolve(node)
    out = []
    if "enum" in node:
        out.append(("outside the enum", "not_an_option"))
    types = node.get("type")
    if types in ("number", "integer"):
        out.append(("wrong type", "not a number"))
        if "minimum" in node:
            out.append(("below minimum", node["minimum"] - 1))
        if "exclusiveMinimum" in node:
            out.append(("at exclusiveMinimum", node["exclusiveMinimum"]))
        if "maximum" in node:
            out.append(("above maximum", node["maximum"] + 1))
        if "exclusiveMaximum" in node:
            out.append(("at exclusiveMaximum", node["exclusiveMaximum"]))
        if types == "integer":
            out.append(("not an integer", value + 0.5 if isinstance(value, int) else 1.5))
    elif types == "boolean":
        out.append(("wrong type", "yes"))
    elif types == "string":
        out.append(("wrong type", 12345))
        if "pattern" in node:
            out.append(("against the pattern", "has spaces!"))
        if node.get("minLength", 0) > 0:
            out.append(("empty", ""))
    return out


def bad_values(path: tuple, node: dict) -> list[tuple[str, object]]:
    """(label, value) of the bad values of one leaf, chosen from its schema node."""
    value = get(FULL, path)
    if node.get("type") == "array" or isinstance(value, list):
        out = [("wrong type", "not a list")]
        if node.get("minItems", 0) > 0:
            out.append(("too few items", value[:node["minItems"] - 1]))
        if "maxItems" in node and value:
            more = node["maxItems"] - len(value) + 1
            out.append(("too many items", value + [value[-1]] * more))
        if node.get("uniqueItems") and value:
            out.append(("repeated item", value + [value[0]]))
        first = value[0] if value else None
        out += [(f"item {label}", [v, *value[1:]])
                for label, v in _scalar_bad(node.get("items", {}), first)]
        return out
    if isinstance(value, dict):   # an empty free mapping: a setting no spec knows
        return [("wrong type", "not a mapping"), ("unknown setting", {"not_a_setting": 1.0})]
    return _scalar_bad(node, value)


# Values the schema accepts but check_config rejects: relations between fields, names of other
# sections, files, and the specs' own checks. (dotted path, value, why)
SEMANTIC = [
    ("engine.parameters_file", "resources/engine/absent.csv", "a missing file"),
    ("cycles.whtc.file", "resources/cycles/absent.csv", "a missing file"),
    ("tuning.cycle.cycle", "not_a_cycle", "not a configured cycle"),
    ("robustness.cycles", ["not_a_cycle"], "not a configured cycle"),
    ("grid.speed_rpm", [800, 1000, 1000, 1400], "not strictly increasing"),
    ("grid.fuel_mm3", [90, 50, 10], "not strictly increasing"),
    ("engine.idle_speed_rpm", 700, "below the grid"),
    ("engine.governor_cutoff_rpm", 2800, "not above the grid"),
    ("setpoints.egr_min_pct", 60.0, "above egr_max_pct"),
    ("setpoints.egr_max_pct", 1.0, "below egr_min_pct"),
    ("setpoints.vgt_min_pct", 95.0, "above vgt_max_pct"),
    ("setpoints.vgt_max_pct", 3.0, "below vgt_min_pct"),
    ("step_comparison.speed_rpm", 5000, "off the grid"),
    ("step_comparison.fuel_mm3", 95, "off the grid"),
    ("step_comparison.duration_s", 200, "before the last step"),
    ("step_comparison.schedule[1].t_s", 5, "not increasing"),
    ("excitation.hold_min_s", 3.5, "above hold_max_s"),
    ("excitation.hold_max_s", 0.3, "below hold_min_s"),
    ("excitation.seed_train", 2, "equal to seed_val"),
    ("excitation.seed_val", 1, "equal to seed_train"),
    ("validation.window_s", [1800, 0], "end before start"),
    ("figures.ident_point.speed_rpm", 1900, "not a grid node"),
    ("figures.ident_point.fuel_mm3", 65, "not a grid node"),
    ("figures.ahead_points[0].speed_rpm", 1300, "not a grid node"),
    ("figures.ahead_points[1].fuel_mm3", 85, "not a grid node"),
    ("ident.ridge_lambdas", [0.1, 1.0], "plain least squares not first"),
    ("mpc.x_min", [4.0, 0.0], "above x_max"),
    ("mpc.x_max", [3.5, 0.0], "below x_min"),
    ("mpc.u_min", [100.0, 0.0], "not below u_max"),
    ("mpc.u_max", [0.0, 100.0], "not above u_min"),
    ("mpc.preview_s", 0.5, "the study's MPCs are causal"),
    ("tuning.example_point.speed_rpm", 5000, "off the grid"),
    ("tuning.example_point.fuel_mm3", 95, "off the grid"),
    ("tuning.cycle.segment_s", [500, 1100], "overlaps closed_loop.window_s"),
    ("tuning.cycle.segment_s", [1800, 1200], "end before start"),
    ("tuning.cycle.window_s", 599, "with the warm-up longer than the segment"),
    ("tuning.cycle.warm_up_s", 580, "with the window longer than the segment"),
    ("closed_loop.window_s", [600, 0], "end before start"),
    ("closed_loop.preview_s", 2.0, "beyond the horizon"),
    ("closed_loop.preview_s", 0.005, "less than a period"),
    ("closed_loop.tip_in_out.fuel_low_mm3", 70, "above fuel_high_mm3"),
    ("closed_loop.tip_in_out.fuel_high_mm3", 95, "off the grid"),
    ("closed_loop.cycle_limits.block_s", 0.03, "not a whole number of periods"),
    ("closed_loop.cycle_limits.max_block_s", 0.05, "below block_s"),
    ("closed_loop.cycle_limits.resolve_s", 4.0, "beyond horizon_s"),
    ("closed_loop.cycle_limits.horizon_s", 0.05, "below resolve_s"),
    ("closed_loop.cycle_limits.preview_s", 0.01, "less than a period"),
    *[(f"tuning.{key}.start_log10.{name}", 6.0, "outside its bounds")
      for key, sec in FULL["tuning"].items() if key in ("search", "pi")
      for name in sec["start_log10"]],
    *[(f"tuning.{key}.bounds_log10.{name}", [b[1], b[0]], "lo above hi")
      for key, sec in FULL["tuning"].items() if key in ("search", "pi")
      for name, b in sec["bounds_log10"].items()],
]

# The specs' own checks that the schema does not express: check_config finds them by building
# the specs the jobs build (before it built them, these failed only in a job).
SPEC_ONLY = [
    ("setpoints.x_egr_low_speed_high_fuel", 0.3, "SetpointSpec: above the low-fuel target"),
    ("setpoints.x_egr_high_speed_high_fuel", 0.3, "SetpointSpec: above the low-fuel target"),
    ("setpoints.x_egr_low_speed_low_fuel", 0.01, "SetpointSpec: below the high-fuel target"),
    ("setpoints.x_egr_high_speed_low_fuel", 0.01, "SetpointSpec: below the high-fuel target"),
    *[(f"setpoints.vgt_closed_{corner}_pct", 95.0, "SetpointSpec: above vgt_max_pct")
      for corner in ("low_speed_low_fuel", "low_speed_high_fuel", "high_speed_low_fuel",
                     "high_speed_high_fuel")],
    ("engine.displacement_l", 0.6, "EngineParams: manifold volumes below their range"),
    ("engine.thermal.UA_e_W_per_K", 2.0e4, "EngineParams: above the physical range"),
    ("engine.thermal.UA_o_W_per_K", 0.05, "EngineParams: below the physical range"),
    ("engine.thermal.C_e_J_per_K", 1.0e8, "EngineParams: above the physical range"),
    ("engine.thermal.tau_cyl_s", 0.05, "EngineParams: below the physical range"),
    ("engine.overrides", {"not_a_parameter": 1.0}, "EngineParams: no such parameter"),
    ("engine.overrides.c_pa", 1.0e6, "EngineParams: above the physical range"),
    ("mpc.osqp.eps_abs", -1.0, "MPCConfig: OSQP tolerances > 0"),
    ("mpc.osqp.max_iter", 0, "MPCConfig: at least one iteration"),
    ("tuning.search.bounds_log10.r_egr", [-400.0, 3.0],
     "MPCWeights: the search's lower corner is a move weight of 0"),
]

# Fields for which no value of the schema's type is bad (the wrong type is still checked).
NO_BAD_VALUE_OF_ITS_TYPE = {
    "mpc.fuel_disturbance": "a switch: true (Model C's measured fuel term) and false are both "
                            "settings",
    **{f"step_comparison.schedule[{i}].{k}": "an offset from the start point (its operating "
       "point or feed-forward): any finite number is an experiment"
       for i, e in enumerate(FULL["step_comparison"]["schedule"]) for k in e if k != "t_s"},
}

LEAVES = leaves()
LEAF_NODES = {dotted(p): (p, n) for p, n in LEAVES}


def _path(name: str) -> tuple:
    return tuple(int(p) if p.isdigit() else p for p in re.split(r"\.|\[|\]\.?", name) if p)


def _cases():
    for p, node in LEAVES:
        for label, value in bad_values(p, node):
            yield pytest.param(p, value, id=f"{dotted(p)}: {label}")
    for name, value, why in SEMANTIC + SPEC_ONLY:
        yield pytest.param(_path(name), value, id=f"{name}: {why}")


def _plain(text: str) -> str:
    """Field names without list indices ([2] or .2), so grid.speed_rpm[2] names grid.speed_rpm."""
    return re.sub(r"\[\d+\]|\.\d+\b", "", text)


def names_field(msg: str, path: tuple) -> bool:
    """msg names the field: its dotted path, or its section's path and its last key."""
    msg, keys = _plain(msg), [p for p in path if isinstance(p, str)]
    return ".".join(keys) in msg or (".".join(keys[:-1]) in msg and keys[-1] in msg)


def test_the_walk_finds_every_section_s_fields():
    names = set(LEAF_NODES)
    assert len(LEAVES) > 150, len(LEAVES)
    for needed in ("results_dir", "engine.thermal.tau_cyl_s", "engine.overrides", "mpc.osqp",
                   "mpc.estimator.measurement_std", "mpc.feedforward.reference",
                   "step_comparison.schedule[4].delta_speed_rpm",
                   "figures.ahead_points[1].fuel_mm3",
                   "cycles.whtc.file", "tuning.search.bounds_log10.r_vgt", "tuning.limits.solver",
                   "closed_loop.cycle_limits.preview_iterations", "robustness.n_samples",
                   "tuning.fuel_step_mm3", "ident.ridge_scales", "mpc.fuel_disturbance"):
        assert needed in names, needed
    # every section the shipped config sets is walked
    assert {dotted(p[:1]) for p, _ in LEAVES} == set(FULL)


def test_every_field_has_a_bad_value_of_its_type_or_a_reason():
    semantic = {name for name, _, _ in SEMANTIC + SPEC_ONLY}
    only_type = {name for name, (p, node) in LEAF_NODES.items()
                 if all(label == "wrong type" for label, _ in bad_values(p, node))
                 and name not in semantic}
    assert only_type == set(NO_BAD_VALUE_OF_ITS_TYPE)
    assert all(name in LEAF_NODES or name.rsplit(".", 1)[0] in LEAF_NODES
               for name in semantic), sorted(semantic - set(LEAF_NODES))


@pytest.mark.parametrize("name,value,why", SEMANTIC + SPEC_ONLY)
def test_semantic_cases_pass_the_schema(name, value, why):
    """The relations and the specs' checks are check_config's: the schema accepts the value."""
    cfg = with_value(FULL, _path(name), value)
    assert list(VALIDATOR.iter_errors(cfg)) == []


@pytest.mark.parametrize("path,value", list(_cases()))
def test_bad_value_fails_naming_the_field(path, value):
    msg = validation_error(with_value(FULL, path, value))
    assert msg is not None, f"accepted {value!r} at {dotted(path)}"
    assert names_field(msg, path), f"{dotted(path)} not named:\n{msg}"


def required_fields(node: dict = SCHEMA, value=FULL, path: tuple = ()) -> list[tuple]:
    """Path of every key the schema requires, within the parts of the schema the config sets."""
    node = _resolve(node)
    out = []
    if isinstance(value, dict):
        out += [(*path, k) for k in node.get("required", ()) if k in value]
        extra = node.get("additionalProperties")
        for k, v in value.items():
            out += required_fields(node.get("properties", {}).get(k, extra), v, (*path, k))
    elif isinstance(value, list) and value and isinstance(value[0], dict):
        for i, v in enumerate(value):
            out += required_fields(node["items"], v, (*path, i))
    return out


REQUIRED = required_fields()


@pytest.mark.parametrize("path", REQUIRED, ids=dotted)
def test_a_missing_required_field_fails_naming_it(path):
    msg = validation_error(with_value(FULL, path, DELETE))
    assert msg is not None, f"accepted without {dotted(path)}"
    assert f"'{path[-1]}' is a required property" in msg and _plain(dotted(path[:-1])) in msg, msg
