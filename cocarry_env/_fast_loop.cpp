// The env's 1 kHz inner loop in compiled code: the human's leg targets, both whole-body
// controllers (MOCA's weighted Cartesian impedance, Kairos's CLIK) and mj_step, for every
// physics tick of a policy step.
//
// It computes exactly what the Python path computes (cocarry_env/env.py with
// controllers/wbc/impedance.py and clik_qp.py, which stay the readable reference): the same
// formulas in the same order, with Pinocchio's own C++ algorithms on a model copied joint by
// joint from the Python Pinocchio model (built from the MJCF in assets/). Results agree with
// the Python path to round-off (tests/test_fast_loop.py). Nothing is owned here: every state
// and parameter array is a numpy buffer of the env or its controllers, read and written in
// place, so the Python objects always show the current state and either path can run any
// tick. ProxSuite stays in Python: on the few ticks where a joint bound binds, the CLIK
// calls back into its controller's own ``solve_qp``.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include "pinocchio/algorithm/crba.hpp"
#include "pinocchio/algorithm/frames.hpp"
#include "pinocchio/algorithm/jacobian.hpp"
#include "pinocchio/algorithm/rnea.hpp"
#include "pinocchio/multibody.hpp"
#include "pinocchio/spatial.hpp"

namespace py = pybind11;
namespace pin = pinocchio;

using Vec = Eigen::VectorXd;
using Mat = Eigen::MatrixXd;
using Mat6x = Eigen::Matrix<double, 6, Eigen::Dynamic>;
using RowMat3 = Eigen::Matrix<double, 3, 3, Eigen::RowMajor>;
using RowMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

namespace {

constexpr int N_BASE = 3;

// A float64 numpy buffer used in place (never a converted copy).
struct Buffer {
  py::array array;
  double* data = nullptr;
  py::ssize_t size = 0;
  py::ssize_t stride0 = 0, stride1 = 0;  // in elements

