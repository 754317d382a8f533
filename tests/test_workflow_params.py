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
                     "plant_params(", "mpc_params(", "input_bounds(")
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
