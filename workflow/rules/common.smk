# Shared definitions: config checks beyond the schema, and the results folder.
import os

from airpath.config import check_config

# One BLAS thread per job: the jobs themselves use the cores (small matrices gain nothing).
for _var in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "OMP_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

check_config(config, source=", ".join(map(str, workflow.overwrite_configfiles)) or "config")

CYCLES = sorted(config["cycles"])
RESULTS = config["results_dir"]
MODELS = ["A", "B", "C"]


def res(path):
    """A path under the results folder (config results_dir); wildcards pass through."""
    return f"{RESULTS}/{path}"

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
