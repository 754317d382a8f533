"""Choice of the delayed structure, and the neighbours' prior of the ridge, over the grid.

The structure is one per model (the MPC's QP has a fixed pattern, and the plant's delays do not
depend on the operating point): per input a delay and a tap count, and the state lags, chosen
by coordinate search from the first-order structure on the validation split of every grid
point, with plain least squares. The score is what the model is for: sum over points and
states of (free-run MAE + 50-step-ahead MAE) / std of the training deviation.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from airpath.ident.arx import fit_arx_lstsq
from airpath.ident.metrics import H_STEPS, point_errors
from airpath.ident.point import validation_score
from airpath.ident.refine import state_scales
from airpath.structure import ModelStructure, spectral_radius_lags


@dataclass(frozen=True)
class PointData:
    """Deviation data of one grid point: dx/du of the training and validation splits."""

    dx_train: np.ndarray
    du_train: np.ndarray
    dx_val: np.ndarray
    du_val: np.ndarray

    @property
    def scale(self) -> np.ndarray:
        return state_scales(self.dx_train)


def structure_score(points: Sequence[PointData], st: ModelStructure) -> float:
    """Sum over points of the free-run + h50 validation score of the least-squares fit;
    inf if any point's fit is unstable (a structure must serve the whole grid)."""
    total = 0.0
    zeros = np.zeros(2)
    for p in points:
        A, B = fit_arx_lstsq(p.dx_train, p.du_train, st)
        if not spectral_radius_lags(A) < 1.0:
            return float("inf")
        err = point_errors(A, B, zeros, np.zeros(st.n_inputs), p.dx_val, p.du_val,
                           structure=st)
        total += validation_score(err, p.scale, kinds=("freerun", f"h{H_STEPS}"))
    return total


def select_structure(points: Sequence[PointData], n_inputs: int, max_delay: int,
                     max_taps: int, max_state_lags: int, sweeps: int = 3,
                     log: Callable[[str], None] | None = None) -> tuple[ModelStructure, dict]:
    """Coordinate search for the delayed structure; returns it and the scores tried
    {spec: score} (the first-order structure's among them)."""
    best = ModelStructure.first_order(n_inputs)
    best = ModelStructure("delayed", best.na, best.delays, best.taps)
    scores = {best.spec: structure_score(points, best)}

    def consider(st: ModelStructure) -> float:
        if st.spec not in scores:
            scores[st.spec] = structure_score(points, st)
        return scores[st.spec]

    for sweep in range(sweeps):
        before = best
        for q in range(n_inputs):
            for d in range(max_delay + 1):
                for t in range(1, max_taps + 1):
                    cand = best.with_input(q, d, t)
                    if consider(cand) < scores[best.spec]:
                        best = cand
        for na in range(1, max_state_lags + 1):
            cand = best.with_na(na)
            if consider(cand) < scores[best.spec]:
                best = cand
        if log is not None:
            log(f"structure sweep {sweep + 1}: {best.spec} score {scores[best.spec]:.4g} "
                f"({len(scores)} structures tried)")
        if best == before:
            break
    return best, scores


def neighbour_prior(rows_by_node: dict[tuple[int, int], np.ndarray], na: int = 1,
                    nx: int = 2) -> dict:
    """Per node (i_speed, j_fuel), the prior coefficient rows (nx, na nx + p) of its ridge: the
    median of its grid neighbours' rows (up to 8 around it, itself excluded), what bilinear
    interpolation between the nodes assumes a coefficient is; the couplings between the
    states (off-diagonal A_a entries) zero. Why zero: at low load p_im hardly moves in the
    excitation, so p_im's effect on x_egr is not in the data of a whole column of the grid
    (neighbours agree on a value the data do not support), while over a cycle p_im is 1 bar
    away from such a point and a spurious coupling throws x_egr out of [0, 1]."""
    off = np.zeros((nx, na * nx), dtype=bool)
    for a in range(na):
        off[:, a * nx:(a + 1) * nx] = ~np.eye(nx, dtype=bool)
    prior = {}
    for (i, j) in rows_by_node:
        nb = [rows_by_node[(i + a, j + b)] for a in (-1, 0, 1) for b in (-1, 0, 1)
              if (a, b) != (0, 0) and (i + a, j + b) in rows_by_node]
        if not nb:
            prior[(i, j)] = None
            continue
        p = np.median(np.stack(nb), axis=0)
        p[:, :na * nx][off] = 0.0
        prior[(i, j)] = p
    return prior
