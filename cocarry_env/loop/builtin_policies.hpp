// The model-free policies as compiled built-ins over many slots: BuiltinPolicies (bound to
// Python as _fast_loop.BuiltinPolicies by bind_builtin_policies; the Python side is
// cocarry_env/loop/builtin_policies.py).
#pragma once

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

namespace cocarry {

namespace py = pybind11;

// The model-free policies as built-ins over many slots (one robot of one copy each): Eq. 1
// (controllers/admittance.py's AdmittanceFilter) and, for ACI slots, Eq. 2 and 3
// (controllers/aci.py's ReferenceGenerator), the same operations in the same order. Python
// derives every constant (the filter's a, b per axis, the window's sample count) and hands
// them over, so both sides use one derivation. tests/test_builtin_policies.py checks them
// against ACIPolicy and AdmittancePolicy.
struct PolicySlot {
  bool aci = false;
  double a[3] = {0, 0, 0}, b[3] = {0, 0, 0}, deadband[3] = {0, 0, 0};
  bool use_deadband = false;
  // Eq. 2 and 3 (ACIConfig); a negative rate limit or timeout means None.
  int n_window = 1;
  double eps = 1e-6, rest_distance = 0.01, rate_limit = -1.0, alpha_init = 1.0;
  double vh_timeout = -1.0, vh_fade = 0.0;
  bool hold = false;
  // State.
  double v[3] = {0, 0, 0};
  std::vector<double> win_adm, win_h;
  int win_i = 0;
  double total_adm = 0.0, total_h = 0.0, alpha = 1.0, alpha_raw = 1.0, vh_weight = 1.0;

  void reset() {
    for (double& x : v) x = 0.0;
    std::fill(win_adm.begin(), win_adm.end(), 0.0);
    std::fill(win_h.begin(), win_h.end(), 0.0);
    win_i = 0;
    total_adm = total_h = 0.0;
    alpha = alpha_raw = alpha_init;
    vh_weight = 1.0;
  }
};

class BuiltinPolicies {
 public:
  BuiltinPolicies(double dt, int f_index, int vh_index, int age_index)
      : dt_(dt), f_(f_index), vh_(vh_index), age_(age_index) {
    if (!(dt > 0)) throw std::invalid_argument("BuiltinPolicies: dt must be > 0");
  }

  // One slot: the filter's per-axis a = exp(-D dt / M), b = (1 - a) / D and deadband; for
  // ACI also its window's sample count and ACIConfig's fields (None as a negative number).
  void add(std::vector<double> a, std::vector<double> b, std::vector<double> deadband, bool aci,
           int n_window, double eps, bool hold, double rest_distance, double rate_limit,
           double alpha_init, double vh_timeout, double vh_fade) {
    if (a.size() != 3 || b.size() != 3 || deadband.size() != 3)
      throw std::invalid_argument("BuiltinPolicies.add: three values per axis");
    if (aci && n_window < 1) throw std::invalid_argument("BuiltinPolicies.add: n_window must be >= 1");
    PolicySlot p;
    for (int k = 0; k < 3; ++k) {
      p.a[k] = a[k];
      p.b[k] = b[k];
      p.deadband[k] = deadband[k];
      p.use_deadband = p.use_deadband || deadband[k] > 0.0;
    }
    p.aci = aci;
    p.n_window = aci ? n_window : 1;
    p.win_adm.assign(p.n_window, 0.0);
    p.win_h.assign(p.n_window, 0.0);
    p.eps = eps;
    p.hold = hold;
    p.rest_distance = rest_distance;
    p.rate_limit = rate_limit;
    p.alpha_init = alpha_init;
    p.vh_timeout = vh_timeout;
    p.vh_fade = vh_fade;
    p.reset();
    slots_.push_back(std::move(p));
  }

  int size() const { return static_cast<int>(slots_.size()); }

  // Reset the slots flagged (n_slots,) bool.
  void reset(py::array_t<bool> mask) {
    if (mask.ndim() != 1 || mask.shape(0) != size())
      throw std::invalid_argument("BuiltinPolicies.reset: one flag per slot");
    const bool* m = mask.data();
    for (int i = 0; i < size(); ++i)
      if (m[i]) slots_[i].reset();
  }