  Buffer() = default;
  Buffer(py::array a, py::ssize_t min_size, const char* name) : array(std::move(a)) {
    if (!array.dtype().is(py::dtype::of<double>()))
      throw std::invalid_argument(std::string(name) + ": expected a float64 array");
    if (!array.writeable()) throw std::invalid_argument(std::string(name) + ": array is read-only");
    if (array.size() < min_size)
      throw std::invalid_argument(std::string(name) + ": array too small");
    data = static_cast<double*>(array.mutable_data());
    size = array.size();
    const auto item = static_cast<py::ssize_t>(sizeof(double));
    stride0 = array.ndim() > 0 ? array.strides(0) / item : 1;
    stride1 = array.ndim() > 1 ? array.strides(1) / item : 1;
    if (array.ndim() == 1 && stride0 != 1)
      throw std::invalid_argument(std::string(name) + ": 1-D array must be contiguous");
  }
  double& operator[](py::ssize_t i) { return data[i]; }
  double& at(py::ssize_t i, py::ssize_t j) { return data[i * stride0 + j * stride1]; }
};

std::vector<int> int_list(const py::object& obj) { return obj.cast<std::vector<int>>(); }

Vec vec(const py::object& obj) {
  auto v = obj.cast<std::vector<double>>();
  return Eigen::Map<Vec>(v.data(), static_cast<Eigen::Index>(v.size()));
}

pin::SE3 se3(const py::array_t<double>& rotation, const py::array_t<double>& translation) {
  auto R = rotation.unchecked<2>();
  auto p = translation.unchecked<1>();
  pin::SE3::Matrix3 Rm;
  pin::SE3::Vector3 pv;
  for (int i = 0; i < 3; ++i) {
    pv[i] = p(i);
    for (int j = 0; j < 3; ++j) Rm(i, j) = R(i, j);
  }
  return pin::SE3(Rm, pv);
}

// A copy of a Python Pinocchio model: joints (type, parent, placement), inertias stored as
// they are (not re-summed), armature, gravity and the controlled frame.
pin::Model build_model(const py::dict& spec) {
  pin::Model model;
  for (const auto& item : spec["joints"].cast<py::list>()) {
    auto j = item.cast<py::dict>();
    const auto type = j["type"].cast<std::string>();
    const auto parent = j["parent"].cast<pin::JointIndex>();
    const auto placement = se3(j["rotation"].cast<py::array_t<double>>(),
                               j["translation"].cast<py::array_t<double>>());
    const auto name = j["name"].cast<std::string>();
    pin::JointIndex id;
    if (type == "JointModelPX") id = model.addJoint(parent, pin::JointModelPX(), placement, name);
    else if (type == "JointModelPY") id = model.addJoint(parent, pin::JointModelPY(), placement, name);
    else if (type == "JointModelPZ") id = model.addJoint(parent, pin::JointModelPZ(), placement, name);
    else if (type == "JointModelRX") id = model.addJoint(parent, pin::JointModelRX(), placement, name);
    else if (type == "JointModelRY") id = model.addJoint(parent, pin::JointModelRY(), placement, name);
    else if (type == "JointModelRZ") id = model.addJoint(parent, pin::JointModelRZ(), placement, name);
    else if (type == "JointModelRevoluteUnaligned") {
      Eigen::Vector3d axis = vec(j["axis"]);
      id = model.addJoint(parent, pin::JointModelRevoluteUnaligned(axis), placement, name);
    } else if (type == "JointModelPrismaticUnaligned") {
      Eigen::Vector3d axis = vec(j["axis"]);
      id = model.addJoint(parent, pin::JointModelPrismaticUnaligned(axis), placement, name);
    } else {
      throw std::invalid_argument("fast loop: unsupported Pinocchio joint type " + type);
    }
    Eigen::Vector3d lever = vec(j["lever"]);
    auto I = j["inertia"].cast<py::array_t<double>>().unchecked<2>();
    pin::Symmetric3 sym(I(0, 0), I(1, 0), I(1, 1), I(2, 0), I(2, 1), I(2, 2));
    model.inertias[id] = pin::Inertia(j["mass"].cast<double>(), lever, sym);
  }
  model.armature = vec(spec["armature"]);
  model.gravity.linear(vec(spec["gravity"]));
  const auto ee_parent = spec["ee_parent"].cast<pin::JointIndex>();
  const auto ee_placement = se3(spec["ee_rotation"].cast<py::array_t<double>>(),
                                spec["ee_translation"].cast<py::array_t<double>>());
  model.addFrame(pin::Frame("controlled_point", ee_parent, 0, ee_placement, pin::OP_FRAME));
  return model;
}

// Upper Cholesky of an SPD matrix; regularised once (trace-relative) if it fails, as
// controllers/wbc/impedance.py's _cholesky does.
template <typename Matrix>
bool cholesky(Eigen::LLT<Matrix, Eigen::Upper>& llt, const Matrix& A, double damping) {
  llt.compute(A);
  if (llt.info() == Eigen::Success) return true;
  const double reg = damping * std::max(A.trace() / static_cast<double>(A.rows()), 1e-12);
  llt.compute(A + reg * Matrix::Identity(A.rows(), A.cols()));
  return llt.info() == Eigen::Success;
}

using Mat6 = Eigen::Matrix<double, 6, 6>;
using Vec6 = Eigen::Matrix<double, 6, 1>;

struct Robot {
  int kind = 0;  // 0: MOCA (torque), 1: Kairos (position servos)
  std::string name;
  pin::Model model;
  pin::Data data;
  pin::FrameIndex ee = 0;
  int nv = 0, na = 0;
  std::vector<int> qpos_idx, qvel_idx, ctrl_base, ctrl_arm;
  int row = 0;  // this robot's row in the env's x_d / R_d / twist_d / v_d arrays
  Vec q, v;
  Mat6x J;
  Eigen::Matrix<double, 6, 1> e, twist;
  Eigen::Vector3d p;
  Eigen::Matrix3d R;
  // Wrist F/T: sensor site, first sensordata entry, hand weight, the env's tare buffer.
  int ft_site = -1, ft_adr = -1;
  Eigen::Vector3d hand_weight = Eigen::Vector3d::Zero();
  Buffer f_tare;
  double wbc_seconds = 0.0;  // time spent in this robot's controller (when profiling)
  // The env's RobotState arrays (filled by read_states).
  Buffer s_q, s_v, s_p, s_R, s_twist, s_J, s_M, s_nle, s_g;

  // MOCA parameters and state.
  Vec K_d, D_d, m_b_inv, m_b, q_0, nK_0, nD_0, h_inv, tau_max, zoh_a, zoh_b;
  bool h_identity = true;
  double reg = 1e-6;
  int comp_mode = 3;
  Buffer v_b, F_out, tau_0_out, q_0_buf;
  py::array_t<long long> saturated_count;  // the env's per-robot saturation counters
  Mat A, M_a, MG, G;
  Vec tau_0, tau_c, tau_a, dq;
  Eigen::Matrix<double, 6, 1> F, y;
  Eigen::LLT<Mat, Eigen::Upper> llt_a;
  Eigen::LLT<Mat6, Eigen::Upper> llt_task, llt_m;
  Mat6 JA;

  // Kairos parameters and state.
  Vec nK_eff, w_1, w_2, ns_gain, v_max, q_min_dt, q_max_dt;
  double inv_dt = 1.0, k_min = 0.1, k_0 = 2.0, w_0 = 0.02;
  bool guard_bounds = false, ns_active = true, shortcut = true;
  Buffer q_cmd, H_buf, g_buf, lb_buf, ub_buf;
  py::object solve_qp;  // the controller's own ProxQP path, called when a bound binds
  Mat H, w1J;
  Vec g, lb, ub, qdot, qdot_0, x, rhs;
  Eigen::LLT<Mat, Eigen::Upper> llt_p;
};

struct PathTable {
  std::vector<double> t0, T, start, disp;  // start, disp: (n, 3) row-major
  std::vector<char> moving;
};

class FastLoop {
 public:
  FastLoop(std::uintptr_t mj_step, std::uintptr_t model, std::uintptr_t data, py::array qpos,
           py::array qvel, py::array ctrl, double physics_dt)
      : mj_step_(reinterpret_cast<void (*)(const void*, void*)>(mj_step)),
        m_(reinterpret_cast<const void*>(model)),
        d_(reinterpret_cast<void*>(data)),
        qpos_(qpos, 1, "qpos"),
        qvel_(qvel, 1, "qvel"),
        ctrl_(ctrl, 1, "ctrl"),
        dt_(physics_dt) {
    if (!(physics_dt > 0)) throw std::invalid_argument("physics_dt must be > 0");
  }

