"""Rule regions: the six calibration regions of the study on the grid."""

from airpath.io import read_parquet, write_parquet
from airpath.logs import run_logged
from airpath.regions import RegionTable, RegionThresholds
from airpath.study import REGION_NAMES


def main(log, smk):
    steady = read_parquet(smk.input[0], ["speed_rpm", "fuel_mm3", "x_egr"])
    th = RegionThresholds.from_config(smk.params.regions, source="config: tuning.regions")
    table = RegionTable.from_frame(steady, th, source=smk.input[0]).to_frame()
    table["region_name"] = table["region"].map(REGION_NAMES)
    counts = table.region.value_counts().sort_index().to_dict()
    log.info("points per region: %s", counts)
    write_parquet(table, smk.output[0])


run_logged("regions", snakemake.log[0], main, snakemake)
