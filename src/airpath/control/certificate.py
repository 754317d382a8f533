"""Closed-loop stability certificate of a linear controller on a linear plant (spectral radius).

In deviation variables (references and measured disturbances held at the operating point), a
discrete-time plant and controller (python-control's state-space convention, no plant
feed-through):

    plant       s_{k+1} = F s_k + G u_k,      y_k = C s_k
    controller  c_{k+1} = Ac c_k + Bc y_k,    u_k = Cc c_k + Dc y_k

with shapes F (n, n), G (n, m), C (p, n), Ac (q, q), Bc (q, p), Cc (m, q), Dc (m, p); q = 0 is
a static gain u_k = Dc y_k. The loop is z_{k+1} = A_cl z_k, z = [s; c], and it is
asymptotically stable iff the spectral radius of A_cl is < 1. The sign of the feedback is in
the controller: a PI on the error e = r - y is Bc = -dt Ki, Cc = I, Dc = -Kp.
"""

from __future__ import annotations

import numpy as np

from airpath.errors import InputError


def _matrix(src: str, name: str, a, shape: tuple[int | None, int | None]) -> np.ndarray:
    """a as a finite float matrix of the given shape (None: any size along that axis)."""
    m = np.asarray(a, dtype=np.float64)
    wrong = m.ndim != 2 or any(
        want is not None and got != want for got, want in zip(m.shape, shape, strict=True)
    )
    if wrong:
        want = ", ".join("?" if w is None else str(w) for w in shape)
        raise InputError(src, name, f"a 2-d array of shape ({want})", m.shape)
    if not np.all(np.isfinite(m)):
        raise InputError(src, name, "finite entries")
    return m


def closed_loop_matrix(F, G, C, Ac, Bc, Cc, Dc) -> np.ndarray:
    """A_cl (n + q, n + q) = [[F + G Dc C, G Cc], [Bc C, Ac]] for the shapes in the module
    docstring. Raises InputError on a shape mismatch."""
    src = "closed_loop_matrix"
    F = _matrix(src, "F", F, (None, None))
    n = F.shape[0]
    F = _matrix(src, "F", F, (n, n))
    G = _matrix(src, "G", G, (n, None))
    m = G.shape[1]
    C = _matrix(src, "C", C, (None, n))
    p = C.shape[0]
    Ac = _matrix(src, "Ac", Ac, (None, None))
    q = Ac.shape[0]
    Ac = _matrix(src, "Ac", Ac, (q, q))
    Bc = _matrix(src, "Bc", Bc, (q, p))
    Cc = _matrix(src, "Cc", Cc, (m, q))
    Dc = _matrix(src, "Dc", Dc, (m, p))
    return np.block([[F + G @ Dc @ C, G @ Cc], [Bc @ C, Ac]])


def spectral_radius(A) -> float:
    """max |eigenvalue| of a square matrix (0 for an empty one)."""
    A = np.asarray(A, dtype=np.float64)
    if A.size == 0:
        return 0.0
    return float(np.max(np.abs(np.linalg.eigvals(A))))


def open_loop_spectral_radius(F) -> float:
    """Spectral radius of the plant alone, F (n, n): < 1 iff it is asymptotically stable."""
    F = _matrix("open_loop_spectral_radius", "F", F, (None, None))
    return spectral_radius(_matrix("open_loop_spectral_radius", "F", F, (F.shape[0],) * 2))


def closed_loop_spectral_radius(F, G, C, Ac, Bc, Cc, Dc) -> float:
    """Spectral radius of closed_loop_matrix(...): < 1 iff the loop is asymptotically stable."""
    return spectral_radius(closed_loop_matrix(F, G, C, Ac, Bc, Cc, Dc))
