"""Shared set-up for the benchmarks: the default engine, its maps and an LPV model.

With an artefact folder (``--results results``) the study's own maps and LPV tables are used;
without one, a 3 x 3 study is built in-process (about 10 s), so a fresh clone can benchmark.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import yaml

ROOT = Path(__file__).resolve().parents[1]


def engine():
    from airpath.engine.params import EngineParams

    cfg = yaml.safe_load((ROOT / "config" / "config.yaml").read_text())
    return EngineParams.from_config(cfg["engine"], base_dir=ROOT), cfg


def study_artefacts(results: str | Path):
    """(params, config, maps) of the default engine with a finished study's maps (an artefact
    folder with plant/steady_state.parquet), numba on one thread."""
    import numba

    from airpath.engine.torque import OperatingMaps
    from airpath.io import read_parquet

    numba.set_num_threads(1)
    params, cfg = engine()
    maps = OperatingMaps(read_parquet(Path(results) / "plant/steady_state.parquet"))
    return params, cfg, maps


def maps_and_lpv(results: str | None, model: str = "B"):
    from airpath.engine.maps import SetpointSpec, build_setpoint_maps
    from airpath.engine.torque import OperatingMaps
    from airpath.ident.experiments import ExcitationSpec, identify_grid, run_excitation
    from airpath.ident.point import IdentConfig
    from airpath.lpv import LPVModel
    from airpath.mpc import MPCConfig

    params, cfg = engine()
    if results:
        r = ROOT / results
        steady = pd.read_parquet(r / "plant" / "steady_state.parquet")
        lpv = LPVModel.from_table(pd.read_parquet(r / "lpv" / f"model_{model}.parquet"),
                                  structure=MPCConfig().structure)
        return params, OperatingMaps(steady), lpv, steady
    steady = build_setpoint_maps(params, np.array([800.0, 1600.0, 2400.0]),
                                 np.array([10.0, 50.0, 90.0]),
                                 SetpointSpec.from_config(cfg["setpoints"]))
    data = run_excitation(params, steady, ExcitationSpec(duration_s=20.0), transient=True,
                          experiments=("egr_vgt",), dt_s=0.02, substeps=4)
    rows = identify_grid(data, steady, "B", IdentConfig())
    lpv = LPVModel.from_table(rows, name="B", structure=MPCConfig().structure)
    return params, OperatingMaps(steady), lpv, steady
