// The two whole-body control laws in C++, for the env's compiled inner loop
// (cocarry_env/_fast_loop.cpp). MuJoCo-free, like the rest of controllers/: they take a
// Pinocchio model, joint states and references, and return commands.
//
// Each is a line-by-line transcription of its Python reference, which documents the
// equations: ImpedanceLaw <- controllers/wbc/impedance.py (ImpedanceController.compute),
// ClikLaw <- controllers/wbc/clik_qp.py (ClikController.compute). Same formulas, same order
// of operations; tests/test_fast_loop.py checks the two against each other. A law's state
// (MOCA's base admittance velocity, Kairos's integrated arm target) lives in buffers that the
// Python controller owns, so both implementations share one state.
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <functional>
#include <stdexcept>
#include <string>

#include "pinocchio/algorithm/crba.hpp"
#include "pinocchio/algorithm/frames.hpp"
#include "pinocchio/algorithm/jacobian.hpp"
#include "pinocchio/algorithm/rnea.hpp"
#include "pinocchio/multibody.hpp"
#include "pinocchio/spatial.hpp"

namespace cocarry {

namespace pin = pinocchio;
using Vec = Eigen::VectorXd;
using Mat = Eigen::MatrixXd;
using Mat6x = Eigen::Matrix<double, 6, Eigen::Dynamic>;
using Mat6 = Eigen::Matrix<double, 6, 6>;
using Vec6 = Eigen::Matrix<double, 6, 1>;
using RowMat3 = Eigen::Matrix<double, 3, 3, Eigen::RowMajor>;

constexpr int N_BASE = 3;  // planar x, y, yaw of the omnidirectional base

// The robot's state became unusable (non-finite numbers); Python sees SimulationError.
struct SimulationFailure : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// Upper Cholesky of an SPD matrix, regularised once (trace-relative) if it fails, as
// impedance.py's _cholesky does.
template <typename Matrix>
bool cholesky(Eigen::LLT<Matrix, Eigen::Upper>& llt, const Matrix& A, double damping) {
  llt.compute(A);
  if (llt.info() == Eigen::Success) return true;
  const double reg = damping * std::max(A.trace() / static_cast<double>(A.rows()), 1e-12);
  llt.compute(A + reg * Matrix::Identity(A.rows(), A.cols()));
  return llt.info() == Eigen::Success;
}

// One robot's Pinocchio model and the terms of controllers/robot_model.py's RobotState.
struct RobotTerms {
  std::string name;
  pin::Model model;
  pin::Data data;
  pin::FrameIndex ee = 0;  // the controlled frame (grasp site)
  int nv = 0, na = 0;
  Vec q, v;
  Mat6x J;  // LOCAL_WORLD_ALIGNED Jacobian of the grasp site
  Eigen::Vector3d p;
  Eigen::Matrix3d R;
  Vec6 twist;

  void init(pin::Model m, pin::FrameIndex frame) {
    model = std::move(m);
    data = pin::Data(model);
    ee = frame;
    nv = model.nv;
    na = nv - N_BASE;
    q = Vec::Zero(nv);
    v = Vec::Zero(nv);
    J = Mat6x::Zero(6, nv);
  }

  // M (full, symmetric), nle (and g if asked), the frame's pose, Jacobian and twist at q, v.
  // Python takes these from computeAllTerms; the three dedicated passes give the same M bit
  // for bit and nle, g to ~1e-14, at half the cost (computeAllTerms also computes centroidal
  // and energy terms nobody reads here).
  void dynamics(bool with_gravity) {
    pin::crba(model, data, q, pin::Convention::WORLD);
    data.M.triangularView<Eigen::StrictlyLower>() =
        data.M.transpose().triangularView<Eigen::StrictlyLower>();
    pin::nonLinearEffects(model, data, q, v);
    if (with_gravity) pin::computeGeneralizedGravity(model, data, q);
    kinematics();
    twist.noalias() = J * v;
  }

