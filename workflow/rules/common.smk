# Shared definitions: config checks beyond the schema, the results folder, the canonical form of
# config values for params:.
import os

from airpath.config import check_config

# One BLAS thread per job: the jobs themselves use the cores (small matrices gain nothing).
for _var in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "OMP_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

# The message names every config file merged into this run (defaults first, overrides after).
check_config(config, source=" + ".join(map(str, workflow.configfiles)) or "config")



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


def controller_inputs(wc):
    """The artefacts a controller is built from (none for feed-forward only)."""
    if wc.controller.startswith("mpc_"):
        return {"lpv": res(f"lpv/model_{wc.controller[-1]}.parquet"),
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
    for name in CONTROLLERS:
        if name.startswith("mpc_"):
            out[f"lpv_{name[-1]}"] = res(f"lpv/model_{name[-1]}.parquet")
            out["weights"] = res("tuning/weights.parquet")
        elif name == "pi":
            out["pi_gains"] = res("tuning/pi_gains.parquet")
    return out


def controller_params(wc):
    """The config a controller is built from: MPC settings for the MPCs, the input bounds for the
    PI, nothing for feed-forward only (so an MPC change does not rerun the others)."""
    if wc.controller.startswith("mpc_"):
        return canonical(config["mpc"])
    if wc.controller == "pi":
        return canonical({"u_min": config["mpc"]["u_min"], "u_max": config["mpc"]["u_max"]})
    return {}


def tuning_params(family):
    """The tuning config one controller family uses: the MPC weights' start and bounds or the
    PI gains', not both (the search method, budget and seed serve both)."""
    tun = {k: v for k, v in config["tuning"].items() if k not in ("pi", "example_point")}
    if family == "pi":
        tun["search"] = {k: v for k, v in tun["search"].items()
                         if k not in ("start_log10", "bounds_log10")}
        tun["pi"] = config["tuning"]["pi"]
    return canonical(tun)
