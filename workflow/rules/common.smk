# Shared definitions: config checks beyond the schema, the results folder, the canonical form of
# config values for params:, and the thread cap on a SLURM cluster.
import os
import re
import shutil
import subprocess
import sys

from airpath import study
from airpath.config import check_config

# One BLAS thread per job: the jobs themselves use the cores (small matrices gain nothing).
for _var in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "OMP_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

# The message names every config file merged into this run (defaults first, overrides after).
check_config(config, source=" + ".join(map(str, workflow.configfiles)) or "config")



def slurm_node_cpus(partition=None, timeout_s=10):
    """The CPUs of the smallest node of a SLURM partition (all partitions when None), from
    `sinfo`; None where no SLURM answers (no sinfo, no controller within timeout_s)."""
    if not shutil.which("sinfo"):
        return None
    cmd = ["sinfo", "-h", "-N", "-o", "%c"] + (["-p", str(partition)] if partition else [])
    try:
        out = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s,
                             check=True).stdout
    except (OSError, subprocess.SubprocessError):
        return None
    cpus = [int(v) for v in out.split() if v.isdigit()]
    return min(cpus) if cpus else None


def cap_threads_at_node_size():
    """On a SLURM cluster, cap every job's threads, and a group job's width, at the CPUs of the
    smallest node of the partition jobs go to (`slurm_partition` of default-resources, else
    every partition; asked from sinfo): a job asking for more CPUs than any node has would stay
    pending for ever. Inside a SLURM job (the job step that runs a job or a group job), the cap
    is the job's own allocation. Snakemake's --cores is that cap on a cluster (it does not limit
    how many jobs run at once there); a smaller --cores given by the user wins. Local runs
    (no --jobs), and machines where no SLURM answers, are left alone."""
    if os.environ.get("AIRPATH_NO_NODE_CAP"):
        return
    where = "this SLURM job's allocation"
    if "SLURM_JOB_ID" in os.environ:
        alloc = os.environ.get("SLURM_CPUS_PER_TASK") or os.environ.get("SLURM_CPUS_ON_NODE")
        cpus = int(alloc) if alloc and alloc.isdigit() else None
    elif getattr(workflow.global_resources.get("_nodes"), "value", None) is None:
        return  # not a cluster run (Snakemake sets _nodes, i.e. --jobs, for those only)
    else:
        default = workflow.resource_settings.default_resources
        part = default.get("slurm_partition") if default is not None else None
        raw = getattr(part, "raw", None)
        partition = str(raw).strip("'\"") if isinstance(raw, str) else ""
        cpus = slurm_node_cpus(partition or None)
        where = f"the SLURM nodes{' of partition ' + partition if partition else ''}"
    if cpus is None:
        return
    cores = workflow.global_resources.get("_cores")
    current = getattr(cores, "value", cores)
    if current is None or current > cpus:
        workflow.global_resources["_cores"] = cpus
        print(f"airpath: threads per job (and a group job's CPUs) capped at {cpus}, the CPUs of "
              f"{where}", file=sys.stderr)


cap_threads_at_node_size()

CYCLES = sorted(config["cycles"])
RESULTS = config["results_dir"]
MODELS = list(study.MODELS)
REGIONS = list(study.REGIONS)
CONTROLLERS = config["closed_loop"]["controllers"]
CYCLE_LIMITS = list(study.CYCLE_LIMITS)
# The Monte Carlo runs the study's controllers (not the variants that answer one question).
ROBUSTNESS_CONTROLLERS = [c for c in CONTROLLERS if study.CONTROLLERS[c].in_robustness]
# The closed-loop figures compare the causal controllers (a preview row is in the table only).
COMPARED_CONTROLLERS = [c for c in CONTROLLERS if not study.CONTROLLERS[c].preview]



def res(path):
    """A path under the results folder (config results_dir); wildcards pass through."""
    return f"{RESULTS}/{path}"