  // v_d of every slot flagged in `mask` from its observation row: obs (n_slots, obs_dim)
  // float64, out (n_slots, 3) float64; the other rows are left as they are.
  void act(py::array_t<double, py::array::c_style> obs, py::array_t<bool> mask,
           py::array_t<double, py::array::c_style> out) {
    const int n = size();
    if (obs.ndim() != 2 || obs.shape(0) != n || obs.shape(1) <= std::max({f_ + 2, vh_ + 2, age_}))
      throw std::invalid_argument("BuiltinPolicies.act: obs must be (n_slots, obs_dim)");
    if (out.ndim() != 2 || out.shape(0) != n || out.shape(1) != 3 || !out.writeable())
      throw std::invalid_argument("BuiltinPolicies.act: out must be a writeable (n_slots, 3) array");
    if (mask.ndim() != 1 || mask.shape(0) != n)
      throw std::invalid_argument("BuiltinPolicies.act: one flag per slot");
    const auto dim = obs.shape(1);
    const double* o = obs.data();
    const bool* m = mask.data();
    double* v_d = out.mutable_data();
    for (int i = 0; i < n; ++i) {
      if (!m[i]) continue;
      const double* row = o + i * dim;
      for (int k = 0; k < 3; ++k)
        if (!std::isfinite(row[f_ + k]) || !std::isfinite(row[vh_ + k]))
          throw std::invalid_argument("BuiltinPolicies.act: slot " + std::to_string(i) +
                                      ": force or v_h not finite");
      if (!(row[age_] >= 0.0))
        throw std::invalid_argument("BuiltinPolicies.act: slot " + std::to_string(i) + ": v_h_age must be >= 0");
      step(slots_[i], row + f_, row + vh_, row[age_], v_d + 3 * i);
    }
  }

  // Each slot's latest alpha (1 for admittance slots) and v_adm (n_slots, 3).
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

 private:
  void step(PolicySlot& p, const double* f, const double* v_h, double age, double* v_d) const {
    // Eq. 1: v <- a v + b f per axis (with the deadband: b sign(f) max(|f| - db, 0)).
    for (int k = 0; k < 3; ++k) {
      const double w = p.use_deadband ? std::copysign(std::max(std::fabs(f[k]) - p.deadband[k], 0.0), f[k]) * p.b[k]
                                      : p.b[k] * f[k];
      p.v[k] = p.v[k] * p.a[k] + w;
    }
    if (!p.aci) {
      for (int k = 0; k < 3; ++k) v_d[k] = p.v[k];
      return;
    }
    // Eq. 2 over the sliding window (SlidingWindowSum: resummed once per lap).
    const double n_adm = std::hypot(p.v[0], p.v[1], p.v[2]);
    const double n_h = std::hypot(v_h[0], v_h[1], v_h[2]);
    const int i = p.win_i;
    p.total_adm += n_adm - p.win_adm[i];
    p.win_adm[i] = n_adm;
    p.total_h += n_h - p.win_h[i];
    p.win_h[i] = n_h;
    if (i + 1 == p.n_window) {
      p.win_i = 0;
      p.total_adm = pairwise_sum(p.win_adm.data(), p.n_window);
      p.total_h = pairwise_sum(p.win_h.data(), p.n_window);
    } else {
      p.win_i = i + 1;
    }
    const double i_adm = std::max(p.total_adm, 0.0) * dt_;
    const double i_h = std::max(p.total_h, 0.0) * dt_;
    double raw = 1.0 - i_adm / (i_h + p.eps);
    raw = raw < 0.0 ? 0.0 : (raw > 1.0 ? 1.0 : raw);
    p.alpha_raw = raw;
    double alpha = raw;
    if (p.hold && i_h < p.rest_distance) alpha = p.alpha;
    if (p.rate_limit >= 0.0) {  // rate_limited()
      const double lim = p.rate_limit * dt_;
      alpha = std::min(std::max(alpha, p.alpha - lim), p.alpha + lim);
    }
    p.alpha = alpha;
    // human_term_weight(): the motion-capture timeout's fade.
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
    for (int a = 0; a < 3; ++a) v_d[a] = v_h[a] * k + p.v[a];  // Eq. 3
  }

  // numpy's float64 sum of a contiguous array (pairwise, 8 accumulators below 128 items).
  static double pairwise_sum(const double* a, int n) {
    if (n < 8) {
      double res = 0.0;  // numpy starts from -0.0 here; the sums are >= 0, so the same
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

  double dt_;
  int f_, vh_, age_;
  std::vector<PolicySlot> slots_;
};

inline void bind_builtin_policies(py::module_& m) {
  py::class_<BuiltinPolicies>(m, "BuiltinPolicies")
      .def(py::init<double, int, int, int>())
      .def("add", &BuiltinPolicies::add)
      .def("reset", &BuiltinPolicies::reset)
      .def("act", &BuiltinPolicies::act)
      .def("alpha", &BuiltinPolicies::alpha)
      .def("v_adm", &BuiltinPolicies::v_adm)
      .def_property_readonly("size", &BuiltinPolicies::size);
}

}  // namespace cocarry
