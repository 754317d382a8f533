# Shared definitions: config checks beyond the schema, and the results folder.
from airpath.config import check_config

check_config(config, source=", ".join(map(str, workflow.overwrite_configfiles)) or "config")

CYCLES = sorted(config["cycles"])
RESULTS = config["results_dir"]
MODELS = ["A", "B", "C"]


def res(path):
    """A path under the results folder (config results_dir); wildcards pass through."""
    return f"{RESULTS}/{path}"
