"""ARX (equation-error) least-squares estimate of A and B from deviation data.

Per state i the MISO regression is

    dx_i[k+1] = A_ii dx_i[k] + A_ij dx_j[k] + sum_q B_iq du_q[k]        (no constant term)

Two implementations that must agree: ``fit_arx_lstsq`` (numpy.linalg.lstsq on the stacked
regressors) and ``fit_arx_sysidentpy`` (sysidentpy FROLS, one MISO model per state, degree-1
polynomial basis, ylag=1, xlag=1 for every exogenous input, LeastSquares estimator).
"""

from __future__ import annotations

from functools import cache

import numpy as np

from airpath.errors import InputError


class IdentificationError(InputError):
    """Identification at one operating point failed (unstable A, unexcited input, ...).

    A subclass of InputError so callers that catch bad input catch this too; ``source`` names
    the point, e.g. ``"ident point 2000 rpm / 60 mm3"``.
    """


def regressors(dx: np.ndarray, du: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Regressor matrix Phi (n-1, nx+m) = [dx_k, du_k] and targets Y (n-1, nx) = dx_{k+1}."""
    return np.hstack([dx[:-1], du[:-1]]), dx[1:]


def check_excitation(dx, du, source: str, cond_max: float = 1e8) -> float:
    """Raise IdentificationError if a regressor is constant-zero or the regressors are
    (numerically) collinear; returns the condition number of the column-normalised Phi.

    Why: an input clipped at its bound for the whole series, or a state that never moves,
    makes A/B unidentifiable; lstsq would silently return a minimum-norm answer.
    """
    phi, _ = regressors(dx, du)
    names = [f"dx_{k}" for k in range(dx.shape[1])] + [f"du_{k}" for k in range(du.shape[1])]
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


def fit_arx_lstsq(dx: np.ndarray, du: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Plain least squares (numpy.linalg.lstsq), all states at once.

    dx (n, nx) state deviations, du (n, m) input deviations. Returns A (nx, nx), B (nx, m).
    """
    phi, y = regressors(dx, du)
    theta, *_ = np.linalg.lstsq(phi, y, rcond=None)  # (nx+m, nx)
    nx = dx.shape[1]
    return theta[:nx].T.copy(), theta[nx:].T.copy()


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


def fit_arx_sysidentpy(dx: np.ndarray, du: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """sysidentpy FROLS per state; same model and data as ``fit_arx_lstsq``.

    For state i the output is dx_i and the exogenous inputs are X = [dx_others..., du_1..du_m],
    all at lag 1. With n_terms equal to the number of candidates every regressor is kept, so
    FROLS reduces to least squares; it orders terms by error-reduction ratio, so coefficients
    are mapped back through the regressor codes (``final_model``), never by position:
    code = 1000 * v + lag with v = 1 for the output y and v = 1 + c for column c of X.
    """
    from sysidentpy.basis_function import Polynomial
    from sysidentpy.parameter_estimation import LeastSquares

    frols = _frols_without_constant()
    nx, m = dx.shape[1], du.shape[1]
    A = np.full((nx, nx), np.nan)
    B = np.full((nx, m), np.nan)
    for i in range(nx):
        others = [j for j in range(nx) if j != i]
        X = np.hstack([dx[:, others], du])
        model = frols(
            order_selection=False,
            n_terms=1 + X.shape[1],
            ylag=1,
            xlag=[[1]] * X.shape[1],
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
            if lag != 1 or var < 1 or var > 1 + X.shape[1] or var in seen:
                raise RuntimeError(f"unexpected sysidentpy regressor code {code}")
            seen.add(var)
            if var == 1:
                A[i, i] = value
            elif var - 2 < len(others):
                A[i, others[var - 2]] = value
            else:
                B[i, var - 2 - len(others)] = value
        if len(seen) != 1 + X.shape[1]:
            raise RuntimeError(f"sysidentpy kept {sorted(seen)}, expected every regressor")
    return A, B