  void set_references(py::array x_d, py::array R_d, py::array twist_d, py::array v_d) {
    x_d_ = Buffer(x_d, 3, "x_d");
    R_d_ = Buffer(R_d, 9, "R_d");
    twist_d_ = Buffer(twist_d, 6, "twist_d");
    v_d_ = Buffer(v_d, 3, "v_d");
  }

  void add_robot(const std::string& kind, const std::string& name, const py::dict& model_spec,
                 const py::dict& io, const py::dict& params, const py::dict& state) {
    Robot r;
    r.kind = kind == "moca" ? 0 : (kind == "kairos" ? 1 : -1);
    if (r.kind < 0) throw std::invalid_argument("fast loop: unknown controller kind " + kind);
    r.name = name;
    r.model = build_model(model_spec);
    r.data = pin::Data(r.model);
    r.ee = static_cast<pin::FrameIndex>(r.model.nframes - 1);
    r.nv = r.model.nv;
    r.na = r.nv - N_BASE;
    r.qpos_idx = int_list(io["qpos_idx"]);
    r.qvel_idx = int_list(io["qvel_idx"]);
    r.ctrl_base = int_list(io["ctrl_base_idx"]);
    r.ctrl_arm = int_list(io["ctrl_arm_idx"]);
    r.row = io["row"].cast<int>();
    r.ft_site = io["ft_site"].cast<int>();
    r.ft_adr = io["ft_adr"].cast<int>();
    r.hand_weight = vec(io["hand_weight_world"]);
    r.f_tare = Buffer(io["f_tare_world"], 3, "f_tare_world");
    if (static_cast<int>(r.qpos_idx.size()) != r.nv || static_cast<int>(r.ctrl_arm.size()) != r.na)
      throw std::invalid_argument("fast loop: index lists do not match the model");
    const int nv = r.nv;
    r.q = Vec::Zero(nv);
    r.v = Vec::Zero(nv);
    r.J = Mat6x::Zero(6, nv);
    r.s_q = Buffer(state["q"], nv, "state.q");
    r.s_v = Buffer(state["v"], nv, "state.v");
    r.s_p = Buffer(state["p_world_ee"], 3, "state.p_world_ee");
    r.s_R = Buffer(state["R_world_ee"], 9, "state.R_world_ee");
    r.s_twist = Buffer(state["twist_ee_world"], 6, "state.twist_ee_world");
    r.s_J = Buffer(state["J_ee_world"], 6 * nv, "state.J_ee_world");
    r.s_M = Buffer(state["M"], nv * nv, "state.M");
    r.s_nle = Buffer(state["nle"], nv, "state.nle");
    r.s_g = Buffer(state["g"], nv, "state.g");
    if (r.kind == 0) {
      r.K_d = vec(params["K_d"]);
      r.D_d = vec(params["D_d"]);
      r.m_b = vec(params["m_b"]);
      r.m_b_inv = vec(params["m_b_inv"]);
      r.q_0 = Vec::Zero(nv);
      r.nK_0 = vec(params["nK_0"]);
      r.nD_0 = vec(params["nD_0"]);
      r.h_inv = vec(params["h_inv"]);
      r.h_identity = params["h_identity"].cast<bool>();
      r.reg = params["reg"].cast<double>();
      r.comp_mode = params["comp_mode"].cast<int>();
      r.tau_max = vec(params["tau_max"]);
      r.zoh_a = vec(params["zoh_a"]);
      r.zoh_b = vec(params["zoh_b"]);
      r.v_b = Buffer(params["v_b"], 3, "v_b");
      r.F_out = Buffer(params["F"], 6, "F");
      r.tau_0_out = Buffer(params["tau_0"], nv, "tau_0");
      r.q_0_buf = Buffer(params["q_0"], nv, "q_0");
      r.saturated_count = params["saturated"].cast<py::array_t<long long>>();
      r.A = Mat::Zero(nv, 6);
      r.MG = Mat::Zero(nv, 6);
      r.G = Mat::Zero(nv, 6);
      r.M_a = Mat::Zero(r.na, r.na);
      r.tau_0 = Vec::Zero(nv);
      r.tau_c = Vec::Zero(nv);
      r.tau_a = Vec::Zero(r.na);
      r.dq = Vec::Zero(nv);
    } else {
      r.nK_eff = vec(params["nK_eff"]);
      r.w_1 = vec(params["w_1"]);
      r.w_2 = vec(params["w_2"]);
      r.ns_gain = vec(params["ns_gain"]);
      r.ns_active = params["ns_active"].cast<bool>();
      r.shortcut = params["qp_shortcut"].cast<bool>();
      r.v_max = vec(params["v_max"]);
      r.q_min_dt = vec(params["q_min_dt"]);
      r.q_max_dt = vec(params["q_max_dt"]);
      r.inv_dt = params["inv_dt"].cast<double>();
      r.guard_bounds = params["guard_bounds"].cast<bool>();
      r.k_min = params["damping_min"].cast<double>();
      r.k_0 = params["damping_max"].cast<double>();
      r.w_0 = params["manipulability_threshold"].cast<double>();
      r.q_0 = vec(params["q_0"]);
      r.q_cmd = Buffer(params["q_cmd"], nv, "q_cmd");
      r.H_buf = Buffer(params["H"], nv * nv, "H");
      r.g_buf = Buffer(params["g"], nv, "g");
      r.lb_buf = Buffer(params["lb"], nv, "lb");
      r.ub_buf = Buffer(params["ub"], nv, "ub");
      r.solve_qp = params["solve_qp"];
      r.H = Mat::Zero(nv, nv);
      r.w1J = Mat::Zero(6, nv);
      r.g = Vec::Zero(nv);
      r.lb = Vec::Zero(nv);
      r.ub = Vec::Zero(nv);
      r.qdot = Vec::Zero(nv);
      r.qdot_0 = Vec::Zero(nv);
      r.x = Vec::Zero(nv);
      r.rhs = Vec::Zero(nv);
    }
    robots_.push_back(std::move(r));
  }

