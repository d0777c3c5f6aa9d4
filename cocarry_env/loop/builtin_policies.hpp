// The model-free policies as compiled built-ins over many slots (one robot of one copy each):
// BuiltinPolicies, bound to Python as _fast_loop.BuiltinPolicies by bind_builtin_policies
// (the Python side: cocarry_env/loop/builtin_policies.py).
//
// Each kind repeats its Python policy (controllers/policies.py), the same operations in the
// same order:
//   admittance  Eq. 1 (controllers/admittance.py's AdmittanceFilter);
//   aci         Eq. 1, then Eq. 2 and 3 (controllers/aci.py's ReferenceGenerator);
//   aci_robust  Eq. 1, then the robust index (controllers/aci_robust.py's
//               RobustReferenceGenerator);
//   aci_rot     the aci slot on the re-tared force, plus its angular channel, itself an aci
//               slot fed (0, 0, tau_z) and (0, 0, omega_h) (controllers/aci_rotation.py's
//               AngularReference), the lever term and the integrated yaw (ACIRotationPolicy).
// Python derives every constant (the filters' a, b per axis, the windows' sample counts) and
// hands them over, so both sides use one derivation. tests/test_builtin_policies.py checks
// them against the Python policies.
#pragma once

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include "controllers/wbc/kernels.hpp"

namespace cocarry {

namespace py = pybind11;

enum class PolicyKind : int { admittance = 0, aci = 1, aci_robust = 2, aci_rot = 3 };

struct PolicySlot {
  PolicyKind kind = PolicyKind::admittance;
  double a[3] = {0, 0, 0}, b[3] = {0, 0, 0}, deadband[3] = {0, 0, 0};
  bool use_deadband = false;
  // Eq. 2 and 3 (ACIConfig) or the robust index (RobustACIConfig); a negative rate limit or
  // timeout means None.
  int n_window = 1;
  double eps = 1e-6, rest_distance = 0.01, rate_limit = -1.0, alpha_init = 1.0;
  double vh_timeout = -1.0, vh_fade = 0.0;
  bool hold = false;
  double alpha_max = 0.95, gain = 1.0;  // aci_robust
  bool compensate = true;
  // aci_rot: its angular channel (an index into BuiltinPolicies::angular_) and options.
  int angular = -1;
  bool rigid_body = true, turn_tare = true;
  double omega_limit = 1.0;
  // State. The windows: n_sums sliding sums of n_window samples each, sum j's samples at
  // win[j * n_window ...]: aci ||v_adm||, ||v_h||; aci_robust v_adm, v_h and the free motion
  // per axis (nine, as its three _WindowVector of three SlidingWindowSum).
  double v[3] = {0, 0, 0};
  int n_sums = 0;
  std::vector<double> win, total;
  int win_i = 0;
  double alpha = 1.0, alpha_raw = 1.0, vh_weight = 1.0;
  double transmission = std::numeric_limits<double>::quiet_NaN();
  double yaw_d = 0.0;

  void reset() {
    for (double& x : v) x = 0.0;
    std::fill(win.begin(), win.end(), 0.0);
    std::fill(total.begin(), total.end(), 0.0);
    win_i = 0;
    alpha = alpha_raw = alpha_init;
    vh_weight = 1.0;
    transmission = std::numeric_limits<double>::quiet_NaN();
    yaw_d = 0.0;
  }

  // SlidingWindowSum.push on every sum: the value n_window pushes ago leaves, and once per
  // lap each sum is recomputed from its buffer (numpy's sum), as the Python one does.
  void push(const double* x) {
    const int i = win_i;
    for (int j = 0; j < n_sums; ++j) {
      double& slot = win[j * n_window + i];
      total[j] += x[j] - slot;
      slot = x[j];
    }
    if (i + 1 == n_window) {
      win_i = 0;
      for (int j = 0; j < n_sums; ++j) total[j] = pairwise_sum(win.data() + j * n_window, n_window);
    } else {
      win_i = i + 1;
    }
  }

