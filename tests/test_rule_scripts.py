"""Each rule runs the script of its own name (workflow/scripts/<rule>.py), but for the rules
that run another rule's job on other inputs, named here with the rule whose script they share."""

import re
from pathlib import Path

RULES = Path(__file__).parents[1] / "workflow" / "rules"
# rule -> the rule whose script it runs (the same job: the causal cycle limit over the
# calibration's segment, the PI's calibration, the response limit at the tip-in/out point, the
# tip-in/out of feed-forward only and the PI)
SHARED = {"tuning_cycle_limit": "cycle_limit", "tune_pi": "tune_pair",
          "response_limits_tip": "response_limits", "tip_in_out_baselines": "tip_in_out"}


def rule_scripts() -> dict[str, str]:
    """{rule: its script's stem} of every rule with a script: directive."""
    out = {}
    for smk in sorted(RULES.glob("*.smk")):
        rule = None
        lines = smk.read_text().splitlines()
        for i, line in enumerate(lines):
            m = re.match(r"^(?:local)?rule (\w+):", line)
            if m:
                rule = m[1]
            if line.strip() == "script:" and rule:
                out[rule] = Path(lines[i + 1].strip().strip('"')).stem
    return out


def test_a_rule_and_its_script_share_a_name():
    scripts = rule_scripts()
    assert len(scripts) > 30 and set(SHARED) <= set(scripts)
    named_otherwise = {r: s for r, s in scripts.items() if r != s}
    assert named_otherwise == SHARED


def test_each_script_first_names_its_rule():
    for rule, stem in rule_scripts().items():
        first = (RULES.parent / "scripts" / f"{stem}.py").read_text().splitlines()[0]
        assert first.startswith(f'"""Rule {stem}') or first.startswith(f'"""Rules {stem}'), \
            (rule, first)
