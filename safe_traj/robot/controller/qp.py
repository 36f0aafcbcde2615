"""ProxSuite's dense ProxQP, created once and updated every tick (Ragaglia et al. eq. 66).

The problem ``min ½ uᵀHu + gᵀu  s.t.  l <= C u <= u_,  lo <= u <= hi`` has a fixed number of
variables but a varying number of safety rows. ProxQP's dense solver fixes its dimensions at
construction, so rows are padded to a capacity (zero rows with infinite bounds) that doubles,
with one reallocation, when a tick needs more: no allocation in the steady state.

Warm start from the previous tick's solution (never before the first successful solve: ProxQP
0.8 segfaults when asked to warm-start without a previous result). ProxQP 0.8 has been seen to report false primal
infeasibility on warm starts (about 4 in 1,000 ticks of a feasible problem), so on any status
other than solved the tick retries once from a cold start before declaring failure.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import proxsuite

_SOLVED = proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
_BIG = 1e20


@dataclass
class QPOutcome:
    solved: bool
    retried: bool
    status: str
    iterations: int
    resized: bool


class DenseQP:
    """A reusable ProxQP dense problem with ``n`` variables, box constraints and padded rows."""

    def __init__(self, n: int, capacity: int = 64, eps_abs: float = 1e-9, max_iter: int = 200) -> None:
        self.n = n
        self.eps_abs = eps_abs
        self.max_iter = max_iter
        self._alloc(capacity)
        self.x = np.zeros(n)

    def _alloc(self, capacity: int) -> None:
        self.capacity = capacity
        self.C = np.zeros((capacity, self.n))
        self.l = np.full(capacity, -_BIG)
        self.u = np.full(capacity, _BIG)
        self._A0 = np.zeros((0, self.n))  # no equality constraints (passing None crashes 0.8)
        self._b0 = np.zeros(0)
        self._qp = proxsuite.proxqp.dense.QP(self.n, 0, capacity, True)
        s = self._qp.settings
        s.eps_abs = self.eps_abs
        s.eps_rel = 0.0
        s.max_iter = self.max_iter
        # ProxQP's default primal-infeasibility certificate (1e-4) fires on feasible but
        # degenerate safety-row sets (many rows through one point when f = 0, robot at rest);
        # DAQP, quadprog and an LP all find them feasible. A tight threshold removes those false
        # alarms; a truly infeasible tick then ends at max_iter and brakes all the same.
        s.eps_primal_inf = 1e-12
        s.verbose = False
        s.initial_guess = proxsuite.proxqp.InitialGuess.NO_INITIAL_GUESS
        self._initialised = False
        self._has_result = False

    def solve(self, H: np.ndarray, g: np.ndarray, C: np.ndarray, l: np.ndarray, u: np.ndarray,
              lo: np.ndarray, hi: np.ndarray, force_cold: bool = False) -> QPOutcome:
        """Solve; the solution is in :attr:`x` (only meaningful when ``solved``)."""
        m = C.shape[0]
        resized = False
        if m > self.capacity:
            self._alloc(max(m, 2 * self.capacity))
            resized = True
        self.C[:m] = C
        self.l[:m] = l
        self.u[:m] = u
        if m < self.capacity:  # clear what the previous tick left in the padding
            self.C[m:] = 0.0
            self.l[m:] = -_BIG
            self.u[m:] = _BIG
        qp = self._qp
        if not self._initialised:
            qp.init(H=H, g=g, A=self._A0, b=self._b0, C=self.C, l=self.l, u=self.u, l_box=lo, u_box=hi)
            self._initialised = True
        else:
            # Keeping the first tick's preconditioner is 3x faster than recomputing it and the
            # rows are unit-normalised anyway; accuracy is checked by the controller's verification.
            qp.update(H=H, g=g, A=self._A0, b=self._b0, C=self.C, l=self.l, u=self.u, l_box=lo, u_box=hi,
                      update_preconditioner=False)
        # warm-starting without a previous result segfaults ProxQP 0.8: only warm after a solve
        warm = self._has_result and not (force_cold or resized)
        qp.settings.initial_guess = (proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT if warm
                                     else proxsuite.proxqp.InitialGuess.NO_INITIAL_GUESS)
        qp.solve()
        info = qp.results.info
        retried = False
        if info.status != _SOLVED and warm:
            retried = True
            qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.NO_INITIAL_GUESS
            qp.solve()
            info = qp.results.info
        solved = info.status == _SOLVED
        self._has_result = solved
        if solved:
            self.x[:] = qp.results.x
        return QPOutcome(solved, retried, str(info.status).rsplit(".", 1)[-1], int(info.iter), resized)
