"""Rule tune_pair / tune_pi: automatic tuning of one controller family in one region."""

import numba
import pandas as pd

from airpath.control.factory import ControllerConfig
from airpath.engine.simulate import Numerics
from airpath.engine.torque import OperatingMaps
from airpath.engines import engine_from_config
from airpath.io import read_parquet, write_parquet
from airpath.logs import run_logged
from airpath.regions import RegionTable
from airpath.tuning.config import TuningConfig
from airpath.tuning.pair import tune_pair


def optional(inputs, name):
    """An input the DAG gives only on the built-in plant (common.smk limit_inputs)."""
    path = getattr(inputs, name, None)
    return read_parquet(path) if path else None


def main(log, smk):
    numba.set_num_threads(1)
    lpv_path = getattr(smk.input, "lpv", None)   # the MPC rules only
    row = tune_pair(
        smk.params.family, int(smk.wildcards.region),
        params=engine_from_config(smk.params.engine, getattr(smk.params, "plant", None)),
        maps=OperatingMaps(read_parquet(smk.input.steady_state), source=smk.input.steady_state),
        regions=RegionTable.from_regions(read_parquet(smk.input.regions)),
        cycle=read_parquet(smk.input.cycle), limits=optional(smk.input, "limits"),
        tuning=TuningConfig.from_config(smk.params.tuning),
        numerics=Numerics.from_config(smk.params.numerics),
        config=ControllerConfig.from_config(smk.params.controller_config),
        lpv_table=read_parquet(lpv_path) if lpv_path else None, lpv_source=str(lpv_path),
        cycle_limit=optional(smk.input, "cycle_limit"), log=log)
    write_parquet(pd.DataFrame([row]), smk.output[0])


run_logged("tune_pair", snakemake.log[0], main, snakemake)
