"""The OSQP calls of RateBasedMPC's control step (update vectors and matrix values, warm
start, solve), through the compiled extension object where osqp 1.x has one."""

from __future__ import annotations

import osqp


class OSQPHotPath:
    """The OSQP calls of the hot path.

    osqp.OSQP.solve() copies every info field into a fresh namespace and update() re-clips the
    bounds and refreshes a derivative cache on each call, together ~25 us per step; the
    compiled extension object underneath takes the same arrays directly. Used when present
    (osqp 1.x); otherwise the public API.
    """

    def __init__(self, prob: osqp.OSQP):
        self.prob = prob
        ext = getattr(prob, "_solver", None)
        needed = ("update_data_vec", "update_data_mat", "solve", "warm_start", "info", "solution")
        self.raw = ext if ext is not None and all(hasattr(ext, a) for a in needed) else None

    def update_vec(self, q, l, u):
        if self.raw is not None:
            self.raw.update_data_vec(q=q, l=l, u=u)
        else:
            self.prob.update(q=q, l=l, u=u)

    def update_mat(self, Px, Ax):
        if self.raw is not None:
            self.raw.update_data_mat(P_x=Px, P_i=None, A_x=Ax, A_i=None)
        else:
            self.prob.update(Px=Px, Ax=Ax)

    def warm_start(self, x, y):
        self.prob.warm_start(x=x, y=y)

    def solve(self):
        """(x, y, status_val, status, iterations, solve_time_s)."""
        if self.raw is not None:
            self.raw.solve()
            info = self.raw.info
            sol = self.raw.solution
            return sol.x, sol.y, int(info.status_val), info.status, int(info.iter), \
                info.solve_time
        res = self.prob.solve(raise_error=False)
        i = res.info
        return res.x, res.y, int(i.status_val), i.status, int(i.iter), i.solve_time
