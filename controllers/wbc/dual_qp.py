"""A strictly convex QP with bounds and inequality rows, solved exactly by a dual active set.

    min_x 1/2 x^T H x + g^T x   s.t.   lb <= x <= ub,   C x >= b        (H symmetric, > 0)

Goldfarb and Idnani's dual method (D. Goldfarb, A. Idnani, "A numerically stable dual method
for solving strictly convex quadratic programs", Math. Programming 27, 1983): start at the
unconstrained minimiser ``-H^-1 g`` (dual feasible, the empty active set) and add the most
violated constraint, one at a time, each time stepping along the primal direction that keeps
the active constraints satisfied, and dropping an active constraint whose multiplier would turn
negative, until no constraint is violated. Each added constraint raises the cost, so no active
set repeats: the method ends in finitely many steps, with the exact minimiser (the KKT point on
its active set, to round-off), or proves the rows infeasible.

Why not an iterative solver here: Kairos's CLIK QP (``controllers.wbc.clik_qp``) is small (9
variables, 18 bounds, a few base dampers), strictly convex by construction (the damping term
``k^2 W_2`` with ``k >= k_min > 0``), and solved on every tick where a bound binds. An exact
answer needs no tolerance, no polish and no warm start: the same problem gives the same answer
whichever loop asks, and the compiled loop solves it in C++ without the GIL
(``controllers/wbc/dual_qp.hpp`` repeats this function step for step;
``tests/test_dual_qp.py`` checks the two against each other and both against ProxSuite).

The algorithm is written with small dense solves (``H``'s Cholesky factor once, then per step
the active normals' ``N^T H^-1 N``), fine for problems of this size (n <= 20 or so), not meant
for large ones. The answer is the minimiser on the final active set solved afresh (not the sum
of the steps), so its accuracy is one solve's whatever the number of steps.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.linalg.lapack import dpotrf, dpotrs

__all__ = ["STATUS_NAMES", "QPResult", "solve_dual_qp"]

SOLVED, INFEASIBLE, MAX_ITER, NOT_CONVEX, NON_FINITE = 0, 1, 2, 3, 4
STATUS_NAMES = ("solved", "infeasible", "max_iter", "not_convex", "non_finite")

# A constraint counts as violated below -VIOLATION_TOL (the quantities are velocities, O(1)
# [m/s, rad/s]; round-off is 1e-16 of that). A primal step direction z counts as zero when
# z^T n_p <= ZERO_STEP_REL * n_p^T H^-1 n_p (n_p then lies in the span of the active normals).
VIOLATION_TOL = 1e-12
ZERO_STEP_REL = 1e-12


class QPResult(NamedTuple):
    """The answer: ``x`` (n,), the status (:data:`STATUS_NAMES` index; 0 solved), the steps
    taken, and the active set (constraint indices: ``i`` the lower bound of ``x_i``, ``n + i``
    its upper bound, ``2 n + k`` row ``k``) with its multipliers (>= 0)."""

    x: np.ndarray
    status: int
    steps: int
    active: tuple[int, ...]
    multipliers: tuple[float, ...]


def _normal(p: int, n: int, C: np.ndarray) -> np.ndarray:
    """The normal of constraint ``p`` (its row of the ``a^T x >= b`` form)."""
    if p < n:
        v = np.zeros(n)
        v[p] = 1.0
    elif p < 2 * n:
        v = np.zeros(n)
        v[p - n] = -1.0
    else:
        v = C[p - 2 * n].astype(float)
    return v


def _normals(active: list[int], n: int, C: np.ndarray) -> np.ndarray:
    """The active constraints' normals as columns, (n, q)."""
    return np.stack([_normal(j, n, C) for j in active], axis=1)


