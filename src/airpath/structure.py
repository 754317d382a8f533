"""Model structures of the per-point models: state lags, and per input a delay and a tap count.

    dx_{k+1} = sum_{a=1..na} A_a dx_{k+1-a} + sum_q sum_{t=0..taps_q-1} b_{q,t} du_{q, k-d_q-t}

dx = x - x_ss (2 states: p_im [bar], x_egr [-]), du = u - u_ss (m inputs). ``first_order`` is
the study's structure (na = 1, no delay, one tap: x+ = A x + B u); ``delayed`` carries the
actuators' transport delays (d_q samples) and lags (a second tap, or a second state lag) that
the plant has. The lagged inputs are stacked into one regressor vector U_k (p,) so that the
model is dx_{k+1} = sum_a A_a dx_{k+1-a} + B U_k with B (2, p): for ``first_order`` U_k = du_k
and B is the study's B.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from airpath.errors import InputError

STRUCTURE_NAMES = ("first_order", "delayed")
INPUT_KEYS = ("egr", "vgt", "fuel")
_SPEC = re.compile(r"^na(\d+)((?:_[a-z]+d\d+t\d+)+)$")
_TERM = re.compile(r"_([a-z]+)d(\d+)t(\d+)")


@dataclass(frozen=True)
class ModelStructure:
    """State lags ``na`` and per input ``delays`` [samples] and ``taps`` (>= 1)."""

    name: str
    na: int
    delays: tuple[int, ...]
    taps: tuple[int, ...]

    def __post_init__(self):
        src = f"model structure {self.name!r}"
        if self.name not in STRUCTURE_NAMES:
            raise InputError(src, "name", f"one of {STRUCTURE_NAMES}", self.name)
        if len(self.delays) != len(self.taps) or not 2 <= len(self.taps) <= 3:
            raise InputError(src, "delays/taps", "one entry per input (2 or 3)",
                             (self.delays, self.taps))
        if self.na < 1 or min(self.delays) < 0 or min(self.taps) < 1:
            raise InputError(src, "na/delays/taps", "na >= 1, delays >= 0, taps >= 1",
                             (self.na, self.delays, self.taps))

    @classmethod
    def first_order(cls, n_inputs: int) -> ModelStructure:
        return cls("first_order", 1, (0,) * n_inputs, (1,) * n_inputs)

    @property
    def n_inputs(self) -> int:
        return len(self.taps)

    @property
    def input_lags(self) -> list[tuple[int, int]]:
        """(input q, lag l) of every column of U, in order: du_{q, k-l}."""
        return [(q, d + t) for q, (d, n) in enumerate(zip(self.delays, self.taps, strict=True))
                for t in range(n)]

    @property
    def n_regressors(self) -> int:
        return len(self.input_lags)

    @property
    def history(self) -> int:
        """Samples a prediction needs before its first step: max(na, largest input lag + 1)."""
        return max(self.na, max(lag for _, lag in self.input_lags) + 1)

    @property
    def spec(self) -> str:
        """Canonical text, e.g. 'na2_egrd3t2_vgtd2t2' (stored with the models)."""
        terms = "".join(f"_{k}d{d}t{t}" for k, d, t in
                        zip(INPUT_KEYS, self.delays, self.taps, strict=False))
        return f"na{self.na}{terms}"

    @classmethod
    def from_spec(cls, name: str, spec: str, source: str = "model structure") -> ModelStructure:
        m = _SPEC.match(str(spec))
        if not m:
            raise InputError(source, "structure_spec", "text like 'na1_egrd0t1_vgtd0t1'", spec)
        terms = _TERM.findall(m.group(2))
        if [t[0] for t in terms] != list(INPUT_KEYS[:len(terms)]):
            raise InputError(source, "structure_spec", f"inputs in order {INPUT_KEYS}", spec)
        return cls(name, int(m.group(1)), tuple(int(t[1]) for t in terms),
                   tuple(int(t[2]) for t in terms))

    def with_input(self, q: int, delay: int, taps: int) -> ModelStructure:
        d, t = list(self.delays), list(self.taps)
        d[q], t[q] = delay, taps
        return ModelStructure(self.name, self.na, tuple(d), tuple(t))

    def with_na(self, na: int) -> ModelStructure:
        return ModelStructure(self.name, na, self.delays, self.taps)

    # -- data --------------------------------------------------------------------------------
    def lagged_inputs(self, du: np.ndarray, before: np.ndarray | None = None) -> np.ndarray:
        """U (n, p): row k holds du_{q, k-l} for every (q, l) of ``input_lags``.

        du (n, m); samples before the series take ``before`` (m,) (default: du[0], the input
        held before the start).
        """
        du = np.asarray(du, dtype=float)
        n = du.shape[0]
        pad = du[0] if before is None else np.asarray(before, dtype=float)
        U = np.empty((n, self.n_regressors))
        for c, (q, lag) in enumerate(self.input_lags):
            U[:lag, c] = pad[q]
            U[lag:, c] = du[: n - lag, q]
        return U

    def regressors(self, dx: np.ndarray, du: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Phi (n - h, 2 na + p) = [dx_k, ..., dx_{k-na+1}, U_k] and Y = dx_{k+1}, k >= h - 1.

        Only rows whose every regressor is in the data (h = ``history``), so nothing depends
        on what happened before the series.
        """
        dx = np.asarray(dx, dtype=float)
        h, n = self.history, dx.shape[0]
        U = self.lagged_inputs(du)
        cols = [dx[h - 1 - a: n - 1 - a] for a in range(self.na)]
        return np.hstack(cols + [U[h - 1: n - 1]]), dx[h:]

    def split_theta(self, theta: np.ndarray, nx: int = 2) -> tuple[np.ndarray, np.ndarray]:
        """theta (nx, 2 na + p) rows per state -> A_lags (na, nx, nx), B (nx, p)."""
        theta = np.asarray(theta, dtype=float)
        A = np.stack([theta[:, a * nx:(a + 1) * nx] for a in range(self.na)])
        return A, theta[:, self.na * nx:].copy()


def companion(A_lags: np.ndarray) -> np.ndarray:
    """Companion matrix (na nx, na nx) of dx_{k+1} = sum_a A_a dx_{k+1-a}."""
    A_lags = np.asarray(A_lags, dtype=float)
    na, nx = A_lags.shape[0], A_lags.shape[1]
    C = np.zeros((na * nx, na * nx))
    C[:nx] = np.hstack(list(A_lags))
    C[nx:, :-nx] = np.eye((na - 1) * nx)
    return C


def spectral_radius_lags(A_lags: np.ndarray) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(companion(A_lags)))))
