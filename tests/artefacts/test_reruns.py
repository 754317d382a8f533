"""Incremental reruns, planned by Snakemake dry runs over the completed study (its results folder
and the metadata in .snakemake/): changing an MPC weight or the horizon reruns tuning, closed
loop, tables and report but no excitation or identification job; changing an engine parameter
reruns everything; no change reruns nothing, and neither does the same config with its keys in
another order.

Each case writes one changed value to a temporary YAML file and merges it last:
    snakemake -n --cores 2 --configfile <AIRPATH_CONFIG> <change.yaml>
and parses the planned jobs (the job blocks and the "Job stats" table of the dry run). Nothing
is written under the results folder (checked).

The change cases ignore the `code` rerun trigger, so that a script edited since the study ran
does not blur which rules the config change itself reaches; the no-change case uses every
trigger (a fresh study plans nothing at all).
"""

from __future__ import annotations

import re
from collections import Counter
from dataclasses import dataclass, field

import pytest
import yaml

pytestmark = pytest.mark.artefacts

# Everything that does not depend on the MPC or its tuning: plant maps, cycles, excitation,
# identification, LPV tables, open-loop validation, regions and their figures.
UPSTREAM = {"steady_state", "cycle", "step_comparison", "figure_step_comparison",
            "figure_setpoint_maps", "turbine_efficiency_comparison", "figure_plant_smoothing",
            "excitation", "identify", "lpv", "validate",
            "figure_ident_point", "figure_validation", "regions", "figure_regions"}
# What an MPC change must reach: tuning, closed loop, its tables and figures.
MPC_STAGE = {"tune_pair", "tuning_weights", "tuning_example", "figure_tuning_example",
             "closed_loop", "closed_loop_table", "figure_closed_loop", "tip_in_out",
             "figure_tip_in_out", "all"}
NO_CODE_TRIGGER = ["mtime", "params", "input", "software-env"]

JOB = re.compile(r"^(?:local)?(?:rule|checkpoint) (?P<rule>[A-Za-z_]\w*):\s*$")
STATS_ROW = re.compile(r"^(?P<rule>[A-Za-z_]\w*)\s+(?P<count>\d+)\s*$")


@dataclass
class Job:
    rule: str
    wildcards: dict[str, str] = field(default_factory=dict)
    output: str = ""
    reason: str = ""


@dataclass
class Plan:
    jobs: list[Job]
    stats: Counter
    text: str

    @property
    def rules(self) -> set[str]:
        return set(self.stats)

    def wildcards(self, rule: str, key: str) -> set[str]:
        return {j.wildcards.get(key, "") for j in self.jobs if j.rule == rule}

    def describe(self) -> str:
        if not self.jobs:
            return "nothing"
        return "\n".join(f"  {j.rule} {j.wildcards or ''}: {j.reason[:300]}" for j in self.jobs)


def parse_dry_run(text: str) -> Plan:
    """The planned jobs of `snakemake -n` output: its job blocks and its Job stats table (which
    must agree)."""
    lines = text.splitlines()
    jobs: list[Job] = []
    current = None
    for line in lines:
        m = JOB.match(line)
        if m:
            current = Job(m["rule"])
            jobs.append(current)
            continue
        if current is None:
            continue
        if not line.startswith("    "):
            current = None
            continue
        key, _, value = line.strip().partition(": ")
        if key == "wildcards":
            current.wildcards = dict(kv.split("=", 1) for kv in value.split(", ") if "=" in kv)
        elif key in ("output", "reason"):
            setattr(current, key, value)
    stats: Counter = Counter()
    if "Job stats:" in lines:
        i = lines.index("Job stats:") + 3  # the header and the dashes
        for line in lines[i:]:
            m = STATS_ROW.match(line)
            if not m:
                raise AssertionError(f"unexpected line in the Job stats table: {line!r}")
            if m["rule"] == "total":
                assert int(m["count"]) == sum(stats.values()), "Job stats total"
                break
            stats[m["rule"]] = int(m["count"])
    elif jobs or "Nothing to be done" not in text:
        raise AssertionError(f"a dry run without a Job stats table:\n{text[-3000:]}")
    assert Counter(j.rule for j in jobs) == stats, (
        f"job blocks {Counter(j.rule for j in jobs)} disagree with Job stats {stats}")
    return Plan(jobs, stats, text)