  void set_human(py::object torso_act, py::array torso0, py::array lead, py::object vh_idx,
                 py::array vh_weights) {
    torso_act_ = int_list(torso_act);
    auto t0 = torso0.cast<py::array_t<double>>();
    auto ld = lead.cast<py::array_t<double>>();
    for (int a = 0; a < 3; ++a) {
      torso0_[a] = t0.at(a);
      lead_[a] = ld.at(a);
    }
    vh_idx_ = int_list(vh_idx);
    auto w = vh_weights.cast<py::array_t<double>>();
    vh_w_.assign(w.data(), w.data() + w.size());
    if (vh_idx_.size() != 3 * vh_w_.size())
      throw std::invalid_argument("fast loop: v_h index and weight sizes differ");
  }

  void set_path(py::object t0, py::object T, py::object moving, py::object start, py::object disp) {
    path_.t0 = t0.cast<std::vector<double>>();
    path_.T = T.cast<std::vector<double>>();
    auto mv = moving.cast<std::vector<bool>>();
    path_.moving.assign(mv.begin(), mv.end());
    path_.start = start.cast<std::vector<double>>();
    path_.disp = disp.cast<std::vector<double>>();
    const size_t n = path_.t0.size();
    if (n == 0 || path_.T.size() != n || path_.moving.size() != n || path_.start.size() != 3 * n ||
        path_.disp.size() != 3 * n)
      throw std::invalid_argument("fast loop: inconsistent path table");
  }

  // The WBC of every robot for one tick (no physics step): what env._control_tick does.
  void control_tick() {
    for (auto& r : robots_) {
      const auto t0 = profile_ ? Clock::now() : Clock::time_point();
      for (int a = 0; a < 3; ++a) twist_d_[6 * r.row + a] = v_d_[3 * r.row + a];
      if (r.kind == 0) moca_tick(r);
      else kairos_tick(r);
      if (profile_) r.wbc_seconds += seconds_since(t0);
    }
  }

  // Where the inner loop's time goes: on between timings() calls, which return and reset the
  // totals [s]. Off by default (the clock reads cost ~0.1 us per tick).
  void set_profiling(bool on) { profile_ = on; }

  py::dict timings() {
    py::dict out;
    out["ticks"] = ticks_;
    out["physics"] = t_physics_;
    out["human"] = t_human_;
    out["loop_other"] = t_other_;
    py::dict wbc;
    for (auto& r : robots_) {
      wbc[py::str(r.name)] = r.wbc_seconds;
      r.wbc_seconds = 0.0;
    }
    out["wbc"] = wbc;
    ticks_ = 0;
    t_physics_ = t_human_ = t_other_ = 0.0;
    return out;
  }

