"""Rule lpv: assemble the per-point models into the checked LPV table, one block per structure."""

import numpy as np
import pandas as pd

from airpath.errors import InputError
from airpath.io import read_parquet, write_parquet
from airpath.logs import run_logged
from airpath.lpv import LPVModel, fill_absent_coefficients


def main(log, smk):
    src = smk.input[0]
    rows = read_parquet(src)
    grid = smk.params.grid
    tables = []
    for structure in rows["structure"].unique():
        lpv = LPVModel.from_table(rows, name=smk.wildcards.model, source=src, structure=structure)
        for key, nodes in (("speed_rpm", lpv.speed_grid_rpm), ("fuel_mm3", lpv.fuel_grid_mm3)):
            if not np.allclose(nodes, grid[key]):
                raise InputError(src, key, f"the configured grid {grid[key]}", list(nodes))
        rho = lpv.spectral_radius()
        if np.any(rho >= 1.0):
            raise InputError(src, f"A ({structure})",
                             "stable A at every node (spectral radius < 1)", float(rho.max()))
        table = lpv.to_table()
        table["spectral_radius"] = rho.ravel()
        tables.append(table)
        log.info("model %s, %s (%s): %d x %d nodes, spectral radius %.4f..%.4f",
                 smk.wildcards.model, structure, lpv.structure.spec, lpv.speed_grid_rpm.size,
                 lpv.fuel_grid_mm3.size, rho.min(), rho.max())
    write_parquet(fill_absent_coefficients(pd.concat(tables, ignore_index=True)), smk.output[0],
                  metadata={"model": smk.wildcards.model})


run_logged("lpv", snakemake.log[0], main, snakemake)