@pytest.fixture(scope="module")
def dry_run(study, run_snakemake, tmp_path_factory):
    """dry_run(change=None, triggers=None, extra=()) -> the Plan of
    `snakemake -n --cores 2 --configfile <AIRPATH_CONFIG> [<change.yaml>]`."""

    def plan(change: dict | None = None, triggers=None, extra=(), sort_keys=True) -> Plan:
        configs = [str(study.config_file)]
        if change is not None:
            f = tmp_path_factory.mktemp("change") / "change.yaml"
            f.write_text(yaml.safe_dump(change, sort_keys=sort_keys))
            configs.append(str(f))
        args = ["-n", "--cores", "2", "--workflow-profile", "none", *extra]
        if triggers:
            args += ["--rerun-triggers", *triggers]
        args += ["--configfile", *configs]
        rc, text = run_snakemake(*args)
        assert rc == 0, f"`snakemake {' '.join(args)}` failed ({rc}):\n{text[-3000:]}"
        return parse_dry_run(text)

    return plan


def snapshot(folder) -> dict[str, tuple[int, int]]:
    return {str(p): (p.stat().st_mtime_ns, p.stat().st_size)
            for p in folder.rglob("*") if p.is_file()}


@pytest.fixture(scope="module", autouse=True)
def results_untouched(study):
    """The dry runs write nothing into the results folder."""
    before = snapshot(study.results)
    yield
    after = snapshot(study.results)
    changed = sorted(k for k in set(before) | set(after) if before.get(k) != after.get(k))
    assert not changed, f"dry runs changed files under {study.results}: {changed[:20]}"


@pytest.fixture(scope="module")
def everything(dry_run) -> Plan:
    """Every job of the DAG (a forced dry run)."""
    return dry_run(extra=("--forceall",))


@pytest.fixture(scope="module")
def baseline(study, dry_run) -> Plan:
    """The plan without a change under the change cases' triggers: must be empty, else the
    change cases cannot tell what the change reruns."""
    plan = dry_run(triggers=NO_CODE_TRIGGER)
    if plan.jobs:
        pytest.fail(f"{study.results} is not up to date for {study.config_file.name} even "
                    f"without a change (rerun the study first); planned:\n{plan.describe()}",
                    pytrace=False)
    return plan


def report_rules(everything: Plan) -> set[str]:
    return {j.rule for j in everything.jobs if j.output.endswith("report.html")}


def nested(path: str, value) -> dict:
    out: object = value
    for key in reversed(path.split(".")):
        out = {key: out}
    return out


def lookup(config: dict, path: str):
    for key in path.split("."):
        config = config[key]
    return config


def test_no_change_plans_nothing(dry_run):
    plan = dry_run()
    assert not plan.jobs, (f"a dry run without any change plans jobs (all rerun triggers):\n"
                           f"{plan.describe()}")
    assert "Nothing to be done" in plan.text


def reversed_keys(value):
    """The same config with every mapping's keys in reverse order, at every depth."""
    if isinstance(value, dict):
        return {k: reversed_keys(value[k]) for k in reversed(list(value))}
    if isinstance(value, list):
        return [reversed_keys(v) for v in value]
    return value


@pytest.mark.parametrize("order", ["reversed", "sorted"])
def test_same_config_in_another_key_order_plans_nothing(study, dry_run, order):
    """The study's whole effective config written back with every mapping's keys reversed (or
    sorted, as a YAML tool writes it) and merged last: the same values, so nothing reruns under
    every rerun trigger (the params reach the rules key-sorted, workflow/rules/common.smk)."""
    full = study.config
    if order == "reversed":
        change, sort_keys = reversed_keys(full), False
        assert list(change) == list(reversed(list(full)))
        assert list(change["mpc"]) == list(reversed(list(full["mpc"])))
    else:
        change, sort_keys = full, True
    plan = dry_run(change, sort_keys=sort_keys)
    assert not plan.jobs, (f"the same config with its keys {order} plans jobs:\n"
                           f"{plan.describe()}")
    assert "Nothing to be done" in plan.text


def check_mpc_change(plan: Plan, everything: Plan, what: str) -> None:
    assert not plan.rules & UPSTREAM, (
        f"{what} reruns upstream jobs {sorted(plan.rules & UPSTREAM)}:\n{plan.describe()}")
    want = (MPC_STAGE & everything.rules) | report_rules(everything)
    missing = want - plan.rules
    assert not missing, f"{what} does not rerun {sorted(missing)}; planned {sorted(plan.rules)}"
    assert plan.stats["tune_pair"] == everything.stats["tune_pair"], (
        f"{what}: {plan.stats['tune_pair']} of {everything.stats['tune_pair']} tune_pair jobs")
    mpcs = {c for c in everything.wildcards("closed_loop", "controller") if c.startswith("mpc_")}
    assert mpcs <= plan.wildcards("closed_loop", "controller"), (
        f"{what}: closed loops planned for {sorted(plan.wildcards('closed_loop', 'controller'))}")
    assert plan.stats["closed_loop_table"] == everything.stats["closed_loop_table"], what


