"""LPV model on the (speed, fuel) grid with bilinear interpolation, clamped at the grid edge.

Per grid point i the identified model is

    x_{k+1} - x_ss = A_i (x_k - x_ss) + B_i (u_k - u_ss)

with x = (p_im [bar], x_egr [-]) and u = (u_egr [% open], u_vgt [% closed]) for Models A and B,
plus fuel [mm^3/stroke] as a third input for Model C. A(rho), B(rho), x_ss(rho), u_ss(rho) are
bilinear in rho = (speed [rpm], fuel [mm^3/stroke]) between the nodes (the study's look-up
table), and held at the edge value outside the grid.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from airpath.errors import InputError

STATE_NAMES = ("p_im_bar", "x_egr")
INPUT_NAMES = ("egr_pct", "vgt_pct", "fuel_mm3")


@dataclass(frozen=True)
class LocalModel:
    """The frozen LPV model at one operating point.

    Shapes: A (2, 2), B (2, m), x_ss (2,), u_ss (m,).
    """

    A: np.ndarray
    B: np.ndarray
    x_ss: np.ndarray
    u_ss: np.ndarray

    def step(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """One step of the deviation model: returns x_{k+1} for x_k, u_k."""
        return self.x_ss + self.A @ (x - self.x_ss) + self.B @ (u - self.u_ss)


def coefficient_columns(n_inputs: int) -> list[str]:
    """Names of the A and B entries in a per-point table: A_11..A_22, B_11..B_2m."""
    cols = [f"A_{i}{j}" for i in (1, 2) for j in (1, 2)]
    cols += [f"B_{i}{j}" for i in (1, 2) for j in range(1, n_inputs + 1)]
    return cols


def steady_state_columns(n_inputs: int) -> list[str]:
    return [f"x_ss_{s}" for s in STATE_NAMES] + [f"u_ss_{u}" for u in INPUT_NAMES[:n_inputs]]


class LPVModel:
    """A(rho), B(rho), x_ss(rho), u_ss(rho) tabulated on a rectangular grid.

    Arrays: A (n_speed, n_fuel, 2, 2), B (n_speed, n_fuel, 2, m), x_ss (n_speed, n_fuel, 2),
    u_ss (n_speed, n_fuel, m); grids strictly increasing, speed in rpm and fuel in mm^3/stroke.
    """

    def __init__(self, speed_grid_rpm, fuel_grid_mm3, A, B, x_ss, u_ss, name: str = ""):
        self.speed_grid_rpm = np.asarray(speed_grid_rpm, dtype=float)
        self.fuel_grid_mm3 = np.asarray(fuel_grid_mm3, dtype=float)
        self.A = np.asarray(A, dtype=float)
        self.B = np.asarray(B, dtype=float)
        self.x_ss = np.asarray(x_ss, dtype=float)
        self.u_ss = np.asarray(u_ss, dtype=float)
        self.name = name
        ns, nf = self.speed_grid_rpm.size, self.fuel_grid_mm3.size
        for grid, label in ((self.speed_grid_rpm, "speed_rpm"), (self.fuel_grid_mm3, "fuel_mm3")):
            if grid.size < 2 or np.any(np.diff(grid) <= 0):
                raise InputError(
                    name or "LPV model", label, "a strictly increasing grid of >= 2 nodes"
                )
        m = self.B.shape[-1]
        expect = {
            "A": (ns, nf, 2, 2),
            "B": (ns, nf, 2, m),
            "x_ss": (ns, nf, 2),
            "u_ss": (ns, nf, m),
        }
        for key, shape in expect.items():
            if getattr(self, key).shape != shape:
                raise InputError(
                    name or "LPV model", key, f"shape {shape}", getattr(self, key).shape
                )
        # One stacked table lets a single weighted sum of four corners interpolate everything.
        self._stack = np.concatenate(
            [self.A.reshape(ns, nf, -1), self.B.reshape(ns, nf, -1), self.x_ss, self.u_ss], axis=2
        )
        self._m = m

    @property
    def n_inputs(self) -> int:
        return self._m

    def _corners(self, speed_rpm: float, fuel_mm3: float):
        s = min(max(float(speed_rpm), self.speed_grid_rpm[0]), self.speed_grid_rpm[-1])
        f = min(max(float(fuel_mm3), self.fuel_grid_mm3[0]), self.fuel_grid_mm3[-1])
        i = int(np.searchsorted(self.speed_grid_rpm, s, side="right")) - 1
        j = int(np.searchsorted(self.fuel_grid_mm3, f, side="right")) - 1
        i = min(max(i, 0), self.speed_grid_rpm.size - 2)
        j = min(max(j, 0), self.fuel_grid_mm3.size - 2)
        ts = (s - self.speed_grid_rpm[i]) / (self.speed_grid_rpm[i + 1] - self.speed_grid_rpm[i])
        tf = (f - self.fuel_grid_mm3[j]) / (self.fuel_grid_mm3[j + 1] - self.fuel_grid_mm3[j])
        return i, j, ts, tf

    def interpolate_flat(self, speed_rpm: float, fuel_mm3: float) -> np.ndarray:
        """All coefficients at rho as one flat vector [A (row-major), B, x_ss, u_ss]."""
        i, j, ts, tf = self._corners(speed_rpm, fuel_mm3)
        t = self._stack
        return (
            ((1 - ts) * (1 - tf)) * t[i, j]
            + (ts * (1 - tf)) * t[i + 1, j]
            + ((1 - ts) * tf) * t[i, j + 1]
            + (ts * tf) * t[i + 1, j + 1]
        )

    def at(self, speed_rpm: float, fuel_mm3: float) -> LocalModel:
        """The interpolated model at (speed [rpm], fuel [mm^3/stroke])."""
        v = self.interpolate_flat(speed_rpm, fuel_mm3)
        m = self._m
        return LocalModel(
            A=v[:4].reshape(2, 2),
            B=v[4 : 4 + 2 * m].reshape(2, m),
            x_ss=v[4 + 2 * m : 6 + 2 * m],
            u_ss=v[6 + 2 * m : 6 + 3 * m],
        )

    def simulate(self, x0, u, speed_rpm, fuel_mm3) -> np.ndarray:
        """Free-run simulation of the LPV model.

        x0 (2,), u (n, m) inputs, speed_rpm (n,), fuel_mm3 (n,) operating points; for a
        two-input model u may carry more columns (only the first m are used). Returns x (n, 2)
        with x[0] = x0 and x[k+1] = model at rho_k applied to x[k], u[k].
        """
        u = np.asarray(u, dtype=float)
        n = u.shape[0]
        x = np.empty((n, 2))
        x[0] = x0
        for k in range(n - 1):
            loc = self.at(speed_rpm[k], fuel_mm3[k])
            x[k + 1] = loc.step(x[k], u[k, : self._m])
        return x

    # -- tables ------------------------------------------------------------------------------
    def to_table(self) -> pd.DataFrame:
        """One row per grid node: speed_rpm, fuel_mm3, A_ij, B_ij, x_ss_*, u_ss_*."""
        rows = []
        m = self._m
        for i, s in enumerate(self.speed_grid_rpm):
            for j, f in enumerate(self.fuel_grid_mm3):
                row = {"speed_rpm": s, "fuel_mm3": f}
                row.update(
                    zip(
                        coefficient_columns(m),
                        np.concatenate([self.A[i, j].ravel(), self.B[i, j].ravel()]),
                        strict=True,
                    )
                )
                row.update(
                    zip(
                        steady_state_columns(m),
                        np.concatenate([self.x_ss[i, j], self.u_ss[i, j]]),
                        strict=True,
                    )
                )
                rows.append(row)
        return pd.DataFrame(rows)

    @classmethod
    def from_table(cls, df: pd.DataFrame, name: str = "", source: str = "LPV table") -> LPVModel:
        """Assemble from a per-point table (one row per grid node, any order)."""
        m = 3 if "B_13" in df.columns else 2
        cols = ["speed_rpm", "fuel_mm3"] + coefficient_columns(m) + steady_state_columns(m)
        missing = [c for c in cols if c not in df.columns]
        if missing:
            raise InputError(source, missing[0], "column present", "missing")
        if df[cols].isna().to_numpy().any():
            bad = df[cols].columns[df[cols].isna().any()].tolist()[0]
            raise InputError(source, bad, "no missing values", "NaN")
        speeds = np.unique(df["speed_rpm"].to_numpy(float))
        fuels = np.unique(df["fuel_mm3"].to_numpy(float))
        if len(df) != speeds.size * fuels.size or df.duplicated(["speed_rpm", "fuel_mm3"]).any():
            raise InputError(
                source,
                "speed_rpm/fuel_mm3",
                f"one row per node of a full {speeds.size} x {fuels.size} grid",
                f"{len(df)} rows",
            )
        d = df.sort_values(["speed_rpm", "fuel_mm3"])
        ns, nf = speeds.size, fuels.size
        A = d[coefficient_columns(m)[:4]].to_numpy(float).reshape(ns, nf, 2, 2)
        B = d[coefficient_columns(m)[4:]].to_numpy(float).reshape(ns, nf, 2, m)
        x_ss = d[steady_state_columns(m)[:2]].to_numpy(float).reshape(ns, nf, 2)
        u_ss = d[steady_state_columns(m)[2:]].to_numpy(float).reshape(ns, nf, m)
        return cls(speeds, fuels, A, B, x_ss, u_ss, name=name)

    def spectral_radius(self) -> np.ndarray:
        """max |eig(A)| at every node, shape (n_speed, n_fuel)."""
        return np.max(np.abs(np.linalg.eigvals(self.A)), axis=-1)
