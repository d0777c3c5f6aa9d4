"""The CLIK's exact QP (controllers/wbc/dual_qp.py): the KKT point of the problem, ProxSuite's
answer, and the compiled copy's answer (dual_qp.hpp) on the same problems."""

from __future__ import annotations

import numpy as np
import pytest
from proxsuite import proxqp

from cocarry_env.loop import compiled as fast_loop
from controllers.wbc.dual_qp import INFEASIBLE, MAX_ITER, NON_FINITE, NOT_CONVEX, SOLVED, solve_dual_qp

N = 9  # Kairos: 3 base + 6 arm joints


def _problem(rng, m=None):
    """A CLIK-like problem: H = J^T W J + k^2 W_2, box bounds around 0, dampers on the base."""
    J = rng.normal(size=(6, N))
    damping = rng.uniform(0.01, 1.0) * np.diag(rng.uniform(0.5, 10, N))
    H = J.T @ (rng.uniform(1, 1000, 6)[:, None] * J) + damping
    g = rng.normal(size=N) * rng.uniform(0.1, 300)
    lb, ub = -rng.uniform(0.05, 1.0, N), rng.uniform(0.05, 1.0, N)
    m = int(rng.integers(0, 4)) if m is None else m
    C = np.zeros((m, N))
    C[:, :3] = rng.normal(size=(m, 3))
    b = rng.uniform(-0.5, 0.05, m)
    return H, g, lb, ub, C, b


def _normals(active, C):
    cols = []
    for p in active:
        v = np.zeros(N)
        if p < N:
            v[p] = 1.0
        elif p < 2 * N:
            v[p - N] = -1.0
        else:
            v = C[p - 2 * N]
        cols.append(v)
    return np.stack(cols, axis=1) if cols else np.zeros((N, 0))


def test_the_answer_is_the_kkt_point():
    """Stationarity, primal feasibility, dual feasibility and complementarity, to round-off."""
    rng = np.random.default_rng(0)
    solved = 0
    for _ in range(300):
        H, g, lb, ub, C, b = _problem(rng)
        res = solve_dual_qp(H, g, lb, ub, C, b)
        if res.status == INFEASIBLE:
            continue
        assert res.status == SOLVED
        solved += 1
        u = np.array(res.multipliers)
        # Round-off of H x + g: its terms times eps times H's condition (~1e7 here, as in the CLIK).
        scale = np.abs(H).max() * np.abs(res.x).max() + np.abs(g).max()
        np.testing.assert_allclose(H @ res.x + g, _normals(res.active, C) @ u, rtol=0, atol=1e-12 * scale)
        slack = np.concatenate([res.x - lb, ub - res.x, C @ res.x - b])
        assert slack.min() >= -1e-10
        assert (u >= -1e-10).all()
        np.testing.assert_allclose(slack[list(res.active)], 0.0, atol=1e-10)  # active means tight
    assert solved > 250


def test_it_agrees_with_proxsuite():
    """Where ProxSuite solves (to 1e-12), both give the same point, up to ProxSuite's accuracy."""
    rng = np.random.default_rng(1)
    worst = 0.0
    for _ in range(200):
        H, g, lb, ub, C, b = _problem(rng)
        res = solve_dual_qp(H, g, lb, ub, C, b)
        m = len(b)
        qp = proxqp.dense.QP(N, 0, m, True)
        qp.settings.eps_abs, qp.settings.eps_rel, qp.settings.max_iter = 1e-12, 0.0, 10_000
        qp.settings.verbose = False
        qp.init(H, g, None, None, C if m else None, b if m else None, np.full(m, 1e20) if m else None, lb, ub)
        qp.solve()
        if qp.results.info.status != proxqp.QPSolverOutput.PROXQP_SOLVED:
            continue
        assert res.status == SOLVED
        worst = max(worst, float(np.abs(res.x - qp.results.x).max() / (1.0 + np.abs(res.x).max())))
    assert worst < 1e-6


def test_no_binding_bound_gives_the_unconstrained_minimiser():
    rng = np.random.default_rng(2)
    H, g, _, _, C, b = _problem(rng, m=0)
    res = solve_dual_qp(H, g, np.full(N, -1e6), np.full(N, 1e6))
    assert res.status == SOLVED and res.active == () and res.steps == 0
    np.testing.assert_allclose(res.x, np.linalg.solve(H, -g), rtol=1e-8)


def test_infeasible_rows_not_convex_non_finite_and_step_cap_are_reported():
    H, g = np.eye(2), np.zeros(2)
    lb, ub = np.array([-1.0, -1.0]), np.array([1.0, 1.0])
    # x_0 >= 2 cannot hold inside the box.
    assert solve_dual_qp(H, g, lb, ub, np.array([[1.0, 0.0]]), np.array([2.0])).status == INFEASIBLE
    assert solve_dual_qp(-np.eye(2), g, lb, ub).status == NOT_CONVEX
    nan_state = solve_dual_qp(H, np.array([np.nan, 0.0]), lb, ub)  # a diverged robot's problem
    assert nan_state.status == NON_FINITE and np.isnan(nan_state.x).all()
    rng = np.random.default_rng(3)
    H, g, lb, ub, C, b = _problem(rng, m=3)
    full = solve_dual_qp(H, g, lb, ub, C, b)
    assert full.steps > 1
    assert solve_dual_qp(H, g, lb, ub, C, b, max_steps=full.steps - 1).status == MAX_ITER


@pytest.mark.skipif(not fast_loop.available(), reason=f"compiled loop not built: {fast_loop.IMPORT_ERROR}")
def test_the_compiled_copy_gives_the_same_answer():
    """dual_qp.hpp repeats the Python method step for step: the same final active set and the
    same answer to round-off (a near-tie between two steps, decided differently by round-off,
    may change the path, never the end: the minimiser is unique)."""
    from cocarry_env.loop import _fast_loop

    rng = np.random.default_rng(4)
    same_path = 0
    for _ in range(300):
        H, g, lb, ub, C, b = _problem(rng)
        res = solve_dual_qp(H, g, lb, ub, C, b)
        x, status, steps, active = _fast_loop.solve_dual_qp(H, g, lb, ub, C, b, 1000)
        assert (status, sorted(active)) == (res.status, sorted(res.active))
        same_path += (steps, tuple(active)) == (res.steps, res.active)
        np.testing.assert_allclose(x, res.x, rtol=0, atol=1e-11 * (1.0 + np.abs(res.x).max()))
    assert same_path >= 280