  void set_sensors(py::array site_xpos, py::array site_xmat, py::array sensordata,
                   py::array actuator_force, py::object eff_site, py::object eff_act, py::array hold,
                   py::array p_h, py::array v_h, py::array f_human, py::array f_regions,
                   py::array f_regions_total, py::array f_ee) {
    site_xpos_ = Buffer(site_xpos, 3, "site_xpos");
    site_xmat_ = Buffer(site_xmat, 9, "site_xmat");
    sensordata_ = Buffer(sensordata, 3, "sensordata");
    actuator_force_ = Buffer(actuator_force, 1, "actuator_force");
    eff_site_ = int_list(eff_site);
    eff_act_ = int_list(eff_act);
    const auto n_eff = static_cast<py::ssize_t>(eff_site_.size());
    if (n_eff == 0 || static_cast<py::ssize_t>(eff_act_.size()) != 3 * n_eff)
      throw std::invalid_argument("fast loop: attachment sites and actuators differ in number");
    hold_ = Buffer(hold, 3 * n_eff, "hold");
    p_h_ = Buffer(p_h, 3, "p_h");
    v_h_ = Buffer(v_h, 3, "v_h");
    f_human_ = Buffer(f_human, 3, "f_human");
    f_regions_ = Buffer(f_regions, n_eff, "f_regions");
    f_regions_total_ = Buffer(f_regions_total, n_eff, "f_regions_total");
    f_ee_ = Buffer(f_ee, 3 * static_cast<py::ssize_t>(robots_.size()), "f_ee");
  }

  // What env._read_human and RobotIO.wrist_force read, in one call: the human's mean
  // attachment position and velocity, its effort (total and per region, with and without the
  // held load), and every robot's tared wrist force in the world frame.
  void read_sensors() {
    const size_t n_eff = eff_site_.size();
    double f_tot[3] = {0, 0, 0}, pos[3] = {0, 0, 0};
    for (size_t e = 0; e < n_eff; ++e) {
      double sq = 0.0, sq_total = 0.0;
      for (int a = 0; a < 3; ++a) {
        pos[a] += site_xpos_[3 * eff_site_[e] + a];
        const double f = actuator_force_[eff_act_[3 * e + a]] - hold_[3 * e + a];
        f_tot[a] += f;
        sq += f * f;
        const double total = f + hold_[3 * e + a];
        sq_total += total * total;
      }
      f_regions_[e] = std::sqrt(sq);
      f_regions_total_[e] = std::sqrt(sq_total);
    }
    for (int a = 0; a < 3; ++a) {
      p_h_[a] = pos[a] / static_cast<double>(n_eff);
      f_human_[a] = f_tot[a];
    }
    true_v_h(v_h_.data);
    for (auto& r : robots_) {
      // MuJoCo's force sensor gives, in the site frame, the force the hand transmits to the
      // flange; the object's force on the hand is the hand's weight minus it (world frame).
      const double* R = &site_xmat_[9 * r.ft_site];
      const double* f = &sensordata_[r.ft_adr];
      for (int a = 0; a < 3; ++a) {
        const double rf = R[3 * a] * f[0] + R[3 * a + 1] * f[1] + R[3 * a + 2] * f[2];
        f_ee_[3 * r.row + a] = (r.hand_weight[a] - rf) - r.f_tare[a];
      }
    }
  }

  // n physics ticks from time t: human targets, x_d += v_d dt and the WBCs (twist mode),
  // mj_step, then the true v_h of the tick into v_h_out (n, 3) and its time into times_out.
  double run(int n, double t, bool twist_mode, py::array times_out, py::array v_h_out) {
    Buffer times(times_out, n, "times_out"), vh(v_h_out, 3 * static_cast<py::ssize_t>(n), "v_h_out");
    const size_t n_rob = robots_.size();
    for (int k = 0; k < n; ++k) {
      auto t0 = profile_ ? Clock::now() : Clock::time_point();
      human_targets(t);
      if (profile_) t_human_ += seconds_since(t0);
      if (twist_mode) {
        for (size_t i = 0; i < n_rob; ++i) {
          const int row = robots_[i].row;
          for (int a = 0; a < 3; ++a) x_d_[3 * row + a] += v_d_[3 * row + a] * dt_;
        }
        control_tick();
      }
      if (profile_) t0 = Clock::now();
      mj_step_(m_, d_);
      if (profile_) t_physics_ += seconds_since(t0);
      if (profile_) t0 = Clock::now();
      t += dt_;
      times[k] = t;
      true_v_h(&vh[3 * k]);
      if (profile_) t_other_ += seconds_since(t0);
    }
    ticks_ += n;
    return t;
  }

  // Fill each robot's Python RobotState with one Pinocchio pass (as RobotIO.read_state).
  void read_states() {
    for (auto& r : robots_) {
      full_state(r, true);
      for (int i = 0; i < r.nv; ++i) {
        r.s_q[i] = r.q[i];
        r.s_v[i] = r.v[i];
        r.s_nle[i] = r.data.nle[i];
        r.s_g[i] = r.data.g[i];
        for (int j = 0; j < r.nv; ++j) r.s_M.at(i, j) = r.data.M(i, j);
      }
      for (int a = 0; a < 3; ++a) {
        r.s_p[a] = r.p[a];
        for (int b = 0; b < 3; ++b) r.s_R.at(a, b) = r.R(a, b);
      }
      for (int a = 0; a < 6; ++a) {
        r.s_twist[a] = r.twist[a];
        for (int j = 0; j < r.nv; ++j) r.s_J.at(a, j) = r.J(a, j);
      }
    }
  }

  int n_robots() const { return static_cast<int>(robots_.size()); }