  // numpy's float64 sum of a contiguous array (pairwise, 8 accumulators below 128 items).
  static double pairwise_sum(const double* a, int n) {
    if (n < 8) {
      double res = -0.0;  // as numpy: a sum of -0.0s stays -0.0
      for (int i = 0; i < n; ++i) res += a[i];
      return res;
    }
    if (n <= 128) {
      double r[8];
      for (int j = 0; j < 8; ++j) r[j] = a[j];
      int i = 8;
      for (; i < n - (n % 8); i += 8)
        for (int j = 0; j < 8; ++j) r[j] += a[i + j];
      double res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
      for (; i < n; ++i) res += a[i];
      return res;
    }
    int n2 = n / 2;
    n2 -= n2 % 8;
    return pairwise_sum(a, n2) + pairwise_sum(a + n2, n - n2);
  }
};

class BuiltinPolicies {
 public:
  // The observation layout (controllers/observation.py): the start of f_ee_world, v_h_world,
  // v_h_age and of the angular fields tau_ee_world (its z entry), omega_h_z, r_ee_human,
  // f_tare_world.
  BuiltinPolicies(double dt, int f_index, int vh_index, int age_index, int tau_z_index,
                  int omega_h_index, int r_index, int tare_index)
      : dt_(dt), f_(f_index), vh_(vh_index), age_(age_index), tau_z_(tau_z_index),
        omega_h_(omega_h_index), r_(r_index), tare_(tare_index) {
    if (!(dt > 0)) throw std::invalid_argument("BuiltinPolicies: dt must be > 0");
  }

  // One slot of kind 0 admittance, 1 aci, 2 aci_robust or 3 aci_rot (its translational part;
  // then add_rotation): the filter's per-axis a = exp(-D dt / M), b = (1 - a) / D and
  // deadband; the window's sample count and the index's fields (None as a negative number;
  // alpha_max, gain, compensate only for aci_robust, hold only for aci). Returns its index.
  int add(int kind, std::vector<double> a, std::vector<double> b, std::vector<double> deadband,
          int n_window, double eps, bool hold, double rest_distance, double rate_limit,
          double alpha_init, double vh_timeout, double vh_fade, double alpha_max, double gain,
          bool compensate) {
    if (kind < 0 || kind > 3) throw std::invalid_argument("BuiltinPolicies.add: kind must be 0..3");
    slots_.push_back(make_slot(static_cast<PolicyKind>(kind), a, b, deadband, n_window, eps, hold,
                               rest_distance, rate_limit, alpha_init, vh_timeout, vh_fade));
    PolicySlot& p = slots_.back();
    p.alpha_max = alpha_max;
    p.gain = gain;
    p.compensate = compensate;
    return size() - 1;
  }

  // The angular channel of aci_rot slot `slot` (RotationConfig: its admittance's a, b,
  // deadband and its aci's fields as for add), the lever term, the tare's turn and the bound
  // on omega_d the integrated yaw is clipped to [rad/s].
  void add_rotation(int slot, std::vector<double> a, std::vector<double> b,
                    std::vector<double> deadband, int n_window, double eps, bool hold,
                    double rest_distance, double rate_limit, double alpha_init, double vh_timeout,
                    double vh_fade, bool rigid_body, bool turn_tare, double omega_limit) {
    if (slot < 0 || slot >= size() || slots_[slot].kind != PolicyKind::aci_rot || slots_[slot].angular >= 0)
      throw std::invalid_argument("BuiltinPolicies.add_rotation: slot must be an aci_rot slot without one");
    angular_.push_back(make_slot(PolicyKind::aci, a, b, deadband, n_window, eps, hold, rest_distance,
                                 rate_limit, alpha_init, vh_timeout, vh_fade));
    PolicySlot& p = slots_[slot];
    p.angular = static_cast<int>(angular_.size()) - 1;
    p.rigid_body = rigid_body;
    p.turn_tare = turn_tare;
    p.omega_limit = omega_limit;
    width_ = 6;
  }

  int size() const { return static_cast<int>(slots_.size()); }
  int width() const { return width_; }

  // Reset the slots flagged (n_slots,) bool.
  void reset(py::array_t<bool> mask) {
    if (mask.ndim() != 1 || mask.shape(0) != size())
      throw std::invalid_argument("BuiltinPolicies.reset: one flag per slot");
    const bool* m = mask.data();
    for (int i = 0; i < size(); ++i) {
      if (!m[i]) continue;
      slots_[i].reset();
      if (slots_[i].angular >= 0) angular_[slots_[i].angular].reset();
    }
  }

