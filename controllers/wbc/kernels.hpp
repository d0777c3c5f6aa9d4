// The two whole-body control laws (and their base obstacle avoidance) in C++, for the env's
// compiled inner loop (cocarry_env/loop/_fast_loop.cpp). MuJoCo-free, like the rest of controllers/: they take a
// Pinocchio model, joint states and references, and return commands.
//
// Each is a line-by-line transcription of its Python reference, which documents the
// equations: ImpedanceLaw <- controllers/wbc/impedance.py (ImpedanceController.compute),
// ClikLaw <- controllers/wbc/clik_qp.py (ClikController.compute), and the base obstacle
// avoidance both use, Avoidance <- controllers/wbc/avoidance.py (damper_rows,
// project_base_velocity). Same formulas, same order
// of operations; tests/test_fast_loop.py checks the two against each other. A law's
// parameters are its typed struct below (ImpedanceParams, ClikParams: the Python law's
// parameter dataclass, field for field); its state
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
#include <vector>

#include "controllers/wbc/dual_qp.hpp"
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

// Eq. 1 per axis (controllers/admittance.py's AdmittanceFilter.update, its exact ZOH):
// v <- a v + b f, with the deadband b sign(f) max(|f| - db, 0). The built-in policies' slots
// and the batched env's infos (v_adm) both step it here.
inline void admittance_step(const double* a, const double* b, const double* deadband, bool use_deadband,
                            const double* f, double* v) {
  for (int k = 0; k < 3; ++k) {
    const double w = use_deadband ? std::copysign(std::max(std::fabs(f[k]) - deadband[k], 0.0), f[k]) * b[k]
                                  : b[k] * f[k];
    v[k] = v[k] * a[k] + w;
  }
}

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
    // The world convention's forward pass also leaves the joints' placements data.oMi and
    // Jacobian columns data.J, as computeJointJacobians computes them (the same products), and
    // the passes below change neither: the frame's terms need no pass of their own.
    pin::crba(model, data, q, pin::Convention::WORLD);
    data.M.triangularView<Eigen::StrictlyLower>() =
        data.M.transpose().triangularView<Eigen::StrictlyLower>();
    pin::nonLinearEffects(model, data, q, v);
    if (with_gravity) pin::computeGeneralizedGravity(model, data, q);
    frame_terms();
    twist.noalias() = J * v;
  }

  // Pose and Jacobian of the frame at q (robot_model.update_kinematics).
  void kinematics() {
    pin::computeJointJacobians(model, data, q);
    frame_terms();
  }

  // The frame's pose and Jacobian from the joints' placements and Jacobian columns.
  void frame_terms() {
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

// The laws' parameters, one typed struct per law. Each field list is the single list of the
// Python dataclass it mirrors (controllers/wbc/impedance.py's ImpedanceLawParameters,
// controllers/wbc/clik_law.py's ClikLawParameters): same names, same meaning. The struct and
// its Python binding are both generated from the list (X-macro), and
// cocarry_env/loop/compiled.py copies the dataclass into it field by field, refusing a field
// either side lacks, so a parameter cannot be dropped silently on its way to C++.
#define COCARRY_IMPEDANCE_PARAMETERS(X)                                                       \
  X(double, dt)               /* tick length the ZOH coefficients are for [s] */            \
  X(Vec, K_d)                 /* (6,) Cartesian stiffness */                                \
  X(Vec, D_d)                 /* (6,) Cartesian damping */                                  \
  X(Vec, m_b)                 /* (3,) virtual base inertia */                               \
  X(Vec, m_b_inv)             /* (3,) its inverse */                                        \
  X(Vec, neg_K_0)             /* (nv,) -K_0, base rows 0 when the base target is current */ \
  X(Vec, neg_D_0)             /* (nv,) -D_0 */                                              \
  X(Vec, h_inv)               /* (nv,) diagonal of H^-1 */                                  \
  X(bool, h_identity)         /* H = I: Khatib's form */                                    \
  X(double, singular_damping) /* Cholesky regularisation (relative) */                      \
  X(int, compensation)        /* 0 none, 1 g_a, 2 Coriolis only, 3 both (nle_a) */          \
  X(Vec, tau_max)             /* (na,) arm torque limits */                                 \
  X(Vec, zoh_a)               /* (3,) base admittance ZOH: v <- a v + b tau */              \
  X(Vec, zoh_b)               /* (3,) */                                                    \
  X(Vec, q_0_arm)             /* (na,) arm null-space target */                             \
  X(bool, load_feedforward)   /* F_z gets -f_tare_z */                                      \
  X(Vec, zoh_v)               /* (3,) base velocity feed-forward: v += zoh_v v_ref */

#define COCARRY_CLIK_PARAMETERS(X)                                                            \
  X(double, dt)                       /* tick length the bounds and gains are for [s] */    \
  X(Vec, neg_K_eff)                   /* (6,) -K_eff [1/s] */                               \
  X(Vec, w_1)                         /* (6,) task weights */                               \
  X(Vec, w_2)                         /* (nv,) damping weights */                           \
  X(Vec, ns_gain)                     /* (nv,) 2 gain W_3 */                                \
  X(bool, ns_active)                  /* any ns_gain > 0 */                                 \
  X(bool, qp_shortcut)                /* closed form when no bound binds */                 \
  X(Vec, v_max)                       /* (nv,) joint speed limits */                        \
  X(Vec, q_min_dt)                    /* (nv,) q_min / dt */                                \
  X(Vec, q_max_dt)                    /* (nv,) q_max / dt */                                \
  X(double, inv_dt)                   /* 1 / dt */                                          \
  X(bool, guard_bounds)               /* q may lie outside its limits (limited base) */     \
  X(double, damping_min)              /* k_min */                                           \
  X(double, damping_max)              /* k_0 */                                             \
  X(double, manipulability_threshold) /* w_0 */                                             \
  X(Vec, q_0)                         /* (nv,) posture target */                            \
  X(bool, servo_feedforward)          /* the arm velocity goes to the servos */             \
  X(bool, exact_qp)                   /* the law's own QP (dual_qp.hpp), not ProxQP */      \
  X(int, qp_max_steps)                /* its step cap */

// controllers/wbc/avoidance.py's AvoidanceLawParameters: the velocity dampers and MOCA's
// projection of its base velocity on them.
#define COCARRY_AVOIDANCE_PARAMETERS(X)                                          \
  X(Vec, footprint)            /* (2,) base length, width [m] */               \
  X(double, influence_distance) /* d_i [m] */                                  \
  X(double, safety_distance)   /* d_s [m] */                                   \
  X(double, gain)              /* xi [m/s] */                                  \
  X(Vec, weights)              /* (3,) projection metric on [v_x, v_y, omega] */ \
  X(int, iterations)           /* projection sweeps */

#define COCARRY_DECLARE_FIELD(type, name) type name{};
struct ImpedanceParams {
  COCARRY_IMPEDANCE_PARAMETERS(COCARRY_DECLARE_FIELD)
};
struct ClikParams {
  COCARRY_CLIK_PARAMETERS(COCARRY_DECLARE_FIELD)
};
struct AvoidanceParams {
  COCARRY_AVOIDANCE_PARAMETERS(COCARRY_DECLARE_FIELD)
};
#undef COCARRY_DECLARE_FIELD

inline void check_size(const Vec& v, Eigen::Index n, const char* law, const char* field) {
  if (v.size() != n)
    throw std::invalid_argument(std::string(law) + " parameter " + field + " has " +
                                std::to_string(v.size()) + " entries, expected " + std::to_string(n));
}

// Base obstacle avoidance (controllers/wbc/avoidance.py): the velocity dampers of the
// obstacle points near the base's footprint, and the projection of a base velocity on them.
// The points live in the Python controller's ObstaclePoints buffer (the env refreshes them at
// the scanner's rate); the rows go to work arrays of MAX_OBSTACLE_POINTS rows.
struct Avoidance {
  bool on = false;
  AvoidanceParams p;
  const double* points = nullptr;     // (capacity, 2) world x, y [m]
  const long long* count = nullptr;   // (1,) points in use
  long long capacity = 0;
  std::vector<double> A, b, lam;  // this tick's rows (capacity, 3), (capacity,); multipliers

  void init(AvoidanceParams params, long long cap) {
    check_size(params.footprint, 2, "avoidance", "footprint");
    check_size(params.weights, N_BASE, "avoidance", "weights");
    if (params.iterations < 0) throw std::invalid_argument("avoidance parameter iterations must be >= 0");
    p = std::move(params);
    capacity = cap;
    A.assign(static_cast<size_t>(3 * cap), 0.0);
    b.assign(static_cast<size_t>(cap), 0.0);
    lam.assign(static_cast<size_t>(cap), 0.0);
    on = true;
  }

  long long points_in_use() const {
    const long long n = *count;
    if (n < 0 || n > capacity) throw std::runtime_error("avoidance: obstacle point count out of range");
    return n;
  }

  // damper_rows(pose, points, config): rows A v_b >= b of the points within d_i, written to
  // A, b; returns their number.
  int rows(const double* pose) {
    const long long n = points_in_use();
    const double x = pose[0], y = pose[1], c = std::cos(pose[2]), s = std::sin(pose[2]);
    const double hx = p.footprint[0] / 2, hy = p.footprint[1] / 2;
    const double d_i = p.influence_distance, d_s = p.safety_distance;
    int m = 0;
    for (long long k = 0; k < n; ++k) {
      const double px = points[2 * k], py = points[2 * k + 1];
      const double rx = px - x, ry = py - y;
      const double lx = c * rx + s * ry, ly = -s * rx + c * ry;
      const double cx = std::min(std::max(lx, -hx), hx), cy = std::min(std::max(ly, -hy), hy);
      const double dx = cx - lx, dy = cy - ly;  // point -> footprint, base frame
      const double d = std::hypot(dx, dy);
      double nx, ny, wx, wy;  // the normal and the closest footprint point, world
      if (d > 1e-12) {
        const double ux = dx / d, uy = dy / d;
        nx = ux * c - uy * s;
        ny = ux * s + uy * c;
        wx = cx * c - cy * s + x;
        wy = cx * s + cy * c + y;
      } else {
        // inside the footprint: away from the point towards the centre (none at the centre)
        const double ax = x - px, ay = y - py, norm = std::hypot(ax, ay);
        if (norm <= 1e-9) continue;
        nx = ax / norm;
        ny = ay / norm;
        wx = px;
        wy = py;
      }
      if (!(d < d_i)) continue;
      const double qx = wx - x, qy = wy - y;
      double* row = &A[3 * m];
      row[0] = nx;
      row[1] = ny;
      row[2] = nx * -qy + ny * qx;
      b[m] = -p.gain * (d - d_s) / (d_i - d_s);
      ++m;
    }
    return m;
  }

  // Whether v (3,) breaks row k by more than tol.
  bool breaks(const double* v, int m, double tol) const {
    for (int k = 0; k < m; ++k)
      if (A[3 * k] * v[0] + A[3 * k + 1] * v[1] + A[3 * k + 2] * v[2] < b[k] - tol) return true;
    return false;
  }

  // project_base_velocity(v, A, b, weights, iterations) in place: Hildreth's cyclic projection.
  void project(double* v, int m) {
    if (m == 0 || !breaks(v, m, 1e-12)) return;
    double w_inv[N_BASE];
    for (int i = 0; i < N_BASE; ++i) w_inv[i] = 1.0 / p.weights[i];
    std::fill(lam.begin(), lam.begin() + m, 0.0);
    for (int it = 0; it < p.iterations; ++it) {
      bool changed = false;
      for (int k = 0; k < m; ++k) {
        const double* a = &A[3 * k];
        const double norm = a[0] * a[0] * w_inv[0] + a[1] * a[1] * w_inv[1] + a[2] * a[2] * w_inv[2];
        if (norm <= 1e-15) continue;
        const double step = (b[k] - (a[0] * v[0] + a[1] * v[1] + a[2] * v[2])) / norm;
        const double next = std::max(0.0, lam[k] + step);
        const double delta = next - lam[k];
        if (std::abs(delta) > 1e-14) {
          for (int i = 0; i < N_BASE; ++i) v[i] += delta * w_inv[i] * a[i];
          lam[k] = next;
          changed = true;
        }
      }
      if (!changed) break;
    }
  }
};

// MOCA's weighted whole-body Cartesian impedance controller (impedance.py, Eqs. 3-5).
struct ImpedanceLaw {
  ImpedanceParams p;
  // The Python controller's buffers: base admittance velocity (3,), last F (6,) and tau_0
  // (nv,), the base rows of the null-space target (3,; set at reset).
  double *v_b = nullptr, *F_out = nullptr, *tau_0_out = nullptr;
  const double* q_0_base = nullptr;
  const double* f_tare = nullptr;  // (3,) the wrist's tare at grasp (set_wrist_tare)
  Avoidance avoid;  // base obstacle avoidance (off unless set)
  // Work.
  Mat A, M_a, MG, G;
  Vec tau_0, tau_c;
  Vec6 F, y;
  Mat6 JA;
  Eigen::LLT<Mat, Eigen::Upper> llt_a;
  Eigen::LLT<Mat6, Eigen::Upper> llt_task;

  void init(ImpedanceParams params, int nv) {
    const int na = nv - N_BASE;
#define COCARRY_CHECK(field, n) check_size(params.field, n, "impedance", #field)
    COCARRY_CHECK(K_d, 6);
    COCARRY_CHECK(D_d, 6);
    COCARRY_CHECK(m_b, N_BASE);
    COCARRY_CHECK(m_b_inv, N_BASE);
    COCARRY_CHECK(zoh_a, N_BASE);
    COCARRY_CHECK(zoh_b, N_BASE);
    COCARRY_CHECK(zoh_v, N_BASE);
    COCARRY_CHECK(neg_K_0, nv);
    COCARRY_CHECK(neg_D_0, nv);
    COCARRY_CHECK(h_inv, nv);
    COCARRY_CHECK(tau_max, na);
    COCARRY_CHECK(q_0_arm, na);
#undef COCARRY_CHECK
    if (params.compensation < 0 || params.compensation > 3)
      throw std::invalid_argument("impedance parameter compensation must be 0..3");
    p = std::move(params);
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
    for (int a = 0; a < 6; ++a) F[a] = (ref.twist_d[a] - s.twist[a]) * p.D_d[a] + e[a] * p.K_d[a];
    if (p.load_feedforward) F[2] -= f_tare[2];  // the arm carries the weight felt at grasp
    // tau_0 = -D_0 qdot - K_0 (q - q_0)
    for (int i = 0; i < nv; ++i) {
      const double q_0 = i < N_BASE ? q_0_base[i] : p.q_0_arm[i - N_BASE];
      tau_0[i] = p.neg_D_0[i] * s.v[i] + (s.q[i] - q_0) * p.neg_K_0[i];
    }
    // A = M^-1 J^T with M = blockdiag(M_b, M_a)
    for (int i = 0; i < N_BASE; ++i)
      for (int a = 0; a < 6; ++a) A(i, a) = s.J(a, i) * p.m_b_inv[i];
    M_a = s.data.M.bottomRightCorner(na, na);
    const double reg = p.singular_damping;
    if (!cholesky(llt_a, M_a, reg)) s.fail("arm inertia M_a is not positive definite");
    auto A_arm = A.bottomRows(na);
    A_arm = s.J.rightCols(na).transpose();
    llt_a.solveInPlace(A_arm);
    if (p.h_identity) {
      // tau_c = tau_0 + J^T (F - (J M^-1 J^T)^-1 A^T tau_0)
      JA.noalias() = s.J * A;
      if (!cholesky(llt_task, JA, reg)) s.fail("J M^-1 J^T is not positive definite");
      y.noalias() = A.transpose() * tau_0;
      llt_task.solveInPlace(y);
      y = F - y;
      tau_c.noalias() = s.J.transpose() * y;
    } else {
      // C = W^-1 M^-1 J^T = H^-1 M H^-1 A ; Lambda_W^-1 = A^T C
      G = p.h_inv.asDiagonal() * A;
      for (int i = 0; i < N_BASE; ++i) MG.row(i) = G.row(i) * p.m_b[i];
      MG.bottomRows(na).noalias() = M_a * G.bottomRows(na);
      const Mat C = p.h_inv.asDiagonal() * MG;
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
      v_b[i] *= p.zoh_a[i];
      v_b[i] += p.zoh_b[i] * tau_c[i];
      // the reference's base-joint velocity: world x, y, yaw rate
      v_b[i] += p.zoh_v[i] * ref.twist_d[i < 2 ? i : 5];
    }
    // Keep the dampers of the obstacle points: the admittance's own state, so no wind-up.
    if (avoid.on && *avoid.count > 0) avoid.project(v_b, avoid.rows(s.q.data()));
    // Arm torque: task + null space + compensation, saturated to the limits.
    bool saturated = false;
    const Vec& tau_max = p.tau_max;
    for (int j = 0; j < na; ++j) {
      double tau = tau_c[N_BASE + j];
      if (p.compensation == 3) {
        tau += s.data.nle[N_BASE + j];
      } else if (p.compensation == 1) {
        tau += s.data.g[N_BASE + j];
      } else if (p.compensation == 2) {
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
// bound binds, else (exact_qp) the law's own dual active-set QP (dual_qp.hpp, the Python
// controller's solve_dual_qp) or the Python controller's ProxQP (solve_qp); the null-space
// posture task.
struct ClikLaw {
  enum Counter { QP_CALLS = 0, SOLVER_FAILURES = 1, DAMPER_TICKS = 2 };  // ClikController.counters
  ClikParams p;
  // The Python controller's buffers: the commanded configuration (nv,) [measured base,
  // integrated arm target], its QP matrices (written before a ProxQP call), and its counters
  // (qp_calls, solver_failures, damper_ticks: kept by the exact QP here, by ProxQP's path in Python).
  double *q_cmd = nullptr, *H_out = nullptr, *g_out = nullptr, *lb_out = nullptr, *ub_out = nullptr;
  long long* counters = nullptr;
  // solve_qp(damping, manipulability, x_out): the QP in H_out ... ub_out, solved by ProxQP.
  std::function<void(double, double, double*)> solve_qp;
  // Base obstacle avoidance (off unless set); where the answer breaks a damper, the QP again
  // with the m damper rows on the base columns: exactly (exact_qp), or by
  // solve_dampers(damping, manipulability, m, x_out) on H_out ... ub_out and the rows in
  // damper_A, damper_b (the controller's solve_with_dampers, ProxQP).
  Avoidance avoid;
  double *damper_A = nullptr, *damper_b = nullptr;
  std::function<void(double, double, int, double*)> solve_dampers;
  DualQP qp;
  Mat C_rows;
  Vec b_rows;
  // Work.
  Mat H, w1J;
  Vec g, lb, ub, x, qdot_0, rhs;
  Mat6 JJt;
  Eigen::LLT<Mat, Eigen::Upper> llt_p;
  Eigen::LLT<Mat6, Eigen::Upper> llt_m;

  void init(ClikParams params, int nv) {
#define COCARRY_CHECK(field, n) check_size(params.field, n, "CLIK", #field)
    COCARRY_CHECK(neg_K_eff, 6);
    COCARRY_CHECK(w_1, 6);
    COCARRY_CHECK(w_2, nv);
    COCARRY_CHECK(ns_gain, nv);
    COCARRY_CHECK(v_max, nv);
    COCARRY_CHECK(q_min_dt, nv);
    COCARRY_CHECK(q_max_dt, nv);
    COCARRY_CHECK(q_0, nv);
#undef COCARRY_CHECK
    p = std::move(params);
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
    for (int a = 0; a < 6; ++a) nu[a] = e[a] * p.neg_K_eff[a] - ref.twist_d[a];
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
    double k = p.damping_min;
    if (w < p.manipulability_threshold) {
      const double r = 1.0 - w / p.manipulability_threshold;
      k = p.damping_min + p.damping_max * r * r;
    }
    // P = J^T W_1 J + k^2 W_2, g = -J^T W_1 u
    w1J = p.w_1.asDiagonal() * s.J;
    H.noalias() = s.J.transpose() * w1J;
    H.diagonal() += (k * k) * p.w_2;
    g.noalias() = w1J.transpose() * nu;
    // Velocity bounds, aware of the position limits.
    const Vec& v_max = p.v_max;
    for (int i = 0; i < nv; ++i) {
      const double qs = q_cmd[i] * p.inv_dt;
      double lo = std::max(p.q_min_dt[i] - qs, -v_max[i]);
      double hi = std::min(p.q_max_dt[i] - qs, v_max[i]);
      if (p.guard_bounds) {
        lo = std::min(lo, v_max[i]);
        hi = std::max(hi, -v_max[i]);
      }
      lb[i] = lo;
      ub[i] = hi;
    }
    llt_p.compute(H);
    if (llt_p.info() != Eigen::Success) s.fail("CLIK Hessian is not positive definite");
    bool inside = false;
    if (p.qp_shortcut) {
      x = -g;
      llt_p.solveInPlace(x);
      inside = ((x.array() >= lb.array()) && (x.array() <= ub.array())).all();
    }
    if (!inside) {
      if (p.exact_qp) {  // ClikController.solve_qp's exact path
        ++counters[QP_CALLS];
        C_rows.resize(0, nv);
        b_rows.resize(0);
        if (qp.solve(H, g, lb, ub, C_rows, b_rows, p.qp_max_steps) == DualQP::SOLVED) {
          x = qp.x;
        } else {  // the closed form, clipped
          ++counters[SOLVER_FAILURES];
          x = -g;
          llt_p.solveInPlace(x);
          x = x.cwiseMin(ub).cwiseMax(lb);
        }
      } else {  // the controller's own ProxQP (+ polish) on this tick's problem
        write_problem();
        solve_qp(k, w, x.data());
      }
    }
    if (p.ns_active) {
      // N qdot_0 with N = I - J^+ J, J^+ = P^-1 J^T W_1
      for (int i = 0; i < nv; ++i) qdot_0[i] = (p.q_0[i] - q_cmd[i]) * p.ns_gain[i];
      const Vec6 Jq = s.J * qdot_0;
      rhs.noalias() = w1J.transpose() * Jq;
      llt_p.solveInPlace(rhs);
      qdot_0 -= rhs;
      x += qdot_0;
    }
    for (int i = 0; i < nv; ++i) qdot[i] = std::max(std::min(x[i], ub[i]), lb[i]);
    if (avoid.on && *avoid.count > 0) {
      const int m = avoid.rows(q_cmd);
      if (m > 0 && avoid.breaks(qdot, m, 1e-9)) {
        // A damper binds: the QP again with the dampers as rows on the base columns.
        if (p.exact_qp) {
          solve_with_dampers(m, qdot);
        } else {
          write_problem();
          std::copy(avoid.A.begin(), avoid.A.begin() + 3 * m, damper_A);
          std::copy(avoid.b.begin(), avoid.b.begin() + m, damper_b);
          solve_dampers(k, w, m, qdot);
        }
      }
    }
    for (int j = 0; j < na; ++j) q_cmd[N_BASE + j] += qdot[N_BASE + j] * dt;
  }

  // ClikController.solve_with_dampers's exact path: the m rows of avoid on the base columns;
  // if they cannot be met, the closed form with its base part projected on them, clipped.
  void solve_with_dampers(int m, double* qdot) {
    const auto nv = H.rows();
    ++counters[DAMPER_TICKS];
    C_rows.setZero(m, nv);
    b_rows.resize(m);
    for (int r = 0; r < m; ++r) {
      for (int c = 0; c < N_BASE; ++c) C_rows(r, c) = avoid.A[3 * r + c];
      b_rows[r] = avoid.b[r];
    }
    if (qp.solve(H, g, lb, ub, C_rows, b_rows, p.qp_max_steps) == DualQP::SOLVED) {
      for (Eigen::Index i = 0; i < nv; ++i) qdot[i] = qp.x[i];
      return;
    }
    ++counters[SOLVER_FAILURES];
    Vec y = -g;
    llt_p.solveInPlace(y);
    avoid.project(y.data(), m);
    for (Eigen::Index i = 0; i < nv; ++i) qdot[i] = std::max(std::min(y[i], ub[i]), lb[i]);
  }

  // This tick's QP into the Python controller's buffers (before a ProxQP call).
  void write_problem() {
    const auto nv = H.rows();
    for (Eigen::Index i = 0; i < nv; ++i) {
      for (Eigen::Index j = 0; j < nv; ++j) H_out[i * nv + j] = H(i, j);
      g_out[i] = g[i];
      lb_out[i] = lb[i];
      ub_out[i] = ub[i];
    }
  }
};

}  // namespace cocarry