 private:
  void read_joints(Robot& r) {
    for (int i = 0; i < r.nv; ++i) {
      r.q[i] = qpos_[r.qpos_idx[i]];
      r.v[i] = qvel_[r.qvel_idx[i]];
    }
  }

  void frame_terms(Robot& r) {
    pin::updateFramePlacement(r.model, r.data, r.ee);
    const auto& f = r.data.oMf[r.ee];
    r.p = f.translation();
    r.R = f.rotation();
    r.J.setZero();
    pin::getFrameJacobian(r.model, r.data, r.ee, pin::LOCAL_WORLD_ALIGNED, r.J);
  }

  // q, v from MuJoCo, then M, nle (and g if asked), the joint Jacobians and the frame terms:
  // the RobotState of controllers/robot_model.py. Python takes them all from computeAllTerms;
  // here the three dedicated passes (same M bit for bit, nle and g to ~1e-14) cost half as
  // much, as computeAllTerms also computes centroidal and energy terms nobody reads.
  void full_state(Robot& r, bool with_gravity) {
    read_joints(r);
    pin::crba(r.model, r.data, r.q, pin::Convention::WORLD);
    r.data.M.triangularView<Eigen::StrictlyLower>() =
        r.data.M.transpose().triangularView<Eigen::StrictlyLower>();
    pin::nonLinearEffects(r.model, r.data, r.q, r.v);
    if (with_gravity) pin::computeGeneralizedGravity(r.model, r.data, r.q);
    pin::computeJointJacobians(r.model, r.data, r.q);
    frame_terms(r);
    r.twist.noalias() = r.J * r.v;
  }

  // e = [p_d - p; log3(R_d R^T)] (controllers/wbc/reference.py).
  void pose_error(Robot& r, const Eigen::Vector3d& p, const Eigen::Matrix3d& R) {
    Eigen::Map<const RowMat3> R_d(&R_d_[9 * r.row]);
    for (int a = 0; a < 3; ++a) r.e[a] = x_d_[3 * r.row + a] - p[a];
    const Eigen::Matrix3d Rerr = R_d * R.transpose();
    r.e.tail<3>() = pin::log3(Rerr);
  }

  void moca_tick(Robot& r) {
    full_state(r, r.comp_mode != 3);  // g only where the compensation uses it
    const int nv = r.nv, na = r.na;
    pose_error(r, r.p, r.R);
    // F = D_d (xdot_d - xdot) + K_d (x_d - x)
    for (int a = 0; a < 6; ++a)
      r.F[a] = (twist_d_[6 * r.row + a] - r.twist[a]) * r.D_d[a] + r.e[a] * r.K_d[a];
    // tau_0 = -D_0 qdot - K_0 (q - q_0)
    Buffer& q_0 = r.q_0_buf;  // its base rows are reset with the episode
    for (int i = 0; i < nv; ++i) r.tau_0[i] = r.nD_0[i] * r.v[i] + (r.q[i] - q_0[i]) * r.nK_0[i];
    // A = M^-1 J^T, M = blockdiag(M_b, M_a)
    for (int i = 0; i < N_BASE; ++i)
      for (int a = 0; a < 6; ++a) r.A(i, a) = r.J(a, i) * r.m_b_inv[i];
    r.M_a = r.data.M.bottomRightCorner(na, na);
    if (!cholesky(r.llt_a, r.M_a, r.reg)) fail(r, "arm inertia M_a is not positive definite");
    auto A_arm = r.A.bottomRows(na);
    A_arm = r.J.rightCols(na).transpose();
    r.llt_a.solveInPlace(A_arm);
    if (r.h_identity) {
      // tau_c = tau_0 + J^T (F - (J M^-1 J^T)^-1 A^T tau_0)
      r.JA.noalias() = r.J * r.A;
      if (!cholesky(r.llt_task, r.JA, r.reg)) fail(r, "J M^-1 J^T is not positive definite");
      r.y.noalias() = r.A.transpose() * r.tau_0;
      r.llt_task.solveInPlace(r.y);
      r.y = r.F - r.y;
      r.tau_c.noalias() = r.J.transpose() * r.y;
    } else {
      r.G = r.h_inv.asDiagonal() * r.A;
      for (int i = 0; i < N_BASE; ++i) r.MG.row(i) = r.G.row(i) * r.m_b[i];
      r.MG.bottomRows(na).noalias() = r.M_a * r.G.bottomRows(na);
      const Mat C = r.h_inv.asDiagonal() * r.MG;
      const Mat6 AtC = r.A.transpose() * C;
      if (!cholesky(r.llt_task, AtC, r.reg)) fail(r, "J M^-1 W^-1 M^-1 J^T is not positive definite");
      Eigen::Matrix<double, 6, 1> rhs = (r.J * r.A) * r.F;
      rhs -= r.A.transpose() * r.tau_0;
      r.tau_c.noalias() = C * r.llt_task.solve(rhs);
    }
    r.tau_c += r.tau_0;
    // Base admittance, exact zero-order hold; arm torque + compensation, saturated.
    for (int i = 0; i < N_BASE; ++i) {
      r.v_b[i] *= r.zoh_a[i];
      r.v_b[i] += r.zoh_b[i] * r.tau_c[i];
    }
    bool saturated = false;
    for (int j = 0; j < na; ++j) {
      double tau = r.tau_c[N_BASE + j];
      if (r.comp_mode == 3) tau += r.data.nle[N_BASE + j];
      else if (r.comp_mode == 1) tau += r.data.g[N_BASE + j];
      else if (r.comp_mode == 2) {
        tau += r.data.nle[N_BASE + j];
        tau -= r.data.g[N_BASE + j];
      }
      if (std::abs(tau) > r.tau_max[j]) saturated = true;
      r.tau_a[j] = tau;
    }
    if (saturated)
      for (int j = 0; j < na; ++j) r.tau_a[j] = std::max(std::min(r.tau_a[j], r.tau_max[j]), -r.tau_max[j]);
    auto count = r.saturated_count.mutable_unchecked<1>();
    count(r.row) += saturated ? 1 : 0;
    for (int a = 0; a < 6; ++a) r.F_out[a] = r.F[a];
    for (int i = 0; i < nv; ++i) r.tau_0_out[i] = r.tau_0[i];
    for (int i = 0; i < N_BASE; ++i) ctrl_[r.ctrl_base[i]] = r.v_b[i];
    for (int j = 0; j < na; ++j) ctrl_[r.ctrl_arm[j]] = r.tau_a[j];
  }