def canonical(value):
    """A copy of a config value whose mappings have their keys sorted, at every depth (lists keep
    their order). Every value that reaches `params:` goes through this: Snakemake compares params
    by their repr, in which a dict's key order counts, and the order of a merged config follows
    the config files (an override written back by a tool that sorts keys would otherwise rerun
    the whole study with the same values). The scripts then also see one order whatever the
    files' order."""
    if isinstance(value, dict):
        return {str(k): canonical(value[k]) for k in sorted(value, key=str)}
    if isinstance(value, (list, tuple)):
        return [canonical(v) for v in value]
    return value



# The plant every simulating job runs: its parameter file (an input) and its config.
# The plant: the built-in engine (default) or a user's FMU (config plant.kind fmu); the FMU
# files are inputs of every job that simulates, so a changed FMU reruns them.
BLACK_BOX = (config.get("plant") or {}).get("kind", "builtin") == "fmu"


# The rules a black-box plant cannot serve (airpath.engines.BLACK_BOX_SKIPS says why).
BLACK_BOX_RULES = {"turbine_efficiency_comparison", "figure_plant_smoothing", "cycle_limit",
                   "cycle_limits_table", "tuning_cycle_limit", "response_limits",
                   "response_limits_tip", "response_limits_table", "figure_response_limits",
                   "robustness_sample", "robustness_table", "figure_robustness"}


def _fmu_files():
    files = config["plant"]["fmu"]["files"]
    return sorted({files} if isinstance(files, str) else set(files.values()))


PLANT_INPUT = {"parameters": config["engine"]["parameters_file"],
               **({"fmu": _fmu_files()} if BLACK_BOX else {})}


def limit_inputs():
    """The calibration's plant limits: the region's response limits and the causal limit over
    the calibration segment; none for a black-box plant (airpath.engines.BLACK_BOX_SKIPS: the
    fuel steps are scored against the spec, the travel against feed-forward only's)."""
    if BLACK_BOX:
        return {}
    return {"limits": res("tuning/limits/{region}.parquet"),
            "cycle_limit": res("tuning/cycle_limit.parquet")}


def plant_params():
    """params of a job that simulates the plant: engine and numerics (canonical), and the
    plant section for an FMU plant (absent for the built-in engine, so its jobs keep their
    params)."""
    out = {"engine": canonical(config["engine"]), "numerics": canonical(config["numerics"])}
    if BLACK_BOX:
        out["plant"] = canonical(config["plant"])
    return out


def mpc_params(fuel_disturbance=True, preview=False):
    """The MPC's config section, with its period from numerics.dt_control_s (one period for the
    plant's controller and the MPC's model); a preview MPC's with preview_s from
    closed_loop.preview_s (the study's MPCs keep mpc.preview_s, 0)."""
    mpc = {**config["mpc"], "dt_s": config["numerics"]["dt_control_s"]}
    if not fuel_disturbance:
        mpc["fuel_disturbance"] = False
    if preview:
        mpc["preview_s"] = config["closed_loop"]["preview_s"]
    return canonical(mpc)


def input_bounds():
    """The input bounds u_min, u_max [%] (what the PI and the response limits use of mpc)."""
    return canonical({k: config["mpc"][k] for k in ("u_min", "u_max")})


def control_bounds():
    """The input bounds and the soft state bounds x_min, x_max (the violations the closed-loop
    table and the PI's calibration windows measure)."""
    return canonical({k: config["mpc"][k] for k in ("u_min", "u_max", "x_min", "x_max")})


def artefacts_of(name):
    """The artefacts controller ``name`` is built from (its family lists which; none for
    feed-forward only)."""
    spec = study.CONTROLLERS[name]
    paths = {"lpv": f"lpv/model_{spec.model}.parquet", "weights": "tuning/weights.parquet",
             "pi_gains": "tuning/pi_gains.parquet", "regions": "tuning/regions.parquet"}
    return {key: res(paths[key]) for key in spec.family_spec.artefacts}


def controller_inputs(wc):
    """The artefacts of the job's controller."""
    return artefacts_of(wc.controller)


