"""ProxSuite's dense ProxQP, created once and updated every tick (Ragaglia et al. eq. 66).

The problem ``min ½ uᵀHu + gᵀu  s.t.  l <= C u <= u_,  lo <= u <= hi`` has a fixed number of
variables but a number of safety rows that changes every tick. ProxQP's dense solver fixes its
dimensions at construction and its cost grows with them, so we keep one solver per capacity
*tier* (16, 32, 64, ... rows), each created once, the first time a tick needs it, and pad the
rows of a tick to the smallest tier that holds them (zero rows with infinite bounds): no
allocation in the steady state, and a 30-row tick does not pay for a 500-row one.

Warm start from the previous tick's solution when the tier did not change (never before the
tier's first successful solve: ProxQP 0.8 segfaults when asked to warm-start without a previous
result). ProxQP 0.8 has been seen to report false primal infeasibility on warm starts (about 4 in
1,000 ticks of a feasible problem), so a warm start ending in such a verdict is retried once from a
cold start before failure is declared (the controller then asks DAQP, see below).

Two more ProxQP 0.8 quirks handled here: passing ``A=None`` with zero equality constraints
crashes ``init`` (we pass a 0 x n matrix), and the default primal-infeasibility threshold
(1e-4) fires on feasible but degenerate safety-row sets (many rows through one point when
f = 0, robot at rest; DAQP, quadprog and an LP all find them feasible), so it is tightened to
1e-12: a truly infeasible tick then ends at ``max_iter`` and DAQP certifies it.

**Bounded work per tick.** ProxQP's ``max_iter`` caps its outer iterations only; each outer
iteration may run up to ``max_iter_in`` (ProxQP's default 1500) semi-smooth Newton steps, and one measured
tick spent 3,043 iterations (77 ms). Each tier therefore gets caps sized to its capacity
(:func:`iteration_caps`): ``max_iter_in`` (default 2) inner steps per outer iteration and
``max_iter = work_budget / ((capacity + 36)(max_iter_in + 1))`` outer ones (at least 2), so one
attempt costs at most ~``work_budget / (capacity + 36)`` iterations (the measured per-iteration
cost grows like capacity + 36 rows): 25 outer iterations at 16 rows, 4 at 256 (default budget
4,000). A warm attempt that ends in an infeasibility verdict is retried cold (see above); what
ProxQP does not solve within that goes to DAQP in the controller (exact, microseconds; it
replaced the earlier third attempt with a recomputed preconditioner). On tiers where the budget
leaves fewer than :data:`MIN_PROXQP_OUTER` = 8 outer iterations (256 rows and up by default)
ProxQP is not run at all (``PROXQP_NOT_RUN``) and DAQP solves directly: measured on
``bench tick``, ProxQP with 2-4 outer iterations solved none of 2,446 such ticks, so running it
only added 0.3-0.4 ms before the same DAQP solve. The compiled core (src/tick.cpp
``outer_iterations``, ``proxqp_runs``) uses the same formulas, so both backends take the same path.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import proxsuite

_SOLVED = proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
_MAX_ITER = proxsuite.proxqp.QPSolverOutput.PROXQP_MAX_ITER_REACHED
_WARM = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
_COLD = proxsuite.proxqp.InitialGuess.NO_INITIAL_GUESS
_BIG = 1e20
_MIN_TIER = 16


#: ProxQP runs on a tier only if its budget allows this many outer iterations (module docstring)
MIN_PROXQP_OUTER = 8


def _budget_outer(capacity: int, max_iter_in: int, work_budget: float) -> int:
    inner = max(1, int(max_iter_in))
    return int(work_budget / ((float(capacity) + 36.0) * (inner + 1)))


def iteration_caps(capacity: int, max_iter: int, max_iter_in: int, work_budget: float) -> tuple[int, int]:
    """(outer, inner) ProxQP iteration caps of a tier with ``capacity`` rows (module docstring)."""
    return max(2, min(int(max_iter), _budget_outer(capacity, max_iter_in, work_budget))), max(1, int(max_iter_in))


def proxqp_runs(capacity: int, max_iter_in: int, work_budget: float) -> bool:
    """Whether the budget leaves ProxQP enough outer iterations on this tier (else DAQP solves)."""
    return _budget_outer(capacity, max_iter_in, work_budget) >= MIN_PROXQP_OUTER


@dataclass
class QPOutcome:
    solved: bool
    retried: bool
    status: str
    iterations: int
    resized: bool  # a tier was created in this tick (allocation; happens once per tier)
    capacity: int = 0


class _Tier:
    """One ProxQP dense solver with a fixed row capacity and its padded buffers."""

    def __init__(self, n: int, capacity: int, eps_abs: float, max_iter: int, max_iter_in: int = 2,
                 work_budget: float = 4000.0) -> None:
        self.capacity = capacity
        self.C = np.zeros((capacity, n))
        self.l = np.full(capacity, -_BIG)
        self.u = np.full(capacity, _BIG)
        self.used = 0  # rows written by the last tick (the rest is clean padding)
        self.initialised = False
        self.has_result = False
        self.qp = proxsuite.proxqp.dense.QP(n, 0, capacity, True)
        s = self.qp.settings
        s.eps_abs = eps_abs
        s.eps_rel = 0.0
        s.max_iter, s.max_iter_in = iteration_caps(capacity, max_iter, max_iter_in, work_budget)
        s.eps_primal_inf = 1e-12
        s.verbose = False
        s.initial_guess = _COLD


class DenseQP:
    """Reusable ProxQP dense problems with ``n`` variables, box constraints and padded rows."""

    def __init__(self, n: int, capacity: int = 64, eps_abs: float = 1e-9, max_iter: int = 200,
                 max_iter_in: int = 2, work_budget: float = 4000.0) -> None:
        self.n = n
        self.eps_abs = eps_abs
        self.max_iter = max_iter
        self.max_iter_in = max_iter_in
        self.work_budget = work_budget
        self._A0 = np.zeros((0, n))
        self._b0 = np.zeros(0)
        self._tiers: dict[int, _Tier] = {}
        self._last_tier: int | None = None
        self.x = np.zeros(n)
        self._tier_for(capacity)  # pre-allocate the common tier

    @property
    def capacity(self) -> int:
        return max(self._tiers)

    def _tier_for(self, m: int) -> tuple[_Tier, bool]:
        cap = _MIN_TIER
        while cap < m:
            cap *= 2
        tier = self._tiers.get(cap)
        if tier is None:
            tier = self._tiers[cap] = _Tier(self.n, cap, self.eps_abs, self.max_iter, self.max_iter_in, self.work_budget)
            return tier, True
        return tier, False

    def solve(self, H: np.ndarray, g: np.ndarray, C: np.ndarray, l: np.ndarray, u: np.ndarray,
              lo: np.ndarray, hi: np.ndarray, force_cold: bool = False) -> QPOutcome:
        """Solve; the solution is in :attr:`x` (only meaningful when ``solved``)."""
        m = C.shape[0]
        cap = _MIN_TIER
        while cap < m:
            cap *= 2
        if not proxqp_runs(cap, self.max_iter_in, self.work_budget):
            self._last_tier = cap  # (src/tick.cpp does the same)
            return QPOutcome(False, False, "PROXQP_NOT_RUN", 0, False, cap)
        tier, created = self._tier_for(m)
        tier.C[:m] = C
        tier.l[:m] = l
        tier.u[:m] = u
        if tier.used > m:  # clear what an earlier tick left beyond this tick's rows
            tier.C[m : tier.used] = 0.0
            tier.l[m : tier.used] = -_BIG
            tier.u[m : tier.used] = _BIG
        tier.used = m
        qp = tier.qp
        if not tier.initialised:
            qp.init(H=H, g=g, A=self._A0, b=self._b0, C=tier.C, l=tier.l, u=tier.u, l_box=lo, u_box=hi)
            tier.initialised = True
        else:
            # Keeping the tier's first preconditioner is 3x faster than recomputing it; rows are
            # unit-normalised anyway and the controller verifies every solution.
            qp.update(H=H, g=g, A=self._A0, b=self._b0, C=tier.C, l=tier.l, u=tier.u, l_box=lo, u_box=hi,
                      update_preconditioner=False)
        cap = tier.capacity
        warm = tier.has_result and self._last_tier == cap and not force_cold
        qp.settings.initial_guess = _WARM if warm else _COLD
        qp.solve()
        info = qp.results.info
        retried = False
        # cold retry only after a warm start that ended in a (possibly false) infeasibility
        # verdict; an attempt that ran out of its budget goes straight to DAQP (the controller)
        if info.status != _SOLVED and warm and info.status != _MAX_ITER:
            retried = True
            qp.settings.initial_guess = _COLD
            qp.solve()
            info = qp.results.info
        solved = info.status == _SOLVED
        tier.has_result = solved
        self._last_tier = cap
        if solved:
            self.x[:] = qp.results.x
        return QPOutcome(solved, retried, str(info.status).rsplit(".", 1)[-1], int(info.iter), created, cap)