  void kairos_tick(Robot& r) {
    const int nv = r.nv, na = r.na;
    // Kinematics at the commanded configuration [measured base pose, integrated arm target].
    for (int i = 0; i < N_BASE; ++i) r.q_cmd[i] = qpos_[r.qpos_idx[i]];
    for (int i = 0; i < nv; ++i) r.q[i] = r.q_cmd[i];
    pin::computeJointJacobians(r.model, r.data, r.q);
    frame_terms(r);
    // -u = -(xdot_d + K_eff (x_d - x))
    pose_error(r, r.p, r.R);
    Eigen::Matrix<double, 6, 1> nu;
    for (int a = 0; a < 6; ++a) nu[a] = r.e[a] * r.nK_eff[a] - twist_d_[6 * r.row + a];
    // Damping from the arm's manipulability (Nakamura-Hanafusa law with a floor).
    r.JA.noalias() = r.J.rightCols(na) * r.J.rightCols(na).transpose();  // J_a J_a^T
    r.llt_m.compute(r.JA);
    double w = 0.0;
    if (r.llt_m.info() == Eigen::Success) {
      w = 1.0;  // det(U^T U) = prod(diag(U))^2, so sqrt(det) = |prod(diag(U))|
      const auto& U = r.llt_m.matrixLLT();
      for (int i = 0; i < 6; ++i) w *= U(i, i);
      w = std::abs(w);
    }
    double k = r.k_min;
    if (w < r.w_0) {
      const double s = 1.0 - w / r.w_0;
      k = r.k_min + r.k_0 * s * s;
    }
    // P = J^T W_1 J + k^2 W_2, g = -J^T W_1 u
    r.w1J = r.w_1.asDiagonal() * r.J;
    r.H.noalias() = r.J.transpose() * r.w1J;
    r.H.diagonal() += (k * k) * r.w_2;
    r.g.noalias() = r.w1J.transpose() * nu;
    for (int i = 0; i < nv; ++i) {
      const double qs = r.q_cmd[i] * r.inv_dt;
      double lo = std::max(r.q_min_dt[i] - qs, -r.v_max[i]);
      double hi = std::min(r.q_max_dt[i] - qs, r.v_max[i]);
      if (r.guard_bounds) {
        lo = std::min(lo, r.v_max[i]);
        hi = std::max(hi, -r.v_max[i]);
      }
      r.lb[i] = lo;
      r.ub[i] = hi;
    }
    r.llt_p.compute(r.H);
    if (r.llt_p.info() != Eigen::Success) fail(r, "CLIK Hessian is not positive definite");
    bool inside = false;
    if (r.shortcut) {
      r.x = -r.g;
      r.llt_p.solveInPlace(r.x);
      inside = ((r.x.array() >= r.lb.array()) && (r.x.array() <= r.ub.array())).all();
    }
    if (inside) {
      r.qdot = r.x;
    } else {
      // A bound binds: the controller's own ProxQP (+ polish) on this tick's problem.
      RowMat Hrow = r.H;
      std::copy(Hrow.data(), Hrow.data() + nv * nv, r.H_buf.data);
      for (int i = 0; i < nv; ++i) {
        r.g_buf[i] = r.g[i];
        r.lb_buf[i] = r.lb[i];
        r.ub_buf[i] = r.ub[i];
      }
      auto x = r.solve_qp(k, w).cast<py::array_t<double>>();
      for (int i = 0; i < nv; ++i) r.qdot[i] = x.at(i);
    }
    if (r.ns_active) {
      // N qdot_0 with N = I - J^+ J, J^+ = P^-1 J^T W_1
      for (int i = 0; i < nv; ++i) r.qdot_0[i] = (r.q_0[i] - r.q_cmd[i]) * r.ns_gain[i];
      const Vec6 Jq = r.J * r.qdot_0;
      r.rhs.noalias() = r.w1J.transpose() * Jq;
      r.llt_p.solveInPlace(r.rhs);
      r.qdot_0 -= r.rhs;
      r.qdot += r.qdot_0;
    }
    for (int i = 0; i < nv; ++i) r.qdot[i] = std::max(std::min(r.qdot[i], r.ub[i]), r.lb[i]);
    for (int j = 0; j < na; ++j) r.q_cmd[N_BASE + j] += r.qdot[N_BASE + j] * dt_;
    for (int i = 0; i < N_BASE; ++i) ctrl_[r.ctrl_base[i]] = r.qdot[i];
    for (int j = 0; j < na; ++j) ctrl_[r.ctrl_arm[j]] = r.q_cmd[N_BASE + j];
  }