def _offsets(active: list[int], n: int, lb: np.ndarray, ub: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The active constraints' right-hand sides (``a^T x = offset`` when tight), (q,)."""
    return np.array([lb[j] if j < n else -ub[j - n] if j < 2 * n else b[j - 2 * n] for j in active])


def _slacks(x: np.ndarray, lb: np.ndarray, ub: np.ndarray, C: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Every constraint's ``a^T x - b`` (>= 0 where satisfied), in index order."""
    return np.concatenate([x - lb, ub - x, C @ x - b])


def solve_dual_qp(H: np.ndarray, g: np.ndarray, lb: np.ndarray, ub: np.ndarray, C: np.ndarray | None = None,
                  b: np.ndarray | None = None, max_steps: int = 1000) -> QPResult:
    """Solve ``min 1/2 x^T H x + g^T x`` s.t. ``lb <= x <= ub``, ``C x >= b`` exactly.

    Args:
        H: (n, n), symmetric positive definite (its upper triangle is read).
        g: (n,).
        lb: (n,) lower bounds, ``lb <= ub`` (-inf for none).
        ub: (n,) upper bounds (+inf for none).
        C: (m, n) inequality rows ``C x >= b``, or None.
        b: (m,) their right-hand sides, or None.
        max_steps: the most primal or dual steps before giving up (status ``max_iter``).

    Returns:
        The :class:`QPResult`. When not solved, ``x`` is where the method stopped (zeros if
        ``H`` is not positive definite, NaN for a non-finite problem): the caller decides.
    """
    g = np.asarray(g, dtype=float)
    n = g.shape[0]
    C = np.zeros((0, n)) if C is None else np.asarray(C, dtype=float).reshape(-1, n)
    b = np.zeros(0) if b is None else np.asarray(b, dtype=float).ravel()
    H = np.asarray(H, dtype=float)
    lb, ub = np.asarray(lb, dtype=float), np.asarray(ub, dtype=float)
    if not all(np.isfinite(a).all() for a in (H, g, C, b)) or np.isnan(lb).any() or np.isnan(ub).any():
        return QPResult(np.full(n, np.nan), NON_FINITE, 0, (), ())  # a diverged state: nothing to solve
    c, info = dpotrf(H, lower=0, clean=1)
    if info != 0:
        return QPResult(np.zeros(n), NOT_CONVEX, 0, (), ())

    def h_solve(v: np.ndarray) -> np.ndarray:  # H^-1 v by the Cholesky factor (v: (n,) or (n, q))
        return dpotrs(c, v, lower=0)[0]

    x0 = -h_solve(g)
    x = x0.copy()
    active: list[int] = []
    u: list[float] = []
    steps = 0
    while True:
        s = _slacks(x, lb, ub, C, b)
        p = int(np.argmin(s))
        if s[p] >= -VIOLATION_TOL:
            if not active:
                return QPResult(x, SOLVED, steps, (), ())
            # The minimiser on the final active set, solved afresh (not the sum of the steps):
            # x = x0 + H^-1 N u with N^T H^-1 N u = b_A - N^T x0.
            N = _normals(active, n, C)
            B = h_solve(N)
            u_final = np.linalg.solve(N.T @ B, _offsets(active, n, lb, ub, b) - N.T @ x0)
            return QPResult(x0 + B @ u_final, SOLVED, steps, tuple(active), tuple(u_final.tolist()))
        n_p = _normal(p, n, C)
        u_p = 0.0
        while True:  # until p is added (a full step) or shown infeasible
            if steps >= max_steps:
                return QPResult(x, MAX_ITER, steps, tuple(active), tuple(u))
            steps += 1
            hn = h_solve(n_p)
            if active:
                N = _normals(active, n, C)
                B = h_solve(N)
                r = np.linalg.solve(N.T @ B, B.T @ n_p)  # the active multipliers' rate of change
                z = hn - B @ r  # the primal direction: keeps the active constraints at zero
            else:
                r = np.zeros(0)
                z = hn
            t1, k = np.inf, -1  # the largest dual step keeping every active multiplier >= 0
            for j in range(len(active)):
                if r[j] > 0.0 and u[j] / r[j] < t1:
                    t1, k = u[j] / r[j], j
            zn = float(z @ n_p)
            t2 = np.inf if zn <= ZERO_STEP_REL * float(n_p @ hn) else -float(s[p]) / zn
            if t1 == np.inf and t2 == np.inf:
                return QPResult(x, INFEASIBLE, steps, tuple(active), tuple(u))
            t = min(t1, t2)
            for j in range(len(active)):
                u[j] -= t * r[j]
            u_p += t
            if t2 < np.inf:
                x = x + t * z
            if t2 <= t1:  # a full step: p is satisfied, with equality
                active.append(p)
                u.append(u_p)
                break
            if k < 0:  # t2 is NaN: an overflow on the way
                return QPResult(x, NON_FINITE, steps, tuple(active), tuple(u))
            del active[k], u[k]  # a partial step: constraint k leaves
            s = _slacks(x, lb, ub, C, b)
