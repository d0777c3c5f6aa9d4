// controllers/wbc/dual_qp.py's solve_dual_qp in C++, step for step (the same constraint
// order, choices and tolerances): min 1/2 x^T H x + g^T x  s.t.  lb <= x <= ub,  C x >= b,
// H symmetric positive definite, by Goldfarb and Idnani's dual active-set method. Exact (the
// KKT point of its final active set, solved afresh, to round-off), so the compiled loop solves Kairos's CLIK QP
// without the GIL and gets the Python controller's answer; tests/test_dual_qp.py checks the
// two against each other and against ProxSuite.
#pragma once

#include <Eigen/Dense>

#include <limits>
#include <vector>

namespace cocarry {

struct DualQP {
  enum Status { SOLVED = 0, INFEASIBLE = 1, MAX_ITER = 2, NOT_CONVEX = 3, NON_FINITE = 4 };
  static constexpr double VIOLATION_TOL = 1e-12;
  static constexpr double ZERO_STEP_REL = 1e-12;

  using Mat = Eigen::MatrixXd;
  using Vec = Eigen::VectorXd;

  Vec x;                     // the answer (or where the method stopped)
  int steps = 0;             // primal or dual steps taken
  std::vector<int> active;   // i: x_i >= lb_i; n + i: x_i <= ub_i; 2 n + k: row k
  std::vector<double> u;     // their multipliers (>= 0)

  // C (m, n) and b (m,): the rows C x >= b (m may be 0).
  int solve(const Mat& H, const Vec& g, const Vec& lb, const Vec& ub, const Mat& C, const Vec& b,
            int max_steps) {
    const Eigen::Index n = g.size(), m = b.size();
    active.clear();
    u.clear();
    steps = 0;
    if (!H.allFinite() || !g.allFinite() || !C.allFinite() || !b.allFinite() || lb.hasNaN() || ub.hasNaN()) {
      x = Vec::Constant(n, std::numeric_limits<double>::quiet_NaN());
      return NON_FINITE;  // a diverged state: nothing to solve
    }
    llt_.compute(H);
    if (llt_.info() != Eigen::Success) {
      x = Vec::Zero(n);
      return NOT_CONVEX;
    }
    x0_ = -llt_.solve(g);
    x = x0_;
    s_.resize(2 * n + m);
    n_p_.resize(n);
    while (true) {
      slacks(lb, ub, C, b);
      Eigen::Index p = 0;
      for (Eigen::Index i = 1; i < s_.size(); ++i)
        if (s_[i] < s_[p]) p = i;  // the first of the most violated (numpy's argmin)
      if (s_[p] >= -VIOLATION_TOL) {
        if (!active.empty()) refine(lb, ub, C, b);
        return SOLVED;
      }
      normal(static_cast<int>(p), n, C, n_p_);
      double u_p = 0.0;
      while (true) {  // until p is added (a full step) or shown infeasible
        if (steps >= max_steps) return MAX_ITER;
        ++steps;
        hn_ = llt_.solve(n_p_);
        const Eigen::Index q = static_cast<Eigen::Index>(active.size());
        if (q > 0) {
          normals(n, C);
          B_ = llt_.solve(N_);
          S_.noalias() = N_.transpose() * B_;
          rhs_.noalias() = B_.transpose() * n_p_;
          r_ = S_.partialPivLu().solve(rhs_);  // the active multipliers' rate of change
          z_ = hn_;
          z_.noalias() -= B_ * r_;  // the primal direction: keeps the active constraints at zero
        } else {
          r_.resize(0);
          z_ = hn_;
        }
        const double inf = std::numeric_limits<double>::infinity();
        double t1 = inf;
        int k = -1;
        for (Eigen::Index j = 0; j < q; ++j)
          if (r_[j] > 0.0 && u[j] / r_[j] < t1) {
            t1 = u[j] / r_[j];
            k = static_cast<int>(j);
          }
        const double zn = z_.dot(n_p_);
        const double t2 = zn <= ZERO_STEP_REL * n_p_.dot(hn_) ? inf : -s_[p] / zn;
        if (t1 == inf && t2 == inf) return INFEASIBLE;
        const double t = std::min(t1, t2);
        for (Eigen::Index j = 0; j < q; ++j) u[j] -= t * r_[j];
        u_p += t;
        if (t2 < inf) x += t * z_;
        if (t2 <= t1) {  // a full step: p is satisfied, with equality
          active.push_back(static_cast<int>(p));
          u.push_back(u_p);
          break;
        }
        if (k < 0) return NON_FINITE;  // t2 is NaN: an overflow on the way
        active.erase(active.begin() + k);  // a partial step: constraint k leaves
        u.erase(u.begin() + k);
        slacks(lb, ub, C, b);
      }
    }
  }

 private:
  Eigen::LLT<Mat, Eigen::Upper> llt_;  // reads the upper triangle, as dpotrf(lower=0)
  Mat N_, B_, S_;
  Vec x0_, s_, n_p_, hn_, z_, r_, rhs_, col_, offsets_;

  // The minimiser on the final active set, solved afresh (not the sum of the steps):
  // x = x0 + H^-1 N u with N^T H^-1 N u = b_A - N^T x0.
  void refine(const Vec& lb, const Vec& ub, const Mat& C, const Vec& b) {
    const Eigen::Index n = x.size(), q = static_cast<Eigen::Index>(active.size());
    normals(n, C);
    offsets_.resize(q);
    for (Eigen::Index j = 0; j < q; ++j) {
      const int a = active[j];
      offsets_[j] = a < n ? lb[a] : a < 2 * n ? -ub[a - n] : b[a - 2 * n];
    }
    B_ = llt_.solve(N_);
    S_.noalias() = N_.transpose() * B_;
    rhs_ = offsets_;
    rhs_.noalias() -= N_.transpose() * x0_;
    r_ = S_.partialPivLu().solve(rhs_);
    x = x0_;
    x.noalias() += B_ * r_;
    for (Eigen::Index j = 0; j < q; ++j) u[j] = r_[j];
  }

  void normals(Eigen::Index n, const Mat& C) {  // the active normals as the columns of N_
    const Eigen::Index q = static_cast<Eigen::Index>(active.size());
    N_.resize(n, q);
    for (Eigen::Index j = 0; j < q; ++j) {
      normal(active[j], n, C, col_);
      N_.col(j) = col_;
    }
  }

  void slacks(const Vec& lb, const Vec& ub, const Mat& C, const Vec& b) {
    const Eigen::Index n = x.size(), m = b.size();
    for (Eigen::Index i = 0; i < n; ++i) {
      s_[i] = x[i] - lb[i];
      s_[n + i] = ub[i] - x[i];
    }
    for (Eigen::Index k = 0; k < m; ++k) s_[2 * n + k] = C.row(k).dot(x) - b[k];
  }

  static void normal(int p, Eigen::Index n, const Mat& C, Vec& out) {
    out.setZero(n);
    if (p < n) out[p] = 1.0;
    else if (p < 2 * n) out[p - n] = -1.0;
    else out = C.row(p - 2 * n).transpose();
  }
};

}  // namespace cocarry
