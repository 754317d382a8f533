"""LPV model on the (speed, fuel) grid with bilinear interpolation, clamped at the grid edge.

Per grid point i the identified model is (first order, the study's structure)

    x_{k+1} - x_ss = A_i (x_k - x_ss) + B_i (u_k - u_ss)

or, for a structure with state lags and input delays (``airpath.structure``),

    x_{k+1} - x_ss = sum_a A_a,i (x_{k+1-a} - x_ss) + sum_(q,l) b_ql,i (u_{q,k-l} - u_ss,q)

with x = (p_im [bar], x_egr [-]) and u = (u_egr [% open], u_vgt [% closed]) for Models A and B,
plus fuel [mm^3/stroke] as a third input for Model C. The coefficients, x_ss(rho) and
u_ss(rho) are bilinear in rho = (speed [rpm], fuel [mm^3/stroke]) between the nodes (the
study's look-up table), and held at the edge value outside the grid. One table may hold
several structures of the same model (column ``structure``).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np
import pandas as pd

from airpath.errors import InputError
from airpath.structure import ModelStructure

STATE_NAMES = ("p_im_bar", "x_egr")
INPUT_NAMES = ("egr_pct", "vgt_pct", "fuel_mm3")
# The states' physical range: an absolute pressure is positive and the EGR rate is a ratio of
# non-negative flows (the EGR flow cannot reverse: the valve's flow is zero once p_im >= p_em),
# so x_egr is in [0, 1]. The linear model does not know it: applied far from its node (after
# the WHTC's fastest fuel drops p_im lags its equilibrium by 0.8 bar) its couplings carry
# x_egr below zero. The free run saturates there, as the plant does (docs/lpv-free-run.md).
PHYSICAL_RANGE = ((0.0, np.inf), (0.0, 1.0))


@dataclass(frozen=True)
class LocalModel:
    """The frozen LPV model at one operating point.

    Shapes: A (2, 2) (the lag-one matrix), B (2, p) on the structure's input regressors
    (first order: p = m, B the study's B), x_ss (2,), u_ss (m,); A_lags (na, 2, 2) and the
    structure (None: first order, A_lags = A[None]).
    """

    A: np.ndarray
    B: np.ndarray
    x_ss: np.ndarray
    u_ss: np.ndarray
    A_lags: np.ndarray | None = None
    structure: ModelStructure | None = None

    @property
    def is_first_order(self) -> bool:
        st = self.structure
        return st is None or (st.na == 1 and st.history == 1)

    def dc_gain(self) -> np.ndarray:
        """Steady-state gain (2, m) of the outputs to each input: (I - sum A_lags)^-1 times the
        sum of each input's B columns (every tap of a delayed input)."""
        lags = self.A[None] if self.A_lags is None else self.A_lags
        st = self.structure
        if st is None:
            B_sum = self.B
        else:
            B_sum = np.zeros((self.B.shape[0], st.n_inputs))
            for col, (q, _) in enumerate(st.input_lags):
                B_sum[:, q] += self.B[:, col]
        return np.linalg.solve(np.eye(lags.shape[1]) - lags.sum(axis=0), B_sum)

    def step(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """One step of the first-order deviation model: returns x_{k+1} for x_k, u_k."""
        if not self.is_first_order:
            raise ValueError(f"step() is for first-order models, not {self.structure.spec}")
        return self.x_ss + self.A @ (x - self.x_ss) + self.B @ (u - self.u_ss)


def coefficient_columns(n_inputs: int, structure: ModelStructure | None = None) -> list[str]:
    """Names of the coefficients in a per-point table, in the order of A_lags.ravel() then
    B.ravel(): A_11..A_22 (lag 1), A2_11..A2_22 (lag 2), ...; B_iq for input q at lag 0 and
    B_iq_lag{l} at lag l (first order: A_11..A_22, B_11..B_2m, the study's)."""
    st = structure or ModelStructure.first_order(n_inputs)
    cols = [f"{'A' if a == 0 else f'A{a + 1}'}_{i}{j}"
            for a in range(st.na) for i in (1, 2) for j in (1, 2)]
    cols += [f"B_{i}{q + 1}" + (f"_lag{lag}" if lag else "")
             for i in (1, 2) for q, lag in st.input_lags]
    return cols


def steady_state_columns(n_inputs: int) -> list[str]:
    return [f"x_ss_{s}" for s in STATE_NAMES] + [f"u_ss_{u}" for u in INPUT_NAMES[:n_inputs]]


class LPVModel:
    """Coefficients, x_ss(rho), u_ss(rho) tabulated on a rectangular grid.

    Arrays: A (n_speed, n_fuel, 2, 2) the lag-one matrix, A_lags (n_speed, n_fuel, na, 2, 2),
    B (n_speed, n_fuel, 2, p), x_ss (n_speed, n_fuel, 2), u_ss (n_speed, n_fuel, m); grids
    strictly increasing, speed in rpm and fuel in mm^3/stroke; structure None = first order.
    """

    def __init__(self, speed_grid_rpm, fuel_grid_mm3, A, B, x_ss, u_ss, name: str = "",
                 A_lags=None, structure: ModelStructure | None = None):
        self.speed_grid_rpm = np.asarray(speed_grid_rpm, dtype=float)
        self.fuel_grid_mm3 = np.asarray(fuel_grid_mm3, dtype=float)
        self.B = np.asarray(B, dtype=float)
        self.x_ss = np.asarray(x_ss, dtype=float)
        self.u_ss = np.asarray(u_ss, dtype=float)
        self.A_lags = np.asarray(A, dtype=float)[:, :, None] if A_lags is None else \
            np.asarray(A_lags, dtype=float)
        self.A = self.A_lags[:, :, 0]
        m = self.u_ss.shape[-1]
        self.structure = structure or ModelStructure.first_order(m)
        self.name = name
        ns, nf = self.speed_grid_rpm.size, self.fuel_grid_mm3.size
        for grid, label in ((self.speed_grid_rpm, "speed_rpm"), (self.fuel_grid_mm3, "fuel_mm3")):
            if grid.size < 2 or np.any(np.diff(grid) <= 0):
                raise InputError(
                    name or "LPV model", label, "a strictly increasing grid of >= 2 nodes"
                )
        st = self.structure
        expect = {
            "A_lags": (ns, nf, st.na, 2, 2),
            "B": (ns, nf, 2, st.n_regressors),
            "x_ss": (ns, nf, 2),
            "u_ss": (ns, nf, st.n_inputs),
        }
        for key, shape in expect.items():
            if getattr(self, key).shape != shape:
                raise InputError(
                    name or "LPV model", key, f"shape {shape}", getattr(self, key).shape
                )
        # One stacked table lets a single weighted sum of four corners interpolate everything.
        self._stack = np.concatenate(
            [self.A_lags.reshape(ns, nf, -1), self.B.reshape(ns, nf, -1), self.x_ss, self.u_ss],
            axis=2,
        )
        self._m = m
        self._n_a = st.na * 4
        self._n_b = 2 * st.n_regressors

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
        """All coefficients at rho as one flat vector [A_lags, B (row-major), x_ss, u_ss]."""
        i, j, ts, tf = self._corners(speed_rpm, fuel_mm3)
        t = self._stack
        return (
            ((1 - ts) * (1 - tf)) * t[i, j]
            + (ts * (1 - tf)) * t[i + 1, j]
            + ((1 - ts) * tf) * t[i, j + 1]
            + (ts * tf) * t[i + 1, j + 1]
        )

    def interpolate_along(self, speed_rpm, fuel_mm3) -> np.ndarray:
        """``interpolate_flat`` at every sample of (n,) arrays: (n, len(flat)), vectorized."""
        sg, fg = self.speed_grid_rpm, self.fuel_grid_mm3
        s = np.clip(np.asarray(speed_rpm, dtype=float), sg[0], sg[-1])
        f = np.clip(np.asarray(fuel_mm3, dtype=float), fg[0], fg[-1])
        i = np.clip(np.searchsorted(sg, s, side="right") - 1, 0, sg.size - 2)
        j = np.clip(np.searchsorted(fg, f, side="right") - 1, 0, fg.size - 2)
        ts = ((s - sg[i]) / (sg[i + 1] - sg[i]))[:, None]
        tf = ((f - fg[j]) / (fg[j + 1] - fg[j]))[:, None]
        t = self._stack
        return ((1 - ts) * (1 - tf) * t[i, j] + ts * (1 - tf) * t[i + 1, j]
                + (1 - ts) * tf * t[i, j + 1] + ts * tf * t[i + 1, j + 1])

    def _unflat(self, v: np.ndarray):
        """flat (..., k) -> A_lags (..., na, 2, 2), B (..., 2, p), x_ss (..., 2), u_ss (..., m)."""
        na, nb, lead = self.structure.na, self._n_b, v.shape[:-1]
        a, b = self._n_a, self._n_a + nb
        return (v[..., :a].reshape(lead + (na, 2, 2)), v[..., a:b].reshape(lead + (2, nb // 2)),
                v[..., b:b + 2], v[..., b + 2:b + 2 + self._m])

    def at(self, speed_rpm: float, fuel_mm3: float) -> LocalModel:
        """The interpolated model at (speed [rpm], fuel [mm^3/stroke])."""
        A_lags, B, x_ss, u_ss = self._unflat(self.interpolate_flat(speed_rpm, fuel_mm3))
        return LocalModel(A=A_lags[0], B=B, x_ss=x_ss, u_ss=u_ss, A_lags=A_lags,
                          structure=self.structure)

    def simulate(self, x0, u, speed_rpm, fuel_mm3, x_range=PHYSICAL_RANGE) -> np.ndarray:
        """Free-run simulation of the LPV model.

        x0 (2,), u (n, m) inputs, speed_rpm (n,), fuel_mm3 (n,) operating points; for a
        two-input model u may carry more columns (only the first m are used). Returns x (n, 2)
        with x[0] = x0 and x[k+1] = the model at rho_k applied to x[k], x[k-1], ... and the
        lagged inputs (before the start: x held at x0, u at u[0]), each state held inside
        x_range ((lo, hi) per state; default the physical range, None: the linear model alone).
        """
        u = np.asarray(u, dtype=float)[:, : self._m]
        n = u.shape[0]
        st = self.structure
        A_lags, B, x_ss, u_ss = self._unflat(self.interpolate_along(speed_rpm, fuel_mm3))
        # u_{q, k-l} for every regressor column, held at u[0] before the start: (n, p)
        U = st.lagged_inputs(u)
        q_of = np.array([q for q, _ in st.input_lags])
        bounds = ((-np.inf, np.inf),) * 2 if x_range is None else x_range
        lo = np.array([b[0] for b in bounds], float)
        hi = np.array([b[1] for b in bounds], float)
        x = np.empty((n, 2))
        x[0] = x0
        for k in range(n - 1):
            acc = x_ss[k] + B[k] @ (U[k] - u_ss[k, q_of])
            for a in range(st.na):
                acc += A_lags[k, a] @ (x[max(k - a, 0)] - x_ss[k])
            x[k + 1] = np.minimum(np.maximum(acc, lo), hi)
        return x

    def rate_predictions(self, x, u, speed_rpm, fuel_mm3, horizon: int):
        """The MPC's h-step predictions along measured data, from every possible start.

        The model frozen at rho_k (as the MPC holds the operating point over its horizon), in
        the rate-based form (``airpath.lti.rate_predict``), fed with the measured inputs.
        x (n, 2) measured states, u (n, >= m) inputs, speed_rpm, fuel_mm3 (n,). Returns
        (starts (s,), x_hat (s, 2)) with x_hat the prediction of x[starts + horizon].
        """
        from airpath.lti import rate_predict

        u = np.asarray(u, dtype=float)[:, : self._m]
        st = self.structure
        starts = np.arange(st.history, u.shape[0] - horizon)
        A_lags, B, _, _ = self._unflat(self.interpolate_along(
            np.asarray(speed_rpm)[starts], np.asarray(fuel_mm3)[starts]))
        U = st.lagged_inputs(u)
        return starts, rate_predict(A_lags, B, x, U, starts, horizon)

    # -- tables ------------------------------------------------------------------------------
    def to_table(self) -> pd.DataFrame:
        """One row per grid node: speed_rpm, fuel_mm3, structure, structure_spec, the
        coefficients (``coefficient_columns``), x_ss_*, u_ss_*."""
        rows = []
        m, st = self._m, self.structure
        for i, s in enumerate(self.speed_grid_rpm):
            for j, f in enumerate(self.fuel_grid_mm3):
                row = {"speed_rpm": s, "fuel_mm3": f, "structure": st.name,
                       "structure_spec": st.spec}
                row.update(
                    zip(
                        coefficient_columns(m, st),
                        np.concatenate([self.A_lags[i, j].ravel(), self.B[i, j].ravel()]),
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
    def from_table(cls, df: pd.DataFrame, name: str = "", source: str = "LPV table",
                   structure: str | None = None) -> LPVModel:
        """Assemble from a per-point table (one row per grid node, any order).

        A table with a ``structure`` column may hold several structures; ``structure`` picks
        one (required when there are several). A table without it is first order.
        """
        m = 3 if "u_ss_fuel_mm3" in df.columns else 2
        st = None
        if "structure" in df.columns:
            names = sorted(df["structure"].astype(str).unique())
            if structure is None and len(names) == 1:
                structure = names[0]
            if structure not in names:
                raise InputError(source, "structure", f"one of {names} (pass structure=)",
                                 structure)
            df = df[df["structure"].astype(str) == structure]
            specs = df["structure_spec"].astype(str).unique()
            if len(specs) != 1:
                raise InputError(source, "structure_spec",
                                 f"one spec for structure {structure!r}", list(specs))
            st = ModelStructure.from_spec(structure, specs[0], source)
        elif structure not in (None, "first_order"):
            raise InputError(source, "structure", "a column naming the structure", "missing")
        st = st or ModelStructure.first_order(m)
        coef = coefficient_columns(m, st)
        cols = ["speed_rpm", "fuel_mm3"] + coef + steady_state_columns(m)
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
        n_a = st.na * 4
        A_lags = d[coef[:n_a]].to_numpy(float).reshape(ns, nf, st.na, 2, 2)
        B = d[coef[n_a:]].to_numpy(float).reshape(ns, nf, 2, st.n_regressors)
        x_ss = d[steady_state_columns(m)[:2]].to_numpy(float).reshape(ns, nf, 2)
        u_ss = d[steady_state_columns(m)[2:]].to_numpy(float).reshape(ns, nf, m)
        return cls(speeds, fuels, A_lags[:, :, 0], B, x_ss, u_ss, name=name, A_lags=A_lags,
                   structure=st)

    def spectral_radius(self) -> np.ndarray:
        """Spectral radius at every node (of the companion matrix), shape (n_speed, n_fuel)."""
        from airpath.structure import companion

        ns, nf = self.A_lags.shape[:2]
        return np.array([[np.max(np.abs(np.linalg.eigvals(companion(self.A_lags[i, j]))))
                          for j in range(nf)] for i in range(ns)])


def fill_absent_coefficients(table: pd.DataFrame) -> pd.DataFrame:
    """A table of several structures has the union of their coefficient columns; a regressor
    that a structure does not have has coefficient 0 in it (not NaN)."""
    coef = [c for c in table.columns if re.match(r"^(A\d?|B)_\d\d(_lag\d+)?$", c)]
    return table.fillna({c: 0.0 for c in coef})