  // Pose and Jacobian of the frame at q (robot_model.update_kinematics).
  void kinematics() {
    pin::computeJointJacobians(model, data, q);
    pin::updateFramePlacement(model, data, ee);
    const auto& f = data.oMf[ee];
    p = f.translation();
    R = f.rotation();
    J.setZero();
    pin::getFrameJacobian(model, data, ee, pin::LOCAL_WORLD_ALIGNED, J);
  }

  [[noreturn]] void fail(const std::string& what) const {
    throw SimulationFailure(name + ": " + what + " (non-finite state?)");
  }
};

// A reference as the env stores it: p_d (3,), R_d (3, 3) row-major, twist_d (6,).
struct Reference {
  const double* p_d;
  const double* R_d;
  const double* twist_d;
};

// e = [p_d - p; log3(R_d R^T)] (controllers/wbc/reference.py's pose_error).
inline Vec6 pose_error(const Reference& ref, const Eigen::Vector3d& p, const Eigen::Matrix3d& R) {
  Eigen::Map<const RowMat3> R_d(ref.R_d);
  Vec6 e;
  for (int a = 0; a < 3; ++a) e[a] = ref.p_d[a] - p[a];
  const Eigen::Matrix3d R_err = R_d * R.transpose();
  e.tail<3>() = pin::log3(R_err);
  return e;
}

// MOCA's weighted whole-body Cartesian impedance controller (impedance.py, Eqs. 3-5).
struct ImpedanceLaw {
  // Parameters (ImpedanceController's, copied at build time).
  Vec K_d, D_d, m_b, m_b_inv, nK_0, nD_0, h_inv, tau_max, zoh_a, zoh_b;
  bool h_identity = true;
  double reg = 1e-6;
  int comp_mode = 3;  // 0 none, 1 g_a, 2 Coriolis only, 3 both (nle_a)
  // The Python controller's buffers: base admittance velocity (3,), last F (6,) and tau_0
  // (nv,), null-space target q_0 (nv,; its base rows are reset with the episode).
  double *v_b = nullptr, *F_out = nullptr, *tau_0_out = nullptr;
  const double* q_0 = nullptr;
  // Work.
  Mat A, M_a, MG, G;
  Vec tau_0, tau_c;
  Vec6 F, y;
  Mat6 JA;
  Eigen::LLT<Mat, Eigen::Upper> llt_a;
  Eigen::LLT<Mat6, Eigen::Upper> llt_task;

  void init(int nv) {
    const int na = nv - N_BASE;
    A = Mat::Zero(nv, 6);
    MG = Mat::Zero(nv, 6);
    G = Mat::Zero(nv, 6);
    M_a = Mat::Zero(na, na);
    tau_0 = Vec::Zero(nv);
    tau_c = Vec::Zero(nv);
  }