def all_controller_inputs(wc):
    """The artefacts of every controller of the Monte Carlo: regions, weights, pi_gains, and
    each MPC's LPV table as lpv_A ...."""
    out = {}
    for name in ROBUSTNESS_CONTROLLERS:
        for key, path in artefacts_of(name).items():
            out[f"lpv_{study.CONTROLLERS[name].model}" if key == "lpv" else key] = path
    return out


def model_inputs(pattern):
    """One named input per model: {"lpv_A": pattern with A, ...} (no script parses a path)."""
    return {f"lpv_{m}": res(pattern.format(model=m)) for m in MODELS}


def controller_runs(pattern, names=None):
    """One named input per configured controller (or per one of ``names``), {name: pattern
    with that controller} (other wildcards of the pattern stay)."""
    return {c: res(pattern.replace("{controller}", c))
            for c in (CONTROLLERS if names is None else names)}


def controller_params(wc):
    """The config a controller is built from: MPC settings for the MPCs, the input bounds for the
    PI, nothing for feed-forward only (so an MPC change does not rerun the others)."""
    spec = study.CONTROLLERS[wc.controller]
    # by the kind of config the family reads (airpath.study.FamilySpec.config)
    config_of = {"mpc": lambda: mpc_params(spec.fuel_disturbance, spec.preview),
                 "input_bounds": input_bounds, "none": dict}
    return config_of[spec.family_spec.config]()


# The tuning config each consumer reads, by name (optional keys only where set): the step
# experiment and its metrics; what both searches add; each family's own search settings.
STEP_EXPERIMENT_KEYS = ("desired", "min_step", "points_per_region", "fuel_step_mm3",
                        "t_before_s", "t_after_s")
SEARCH_KEYS = STEP_EXPERIMENT_KEYS + ("spec", "regions", "x_egr_scale", "p_im_scale_bar", "cycle")
SHARED_SEARCH_KEYS = ("method", "max_evaluations", "seed")
FAMILY_KEYS = {"mpc": {"search": SHARED_SEARCH_KEYS + ("start_log10", "bounds_log10"),
                       "certificate": None},
               "pi": {"search": SHARED_SEARCH_KEYS, "pi": None, "certificate": None}}


def _pick(section, keys):
    return {k: section[k] for k in keys if k in section}


def tuning_params(family):
    """The tuning config one controller family ("mpc" or "pi") uses: the step experiment, the
    objective and the family's own search section (MPC: start and bounds; PI: tuning.pi), the
    stability certificate and the search method, budget and seed both share."""
    tun = config["tuning"]
    out = _pick(tun, SEARCH_KEYS)
    for key, sub in FAMILY_KEYS[family].items():
        if key in tun:
            out[key] = tun[key] if sub is None else _pick(tun[key], sub)
    return canonical(out)


# The settings of closed_loop.cycle_limits each limit uses (so a preview setting does not rerun
# the causal limits, nor x_egr_weight_p_im the others).
CYCLE_LIMIT_SHARED_KEYS = ("horizon_s", "block_s", "fine_s", "growth", "max_block_s", "resolve_s",
                           "move_weight")
CYCLE_LIMIT_KEYS = {"causal": CYCLE_LIMIT_SHARED_KEYS + ("iterations",),
                    "causal_p_im": CYCLE_LIMIT_SHARED_KEYS + ("iterations", "x_egr_weight_p_im"),
                    "preview": CYCLE_LIMIT_SHARED_KEYS + ("preview_s", "preview_iterations")}


def cycle_limit_params(wc, limit=None):
    """The config one cycle limit (``limit``, default the job's wildcard) is computed from: its
    keys of closed_loop.cycle_limits and the calibration's error scales (tuning.p_im_scale_bar,
    tuning.x_egr_scale), canonical."""
    section = config["closed_loop"]["cycle_limits"]
    name = limit or wc.limit
    return canonical({"cycle_limits": _pick(section, CYCLE_LIMIT_KEYS[name]),
                      "scales": _pick(config["tuning"], ("p_im_scale_bar", "x_egr_scale"))})