  // The action of every slot flagged in `mask` from its observation row: obs (n_slots,
  // obs_dim) float64, out (n_slots, width) float64 (width 6 once any slot is aci_rot; the
  // twist slots' angular entries are then 0); the other rows are left as they are. Every
  // flagged row is checked before any slot updates: a refused call changes nothing.
  void act(py::array_t<double, py::array::c_style> obs, py::array_t<bool> mask,
           py::array_t<double, py::array::c_style> out) {
    const int n = size();
    const int need = width_ == 6 ? std::max({f_ + 3, vh_ + 3, age_ + 1, tau_z_ + 1, omega_h_ + 1, r_ + 3, tare_ + 3})
                                 : std::max({f_ + 3, vh_ + 3, age_ + 1});
    if (obs.ndim() != 2 || obs.shape(0) != n || obs.shape(1) < need)
      throw std::invalid_argument("BuiltinPolicies.act: obs must be (n_slots, obs_dim) with obs_dim >= " +
                                  std::to_string(need));
    if (out.ndim() != 2 || out.shape(0) != n || out.shape(1) != width_ || !out.writeable())
      throw std::invalid_argument("BuiltinPolicies.act: out must be a writeable (n_slots, " +
                                  std::to_string(width_) + ") array");
    if (mask.ndim() != 1 || mask.shape(0) != n)
      throw std::invalid_argument("BuiltinPolicies.act: one flag per slot");
    const auto dim = obs.shape(1);
    const double* o = obs.data();
    const bool* m = mask.data();
    double* actions = out.mutable_data();
    double f[3];
    for (int i = 0; i < n; ++i)
      if (m[i]) check(i, o + i * dim, f);
    for (int i = 0; i < n; ++i) {
      if (!m[i]) continue;
      const double* row = o + i * dim;
      PolicySlot& p = slots_[i];
      double* u = actions + width_ * i;
      force(p, row, f);
      switch (p.kind) {
        case PolicyKind::admittance:
          filter(p, f);
          for (int k = 0; k < 3; ++k) u[k] = p.v[k];
          break;
        case PolicyKind::aci:
          aci(p, f, row + vh_, row[age_], u);
          break;
        case PolicyKind::aci_robust:
          robust(p, f, row + vh_, row[age_], u);
          break;
        case PolicyKind::aci_rot:
          rotation(p, f, row, u);
          break;
      }
      if (width_ == 6 && p.kind != PolicyKind::aci_rot) u[3] = u[4] = u[5] = 0.0;
    }
  }

  // Each slot's latest alpha (alpha_init for admittance slots), v_adm (n_slots, 3), the
  // angular index of aci_rot slots and the transmission estimate of aci_robust ones (NaN for
  // the others, and below the robust index's gate).
  py::array_t<double> alpha() const {
    py::array_t<double> out(size());
    for (int i = 0; i < size(); ++i) out.mutable_at(i) = slots_[i].alpha;
    return out;
  }
  py::array_t<double> v_adm() const {
    py::array_t<double> out({size(), 3});
    for (int i = 0; i < size(); ++i)
      for (int k = 0; k < 3; ++k) out.mutable_at(i, k) = slots_[i].v[k];
    return out;
  }
  py::array_t<double> alpha_rot() const {
    py::array_t<double> out(size());
    for (int i = 0; i < size(); ++i)
      out.mutable_at(i) = slots_[i].angular >= 0 ? angular_[slots_[i].angular].alpha
                                                 : std::numeric_limits<double>::quiet_NaN();
    return out;
  }
  py::array_t<double> transmission() const {
    py::array_t<double> out(size());
    for (int i = 0; i < size(); ++i)
      out.mutable_at(i) = slots_[i].kind == PolicyKind::aci_robust ? slots_[i].transmission
                                                                   : std::numeric_limits<double>::quiet_NaN();
    return out;
  }