  [[noreturn]] void fail(const Robot& r, const std::string& what) {
    throw std::runtime_error(r.name + ": " + what + " (non-finite state?)");
  }

  // torso target = torso0 + plan_p(t) + lead * plan_v(t) (cocarry_env/human.py and path.py).
  void human_targets(double t) {
    const auto& P = path_;
    // bisect_right(t0, t) - 1
    const auto it = std::upper_bound(P.t0.begin(), P.t0.end(), t);
    long i = static_cast<long>(it - P.t0.begin()) - 1;
    double tau = 0.0;
    if (i < 0) {
      i = 0;
    } else {
      const double T = P.T[i];
      tau = T <= 0.0 ? 1.0 : (t - P.t0[i]) / T;
      if (tau > 1.0) tau = 1.0;
    }
    const double s = P.moving[i] ? tau * tau * tau * (10.0 + tau * (-15.0 + 6.0 * tau)) : 0.0;
    double ds = 0.0;
    if (P.moving[i]) {
      const double u = tau * (1.0 - tau);
      ds = 30.0 * u * u / P.T[i];
    }
    for (int a = 0; a < 3; ++a) {
      const double pos = P.start[3 * i + a] + s * P.disp[3 * i + a];
      const double vel = ds * P.disp[3 * i + a];
      ctrl_[torso_act_[a]] = (torso0_[a] + pos) + lead_[a] * vel;
    }
  }

  // v_h = weights @ qvel[vh_idx] (torso velocity plus the attachment points' mean motion).
  void true_v_h(double* out) {
    for (int a = 0; a < 3; ++a) {
      double sum = 0.0;
      for (size_t k = 0; k < vh_w_.size(); ++k) sum += vh_w_[k] * qvel_[vh_idx_[3 * k + a]];
      out[a] = sum;
    }
  }

  using Clock = std::chrono::steady_clock;
  static double seconds_since(Clock::time_point t0) {
    return std::chrono::duration<double>(Clock::now() - t0).count();
  }

  bool profile_ = false;
  long long ticks_ = 0;
  double t_physics_ = 0.0, t_human_ = 0.0, t_other_ = 0.0;
  Buffer site_xpos_, site_xmat_, sensordata_, actuator_force_, hold_;
  Buffer p_h_, v_h_, f_human_, f_regions_, f_regions_total_, f_ee_;
  std::vector<int> eff_site_, eff_act_;
  void (*mj_step_)(const void*, void*);
  const void* m_;
  void* d_;
  Buffer qpos_, qvel_, ctrl_;
  double dt_;
  Buffer x_d_, R_d_, twist_d_, v_d_;
  std::vector<Robot> robots_;
  std::vector<int> torso_act_, vh_idx_;
  double torso0_[3] = {0, 0, 0}, lead_[3] = {0, 0, 0};
  std::vector<double> vh_w_;
  PathTable path_;
};

}  // namespace

PYBIND11_MODULE(_fast_loop, m) {
  m.doc() = "Compiled 1 kHz inner loop of CoCarryEnv (see cocarry_env/fast_loop.py).";
  py::class_<FastLoop>(m, "FastLoop")
      .def(py::init<std::uintptr_t, std::uintptr_t, std::uintptr_t, py::array, py::array, py::array,
                    double>())
      .def("set_references", &FastLoop::set_references)
      .def("add_robot", &FastLoop::add_robot)
      .def("set_human", &FastLoop::set_human)
      .def("set_path", &FastLoop::set_path)
      .def("control_tick", &FastLoop::control_tick)
      .def("run", &FastLoop::run)
      .def("read_states", &FastLoop::read_states)
      .def("set_sensors", &FastLoop::set_sensors)
      .def("read_sensors", &FastLoop::read_sensors)
      .def("set_profiling", &FastLoop::set_profiling)
      .def("timings", &FastLoop::timings)
      .def_property_readonly("n_robots", &FastLoop::n_robots);
}