  // One tick on s (already updated by s.dynamics): advances v_b (the base velocity command)
  // and writes the saturated arm torques into tau_arm; returns whether any torque saturated.
  bool compute(RobotTerms& s, const Reference& ref, double* tau_arm) {
    const int nv = s.nv, na = s.na;
    const Vec6 e = pose_error(ref, s.p, s.R);
    // F = D_d (xdot_d - xdot) + K_d (x_d - x)
    for (int a = 0; a < 6; ++a) F[a] = (ref.twist_d[a] - s.twist[a]) * D_d[a] + e[a] * K_d[a];
    // tau_0 = -D_0 qdot - K_0 (q - q_0)
    for (int i = 0; i < nv; ++i) tau_0[i] = nD_0[i] * s.v[i] + (s.q[i] - q_0[i]) * nK_0[i];
    // A = M^-1 J^T with M = blockdiag(M_b, M_a)
    for (int i = 0; i < N_BASE; ++i)
      for (int a = 0; a < 6; ++a) A(i, a) = s.J(a, i) * m_b_inv[i];
    M_a = s.data.M.bottomRightCorner(na, na);
    if (!cholesky(llt_a, M_a, reg)) s.fail("arm inertia M_a is not positive definite");
    auto A_arm = A.bottomRows(na);
    A_arm = s.J.rightCols(na).transpose();
    llt_a.solveInPlace(A_arm);
    if (h_identity) {
      // tau_c = tau_0 + J^T (F - (J M^-1 J^T)^-1 A^T tau_0)
      JA.noalias() = s.J * A;
      if (!cholesky(llt_task, JA, reg)) s.fail("J M^-1 J^T is not positive definite");
      y.noalias() = A.transpose() * tau_0;
      llt_task.solveInPlace(y);
      y = F - y;
      tau_c.noalias() = s.J.transpose() * y;
    } else {
      // C = W^-1 M^-1 J^T = H^-1 M H^-1 A ; Lambda_W^-1 = A^T C
      G = h_inv.asDiagonal() * A;
      for (int i = 0; i < N_BASE; ++i) MG.row(i) = G.row(i) * m_b[i];
      MG.bottomRows(na).noalias() = M_a * G.bottomRows(na);
      const Mat C = h_inv.asDiagonal() * MG;
      const Mat6 AtC = A.transpose() * C;
      if (!cholesky(llt_task, AtC, reg)) s.fail("J M^-1 W^-1 M^-1 J^T is not positive definite");
      Vec6 rhs = (s.J * A) * F;
      rhs -= A.transpose() * tau_0;
      llt_task.solveInPlace(rhs);
      tau_c.noalias() = C * rhs;
    }
    tau_c += tau_0;
    // Base admittance M_b qddot_b + D_b qdot_b = tau_b, exact zero-order hold.
    for (int i = 0; i < N_BASE; ++i) {
      v_b[i] *= zoh_a[i];
      v_b[i] += zoh_b[i] * tau_c[i];
    }
    // Arm torque: task + null space + compensation, saturated to the limits.
    bool saturated = false;
    for (int j = 0; j < na; ++j) {
      double tau = tau_c[N_BASE + j];
      if (comp_mode == 3) {
        tau += s.data.nle[N_BASE + j];
      } else if (comp_mode == 1) {
        tau += s.data.g[N_BASE + j];
      } else if (comp_mode == 2) {
        tau += s.data.nle[N_BASE + j];
        tau -= s.data.g[N_BASE + j];
      }
      if (std::abs(tau) > tau_max[j]) saturated = true;
      tau_arm[j] = tau;
    }
    if (saturated)
      for (int j = 0; j < na; ++j) tau_arm[j] = std::max(std::min(tau_arm[j], tau_max[j]), -tau_max[j]);
    for (int a = 0; a < 6; ++a) F_out[a] = F[a];
    for (int i = 0; i < nv; ++i) tau_0_out[i] = tau_0[i];
    return saturated;
  }
};

// Kairos's weighted whole-body CLIK (clik_qp.py): the first task's QP in closed form when no
// bound binds, else the Python controller's ProxQP (solve_qp); the null-space posture task.
struct ClikLaw {
  // Parameters (ClikController's, copied at build time).
  Vec nK_eff, w_1, w_2, ns_gain, v_max, q_min_dt, q_max_dt, q_0;
  double inv_dt = 1.0, k_min = 0.1, k_0 = 2.0, w_0 = 0.02;
  bool guard_bounds = false, ns_active = true, shortcut = true;
  // The Python controller's buffers: the commanded configuration (nv,) [measured base,
  // integrated arm target], and its QP matrices, written before a ProxQP call.
  double *q_cmd = nullptr, *H_out = nullptr, *g_out = nullptr, *lb_out = nullptr, *ub_out = nullptr;
  // solve_qp(damping, manipulability, x_out): the QP in H_out ... ub_out, solved by ProxQP.
  std::function<void(double, double, double*)> solve_qp;
  // Work.
  Mat H, w1J;
  Vec g, lb, ub, x, qdot_0, rhs;
  Mat6 JJt;
  Eigen::LLT<Mat, Eigen::Upper> llt_p;
  Eigen::LLT<Mat6, Eigen::Upper> llt_m;

