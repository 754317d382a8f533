# Shared definitions: config checks beyond the schema, the results folder, the canonical form of
# config values for params:, and the thread cap on a SLURM cluster.
import os
import shutil
import subprocess
import sys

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
MODELS = ["A", "B", "C"]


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

CONTROLLERS = config["closed_loop"]["controllers"]
# The Monte Carlo runs the study's controllers; the variant without Model C's fuel term only
# the cycles (it answers one question: what the fuel term does).
ROBUSTNESS_CONTROLLERS = [c for c in CONTROLLERS if not c.endswith("_fuel_off")]


def controller_inputs(wc):
    """The artefacts a controller is built from (none for feed-forward only)."""
    if wc.controller.startswith("mpc_"):
        return {"lpv": res(f"lpv/model_{wc.controller[4]}.parquet"),
                "weights": res("tuning/weights.parquet"),
                "regions": res("tuning/regions.parquet")}
    if wc.controller == "pi":
        return {"pi_gains": res("tuning/pi_gains.parquet"),
                "regions": res("tuning/regions.parquet")}
    return {}


def all_controller_inputs(wc):
    """The artefacts of every configured controller (for jobs that run them all): lpv_A ...,
    weights, regions, pi_gains."""
    out = {"regions": res("tuning/regions.parquet")}
    for name in ROBUSTNESS_CONTROLLERS:
        if name.startswith("mpc_"):
            out[f"lpv_{name[4]}"] = res(f"lpv/model_{name[4]}.parquet")
            out["weights"] = res("tuning/weights.parquet")
        elif name == "pi":
            out["pi_gains"] = res("tuning/pi_gains.parquet")
    return out


def controller_params(wc):
    """The config a controller is built from: MPC settings for the MPCs, the input bounds for the
    PI, nothing for feed-forward only (so an MPC change does not rerun the others)."""
    if wc.controller.endswith("_fuel_off"):
        return canonical({**config["mpc"], "fuel_disturbance": False})
    if wc.controller.startswith("mpc_"):
        return canonical(config["mpc"])
    if wc.controller == "pi":
        return canonical({"u_min": config["mpc"]["u_min"], "u_max": config["mpc"]["u_max"]})
    return {}


def tuning_params(family):
    """The tuning config one controller family uses: the MPC weights' start and bounds or the
    PI gains', not both (the search method, budget and seed serve both); never the response
    limits' settings (tuning.limits: no controller depends on them)."""
    tun = {k: v for k, v in config["tuning"].items()
           if k not in ("pi", "example_point", "limits")}
    if family == "pi":
        tun["search"] = {k: v for k, v in tun["search"].items()
                         if k not in ("start_log10", "bounds_log10")}
        tun["pi"] = config["tuning"]["pi"]
        tun.pop("certificate", None)
    return canonical(tun)


def limits_params():
    """The tuning config the response limits use: the step experiment, the metrics' G(z) and
    min_step, and tuning.limits (nothing of the weight search, so a search change does not rerun
    them)."""
    keys = ("desired", "min_step", "points_per_region", "fuel_step_mm3", "t_before_s",
            "t_after_s", "limits")
    return canonical({k: config["tuning"][k] for k in keys})
