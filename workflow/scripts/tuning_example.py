"""Rule tuning_example: the closed loops of the study's Fig. 8 (start and tuned weights)."""

import numba

from airpath.engine.simulate import Numerics
from airpath.engine.torque import OperatingMaps
from airpath.engines import engine_from_config
from airpath.io import read_parquet, write_parquet
from airpath.logs import run_logged
from airpath.mpc import MPCConfig
from airpath.regions import RegionTable
from airpath.tuning.config import TuningConfig
from airpath.tuning.example import example_runs


def main(log, smk):
    numba.set_num_threads(1)
    runs = example_runs(
        engine_from_config(smk.params.engine, getattr(smk.params, "plant", None)),
        OperatingMaps(read_parquet(smk.input.steady_state)),
        RegionTable.from_regions(read_parquet(smk.input.regions)), read_parquet(smk.input.lpv),
        read_parquet(smk.input.weights), TuningConfig.from_config(smk.params.tuning),
        Numerics.from_config(smk.params.numerics), MPCConfig.from_config(smk.params.mpc),
        lpv_source=smk.input.lpv)
    log.info("example runs: %s", runs.groupby("run", sort=False).size().to_dict())
    write_parquet(runs, smk.output[0])


run_logged("tuning_example", snakemake.log[0], main, snakemake)