  void init(int nv) {
    H = Mat::Zero(nv, nv);
    w1J = Mat::Zero(6, nv);
    g = Vec::Zero(nv);
    lb = Vec::Zero(nv);
    ub = Vec::Zero(nv);
    x = Vec::Zero(nv);
    qdot_0 = Vec::Zero(nv);
    rhs = Vec::Zero(nv);
  }

  // One tick: s.q must hold q_cmd with the measured base pose already written into both.
  // Writes the joint velocities into qdot (nv,) and advances the arm target in q_cmd.
  void compute(RobotTerms& s, const Reference& ref, double dt, double* qdot) {
    const int nv = s.nv, na = s.na;
    s.kinematics();
    // -u = -(xdot_d + K_eff (x_d - x))
    const Vec6 e = pose_error(ref, s.p, s.R);
    Vec6 nu;
    for (int a = 0; a < 6; ++a) nu[a] = e[a] * nK_eff[a] - ref.twist_d[a];
    // Damping from the arm's manipulability: sqrt(det(J_a J_a^T)) = |prod(diag(U))|.
    JJt.noalias() = s.J.rightCols(na) * s.J.rightCols(na).transpose();
    llt_m.compute(JJt);
    double w = 0.0;
    if (llt_m.info() == Eigen::Success) {
      w = 1.0;
      const auto& U = llt_m.matrixLLT();
      for (int i = 0; i < 6; ++i) w *= U(i, i);
      w = std::abs(w);
    }
    double k = k_min;
    if (w < w_0) {
      const double r = 1.0 - w / w_0;
      k = k_min + k_0 * r * r;
    }
    // P = J^T W_1 J + k^2 W_2, g = -J^T W_1 u
    w1J = w_1.asDiagonal() * s.J;
    H.noalias() = s.J.transpose() * w1J;
    H.diagonal() += (k * k) * w_2;
    g.noalias() = w1J.transpose() * nu;
    // Velocity bounds, aware of the position limits.
    for (int i = 0; i < nv; ++i) {
      const double qs = q_cmd[i] * inv_dt;
      double lo = std::max(q_min_dt[i] - qs, -v_max[i]);
      double hi = std::min(q_max_dt[i] - qs, v_max[i]);
      if (guard_bounds) {
        lo = std::min(lo, v_max[i]);
        hi = std::max(hi, -v_max[i]);
      }
      lb[i] = lo;
      ub[i] = hi;
    }
    llt_p.compute(H);
    if (llt_p.info() != Eigen::Success) s.fail("CLIK Hessian is not positive definite");
    bool inside = false;
    if (shortcut) {
      x = -g;
      llt_p.solveInPlace(x);
      inside = ((x.array() >= lb.array()) && (x.array() <= ub.array())).all();
    }
    if (!inside) {
      // A bound binds: the controller's own ProxQP (+ polish) on this tick's problem.
      for (int i = 0; i < nv; ++i) {
        for (int j = 0; j < nv; ++j) H_out[i * nv + j] = H(i, j);
        g_out[i] = g[i];
        lb_out[i] = lb[i];
        ub_out[i] = ub[i];
      }
      solve_qp(k, w, x.data());
    }
    if (ns_active) {
      // N qdot_0 with N = I - J^+ J, J^+ = P^-1 J^T W_1
      for (int i = 0; i < nv; ++i) qdot_0[i] = (q_0[i] - q_cmd[i]) * ns_gain[i];
      const Vec6 Jq = s.J * qdot_0;
      rhs.noalias() = w1J.transpose() * Jq;
      llt_p.solveInPlace(rhs);
      qdot_0 -= rhs;
      x += qdot_0;
    }
    for (int i = 0; i < nv; ++i) qdot[i] = std::max(std::min(x[i], ub[i]), lb[i]);
    for (int j = 0; j < na; ++j) q_cmd[N_BASE + j] += qdot[N_BASE + j] * dt;
  }
};

}  // namespace cocarry