 private:
  static PolicySlot make_slot(PolicyKind kind, const std::vector<double>& a, const std::vector<double>& b,
                              const std::vector<double>& deadband, int n_window, double eps, bool hold,
                              double rest_distance, double rate_limit, double alpha_init,
                              double vh_timeout, double vh_fade) {
    if (a.size() != 3 || b.size() != 3 || deadband.size() != 3)
      throw std::invalid_argument("BuiltinPolicies.add: three values per axis");
    if (kind != PolicyKind::admittance && n_window < 1)
      throw std::invalid_argument("BuiltinPolicies.add: n_window must be >= 1");
    PolicySlot p;
    p.kind = kind;
    for (int k = 0; k < 3; ++k) {
      p.a[k] = a[k];
      p.b[k] = b[k];
      p.deadband[k] = deadband[k];
      p.use_deadband = p.use_deadband || deadband[k] > 0.0;
    }
    p.n_window = kind == PolicyKind::admittance ? 1 : n_window;
    p.n_sums = kind == PolicyKind::admittance ? 0 : (kind == PolicyKind::aci_robust ? 9 : 2);
    p.win.assign(static_cast<size_t>(p.n_sums) * p.n_window, 0.0);
    p.total.assign(p.n_sums, 0.0);
    p.eps = eps;
    p.hold = hold;
    p.rest_distance = rest_distance;
    p.rate_limit = rate_limit;
    p.alpha_init = alpha_init;
    p.vh_timeout = vh_timeout;
    p.vh_fade = vh_fade;
    p.reset();
    return p;
  }

  // The force Eq. 1 reads: the row's, for aci_rot with turn_tare re-tared in the frame turned
  // by the slot's integrated yaw (aci_rotation.py's turned_tare_correction added to it).
  void force(const PolicySlot& p, const double* row, double* f) const {
    const double* f_in = row + f_;
    if (p.kind == PolicyKind::aci_rot && p.turn_tare) {
      const double c = std::cos(p.yaw_d), s = std::sin(p.yaw_d);
      const double tx = row[tare_], ty = row[tare_ + 1];
      f[0] = f_in[0] + (tx - (c * tx - s * ty));
      f[1] = f_in[1] + (ty - (s * tx + c * ty));
      f[2] = f_in[2] + 0.0;
    } else {
      for (int k = 0; k < 3; ++k) f[k] = f_in[k];
    }
  }

  // What the Python policy refuses (ControllerInputError there), with the slot named.
  void check(int i, const double* row, double* f) const {
    const PolicySlot& p = slots_[i];
    const auto refuse = [i](const char* what) {
      throw std::invalid_argument("BuiltinPolicies.act: slot " + std::to_string(i) + ": " + what);
    };
    force(p, row, f);
    if (!(std::isfinite(f[0]) && std::isfinite(f[1]) && std::isfinite(f[2]))) refuse("force not finite");
    if (p.kind == PolicyKind::admittance) return;  // AdmittancePolicy reads nothing else
    if (!(std::isfinite(row[vh_]) && std::isfinite(row[vh_ + 1]) && std::isfinite(row[vh_ + 2])))
      refuse("v_h not finite");
    if (!(row[age_] >= 0.0)) refuse("v_h_age must be >= 0");
    if (p.kind != PolicyKind::aci_rot) return;
    if (!(std::isfinite(row[tau_z_]) && std::isfinite(row[omega_h_]))) refuse("tau_z or omega_h not finite");
    if (p.rigid_body && !(std::isfinite(row[r_]) && std::isfinite(row[r_ + 1]) && std::isfinite(row[r_ + 2])))
      refuse("r_ee_human not finite");
  }

  // Eq. 1 on the slot's filter (kernels.hpp's admittance_step).
  static void filter(PolicySlot& p, const double* f) {
    admittance_step(p.a, p.b, p.deadband, p.use_deadband, f, p.v);
  }

  // After the index: the rate limit (rate_limited()), the motion-capture weight
  // (human_term_weight()) and Eq. 3, v_d = v_h alpha w + v_adm (ReferenceIntegrator.advance).
  void finish(PolicySlot& p, double alpha, const double* v_h, double age, double* v_d) const {
    if (p.rate_limit >= 0.0) {
      const double lim = p.rate_limit * dt_;
      alpha = std::min(std::max(alpha, p.alpha - lim), p.alpha + lim);
    }
    p.alpha = alpha;
    double w = 1.0;
    if (p.vh_timeout >= 0.0) {
      const double over = age - p.vh_timeout;
      if (p.vh_fade == 0.0) {
        w = over > 0.0 ? 0.0 : 1.0;
      } else {
        const double target = over <= 0.0 ? 1.0 : std::max(0.0, 1.0 - over / p.vh_fade);
        w = std::min(target, p.vh_weight + dt_ / p.vh_fade);
      }
    }
    p.vh_weight = w;
    const double k = alpha * w;
    for (int a = 0; a < 3; ++a) v_d[a] = v_h[a] * k + p.v[a];
  }