def limits_params():
    """The tuning config the response limits use: the step experiment, the metrics' G(z) and
    min_step, and tuning.limits (nothing of the weight search, so a search change does not rerun
    them)."""
    return canonical(_pick(config["tuning"], STEP_EXPERIMENT_KEYS + ("limits",)))


# ---------------------------------------------------------------------------------------------
# The final target list (rule all) and what the report shows of it
# ---------------------------------------------------------------------------------------------
# A black-box plant exposes no parameters to perturb: no Monte Carlo (BLACK_BOX_SKIPS).
ROBUSTNESS_CYCLES = [] if BLACK_BOX else list(config["robustness"]["cycles"])


def study_tables():
    """Every CSV table of the study."""
    return [*expand(res("tables/model_validation_{cycle}.csv"), cycle=CYCLES),
            res("tables/tuning_weights.csv"), res("tables/tuning_pi_gains.csv"),
            *([] if BLACK_BOX else [res("tables/response_limits.csv")]),
            *expand(res("tables/closed_loop_{cycle}.csv"), cycle=CYCLES),
            *([] if BLACK_BOX else [res("tables/cycle_limits.csv")]),
            res("tables/tip_in_out.csv"), res("tables/tip_in_out_baselines.csv"),
            *expand(res("tables/robustness_{cycle}.csv"), cycle=ROBUSTNESS_CYCLES)]


def study_figures():
    """Every figure of the study (PNG; a PDF is written next to each)."""
    return [res("figures/summary.png"),
            res("figures/step_thermal_comparison.png"), res("figures/setpoint_maps.png"),
            *([] if BLACK_BOX else [res("figures/plant_smoothing.png")]),
            *expand(res("figures/model_validation_{cycle}.png"), cycle=CYCLES),
            res("figures/ident_validation_point.png"), res("figures/ident_ahead_prediction.png"),
            res("figures/tuning_regions.png"), res("figures/tuning_example.png"),
            *([] if BLACK_BOX else [res("figures/response_limits.png")]),
            *expand(res("figures/closed_loop_{cycle}.png"), cycle=CYCLES),
            res("figures/tip_in_out.png"),
            *expand(res("figures/solve_times_{cycle}.png"), cycle=CYCLES),
            *expand(res("figures/robustness_{cycle}.png"), cycle=ROBUSTNESS_CYCLES)]


def study_targets():
    """The final target list: the plant's and the models' artefacts, every table and figure,
    and the report (which shows the tables and figures of this list)."""
    return [res("plant/steady_state.parquet"), res("plant/step_thermal_comparison.parquet"),
            *expand(res("cycles/{cycle}.parquet"), cycle=CYCLES),
            *expand(res("lpv/model_{model}.parquet"), model=MODELS),
            res("tuning/weights.parquet"), res("tuning/pi_gains.parquet"),
            *study_tables(), *study_figures(), res("report.html")]


def run_time_files(wc):
    """The benchmark file of every job of the study but the report's own: each rule's benchmark
    pattern over the wildcard values the targets use (the Monte Carlo's rules over its cycles)."""
    values = {"cycle": CYCLES, "controller": CONTROLLERS, "case": list(study.CASES),
              "model": MODELS, "region": REGIONS, "sample": SAMPLES, "limit": CYCLE_LIMITS}
    out = []
    for r in workflow.rules:
        if r.benchmark is None or r.name == "report" or (BLACK_BOX and r.name in BLACK_BOX_RULES):
            continue
        # the pattern as declared: without the wildcard constraints Snakemake adds to it
        pattern = re.sub(r"{(\w+),[^}]*}", r"{\1}", str(r.benchmark))
        domain = {w: values[w] for w in re.findall(r"{(\w+)}", pattern)}
        if r.name in ROBUSTNESS_CYCLE_RULES:
            domain["cycle"] = ROBUSTNESS_CYCLES
        out += expand(pattern, **domain)
    return sorted(set(out))
