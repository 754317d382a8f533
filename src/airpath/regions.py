"""The study's six calibration regions over the (speed, fuel) grid (Section IV, Fig. 9).

A point is "high" in a variable when value >= threshold, "low" when value < threshold
(speed [rpm], fuel [mm^3/stroke], x_egr [-], the EGR rate at the point's steady state/target).

    region  N_e   w_inj  x_egr
    1       low   low    low
    2       low   low    high
    3       low   high   any   (the study lists high fuel only with low EGR)
    4       high  low    low
    5       high  low    high
    6       high  high   any

The study's list has no "high w_inj, high x_egr" region, which implies that EGR is only split at
low fuel; those points go to the high-fuel region of their speed class (3 or 6), so every grid
point has a region.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass

import numpy as np
import pandas as pd

from airpath.errors import InputError
from airpath.study import REGION_LABELS, REGIONS


@dataclass(frozen=True)
class RegionThresholds:
    """Thresholds between "low" and "high": speed [rpm], fuel [mm^3/stroke], x_egr [-]."""

    speed_threshold_rpm: float
    fuel_threshold_mm3: float
    x_egr_threshold: float

    @classmethod
    def from_config(cls, section, source: str = "config") -> RegionThresholds:
        """From a mapping with the keys speed_threshold_rpm, fuel_threshold_mm3, x_egr_threshold."""
        vals = {}
        for key in ("speed_threshold_rpm", "fuel_threshold_mm3", "x_egr_threshold"):
            if key not in section:
                raise InputError(source, key, "present", "missing")
            try:
                vals[key] = float(section[key])
            except (TypeError, ValueError):
                raise InputError(source, key, "a number", section[key]) from None
            if not np.isfinite(vals[key]):
                raise InputError(source, key, "a finite number", section[key])
        return cls(**vals)


def assign_regions(speed_rpm, fuel_mm3, x_egr, thresholds: RegionThresholds) -> np.ndarray:
    """Region 1..6 of each point; inputs broadcast together, result int array of their shape."""
    s = np.asarray(speed_rpm, dtype=float)
    f = np.asarray(fuel_mm3, dtype=float)
    x = np.asarray(x_egr, dtype=float)
    for arr, name in ((s, "speed_rpm"), (f, "fuel_mm3"), (x, "x_egr")):
        if not np.all(np.isfinite(arr)):
            raise InputError("region assignment", name, "finite values", "NaN or inf")
    high_n = s >= thresholds.speed_threshold_rpm
    high_f = f >= thresholds.fuel_threshold_mm3
    high_x = x >= thresholds.x_egr_threshold
    low_speed_region = np.where(high_f, 3, np.where(high_x, 2, 1))
    return np.where(high_n, low_speed_region + 3, low_speed_region).astype(int)


class RegionTable:
    """Regions on a rectangular grid: speed (n_s,) [rpm], fuel (n_f,) [mm^3], regions (n_s, n_f)."""

    def __init__(self, speed_grid_rpm, fuel_grid_mm3, regions):
        self.speed_grid_rpm = np.asarray(speed_grid_rpm, dtype=float)
        self.fuel_grid_mm3 = np.asarray(fuel_grid_mm3, dtype=float)
        self.regions = np.asarray(regions, dtype=int)
        for grid, name in ((self.speed_grid_rpm, "speed_rpm"), (self.fuel_grid_mm3, "fuel_mm3")):
            if grid.ndim != 1 or grid.size < 1 or np.any(np.diff(grid) <= 0):
                raise InputError("region table", name, "a strictly increasing 1-D grid")
        shape = (self.speed_grid_rpm.size, self.fuel_grid_mm3.size)
        if self.regions.shape != shape:
            raise InputError("region table", "regions", f"shape {shape}", self.regions.shape)
        if not np.isin(self.regions, REGIONS).all():
            raise InputError("region table", "regions", "values in 1..6")
        # Midpoints between nodes and plain lists: the per-step scalar look-up is two bisects.
        self._s_mid_arr = 0.5 * (self.speed_grid_rpm[1:] + self.speed_grid_rpm[:-1])
        self._f_mid_arr = 0.5 * (self.fuel_grid_mm3[1:] + self.fuel_grid_mm3[:-1])
        self._s_mid = [float(v) for v in self._s_mid_arr]
        self._f_mid = [float(v) for v in self._f_mid_arr]
        self._rows = [list(map(int, row)) for row in self.regions]

    def nearest_index(self, speed_rpm: float, fuel_mm3: float) -> tuple[int, int]:
        """Grid indices (i_speed, j_fuel) of the nearest node; a tie goes to the lower node."""
        return (bisect.bisect_left(self._s_mid, speed_rpm),
                bisect.bisect_left(self._f_mid, fuel_mm3))

    def lookup(self, speed_rpm: float, fuel_mm3: float) -> int:
        """Region of the nearest grid node for one operating point (scalars)."""
        return self._rows[bisect.bisect_left(self._s_mid, speed_rpm)][
            bisect.bisect_left(self._f_mid, fuel_mm3)]

    def to_frame(self) -> pd.DataFrame:
        """One row per node: speed_rpm, fuel_mm3, region, region_label."""
        S, F = np.meshgrid(self.speed_grid_rpm, self.fuel_grid_mm3, indexing="ij")
        reg = self.regions.ravel()
        return pd.DataFrame({"speed_rpm": S.ravel(), "fuel_mm3": F.ravel(), "region": reg,
                             "region_label": [REGION_LABELS[int(r)] for r in reg]})

    @classmethod
    def from_regions(cls, regions: pd.DataFrame) -> RegionTable:
        """From the regions artefact (to_frame's table: speed_rpm, fuel_mm3, region)."""
        r = regions.sort_values(["speed_rpm", "fuel_mm3"])
        s = np.unique(r.speed_rpm.to_numpy(float))
        f = np.unique(r.fuel_mm3.to_numpy(float))
        return cls(s, f, r.region.to_numpy().reshape(s.size, f.size))

    @classmethod
    def from_grid(cls, speed_grid_rpm, fuel_grid_mm3, x_egr_grid,
                  thresholds: RegionThresholds) -> RegionTable:
        """Assign regions on the grid; x_egr_grid (n_s, n_f) is the EGR rate at each node."""
        s = np.asarray(speed_grid_rpm, dtype=float)
        f = np.asarray(fuel_grid_mm3, dtype=float)
        x = np.asarray(x_egr_grid, dtype=float)
        if x.shape != (s.size, f.size):
            raise InputError("region table", "x_egr", f"shape {(s.size, f.size)}", x.shape)
        S, F = np.meshgrid(s, f, indexing="ij")
        return cls(s, f, assign_regions(S, F, x, thresholds))

    @classmethod
    def from_frame(cls, df: pd.DataFrame, thresholds: RegionThresholds,
                   x_egr_column: str = "x_egr", source: str = "set-point table") -> RegionTable:
        """From a long table with one row per node: speed_rpm, fuel_mm3 and x_egr_column."""
        for col in ("speed_rpm", "fuel_mm3", x_egr_column):
            if col not in df.columns:
                raise InputError(source, col, "column present", "missing")
        speeds = np.unique(df["speed_rpm"].to_numpy(float))
        fuels = np.unique(df["fuel_mm3"].to_numpy(float))
        if len(df) != speeds.size * fuels.size or df.duplicated(["speed_rpm", "fuel_mm3"]).any():
            raise InputError(source, "speed_rpm/fuel_mm3",
                             f"one row per node of a full {speeds.size} x {fuels.size} grid",
                             f"{len(df)} rows")
        d = df.sort_values(["speed_rpm", "fuel_mm3"])
        x = d[x_egr_column].to_numpy(float).reshape(speeds.size, fuels.size)
        return cls.from_grid(speeds, fuels, x, thresholds)


def region_at(speed_rpm, fuel_mm3, table: RegionTable):
    """Region of the nearest grid node of (speed [rpm], fuel [mm^3/stroke]).

    Scalars give an int (two bisects, no numpy: ~0.3 us, cheap enough for every control step);
    arrays (broadcast together) give an int array. Outside the grid the edge node is nearest.
    Nearest is per axis, which is the nearest node for any per-axis scaling of the distance.
    """
    if isinstance(speed_rpm, int | float) and isinstance(fuel_mm3, int | float):
        return table.lookup(speed_rpm, fuel_mm3)  # np.float64 is a float: also this path
    if np.ndim(speed_rpm) == 0 and np.ndim(fuel_mm3) == 0:
        return table.lookup(float(speed_rpm), float(fuel_mm3))
    s, f = np.broadcast_arrays(np.asarray(speed_rpm, float), np.asarray(fuel_mm3, float))
    i = np.searchsorted(table._s_mid_arr, s, side="left")
    j = np.searchsorted(table._f_mid_arr, f, side="left")
    return table.regions[i, j]


@dataclass(frozen=True)
class OperatingPoint:
    """A representative grid node of a region: indices, speed [rpm], fuel [mm^3], role."""

    region: int
    i_speed: int
    j_fuel: int
    speed_rpm: float
    fuel_mm3: float
    role: str  # "centroid" (nearest the region's centroid) or "spread" (farthest-point pick)


def representative_points(table: RegionTable, region: int, n_points: int = 1
                          ) -> list[OperatingPoint]:
    """Up to n_points deterministic representative grid nodes of one region.

    Coordinates are normalised to [0, 1] over the grid's speed and fuel range. The first point
    is the region's node nearest its centroid; each further point is the region node farthest
    from those already chosen (greedy max-min, which picks the extreme corners first). Ties go
    to the lowest (i_speed, j_fuel). Returns [] for a region without nodes, all nodes if the
    region has fewer than n_points.
    """
    if int(region) not in REGIONS:
        raise InputError("representative points", "region", "an integer 1..6", region)
    if int(n_points) < 1:
        raise InputError("representative points", "n_points", "an integer >= 1", n_points)
    idx = np.argwhere(table.regions == int(region))  # row-major: sorted by (i, j)
    if idx.size == 0:
        return []

    def norm(g):
        span = g[-1] - g[0]
        return (g - g[0]) / span if span > 0 else np.zeros_like(g)

    xy = np.column_stack([norm(table.speed_grid_rpm)[idx[:, 0]],
                          norm(table.fuel_grid_mm3)[idx[:, 1]]])
    centroid = xy.mean(axis=0)
    # argmin/argmax return the first extremum, so ties resolve to the lowest (i, j).
    chosen = [int(np.argmin(np.sum((xy - centroid) ** 2, axis=1)))]
    d_min = np.sum((xy - xy[chosen[0]]) ** 2, axis=1)
    while len(chosen) < min(int(n_points), len(idx)):
        k = int(np.argmax(d_min))
        chosen.append(k)
        d_min = np.minimum(d_min, np.sum((xy - xy[k]) ** 2, axis=1))
    out = []
    for rank, k in enumerate(chosen):
        i, j = int(idx[k, 0]), int(idx[k, 1])
        out.append(OperatingPoint(int(region), i, j, float(table.speed_grid_rpm[i]),
                                  float(table.fuel_grid_mm3[j]),
                                  "centroid" if rank == 0 else "spread"))
    return out