  // Eq. 1, then Eq. 2 over the sliding window (ReferenceGenerator.update).
  void aci(PolicySlot& p, const double* f, const double* v_h, double age, double* v_d) {
    filter(p, f);
    const double norms[2] = {std::hypot(p.v[0], p.v[1], p.v[2]), std::hypot(v_h[0], v_h[1], v_h[2])};
    p.push(norms);
    const double i_adm = std::max(p.total[0], 0.0) * dt_;
    const double i_h = std::max(p.total[1], 0.0) * dt_;
    double raw = 1.0 - i_adm / (i_h + p.eps);
    raw = raw < 0.0 ? 0.0 : (raw > 1.0 ? 1.0 : raw);
    p.alpha_raw = raw;
    double alpha = raw;
    if (p.hold && i_h < p.rest_distance) alpha = p.alpha;
    finish(p, alpha, v_h, age, v_d);
  }

  // Eq. 1, then the robust index (RobustReferenceGenerator.update): the windows of v_adm, v_h
  // and the free motion (1 - alpha w) v_h with the alpha and weight of the previous step;
  // below the gate alpha is held, above it alpha = gain (1 - c_hat), clipped.
  void robust(PolicySlot& p, const double* f, const double* v_h, double age, double* v_d) {
    filter(p, f);
    const double keep = p.compensate ? 1.0 - p.alpha * p.vh_weight : 1.0;
    const double x[9] = {p.v[0], p.v[1], p.v[2], v_h[0], v_h[1], v_h[2],
                         keep * v_h[0], keep * v_h[1], keep * v_h[2]};
    p.push(x);
    const double* t = p.total.data();
    const double d_h = std::hypot(t[3], t[4], t[5]) * dt_;
    double alpha = p.alpha;
    if (d_h >= std::max(p.rest_distance, p.eps)) {
      const double d_free = std::max(std::hypot(t[6], t[7], t[8]) * dt_, (1.0 - p.alpha_max) * d_h);
      const double c_hat = std::hypot(t[0], t[1], t[2]) * dt_ / d_free;
      p.transmission = c_hat;
      alpha = std::min(std::max(p.gain * (1.0 - c_hat), 0.0), p.alpha_max);
    } else {
      p.transmission = std::numeric_limits<double>::quiet_NaN();
    }
    p.alpha_raw = alpha;
    finish(p, alpha, v_h, age, v_d);
  }

  // ACIRotationPolicy.act: v_d from the aci part, omega_d from the angular channel, the lever
  // term alpha_rot w omega_h x r_ee_human, then the yaw integrates the clipped omega_d.
  void rotation(PolicySlot& p, const double* f, const double* row, double* u) {
    aci(p, f, row + vh_, row[age_], u);
    PolicySlot& q = angular_[p.angular];
    const double tau[3] = {0.0, 0.0, row[tau_z_]}, omega_h[3] = {0.0, 0.0, row[omega_h_]};
    double w[3];
    aci(q, tau, omega_h, row[age_], w);
    u[3] = 0.0;
    u[4] = 0.0;
    u[5] = w[2];
    if (p.rigid_body) {
      const double k = q.alpha * q.vh_weight * omega_h[2];
      const double* r = row + r_;
      u[0] += -k * r[1];
      u[1] += k * r[0];
      u[2] += 0.0;
    }
    p.yaw_d += std::min(std::max(u[5], -p.omega_limit), p.omega_limit) * dt_;
  }

  double dt_;
  int f_, vh_, age_, tau_z_, omega_h_, r_, tare_;
  int width_ = 3;
  std::vector<PolicySlot> slots_;
  std::vector<PolicySlot> angular_;
};

inline void bind_builtin_policies(py::module_& m) {
  py::class_<BuiltinPolicies>(m, "BuiltinPolicies")
      .def(py::init<double, int, int, int, int, int, int, int>())
      .def("add", &BuiltinPolicies::add)
      .def("add_rotation", &BuiltinPolicies::add_rotation)
      .def("reset", &BuiltinPolicies::reset)
      .def("act", &BuiltinPolicies::act)
      .def("alpha", &BuiltinPolicies::alpha)
      .def("v_adm", &BuiltinPolicies::v_adm)
      .def("alpha_rot", &BuiltinPolicies::alpha_rot)
      .def("transmission", &BuiltinPolicies::transmission)
      .def_property_readonly("size", &BuiltinPolicies::size)
      .def_property_readonly("width", &BuiltinPolicies::width);
}

}  // namespace cocarry
