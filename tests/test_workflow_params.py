"""Every value a rule's `params:` takes from the config goes through `canonical()` (or a helper of
workflow/rules/common.smk that returns it), so that Snakemake, which compares params by their
repr, reruns nothing for the same values with the keys in another order. The behaviour itself is
checked on a finished study by tests/artefacts/test_reruns.py (reversed and sorted keys)."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RULES = ROOT / "workflow" / "rules"
# helpers of common.smk whose return value is canonical()
CANONICAL_HELPERS = ("canonical(", "controller_params", "tuning_params(", "limits_params(",
                     "plant_params(", "mpc_params(", "input_bounds(", "control_bounds(")
CONFIG_NAMES = re.compile(r"\b(config|ROBUST|CONTROLLERS|CYCLES|MODELS)\b")


def params_entries() -> list[tuple[str, str, str]]:
    """(file, rule, 'name=value') of every params: entry in the rules."""
    out = []
    for path in sorted(RULES.glob("*.smk")):
        rule = None
        in_params = False
        for line in path.read_text().splitlines():
            m = re.match(r"^rule (\w+):", line)
            if m:
                rule, in_params = m[1], False
                continue
            if re.match(r"^    \w+:", line):
                in_params = line.strip() == "params:"
                continue
            if in_params and re.match(r"^        (\w+=|\*\*)", line):
                out.append((path.name, rule, line.strip()))
    return out


def test_the_parser_sees_the_params():
    entries = params_entries()
    rules = {r for _, r, _ in entries}
    assert {"steady_state", "excitation", "tune_pair", "closed_loop", "report"} <= rules
    assert len(entries) > 40


def test_config_values_reach_params_canonical():
    bad = [f"{f} rule {r}: {e}" for f, r, e in params_entries()
           if CONFIG_NAMES.search(e.split("=", 1)[-1])
           and not any(h in e for h in CANONICAL_HELPERS)]
    assert not bad, ("params taken from the config without canonical() (key order would "
                     "count):\n" + "\n".join(bad))


def test_canonical_sorts_keys_at_every_depth():
    """canonical() of common.smk, run on its own."""
    text = (RULES / "common.smk").read_text()
    m = re.search(r"^def canonical\(value\):\n(?:    .*\n|\n)+", text, re.MULTILINE)
    assert m, "no canonical() in workflow/rules/common.smk"
    ns: dict = {}
    exec(m[0], ns)  # the helper's own source
    canonical = ns["canonical"]
    a = {"b": {"y": 1, "x": [{"q": 1, "p": 2}]}, "a": 2.5}
    b = {"a": 2.5, "b": {"x": [{"p": 2, "q": 1}], "y": 1}}
    assert repr(canonical(a)) == repr(canonical(b))
    assert list(canonical(a)) == ["a", "b"] and list(canonical(a)["b"]["x"][0]) == ["p", "q"]
    assert canonical([3, 1, 2]) == [3, 1, 2]  # lists keep their order
    assert canonical(a) == a  # same values


def _helpers(*names) -> dict:
    """Functions of common.smk, run on their own (the config and airpath.study given)."""
    import yaml

    from airpath import study

    text = (RULES / "common.smk").read_text()
    config = yaml.safe_load((ROOT / "config" / "config.yaml").read_text())
    ns: dict = {"config": config, "study": study}
    for name in names:
        m = re.search(rf"^def {name}\(.*\n(?:    .*\n|\n)+", text, re.MULTILINE)
        assert m, f"no {name}() in workflow/rules/common.smk"
        exec(m[0], ns)
    return ns


def test_only_the_preview_row_gets_a_preview():
    """controller_params: mpc_A_preview's MPC section carries closed_loop.preview_s; every
    other MPC keeps mpc.preview_s (0)."""
    from types import SimpleNamespace

    ns = _helpers("canonical", "mpc_params", "input_bounds", "controller_params")
    cfg = ns["config"]
    assert cfg["mpc"]["preview_s"] == 0 and cfg["closed_loop"]["preview_s"] > 0
    assert "mpc_A_preview" in cfg["closed_loop"]["controllers"]
    params = {c: ns["controller_params"](SimpleNamespace(controller=c))
              for c in cfg["closed_loop"]["controllers"]}
    assert params["mpc_A_preview"]["preview_s"] == cfg["closed_loop"]["preview_s"]
    assert {k: v for k, v in params["mpc_A_preview"].items() if k != "preview_s"} == \
        {k: v for k, v in params["mpc_A"].items() if k != "preview_s"}
    for c in ("mpc_A", "mpc_B", "mpc_C", "mpc_C_fuel_off"):
        assert params[c]["preview_s"] == 0
    assert ns["mpc_params"]()["preview_s"] == 0   # tuning, tip-in/out, Monte Carlo, table


def test_figures_and_tables_are_annotated_for_snakemakes_report():
    """`snakemake --report FILE` shows every figure (PNG) and table (CSV) of the study and the
    study's own report: each such output is wrapped in report(...) with a caption that exists."""
    text = "\n".join(p.read_text() for p in sorted(RULES.glob("*.smk")))
    outputs = re.findall(r'res\("((?:figures/[^"]+\.png)|(?:tables/[^"]+\.csv)|report\.html)"\)',
                         text)
    assert len(outputs) >= 15, outputs
    for path in outputs:
        assert re.search(r'report\(res\("' + re.escape(path) + r'"\), caption="([^"]+)"', text), (
            f"{path} is not annotated with report(...)")
    for caption in re.findall(r'caption="\.\./report/([^"]+)"', text):
        assert (ROOT / "workflow" / "report" / caption).is_file(), caption
    assert 'report: "workflow/report/workflow.rst"' in (ROOT / "Snakefile").read_text()
