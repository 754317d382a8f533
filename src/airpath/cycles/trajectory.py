"""From a normalised cycle file to the trajectory the closed loop runs along.

:func:`cycle_trajectory` chains the steps of the study's ``cycle`` rule: read and validate the
table, build the engine's full-load curve from its operating maps, denormalise, resample to the
controller period, then add fuel, set-points and feed-forward from the maps
(:func:`operating_points`).
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import pandas as pd

from airpath.cycles.full_load import full_load_curve_from_maps
from airpath.cycles.regulations import DEFAULT_MOTORING, DenormalisedCycle, denormalise, load_cycle
from airpath.cycles.resample import resample
from airpath.engine.torque import OperatingMaps

__all__ = ["CycleTrajectory", "cycle_trajectory", "operating_points"]


@dataclass(frozen=True, eq=False)
class CycleTrajectory:
    """A cycle ready for the closed loop.

    table: DataFrame, one row per controller period, columns ``t_s`` [s], ``speed_rpm``,
    ``torque_nm``, ``motoring`` (bool), ``fuel_mm3`` [mm^3/stroke], ``p_im_trg_bar``,
    ``x_egr_trg`` [-], ``u_egr_ff_pct``, ``u_vgt_ff_pct`` [% closed]; denormalised: the 1 Hz
    cycle in engine units with its characteristic speeds and provenance.
    """

    table: pd.DataFrame
    denormalised: DenormalisedCycle

    def metadata(self, prefix: str = "cycle_") -> dict[str, str]:
        """Provenance and characteristic speeds for the Parquet metadata (str -> str)."""
        return self.denormalised.metadata(prefix)


def operating_points(maps: OperatingMaps, trace: pd.DataFrame) -> pd.DataFrame:
    """Add fuel, set-points and feed-forward to a resampled cycle trace (t_s, speed_rpm,
    torque_nm, motoring): the operating points the closed loop and the validation run along."""
    out = trace.copy()
    out["fuel_mm3"] = maps.fuel_mm3(trace["speed_rpm"], trace["torque_nm"])
    look = maps.lookup(out["speed_rpm"], out["fuel_mm3"])
    out["p_im_trg_bar"] = look["p_im_bar"]
    out["x_egr_trg"] = look["x_egr"]
    out["u_egr_ff_pct"] = look["u_egr_pct"]
    out["u_vgt_ff_pct"] = look["u_vgt_pct"]
    return out


def cycle_trajectory(table_path: str | os.PathLike, regulation: str, maps: OperatingMaps, *,
                     idle_speed_rpm: float, governor_cutoff_rpm: float, dt_s: float,
                     motoring: str = DEFAULT_MOTORING, t_start_s: float | None = None,
                     t_end_s: float | None = None) -> CycleTrajectory:
    """The trajectory of the cycle in ``table_path`` ('whtc' or 'ftp' ``regulation``) on the
    engine of ``maps``: full-load curve from the maps (idle and governor cut-off [rpm]),
    motoring points by ``motoring``, resampled to ``dt_s`` [s] on [t_start_s, t_end_s) (default
    the whole cycle). Bad input raises InputError naming the file and the field."""
    curve = full_load_curve_from_maps(maps, idle_speed_rpm, governor_cutoff_rpm)
    den = denormalise(load_cycle(table_path, regulation), curve, motoring=motoring)
    trace = resample(den, dt_s=dt_s, t_start_s=t_start_s, t_end_s=t_end_s)
    return CycleTrajectory(table=operating_points(maps, trace), denormalised=den)
