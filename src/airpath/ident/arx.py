"""ARX (equation-error) least-squares estimate of A and B from deviation data.

Per state i the MISO regression of the model structure (``airpath.structure``) is

    dx_i[k+1] = sum_a A_a[i, :] dx[k+1-a] + sum_(q,l) b_iql du_q[k-l]     (no constant term)

(first order: dx_i[k+1] = A_ii dx_i[k] + A_ij dx_j[k] + sum_q B_iq du_q[k]). Two
implementations that must agree: ``fit_arx_lstsq`` (numpy.linalg.lstsq on the stacked
regressors) and ``fit_arx_sysidentpy`` (sysidentpy FROLS, one MISO model per state, degree-1
polynomial basis, ylag = na and the structure's input lags, LeastSquares estimator).
``fit_arx_ridge`` adds a Tikhonov pull toward a prior where the data do not pin a coefficient
at the amplitude the model is used at.
"""

from __future__ import annotations

from functools import cache

import numpy as np

from airpath.errors import InputError
from airpath.structure import ModelStructure


class IdentificationError(InputError):
    """Identification at one operating point failed (unstable A, unexcited input, ...).

    A subclass of InputError so callers that catch bad input catch this too; ``source`` names
    the point, e.g. ``"ident point 2000 rpm / 60 mm3"``.
    """


def _structure(du, structure: ModelStructure | None) -> ModelStructure:
    return structure or ModelStructure.first_order(np.asarray(du).shape[1])