def test_horizon_change_reruns_tuning_closed_loop_tables_report_only(study, dry_run, baseline,
                                                                      everything):
    n = lookup(study.config, "mpc.horizon")
    # longer, not shorter: a horizon below a closed loop's reference preview is rejected
    new = n + 10
    plan = dry_run(nested("mpc.horizon", new), NO_CODE_TRIGGER)
    check_mpc_change(plan, everything, f"mpc.horizon {n} -> {new}")


def test_weight_change_reruns_tuning_closed_loop_tables_report_only(study, dry_run, baseline,
                                                                     everything):
    key = "tuning.search.start_log10.r_egr"
    old = lookup(study.config, key)
    lo, hi = lookup(study.config, "tuning.search.bounds_log10.r_egr")
    new = old + 0.5 if old + 0.5 <= hi else old - 0.5
    assert lo <= new <= hi
    plan = dry_run(nested(key, new), NO_CODE_TRIGGER)
    check_mpc_change(plan, everything, f"{key} {old} -> {new}")
    # The feed-forward-only loop depends on neither the MPC weights nor their tuning.
    assert "ff_only" not in plan.wildcards("closed_loop", "controller"), (
        f"a weight change reruns the feed-forward-only closed loop:\n{plan.describe()}")


CALIBRATION = {"tuning_cycle_limit", "tune_pair", "tuning_weights", "tune_pi", "pi_gains",
               "response_limits", "response_limits_tip", "tuning_example"}


def test_evaluation_window_move_reruns_no_calibration(study, dry_run, baseline, everything):
    """Moving closed_loop.window_s (still disjoint from tuning.cycle.segment_s, which
    check_config verifies up front) reruns the closed loops but no calibration job."""
    a, b = lookup(study.config, "closed_loop.window_s")
    lo, hi = lookup(study.config, "tuning.cycle.segment_s")
    new = [a + 10, b + 10]
    assert new[1] <= lo or new[0] >= hi, "the moved window overlaps the tuning segment"
    plan = dry_run(nested("closed_loop.window_s", new), NO_CODE_TRIGGER)
    assert plan.jobs and "closed_loop" in plan.rules, plan.describe()
    assert not plan.rules & CALIBRATION, (
        f"closed_loop.window_s {[a, b]} -> {new} reruns calibration jobs "
        f"{sorted(plan.rules & CALIBRATION)}:\n{plan.describe()}")


def test_engine_parameter_change_reruns_everything(study, dry_run, baseline, everything):
    key = "engine.thermal.C_e_J_per_K"
    old = lookup(study.config, key)
    plan = dry_run(nested(key, old * 1.25), NO_CODE_TRIGGER)
    assert {"excitation", "identify", "steady_state"} <= plan.rules
    assert plan.stats == everything.stats, (
        f"{key} {old} -> {old * 1.25}: planned {dict(plan.stats)}, the DAG has "
        f"{dict(everything.stats)}; not rerun: {sorted(everything.rules - plan.rules)}")


def test_parse_dry_run_reads_jobs_and_stats():
    """The parser on a fixed Snakemake 9 dry-run excerpt (so a format change fails loudly)."""
    text = """Building DAG of jobs...
Job stats:
job                      count
---------------------  -------
tune_pair                    2
all                          1
total                        3

[Sun Dec 13 04:48:32 2026]
rule tune_pair:
    input: a.parquet
    output: results-ci/tuning/pairs/B_4.parquet
    log: results-ci/logs/tuning/B_4.log
    jobid: 28
    reason: Params have changed since last execution
    wildcards: model=B, region=4
    resources: tmpdir=/tmp
[Sun Dec 13 04:48:32 2026]
rule tune_pair:
    output: results-ci/tuning/pairs/A_3.parquet
    wildcards: model=A, region=3
[Sun Dec 13 04:48:32 2026]
localrule all:
    input: results-ci/report.html
    jobid: 0
"""
    plan = parse_dry_run(text)
    assert plan.stats == Counter({"tune_pair": 2, "all": 1})
    assert plan.wildcards("tune_pair", "model") == {"A", "B"}
    assert plan.jobs[0].output == "results-ci/tuning/pairs/B_4.parquet"
    assert parse_dry_run("Building DAG of jobs...\nNothing to be done (all requested files are "
                         "present and up to date).\n").jobs == []