def regressors(dx: np.ndarray, du: np.ndarray,
               structure: ModelStructure | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Regressor matrix Phi and targets Y = dx_{k+1} (first order: Phi = [dx_k, du_k])."""
    return _structure(du, structure).regressors(dx, du)


def _shaped(theta_rows: np.ndarray, structure: ModelStructure | None, nx: int):
    """Rows per state -> (A, B): A (nx, nx) without a structure, else A_lags (na, nx, nx)."""
    if structure is None:
        return theta_rows[:, :nx].copy(), theta_rows[:, nx:].copy()
    return structure.split_theta(theta_rows, nx)


def check_excitation(dx, du, source: str, cond_max: float = 1e8,
                     structure: ModelStructure | None = None) -> float:
    """Raise IdentificationError if a regressor is constant-zero or the regressors are
    (numerically) collinear; returns the condition number of the column-normalised Phi.

    Why: an input clipped at its bound for the whole series, or a state that never moves,
    makes A/B unidentifiable; lstsq would silently return a minimum-norm answer.
    """
    st = _structure(du, structure)
    phi, _ = st.regressors(dx, du)
    names = [f"dx_{k}_lag{a + 1}" for a in range(st.na) for k in range(dx.shape[1])]
    names += [f"du_{q}_lag{lag}" for q, lag in st.input_lags]
    norms = np.linalg.norm(phi, axis=0)
    for name, nrm in zip(names, norms, strict=True):
        if not nrm > 0.0:
            raise IdentificationError(source, name, "a regressor that varies (excited)", 0.0)
    s = np.linalg.svd(phi / norms, compute_uv=False)
    cond = float(s[0] / s[-1]) if s[-1] > 0 else np.inf
    if not cond < cond_max:
        raise IdentificationError(
            source,
            "regressors",
            f"linearly independent regressors (condition < {cond_max:g})",
            cond,
        )
    return cond


def fit_arx_lstsq(dx: np.ndarray, du: np.ndarray, structure: ModelStructure | None = None):
    """Plain least squares (numpy.linalg.lstsq), all states at once.

    dx (n, nx) state deviations, du (n, m) input deviations. Returns A (nx, nx), B (nx, m)
    without a structure; with one, A_lags (na, nx, nx) and B (nx, p) on its regressors.
    """
    phi, y = regressors(dx, du, structure)
    theta, *_ = np.linalg.lstsq(phi, y, rcond=None)  # (2 na + p, nx)
    return _shaped(theta.T, structure, dx.shape[1])


def regressor_scales(structure: ModelStructure, state_scales, input_scales) -> np.ndarray:
    """Scale (c,) of every regressor column: the state's for dx lags, the input's for du lags."""
    state_scales = np.asarray(state_scales, dtype=float)
    input_scales = np.asarray(input_scales, dtype=float)
    return np.concatenate([np.tile(state_scales, structure.na),
                           [input_scales[q] for q, _ in structure.input_lags]])


def fit_arx_ridge(dx, du, structure: ModelStructure, prior_rows: np.ndarray, lam: float,
                  state_scales, input_scales) -> tuple[np.ndarray, np.ndarray]:
    """Least squares with a Tikhonov pull toward a prior, in physical scales.

    With every regressor c divided by a fixed scale s_c (the deviation the model is used at,
    e.g. 0.1 bar of p_im, 5 % of a valve: ``regressor_scales``) and state i by sy_i,
    minimises sum_i |Y_i / sy_i - Phi S^-1 beta_i|^2 + lam n |beta_i - beta_prior,i|^2, with
    beta_ic = theta_ic s_c / sy_i and n the number of rows. A regressor excited with an RMS
    r_c keeps its coefficient while (r_c / s_c)^2 >> lam; one that hardly moved in the data
    (p_im at low load: 3 mbar against 0.1 bar) goes to the prior. prior_rows (nx, 2 na + p)
    in the layout of ``structure.split_theta``; lam >= 0 (0: plain least squares).
    """
    phi, y = structure.regressors(dx, du)
    sc = regressor_scales(structure, state_scales, input_scales)
    sy = np.asarray(state_scales, dtype=float)
    w = np.sqrt(lam * phi.shape[0])
    beta0 = np.asarray(prior_rows, dtype=float).T * sc[:, None] / sy[None, :]   # (cols, nx)
    lhs = np.vstack([phi / sc, w * np.eye(phi.shape[1])])
    rhs = np.vstack([y / sy, w * beta0])
    beta, *_ = np.linalg.lstsq(lhs, rhs, rcond=None)
    return structure.split_theta((beta * sy[None, :] / sc[:, None]).T, dx.shape[1])


@cache
def _frols_without_constant():
    """FROLS whose candidate set excludes the constant regressor.

    sysidentpy 0.9 always puts the constant (regressor code 0) in the candidate set and has no
    ``include_bias`` switch (upstream issue wilsonrljr/sysidentpy#193). The LPV model form has
    no constant, so we override ``run_mss_algorithm`` (the documented hook each MSS algorithm
    implements) to run the ERR search on the non-constant columns only.
    """
    from sysidentpy.model_structure_selection import FROLS

    class _FROLSNoConstant(FROLS):
        def run_mss_algorithm(self, psi, y, process_term_number):
            keep = np.flatnonzero(np.any(self.regressor_code != 0, axis=1))
            err, piv, _ = self.error_reduction_ratio(psi[:, keep], y, process_term_number)
            piv = keep[np.asarray(piv, dtype=np.intp)]
            return err, piv, psi[:, piv]

    return _FROLSNoConstant


def fit_arx_sysidentpy(dx: np.ndarray, du: np.ndarray,
                       structure: ModelStructure | None = None):
    """sysidentpy FROLS per state; same model, data and returns as ``fit_arx_lstsq``.

    For state i the output is dx_i and the exogenous inputs are X = [dx_others..., du_1..du_m];
    the output and the other states at lags 1..na, input q at lags d_q + 1 .. d_q + taps_q
    (sysidentpy's lag of the target dx[k+1]). With n_terms equal to the number of candidates
    every regressor is kept, so FROLS reduces to least squares on the same rows (sysidentpy
    starts at its largest lag, the structure's ``history``); it orders terms by
    error-reduction ratio, so coefficients are mapped back through the regressor codes
    (``final_model``), never by position: code = 1000 * v + lag with v = 1 for the output y
    and v = 1 + c for column c of X.
    """
    from sysidentpy.basis_function import Polynomial
    from sysidentpy.parameter_estimation import LeastSquares

    frols = _frols_without_constant()
    st = _structure(du, structure)
    nx, m = dx.shape[1], du.shape[1]
    state_lags = list(range(1, st.na + 1))
    input_lags = [[lag + 1 for q2, lag in st.input_lags if q2 == q] for q in range(m)]
    # column index in theta rows: A_a[i, j] at a * nx + j, the input (q, lag) after the states
    b_col = {(q, lag + 1): st.na * nx + c for c, (q, lag) in enumerate(st.input_lags)}
    rows = np.full((nx, st.na * nx + st.n_regressors), np.nan)
    for i in range(nx):
        others = [j for j in range(nx) if j != i]
        X = np.hstack([dx[:, others], du])
        xlag = [state_lags] * len(others) + input_lags
        n_terms = st.na + sum(len(lags) for lags in xlag)
        model = frols(
            order_selection=False,
            n_terms=n_terms,
            ylag=state_lags,
            xlag=xlag,
            basis_function=Polynomial(degree=1),
            estimator=LeastSquares(),
            model_type="NARMAX",
        )
        model.fit(X=X, y=dx[:, [i]])
        codes = np.asarray(model.final_model).reshape(-1)
        theta = np.asarray(model.theta, dtype=float).reshape(-1)
        seen = set()
        for code, value in zip(codes, theta, strict=True):
            var, lag = divmod(int(code), 1000)
            if var == 1 and lag in state_lags:
                col = (lag - 1) * nx + i
            elif 2 <= var < 2 + len(others) and lag in state_lags:
                col = (lag - 1) * nx + others[var - 2]
            elif (var - 2 - len(others), lag) in b_col:
                col = b_col[(var - 2 - len(others), lag)]
            else:
                raise RuntimeError(f"unexpected sysidentpy regressor code {code}")
            if col in seen:
                raise RuntimeError(f"sysidentpy regressor code {code} twice")
            seen.add(col)
            rows[i, col] = value
        if len(seen) != rows.shape[1]:
            raise RuntimeError(f"sysidentpy kept {sorted(seen)}, expected every regressor")
    return _shaped(rows, structure, nx)
