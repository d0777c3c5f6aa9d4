// The env's 1 kHz inner loop in compiled code: for every physics tick of a policy step, the
// human's leg targets, x_d += v_d dt, each robot's whole-body controller (the C++ laws of
// controllers/wbc/kernels.hpp) and mj_step; plus, once per policy step, the sensing the
// observation needs.
//
// It computes what the Python loop (cocarry_env/loop/reference.py's PythonLoop) computes: same
// formulas in the same order, Pinocchio's C++ algorithms on a model copied joint by joint
// from the Python one (itself built from the MJCF in assets/); tests/test_fast_loop.py
// checks the two loops against each other. The laws' parameters are copied once into their
// typed structs (kernels.hpp); no state is owned here: every state array is a numpy buffer
// of the env or its controllers, read and written in place, so the Python objects always
// show the current state and either loop can run any tick.
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <csetjmp>
#include <cstdint>
#include <cstdio>
#include <exception>
#include <functional>
#include <mutex>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "controllers/wbc/kernels.hpp"
#include "cocarry_env/loop/book_wrist.hpp"
#include "cocarry_env/loop/builtin_policies.hpp"

namespace py = pybind11;
namespace pin = pinocchio;
using cocarry::Mat;
using cocarry::N_BASE;
using cocarry::Vec;

namespace {

// MuJoCo reports a fatal error (an arena overflow, say) through mju_user_error, whose
// default prints and exits the process; the Python bindings intercept it around their own
// calls only. While the loop steps, this handler jumps back to guarded_step(), which turns
// the error into an exception (raised in Python as SimulationError). Only MuJoCo's C frames
// lie between the two, so no C++ destructor is skipped.
// A thread outside guarded_step (no jump target) that meets a MuJoCo error while the handler
// is installed gets the handler that was there before (the bindings'), else an abort with
// the message: never a jump to nowhere.
using ErrorHandler = void (*)(const char*);
thread_local std::jmp_buf* g_mujoco_error_jump = nullptr;
thread_local char g_mujoco_error_message[512];
std::atomic<ErrorHandler> g_outer_error_handler{nullptr};

extern "C" void fast_loop_on_mujoco_error(const char* message) {
  if (g_mujoco_error_jump == nullptr) {
    const ErrorHandler outer = g_outer_error_handler.load();
    if (outer != nullptr && outer != fast_loop_on_mujoco_error) outer(message);
    std::fprintf(stderr, "MuJoCo error outside the fast loop's step: %s\n", message);
    std::abort();
  }
  std::snprintf(g_mujoco_error_message, sizeof g_mujoco_error_message, "%s", message);
  std::longjmp(*g_mujoco_error_jump, 1);
}


// A float64 numpy buffer used in place (never a converted copy). Flat indexing ([]) needs a
// C-contiguous array; a 2-D array of any layout can be read with at(i, j) (strided = true).
struct Buffer {
  py::array array;
  double* data = nullptr;
  py::ssize_t size = 0;
  py::ssize_t stride0 = 0, stride1 = 0;  // in elements

  Buffer() = default;
  Buffer(const py::object& obj, py::ssize_t min_size, const char* name, bool strided = false) {
    // A numpy array itself, never a converted copy (writes to a copy would be lost).
    if (!py::isinstance<py::array>(obj))
      throw std::invalid_argument(std::string(name) + ": expected a numpy array");
    array = py::reinterpret_borrow<py::array>(obj);
    if (!array.dtype().is(py::dtype::of<double>()))
      throw std::invalid_argument(std::string(name) + ": expected a float64 array");
    if (!array.writeable()) throw std::invalid_argument(std::string(name) + ": array is read-only");
    if (array.size() < min_size)
      throw std::invalid_argument(std::string(name) + ": array too small");
    const bool c_contiguous = (array.flags() & py::array::c_style) != 0;
    if (!(strided ? array.ndim() <= 2 : c_contiguous))
      throw std::invalid_argument(std::string(name) + ": array layout not usable in place");
    data = static_cast<double*>(array.mutable_data());
    size = array.size();
    const auto item = static_cast<py::ssize_t>(sizeof(double));
    stride0 = array.ndim() > 0 ? array.strides(0) / item : 1;
    stride1 = array.ndim() > 1 ? array.strides(1) / item : 1;
  }
  double& operator[](py::ssize_t i) { return data[i]; }
  double& at(py::ssize_t i, py::ssize_t j) { return data[i * stride0 + j * stride1]; }
};

std::vector<int> int_list(const py::object& obj) { return obj.cast<std::vector<int>>(); }

Vec vec(const py::object& obj) {
  auto v = obj.cast<std::vector<double>>();
  return Eigen::Map<Vec>(v.data(), static_cast<Eigen::Index>(v.size()));
}

#include "book_mocap.hpp"  // the Book's motion capture (MocapBook) and angular entries (AngularBook)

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

// One channel of a robot's command path (cocarry_env/world/hardware.py's Channel, the same arithmetic
// on the same state buffer): sample-and-hold, delay line, rate limit, first-order low-pass.
// State layout: primed, hold count, ring head, held (n), ring (delay, n), limited (n), out (n).
struct Channel {
  bool on = false;
  int n = 0, hold = 1, delay = 0;
  bool limit = false;
  std::vector<double> rate_step;
  double gain = 1.0;
  Buffer state;
  std::vector<double> x;

  Channel() = default;
  explicit Channel(const py::dict& spec) {
    n = spec["n"].cast<int>();
    hold = spec["hold_ticks"].cast<int>();
    delay = spec["delay_ticks"].cast<int>();
    rate_step = spec["rate_step"].cast<std::vector<double>>();
    gain = spec["gain"].cast<double>();
    if (n < 1 || hold < 1 || delay < 0 || static_cast<int>(rate_step.size()) != n || !(gain > 0.0))
      throw std::invalid_argument("fast loop: malformed hardware channel");
    state = Buffer(spec["state"], 3 + static_cast<py::ssize_t>(n) * (3 + delay), "channel state");
    for (double r : rate_step) limit = limit || std::isfinite(r);
    x.assign(n, 0.0);
    on = true;
  }
  double* held() { return state.data + 3; }
  double* ring() { return state.data + 3 + n; }
  double* limited() { return state.data + 3 + n + n * delay; }
  double* out() { return state.data + 3 + 2 * n + n * delay; }
  bool primed() const { return state.data[0] != 0.0; }

  void prime(const double* u) {
    for (int i = 0; i < n; ++i) {
      held()[i] = u[i];
      for (int k = 0; k < delay; ++k) ring()[k * n + i] = u[i];
      limited()[i] = u[i];
      out()[i] = u[i];
    }
    state.data[0] = 1.0;
    state.data[1] = 0.0;
    state.data[2] = 0.0;
  }

  // One tick with input u (n); returns out (inside the state).
  const double* step(const double* u) {
    if (state.data[0] == 0.0) prime(u);
    const int count = static_cast<int>(state.data[1]);
    if (count == 0)
      for (int i = 0; i < n; ++i) held()[i] = u[i];
    state.data[1] = static_cast<double>((count + 1) % hold);
    for (int i = 0; i < n; ++i) x[i] = held()[i];
    if (delay) {
      const int head = static_cast<int>(state.data[2]);
      double* row = ring() + head * n;
      for (int i = 0; i < n; ++i) {
        const double oldest = row[i];
        row[i] = x[i];
        x[i] = oldest;
      }
      state.data[2] = static_cast<double>((head + 1) % delay);
    }
    double* lim = limited();
    if (limit) {
      for (int i = 0; i < n; ++i) {
        double dx = x[i] - lim[i];
        if (dx > rate_step[i]) dx = rate_step[i];
        else if (dx < -rate_step[i]) dx = -rate_step[i];
        lim[i] += dx;
        x[i] = lim[i];
      }
    } else {
      for (int i = 0; i < n; ++i) lim[i] = x[i];
    }
    double* y = out();
    if (gain == 1.0) {
      for (int i = 0; i < n; ++i) y[i] = x[i];
    } else {
      for (int i = 0; i < n; ++i) {
        x[i] -= y[i];
        x[i] *= gain;
        y[i] += x[i];
      }
    }
    return y;
  }
};

// One robot as the loop sees it: its terms and control law, its slice of MuJoCo's arrays, and
// the Python buffers it reads and writes (kept alive here).
struct Robot {
  int kind = 0;  // 0: MOCA (torque, ImpedanceLaw), 1: Kairos (position servos, ClikLaw)
  cocarry::RobotTerms terms;
  cocarry::ImpedanceLaw impedance;
  cocarry::ClikLaw clik;
  std::vector<int> qpos_idx, qvel_idx, ctrl_base, ctrl_arm;
  int row = 0;  // this robot's row in the env's x_d / R_d / twist_d / v_d arrays
  Vec command;  // base velocities then arm torques or arm targets
  std::vector<double> servo_lead;  // Kairos: kv / kp per arm servo [s] (RobotIO.servo_lead)
  // Wrist F/T: sensor site, first sensordata entry, hand weight, the env's tare buffer.
  int ft_site = -1, ft_adr = -1;
  Eigen::Vector3d hand_weight = Eigen::Vector3d::Zero();
  Buffer f_tare;
  // The command path (cocarry_env/world/hardware.py): v_d, base velocity, arm command, wrist force.
  Channel reference, base, arm, wrist;
  std::vector<double> set_point;  // Kairos's servo set points before the arm channel
  double wbc_seconds = 0.0;  // time spent in this robot's controller (when profiling)
  // The env's RobotState arrays (filled by read_states).
  Buffer s_q, s_v, s_p, s_R, s_twist, s_J, s_M, s_nle, s_g;
  // The controller's numpy buffers the law works in (held: their memory must stay alive),
  // and the env's saturation counters.
  std::vector<Buffer> held;
  py::array_t<long long> saturated_count;
  py::array_t<long long> obstacle_count;  // the controller's ObstaclePoints.count (held)
  py::array qp_counters;  // Kairos: the controller's counters (held)

  double* hold(const py::dict& buffers, const char* key, py::ssize_t size) {
    if (!buffers.contains(key))
      throw std::invalid_argument(std::string("fast loop: buffer ") + key + " missing");
    held.emplace_back(buffers[key], size, key);
    return held.back().data;
  }
};

struct PathTable {
  std::vector<double> t0, T, start, disp;  // start, disp: (n, 3) row-major
  std::vector<char> moving;
  // A sampled plan (cocarry_env/paths/waypoints.py's SampledPath) instead of the segments when
  // non-empty: rows of x, y, z, yaw, vx, vy, vz, yaw rate every sample_dt from t = 0.
  std::vector<double> samples;
  double sample_dt = 0.0;
};

// The torso's yaw joint (scenes whose path turns): its target, and the rotation into the
// world of the attachment points' velocities (v_h) and forces (f_human).
struct Yaw {
  int actuator = -1, qpos = -1, qvel = -1;
  double lead = 0.0;
  std::vector<int> eff_qpos;      // (E, 3) the attachment slides' qpos addresses
  std::vector<double> eff_nominal;  // (E, 3) the attachment bodies' places on the torso [m]
};


#include "book_safety.hpp"

// The batched env's per-step bookkeeping in C++ (cocarry_env/envs/batched.py's compiled path):
// the task's rules of cocarry_env/task/rules.py (TaskRules) for the configurations it takes,
// mirrored function by function under the same names, in CoCarryEnv.step's order:
//   remember_actions   <- TaskRules.remember_actions
//   diverged           <- TaskRules.diverged
//   observation_row    <- TaskRules.observation_row
//   clip_observations  <- TaskRules.clip_observations
//   object_dropped     <- TaskRules.object_dropped
//   episode_end        <- TaskRules.episode_end (as a code: 0 running, 1 truncated, 2, 3)
//   reward_parts       <- TaskRules.reward_parts
//   angular_row        <- TaskRules.angular_row (AngularBook, action_mode="twist_angular")
// with, after the drop test, the human safety monitor and its protective stop (code 4; v_d held
// at zero: CoCarryEnv.judge_step) and, with infos on, the step infos (book_safety.hpp's
// SafetyBook and InfoBook), and the sensing models they read: the motion capture, whole
// (MocapBook in book_mocap.hpp: sampling on the grid t0 + k / rate, the velocity and yaw-rate
// noise, dropouts and freezes, the latency's ring buffer, from the draws and fault windows
// Python takes from the copy's own streams at the reset), the wrist sensor with its faults
// (book_wrist.hpp's WristBook: sensing/wrist.py's WristSensor.measure, its draws taken by
// Python at the reset), the start offsets turned with the torso's yaw joint (book_wrist.hpp's
// TurnBook: ObservationWriter.turned_offsets) and each robot's laser scanner (book_lidar.hpp:
// sensing/lidar.py's scan with mj_multiRay, its points to the base avoidance, its ranges into
// the rows). Python fills it at every reset (set_book, from TaskRules.compiled_book and
// ObservationWriter's compiled_book and compiled_lidar, the safety monitor's and the infos'
// compiled_book); tests/test_vector.py, tests/test_vector_mocap.py, tests/test_vector_wrist.py,
// tests/test_vector_lidar.py and tests/test_vector_infos.py check the episodes against
// CoCarryEnv's.
#include "book_lidar.hpp"

struct Book {
  bool on = false;
  MocapBook mocap;  // MotionCapture
  AngularBook angular;  // the angular extension's entries (off in twist mode)
  // Observation layout (controllers/observation.py's OBS_SLICES starts) and bounds.
  int obs_dim = 0, s_f = 0, s_vh = 0, s_off = 0, s_vee = 0, s_prev = 0, s_age = 0;
  std::vector<double> low, high, offset0;  // offset0: (n_robots, 3)
  cocarry_book::WristBook wrist;  // the wrist sensors (their range, faults, counts)
  cocarry_book::TurnBook turn;  // the offsets turned with the torso's yaw joint
  double max_age = 0.0, obj_z0 = 0.0, drop_height = 0.0, episode_len = 0.0;
  double w_align = 0.0, w_force = 0.0, w_smooth = 0.0;
  // MuJoCo's divergence warning counters (a strided int32 view) and their values at reset.
  py::array warnings;
  std::vector<int> warning_index, warning_base;
  Buffer qacc, xpos, v_d_prev;
  int obj_body = 0;
  py::array_t<long long> obs_clipped;
  Lidar lidar;  // off without EnvConfig.lidar
  SafetyBook safety;  // book_safety.hpp
  InfoBook infos;
};

class FastLoop {
 public:
  FastLoop(std::uintptr_t mj_step, std::uintptr_t error_handler_slot, std::uintptr_t model,
           std::uintptr_t data, py::object qpos, py::object qvel, py::object ctrl, double physics_dt)
      : mj_step_(reinterpret_cast<void (*)(const void*, void*)>(mj_step)),
        error_slot_(reinterpret_cast<ErrorHandler*>(error_handler_slot)),
        m_(reinterpret_cast<const void*>(model)),
        d_(reinterpret_cast<void*>(data)),
        qpos_(qpos, 1, "qpos"),
        qvel_(qvel, 1, "qvel"),
        ctrl_(ctrl, 1, "ctrl"),
        dt_(physics_dt) {
    if (!(physics_dt > 0)) throw std::invalid_argument("physics_dt must be > 0");
  }

  void set_references(py::object x_d, py::object R_d, py::object twist_d, py::object v_d) {
    x_d_ = Buffer(x_d, 3, "x_d");
    R_d_ = Buffer(R_d, 9, "R_d");
    twist_d_ = Buffer(twist_d, 6, "twist_d");
    v_d_ = Buffer(v_d, 3, "v_d");
  }

  // The ACI's angular extension (opt-in; call after set_sensors): every twist-mode tick then
  // also integrates R_d with omega_d (n, 3) and writes the human's yaw rate into yaw_out,
  // yaw_line holding the attachment line of the last tick (PythonLoop.run with
  // LoopParts.angular; controllers/aci_rotation.py).
  void set_rotation(py::object omega_d, py::object yaw_out, py::object yaw_line) {
    if (eff_site_.size() < 2)
      throw std::invalid_argument("fast loop: the yaw rate needs two attachment points (set_sensors first)");
    omega_d_ = Buffer(omega_d, v_d_.size, "omega_d");
    yaw_out_ = Buffer(yaw_out, 1, "yaw_out");
    yaw_line_ = Buffer(yaw_line, 2, "yaw_line");
    angular_ = true;
  }

  // MOCA: its Pinocchio model, MuJoCo indices, the law's typed parameters, the controller's
  // state buffers (v_b, F, tau_0, q_0_base) and the env's saturation counters.
  void add_moca(const std::string& name, const py::dict& model_spec, const py::dict& io,
                cocarry::ImpedanceParams params, const py::dict& buffers, const py::dict& state) {
    Robot r = make_robot(0, name, model_spec, io, state);
    const int nv = r.terms.nv;
    check_dt(params.dt, name);
    auto& law = r.impedance;
    law.init(std::move(params), nv);
    law.v_b = r.hold(buffers, "v_b", N_BASE);
    law.F_out = r.hold(buffers, "F", 6);
    law.tau_0_out = r.hold(buffers, "tau_0", nv);
    law.q_0_base = r.hold(buffers, "q_0_base", N_BASE);
    law.f_tare = r.hold(buffers, "f_tare", 3);
    py::object counts_obj = buffers["saturated"];
    if (!py::isinstance<py::array>(counts_obj))
      throw std::invalid_argument("saturated: expected the env's int64 counters, one per robot");
    py::array counts = counts_obj;
    if (!counts.dtype().is(py::dtype::of<long long>()) || counts.ndim() != 1 || counts.size() <= r.row)
      throw std::invalid_argument("saturated: expected the env's int64 counters, one per robot");
    r.saturated_count = counts;
    robots_.push_back(std::move(r));
  }

  // Kairos: as add_moca, with the CLIK's buffers (q_cmd, the QP's H, g, lb, ub, its counters)
  // and its ProxQP callback solve_qp(damping, manipulability) -> qdot, for ticks where a bound
  // binds (unless the law's exact_qp solves those itself, without the GIL).
  void add_kairos(const std::string& name, const py::dict& model_spec, const py::dict& io,
                  cocarry::ClikParams params, const py::dict& buffers, py::object solve_qp,
                  const py::dict& state) {
    Robot r = make_robot(1, name, model_spec, io, state);
    const int nv = r.terms.nv;
    check_dt(params.dt, name);
    auto& law = r.clik;
    law.init(std::move(params), nv);
    law.q_cmd = r.hold(buffers, "q_cmd", nv);
    law.H_out = r.hold(buffers, "H", nv * nv);
    law.g_out = r.hold(buffers, "g", nv);
    law.lb_out = r.hold(buffers, "lb", nv);
    law.ub_out = r.hold(buffers, "ub", nv);
    py::object counters_obj = buffers["counters"];  // qp_calls, solver_failures, damper_ticks
    if (!py::isinstance<py::array>(counters_obj))
      throw std::invalid_argument("counters: expected the controller's int64 counters, (3,)");
    py::array counters = counters_obj;
    if (!counters.dtype().is(py::dtype::of<long long>()) || counters.ndim() != 1 || counters.size() != 3 ||
        !(counters.flags() & py::array::c_style))
      throw std::invalid_argument("counters: expected the controller's int64 counters, (3,)");
    r.qp_counters = counters;
    law.counters = static_cast<long long*>(counters.mutable_data());
    r.servo_lead = io["servo_lead"].cast<std::vector<double>>();
    if (static_cast<int>(r.servo_lead.size()) != r.terms.na)
      throw std::invalid_argument("fast loop: servo_lead must have one entry per arm joint");
    law.solve_qp = [solve_qp, nv](double damping, double manipulability, double* x) {
      py::gil_scoped_acquire gil;  // BatchStepper's worker threads run without the GIL
      auto answer = solve_qp(damping, manipulability).cast<py::array_t<double>>();
      if (answer.size() != nv) throw std::runtime_error("solve_qp returned the wrong size");
      for (int i = 0; i < nv; ++i) x[i] = answer.at(i);
    };
    robots_.push_back(std::move(r));
  }

  // Base obstacle avoidance for the robot added last: the dampers' typed parameters and the
  // controller's obstacle points (buffers "obstacles" (capacity, 2), "n_obstacles" int64 (1,));
  // Kairos also its damper rows ("damper_A", "damper_b") and the callback
  // solve_dampers(damping, manipulability, m) -> qdot (its solve_dampers_in_buffers).
  void set_avoidance(cocarry::AvoidanceParams params, const py::dict& buffers, py::object solve_dampers) {
    if (robots_.empty()) throw std::invalid_argument("fast loop: set_avoidance before adding a robot");
    Robot& r = robots_.back();
    py::object count_obj = buffers["n_obstacles"];
    if (!py::isinstance<py::array>(count_obj))
      throw std::invalid_argument("n_obstacles: expected the controller's int64 count, (1,)");
    py::array count = count_obj;
    if (!count.dtype().is(py::dtype::of<long long>()) || count.ndim() != 1 || count.size() != 1)
      throw std::invalid_argument("n_obstacles: expected the controller's int64 count, (1,)");
    r.obstacle_count = count;
    r.held.emplace_back(buffers["obstacles"], 0, "obstacles");
    const Buffer& points = r.held.back();
    if (points.array.ndim() != 2 || points.array.shape(1) != 2)
      throw std::invalid_argument("obstacles: expected the controller's (capacity, 2) points");
    const long long capacity = points.array.shape(0);
    cocarry::Avoidance& avoid = r.kind == 0 ? r.impedance.avoid : r.clik.avoid;
    avoid.init(std::move(params), capacity);
    avoid.points = points.data;
    avoid.count = r.obstacle_count.data();
    if (r.kind == 1) {
      const int nv = r.terms.nv;
      r.clik.damper_A = r.hold(buffers, "damper_A", 3 * capacity);
      r.clik.damper_b = r.hold(buffers, "damper_b", capacity);
      if (solve_dampers.is_none()) throw std::invalid_argument("fast loop: Kairos's avoidance needs solve_dampers");
      r.clik.solve_dampers = [solve_dampers, nv](double damping, double manipulability, int m, double* x) {
        py::gil_scoped_acquire gil;  // BatchStepper's worker threads run without the GIL
        auto answer = solve_dampers(damping, manipulability, m).cast<py::array_t<double>>();
        if (answer.size() != nv) throw std::runtime_error("solve_dampers returned the wrong size");
        for (int i = 0; i < nv; ++i) x[i] = answer.at(i);
      };
    }
  }

  void set_human(py::object torso_act, py::array torso0, py::array lead, py::object vh_idx,
                 py::array vh_weights) {
    torso_act_ = int_list(torso_act);
    if (torso_act_.size() != 3) throw std::invalid_argument("fast loop: the torso has 3 actuators");
    check_indices(torso_act_, ctrl_.size, "torso actuators");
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
    check_indices(vh_idx_, qvel_.size, "v_h qvel indices");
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
    path_.samples.clear();
  }

  // Follow a sampled plan: (n, 8) rows, n >= 2, every sample_dt [s] from t = 0.
  void set_plan_samples(double sample_dt, py::array_t<double, py::array::c_style | py::array::forcecast> rows) {
    if (!(sample_dt > 0.0)) throw std::invalid_argument("fast loop: sample_dt must be > 0");
    if (rows.ndim() != 2 || rows.shape(1) != 8 || rows.shape(0) < 2)
      throw std::invalid_argument("fast loop: plan samples must be (n >= 2, 8)");
    path_.samples.assign(rows.data(), rows.data() + rows.size());
    path_.sample_dt = sample_dt;
  }

  void set_yaw(int actuator, double lead, int qpos, int qvel, py::object eff_qpos, py::object eff_nominal) {
    check_indices({actuator}, ctrl_.size, "yaw actuator");
    check_indices({qpos}, qpos_.size, "yaw qpos");
    check_indices({qvel}, qvel_.size, "yaw qvel");
    yaw_.actuator = actuator;
    yaw_.lead = lead;
    yaw_.qpos = qpos;
    yaw_.qvel = qvel;
    yaw_.eff_qpos = int_list(eff_qpos);
    yaw_.eff_nominal = eff_nominal.cast<std::vector<double>>();
    check_indices(yaw_.eff_qpos, qpos_.size, "attachment qpos");
    if (yaw_.eff_nominal.size() != yaw_.eff_qpos.size() || 3 * (vh_w_.size() - 1) != yaw_.eff_qpos.size())
      throw std::invalid_argument("fast loop: yaw attachment tables differ from the v_h weights");
  }

  // The WBC of every robot for one tick (no physics step): what PythonLoop.control_tick does.
  void control_tick() {
    for (auto& r : robots_) {
      const auto t0 = profile_ ? Clock::now() : Clock::time_point();
      const double* v_ref = r.reference.on ? r.reference.out() : &v_d_[3 * r.row];
      for (int a = 0; a < 3; ++a) twist_d_[6 * r.row + a] = v_ref[a];
      if (angular_)
        for (int a = 0; a < 3; ++a) twist_d_[6 * r.row + 3 + a] = omega_d_[3 * r.row + a];
      robot_tick(r);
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
    out["bookkeeping"] = t_book_;
    py::dict wbc;
    for (auto& r : robots_) {
      wbc[py::str(r.terms.name)] = r.wbc_seconds;
      r.wbc_seconds = 0.0;
    }
    out["wbc"] = wbc;
    ticks_ = 0;
    t_physics_ = t_human_ = t_other_ = t_book_ = 0.0;
    return out;
  }

  void set_sensors(py::object site_xpos, py::object site_xmat, py::object sensordata,
                   py::object actuator_force, py::object eff_site, py::object eff_act, py::object hold,
                   py::object p_h, py::object v_h, py::object f_human, py::object f_regions,
                   py::object f_regions_total, py::object f_ee) {
    site_xpos_ = Buffer(site_xpos, 3, "site_xpos");
    site_xmat_ = Buffer(site_xmat, 9, "site_xmat");
    sensordata_ = Buffer(sensordata, 3, "sensordata");
    actuator_force_ = Buffer(actuator_force, 1, "actuator_force");
    eff_site_ = int_list(eff_site);
    eff_act_ = int_list(eff_act);
    const auto n_eff = static_cast<py::ssize_t>(eff_site_.size());
    if (n_eff == 0 || static_cast<py::ssize_t>(eff_act_.size()) != 3 * n_eff)
      throw std::invalid_argument("fast loop: attachment sites and actuators differ in number");
    check_indices(eff_site_, site_xpos_.size / 3, "attachment sites");
    check_indices(eff_act_, actuator_force_.size, "attachment actuators");
    hold_ = Buffer(hold, 3 * n_eff, "hold");
    p_h_ = Buffer(p_h, 3, "p_h");
    v_h_ = Buffer(v_h, 3, "v_h");
    f_human_ = Buffer(f_human, 3, "f_human");
    f_regions_ = Buffer(f_regions, n_eff, "f_regions");
    f_regions_total_ = Buffer(f_regions_total, n_eff, "f_regions_total");
    f_ee_ = Buffer(f_ee, 3 * static_cast<py::ssize_t>(robots_.size()), "f_ee");
    for (const auto& r : robots_) {
      if (r.ft_site < 0 || 9 * (r.ft_site + 1) > site_xmat_.size || r.ft_adr < 0 ||
          r.ft_adr + 3 > sensordata_.size)
        throw std::invalid_argument("fast loop: wrist sensor index out of range");
    }
  }

  // What PythonLoop.read_sensors reads (cocarry_env/loop/reference.py), in one call: the human's mean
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
    if (yaw_.actuator >= 0) {  // the attachment slides turn with the torso
      const double c = std::cos(qpos_[yaw_.qpos]), s = std::sin(qpos_[yaw_.qpos]);
      const double x = f_tot[0], y = f_tot[1];
      f_tot[0] = c * x - s * y;
      f_tot[1] = s * x + c * y;
    }
    for (int a = 0; a < 3; ++a) {
      p_h_[a] = pos[a] / static_cast<double>(n_eff);
      f_human_[a] = f_tot[a];
    }
    true_v_h(v_h_.data);
    for (auto& r : robots_) {
      // MuJoCo's force sensor gives, in the site frame, the force the hand transmits to the
      // flange; the object's force on the hand is the hand's weight minus it (world frame).
      double raw[3];
      raw_wrist_force(r, raw);
      const double* f = raw;
      if (r.wrist.on) {  // the sensor chain's output (RobotIO.wrist_force)
        if (!r.wrist.primed()) r.wrist.prime(raw);
        f = r.wrist.out();
      }
      for (int a = 0; a < 3; ++a) f_ee_[3 * r.row + a] = f[a] - r.f_tare[a];
    }
  }

  // The object's force on the hand, world frame, hand weight removed (RobotIO.raw_wrist_force):
  // MuJoCo's sensor gives, in the site frame, the force the hand transmits to the flange.
  void raw_wrist_force(Robot& r, double* out) {
    const double* R = &site_xmat_[9 * r.ft_site];
    const double* f = &sensordata_[r.ft_adr];
    for (int a = 0; a < 3; ++a) {
      const double rf = R[3 * a] * f[0] + R[3 * a + 1] * f[1] + R[3 * a + 2] * f[2];
      out[a] = r.hand_weight[a] - rf;
    }
  }

  // n physics ticks from time t: human targets, x_d += v_d dt and the WBCs (twist mode),
  // mj_step, then the true v_h of the tick into v_h_out (n, 3) and its time into times_out.
  double run(int n, double t, bool twist_mode, py::object times_out, py::object v_h_out) {
    Buffer times(times_out, n, "times_out"), vh(v_h_out, 3 * static_cast<py::ssize_t>(n), "v_h_out");
    return run_ticks(n, t, twist_mode, times.data, vh.data);
  }

  // run()'s ticks on raw buffers (times (n,), vh (n, 3)): touches no Python object except in
  // Kairos's ProxQP callback (which takes the GIL), so BatchStepper runs it with the GIL released.
  double run_ticks(int n, double t, bool twist_mode, double* times, double* vh) {
    if (angular_ && yaw_out_.size < n) throw std::invalid_argument("yaw_out: array too small");
    const size_t n_rob = robots_.size();
    int k = 0;
    try {
      for (; k < n; ++k) {
        auto t0 = profile_ ? Clock::now() : Clock::time_point();
        human_targets(t);
        if (profile_) t_human_ += seconds_since(t0);
        if (twist_mode) {
          for (size_t i = 0; i < n_rob; ++i) {
            Robot& r = robots_[i];
            const int row = r.row;
            // Each robot integrates v_d as it received it (its reference channel).
            const double* v = r.reference.on ? r.reference.step(&v_d_[3 * row]) : &v_d_[3 * row];
            for (int a = 0; a < 3; ++a) x_d_[3 * row + a] += v[a] * dt_;
            if (angular_) rotate_reference(row);
          }
          control_tick();
        }
        if (profile_) t0 = Clock::now();
        if (!guarded_step())
          throw cocarry::SimulationFailure(std::string("MuJoCo error in mj_step: ") +
                                           g_mujoco_error_message);
        if (profile_) t_physics_ += seconds_since(t0);
        if (profile_) t0 = Clock::now();
        for (auto& r : robots_)  // the wrist sensor chain takes its sample (RobotIO.sense_tick)
          if (r.wrist.on) {
            double raw[3];
            raw_wrist_force(r, raw);
            r.wrist.step(raw);
          }
        t += dt_;
        times[k] = t;
        true_v_h(&vh[3 * k]);
        if (angular_) yaw_out_[k] = yaw_rate();
        if (profile_) t_other_ += seconds_since(t0);
      }
    } catch (...) {  // a controller or MuJoCo failed: say how far the loop got, then re-raise
      ticks_ += k;
      time_reached_ = t;
      throw;
    }
    ticks_ += n;
    time_reached_ = t;
    return t;
  }

  // Fill each robot's Python RobotState with one Pinocchio pass (as RobotIO.read_state).
  void read_states() {
    for (auto& r : robots_) {
      auto& s = r.terms;
      read_joints(r);
      s.dynamics(true);
      for (int i = 0; i < s.nv; ++i) {
        r.s_nle[i] = s.data.nle[i];
        r.s_g[i] = s.data.g[i];
        for (int j = 0; j < s.nv; ++j) r.s_M.at(i, j) = s.data.M(i, j);
      }
      write_kinematics(r);
    }
  }


  // The batched env's bookkeeping (struct Book): its constants and this episode's state.
  void set_book(const py::dict& b) {
    Book k;
    k.mocap.load(b);
    auto slices = b["slices"].cast<std::vector<int>>();
    if (slices.size() != 7) throw std::invalid_argument("set_book: 7 layout entries");
    k.obs_dim = slices[0];
    k.s_f = slices[1], k.s_vh = slices[2], k.s_off = slices[3], k.s_vee = slices[4];
    k.s_prev = slices[5], k.s_age = slices[6];
    k.low = b["low"].cast<std::vector<double>>();
    k.high = b["high"].cast<std::vector<double>>();
    k.offset0 = b["offset0"].cast<std::vector<double>>();
    if (static_cast<int>(k.low.size()) != k.obs_dim || static_cast<int>(k.high.size()) != k.obs_dim ||
        k.offset0.size() != 3 * robots_.size())
      throw std::invalid_argument("set_book: bounds or offsets misshapen");
    k.wrist.set(b, robots_.size());
    k.turn.on = b["turns"].cast<bool>();
    k.turn.heading0 = b["heading0"].cast<double>();
    if (k.turn.on && yaw_.qpos < 0) throw std::invalid_argument("set_book: turns without the torso's yaw joint");
    k.max_age = b["max_age"].cast<double>();
    k.obj_z0 = b["obj_z0"].cast<double>();
    k.drop_height = b["drop_height"].cast<double>();
    k.episode_len = b["episode_len"].cast<double>();
    k.w_align = b["w_align"].cast<double>();
    k.w_force = b["w_force"].cast<double>();
    k.w_smooth = b["w_smooth"].cast<double>();
    k.warnings = b["warnings"].cast<py::array>();
    if (!k.warnings.dtype().is(py::dtype::of<int>()) || k.warnings.ndim() != 1)
      throw std::invalid_argument("set_book: warnings must be a 1-D int32 view");
    k.warning_index = int_list(b["warning_index"]);
    k.warning_base = int_list(b["warning_base"]);
    check_indices(k.warning_index, k.warnings.shape(0), "warning_index");
    if (k.warning_base.size() != k.warning_index.size())
      throw std::invalid_argument("set_book: one base count per warning");
    k.qacc = Buffer(b["qacc"], 1, "qacc");
    k.xpos = Buffer(b["xpos"], 3, "xpos");
    k.obj_body = b["obj_body"].cast<int>();
    if (k.obj_body < 0 || 3 * (k.obj_body + 1) > k.xpos.size)
      throw std::invalid_argument("set_book: object body outside xpos");
    if (b.contains("lidar"))
      k.lidar.set(b["lidar"].cast<py::dict>(), n_robots(), k.obs_dim, k.xpos.size / 3, qpos_.size);
    k.v_d_prev = Buffer(b["v_d_prev"], 3 * static_cast<py::ssize_t>(robots_.size()), "v_d_prev");
    k.obs_clipped = b["obs_clipped"].cast<py::array_t<long long>>();
    if (k.obs_clipped.size() != static_cast<py::ssize_t>(robots_.size()))
      throw std::invalid_argument("set_book: one clip count per robot");
    k.angular.load(b, robots_.size());
    if (k.angular.on != angular_)
      throw std::invalid_argument("set_book: the angular entries need the loop's angular extension (set_rotation)");
    if (b.contains("safety")) k.safety.set(b["safety"].cast<py::dict>(), f_regions_total_.size);
    if (b.contains("infos")) k.infos.set(b["infos"].cast<py::dict>(), n_robots(), f_regions_.size);
    k.on = true;
    book_ = std::move(k);
  }

  // One policy step of the batched env, with the GIL released (BatchStepper.step): the
  // actions (n_robots, action_width()) into v_d (and omega_d), the ticks, then the bookkeeping (struct Book) into obs
  // (n_robots, obs_dim), reward (n_robots,), parts (3, n_robots: alignment, force,
  // smoothness) and code (0 running, 1 truncated, 2 dropped, 3 diverged, 4 protective stop).
  // Returns the time. With full_states every robot's Python RobotState also gets M, nle and g
  // (read_states in place of read_poses: the same pass, with the dynamics terms), as the single
  // env keeps them; a batch copy keeps the kinematics only.
  // The order is CoCarryEnv.step's: each call below mirrors the cocarry_env.task.rules
  // function (or the sensing model) of the same name.
  double book_step(int n, double t, bool twist_mode, bool full_states, const double* action, double* times,
                   double* vh, double* obs, double* reward, double* parts, int* code) {
    if (!book_.on) throw std::runtime_error("book_step before set_book");
    auto& b = book_;
    const int n_rob = n_robots();
    remember_actions();
    const int width = action_width();  // CoCarryEnv.take_actions: [v_d] or [v_d, omega_d]
    for (int i = 0; i < n_rob; ++i)
      for (int a = 0; a < 3; ++a) {
        v_d_[3 * i + a] = action[width * i + a];
        if (angular_) omega_d_[3 * i + a] = action[width * i + 3 + a];
      }
    t = run_ticks(n, t, twist_mode, times, vh);
    const auto t_book = profile_ ? Clock::now() : Clock::time_point();
    b.mocap.observe_ticks(n, times, vh, angular_ ? yaw_out_.data : nullptr);
    const bool is_diverged = diverged();
    bool dropped = false;
    if (!is_diverged) {
      read_sensors();
      if (full_states)
        read_states();
      else
        read_poses();
      for (int i = 0; i < n_rob; ++i) {
        const Robot& r = robots_[i];
        double* o = obs + static_cast<py::ssize_t>(r.row) * b.obs_dim;
        double* f = &f_ee_[3 * r.row];
        b.wrist.measure(r.row, f);  // WristSensor.measure
        double turned[3];
        const double* off0 = b.turn.offset(&b.offset0[3 * r.row], b.turn.on ? qpos_[yaw_.qpos] : 0.0, turned);
        observation_row(o, f, r.row, r.terms.p.data(), r.terms.twist.data(), off0);
        if (b.angular.on) b.angular.angular_row(o, r.row, b.mocap.delivered[3], r.terms.p.data(), p_h_.data);
      }
      if (b.lidar.on) lidar_scans(t, obs);
      clip_observations(obs);
      double plan[3], plan_v[3];
      plan_at(t, plan, plan_v);
      dropped = object_dropped(b.xpos[3 * b.obj_body + 2], plan[2]);
    }
    // CoCarryEnv.judge_step: the safety monitor after the drop test; its stop holds the robots.
    const bool stopped = !is_diverged && !dropped && b.safety.on && b.safety.update(t, f_regions_total_.data);
    if (stopped) {
      for (py::ssize_t i = 0; i < v_d_.size; ++i) v_d_[i] = 0.0;
      for (py::ssize_t i = 0; omega_d_.data && i < omega_d_.size; ++i) omega_d_[i] = 0.0;
    }
    *code = episode_end(is_diverged ? 3 : dropped ? 2 : stopped ? 4 : 0, t);
    reward_parts(obs, is_diverged, reward, parts);
    if (b.infos.on)  // the wrist sensors' counts are WristBook's
      b.infos.write(t, !is_diverged, robots_, f_ee_.data, f_human_.data, f_regions_.data, f_regions_total_.data,
                    f_regions_.size, p_h_.data, v_h_.data, qpos_.data, actuator_force_.data,
                    b.obs_clipped.data(), b.safety,
                    [&](int row) {
                      const auto& c = b.wrist.robots[row];
                      return WristCounts{c.saturated_samples, c.spikes, c.drift_magnitude()};
                    });
    if (b.infos.on && b.infos.geom_distance != nullptr &&
        !guarded([&] { b.infos.write_clearance(m_, d_); }))
      throw cocarry::SimulationFailure(std::string("MuJoCo error in mj_geomDistance: ") + g_mujoco_error_message);
    if (profile_) t_book_ += seconds_since(t_book);
    return t;
  }

  // Every robot's hand pose and twist only (no M, nle, g: the observation needs no more),
  // also into its Python RobotState (q, v, pose, twist, Jacobian; its M, nle, g are left).
  void read_poses() {
    for (auto& r : robots_) {
      read_joints(r);
      r.terms.kinematics();
      r.terms.twist.noalias() = r.terms.J * r.terms.v;
      write_kinematics(r);
    }
  }

  int n_robots() const { return static_cast<int>(robots_.size()); }
  // Action entries per robot in book_step: v_d (3), with the angular extension also omega_d (3).
  int action_width() const { return angular_ ? 6 : 3; }

  // The Book's wrist sensor counts this episode, one entry per robot (WristBook::state).
  py::dict book_wrist_state() const {
    if (!book_.on) throw std::runtime_error("book_wrist_state before set_book");
    return book_.wrist.state();
  }

  // The Book's motion capture readouts (MotionCapture's t, sample_time, delivered sample, fresh).
  py::dict book_mocap_state() const {
    if (!book_.on) throw std::runtime_error("book_mocap_state before set_book");
    const auto& m = book_.mocap;
    py::dict out;
    out["t"] = m.t;
    out["t_delivered"] = m.t_delivered;
    out["delivered"] = std::vector<double>(m.delivered, m.delivered + 3);
    out["delivered_yaw"] = m.delivered[3];
    out["fresh"] = m.fresh;
    return out;
  }

  // The Book's safety monitor this episode (SafetyBook::state).
  py::dict book_safety_state() const {
    if (!book_.on) throw std::runtime_error("book_safety_state before set_book");
    return book_.safety.state();
  }

  // The scripted dropouts and freezes, (k, 2) [s] each (MotionCapture.fault_windows'
  // "scripted"), replacing the Book's: faults scheduled on the motion capture after the reset.
  void set_book_scripted_faults(py::object dropouts, py::object freezes) {
    if (!book_.on) throw std::runtime_error("set_book_scripted_faults before set_book");
    book_.mocap.dropouts.set_scripted(dropouts);
    book_.mocap.freezes.set_scripted(freezes);
  }

  // The time after the last completed tick of the last run (also when it raised).
  double time_reached() const { return time_reached_; }

  // While held, guarded_step leaves MuJoCo's error handler slot to the caller (BatchStepper).
  void set_handler_held(bool held) { handler_held_ = held; }
  ErrorHandler* error_slot() const { return error_slot_; }

 private:
  Robot make_robot(int kind, const std::string& name, const py::dict& model_spec,
                   const py::dict& io, const py::dict& state) {
    Robot r;
    r.kind = kind;
    pin::Model model = build_model(model_spec);
    const auto ee = static_cast<pin::FrameIndex>(model.nframes - 1);
    r.terms.name = name;
    r.terms.init(std::move(model), ee);
    const int nv = r.terms.nv, na = r.terms.na;
    r.qpos_idx = int_list(io["qpos_idx"]);
    r.qvel_idx = int_list(io["qvel_idx"]);
    r.ctrl_base = int_list(io["ctrl_base_idx"]);
    r.ctrl_arm = int_list(io["ctrl_arm_idx"]);
    r.row = io["row"].cast<int>();
    r.ft_site = io["ft_site"].cast<int>();
    r.ft_adr = io["ft_adr"].cast<int>();
    r.hand_weight = vec(io["hand_weight_world"]);
    r.f_tare = Buffer(io["f_tare_world"], 3, "f_tare_world");
    if (io.contains("channels")) {
      auto channels = io["channels"].cast<py::dict>();
      for (auto item : channels) {
        const auto key = item.first.cast<std::string>();
        Channel ch(item.second.cast<py::dict>());
        if (key == "reference") r.reference = std::move(ch);
        else if (key == "base") r.base = std::move(ch);
        else if (key == "arm") r.arm = std::move(ch);
        else if (key == "wrist") r.wrist = std::move(ch);
        else throw std::invalid_argument("fast loop: unknown hardware channel " + key);
      }
    }
    if (static_cast<int>(r.qpos_idx.size()) != nv || static_cast<int>(r.qvel_idx.size()) != nv ||
        static_cast<int>(r.ctrl_base.size()) != N_BASE || static_cast<int>(r.ctrl_arm.size()) != na)
      throw std::invalid_argument("fast loop: index lists do not match the model");
    check_indices(r.qpos_idx, qpos_.size, "qpos_idx");
    check_indices(r.qvel_idx, qvel_.size, "qvel_idx");
    check_indices(r.ctrl_base, ctrl_.size, "ctrl_base_idx");
    check_indices(r.ctrl_arm, ctrl_.size, "ctrl_arm_idx");
    if (r.row < 0 || 3 * (r.row + 1) > x_d_.size || 9 * (r.row + 1) > R_d_.size)
      throw std::invalid_argument("fast loop: robot row outside the reference arrays");
    r.command = Vec::Zero(nv);
    r.set_point.assign(na, 0.0);
    if ((r.reference.on && r.reference.n != 3) || (r.wrist.on && r.wrist.n != 3) ||
        (r.base.on && r.base.n != N_BASE) || (r.arm.on && r.arm.n != na))
      throw std::invalid_argument("fast loop: a hardware channel has the wrong number of signals");
    r.s_q = Buffer(state["q"], nv, "state.q");
    r.s_v = Buffer(state["v"], nv, "state.v");
    r.s_p = Buffer(state["p_world_ee"], 3, "state.p_world_ee");
    r.s_R = Buffer(state["R_world_ee"], 9, "state.R_world_ee", true);
    r.s_twist = Buffer(state["twist_ee_world"], 6, "state.twist_ee_world");
    r.s_J = Buffer(state["J_ee_world"], 6 * nv, "state.J_ee_world", true);
    r.s_M = Buffer(state["M"], nv * nv, "state.M", true);  // a view of Pinocchio's (F-order) M
    r.s_nle = Buffer(state["nle"], nv, "state.nle");
    r.s_g = Buffer(state["g"], nv, "state.g");
    return r;
  }

  void check_dt(double law_dt, const std::string& name) const {
    if (law_dt != dt_)
      throw std::invalid_argument("fast loop: " + name + "'s law parameters are for dt = " +
                                  std::to_string(law_dt) + " s, the loop ticks at " +
                                  std::to_string(dt_) + " s");
  }

  // One mj_step with MuJoCo's fatal errors caught (see fast_loop_on_mujoco_error).
  bool guarded_step() {
    return guarded([this] { mj_step_(m_, d_); });
  }

  // A call into MuJoCo with its fatal errors caught: false if one jumped out of it. `call`
  // must own nothing with a destructor (the jump skips its frames). The handler slot is
  // process-wide: BatchStepper installs it once around its threads (handler_held_), since
  // per-step swaps from several threads would race.
  template <class Call>
  bool guarded(Call&& call) {
    std::jmp_buf here;
    ErrorHandler previous = *error_slot_;
    g_mujoco_error_jump = &here;
    if (!handler_held_) {
      g_outer_error_handler.store(previous);
      *error_slot_ = fast_loop_on_mujoco_error;
    }
    if (setjmp(here) != 0) {
      g_mujoco_error_jump = nullptr;
      if (!handler_held_) *error_slot_ = previous;
      return false;
    }
    call();
    g_mujoco_error_jump = nullptr;  // this frame ends here: no later error may jump into it
    if (!handler_held_) *error_slot_ = previous;
    return true;
  }

  static void check_indices(const std::vector<int>& idx, py::ssize_t size, const char* what) {
    for (int i : idx)
      if (i < 0 || i >= size)
        throw std::invalid_argument(std::string("fast loop: ") + what + " index out of range");
  }


  // ObservationWriter.write's scans (book_lidar.hpp), robot by robot: a due scan (its near
  // returns to the robot's avoidance), then the held ranges into the robot's row.
  void lidar_scans(double t, double* obs) {
    auto& b = book_;
    for (const Robot& r : robots_) {
      if (b.lidar.due_now(r.row, t)) {
        if (!guarded([&] { b.lidar.cast(r.row, m_, d_, b.xpos.data, qpos_.data); }))
          throw cocarry::SimulationFailure(std::string("MuJoCo error in mj_multiRay: ") + g_mujoco_error_message);
        b.lidar.finish(r.row);
      }
      b.lidar.write(r.row, obs + static_cast<py::ssize_t>(r.row) * b.obs_dim);
    }
  }

  // ---- The task's rules (cocarry_env/task/rules.py, TaskRules), function by function.

  // TaskRules.remember_actions: last step's v_d, for the smoothness term.
  void remember_actions() {
    auto& b = book_;
    for (py::ssize_t i = 0; i < 3 * static_cast<py::ssize_t>(robots_.size()); ++i) b.v_d_prev[i] = v_d_[i];
  }

  // TaskRules.diverged: a divergence warning counted since the reset, or a non-finite qacc.
  bool diverged() {
    auto& b = book_;
    const auto* base = static_cast<const char*>(b.warnings.data());
    const auto stride = b.warnings.strides(0);
    for (size_t w = 0; w < b.warning_index.size(); ++w)
      if (*reinterpret_cast<const int*>(base + stride * b.warning_index[w]) != b.warning_base[w]) return true;
    for (py::ssize_t i = 0; i < b.qacc.size; ++i)
      if (!std::isfinite(b.qacc[i])) return true;
    return false;
  }

  // TaskRules.observation_row: one robot's row of the standard layout (wrist force, reported
  // v_h, ee-to-human offset from its start offset0 (3,), ee velocity, the action, the motion
  // capture's age).
  void observation_row(double* o, const double* f, int row, const double* p_ee, const double* v_ee,
                       const double* offset0) {
    auto& b = book_;
    for (int a = 0; a < 3; ++a) {
      o[b.s_f + a] = f[a];
      o[b.s_vh + a] = b.mocap.delivered[a];
      o[b.s_off + a] = (p_ee[a] - p_h_[a]) - offset0[a];
      o[b.s_vee + a] = v_ee[a];
      o[b.s_prev + a] = v_d_[3 * row + a];
    }
    o[b.s_age] = std::min(b.mocap.age(), b.max_age);
  }

  // TaskRules.clip_observations: every row clipped to the bounds; a row counts once if any
  // entry was clipped.
  void clip_observations(double* obs) {
    auto& b = book_;
    auto clips = b.obs_clipped.mutable_unchecked<1>();
    for (const Robot& r : robots_) {
      double* o = obs + static_cast<py::ssize_t>(r.row) * b.obs_dim;
      bool changed = false;
      for (int j = 0; j < b.obs_dim; ++j) {  // np.clip(obs, low, high)
        const double c = std::min(std::max(o[j], b.low[j]), b.high[j]);
        if (c != o[j]) {
          changed = true;
          o[j] = c;
        }
      }
      if (changed) clips(r.row) += 1;
    }
  }

  // TaskRules.object_dropped: below the path's planned height by more than drop_height.
  bool object_dropped(double obj_z, double plan_z) const {
    const auto& b = book_;
    return obj_z < (b.obj_z0 + plan_z) - b.drop_height;
  }

  // TaskRules.episode_end: a termination code (2 dropped, 3 diverged) stands; else 1 once the
  // episode's time is up (truncated), 0 running.
  int episode_end(int termination, double t) const {
    if (termination != 0) return termination;
    return t >= book_.episode_len - 1e-9 ? 1 : 0;
  }

  // TaskRules.reward_parts: -w_a ||offset|| - w_f sum_r ||f_r|| (- w_s ||v_d - v_d_prev||);
  // the reward is 0 after a divergence, its parts are kept.
  void reward_parts(const double* obs, bool is_diverged, double* reward, double* parts) {
    auto& b = book_;
    const int n_rob = n_robots();
    double f_h = 0.0;
    for (py::ssize_t e = 0; e < f_regions_.size; ++e) f_h += f_regions_[e];
    for (int i = 0; i < n_rob; ++i) {
      const int row = robots_[i].row;
      const double* off = obs + static_cast<py::ssize_t>(row) * b.obs_dim + b.s_off;
      const double r_align = -b.w_align * std::sqrt(off[0] * off[0] + off[1] * off[1] + off[2] * off[2]);
      const double r_force = -b.w_force * f_h;
      double sum = r_align + r_force, r_smooth = 0.0;
      if (b.w_smooth > 0.0) {
        double sq = 0.0;
        for (int a = 0; a < 3; ++a) {
          const double dv = v_d_[3 * row + a] - b.v_d_prev[3 * row + a];
          sq += dv * dv;
        }
        r_smooth = -b.w_smooth * std::sqrt(sq);
        sum += r_smooth;
      }
      parts[row] = r_align;
      parts[n_rob + row] = r_force;
      parts[2 * n_rob + row] = r_smooth;
      reward[row] = is_diverged ? 0.0 : sum;
    }
  }

  void read_joints(Robot& r) {
    for (int i = 0; i < r.terms.nv; ++i) {
      r.terms.q[i] = qpos_[r.qpos_idx[i]];
      r.terms.v[i] = qvel_[r.qvel_idx[i]];
    }
  }

  // The robot's joints, hand pose, twist and Jacobian into its Python RobotState.
  void write_kinematics(Robot& r) {
    const auto& s = r.terms;
    for (int i = 0; i < s.nv; ++i) {
      r.s_q[i] = s.q[i];
      r.s_v[i] = s.v[i];
    }
    for (int a = 0; a < 3; ++a) {
      r.s_p[a] = s.p[a];
      for (int b = 0; b < 3; ++b) r.s_R.at(a, b) = s.R(a, b);
    }
    for (int a = 0; a < 6; ++a) {
      r.s_twist[a] = s.twist[a];
      for (int j = 0; j < s.nv; ++j) r.s_J.at(a, j) = s.J(a, j);
    }
  }

  // One robot's whole-body controller on this tick: MuJoCo state in, actuator commands out.
  void robot_tick(Robot& r) {
    auto& s = r.terms;
    const cocarry::Reference ref{&x_d_[3 * r.row], &R_d_[9 * r.row], &twist_d_[6 * r.row]};
    double* cmd = r.command.data();
    if (r.kind == 0) {
      // MOCA: the terms at the measured state (g only where the compensation uses it).
      read_joints(r);
      s.dynamics(r.impedance.p.compensation != 3);
      const bool saturated = r.impedance.compute(s, ref, cmd + N_BASE);
      for (int i = 0; i < N_BASE; ++i) cmd[i] = r.impedance.v_b[i];
      auto count = r.saturated_count.mutable_unchecked<1>();
      count(r.row) += saturated ? 1 : 0;
      const double* tau = r.arm.on ? r.arm.step(cmd + N_BASE) : cmd + N_BASE;
      for (int j = 0; j < s.na; ++j) ctrl_[r.ctrl_arm[j]] = tau[j];
    } else {
      // Kairos: the loop closes on [measured base pose, integrated arm target].
      double* q_cmd = r.clik.q_cmd;
      for (int i = 0; i < N_BASE; ++i) q_cmd[i] = qpos_[r.qpos_idx[i]];
      for (int i = 0; i < s.nv; ++i) s.q[i] = q_cmd[i];
      r.clik.compute(s, ref, dt_, cmd);
      // The servo set point: target + (kv / kp) qdot_cmd (RobotIO.set_arm_command).
      double* sp = r.set_point.data();
      if (r.clik.p.servo_feedforward)
        for (int j = 0; j < s.na; ++j) sp[j] = q_cmd[N_BASE + j] + r.servo_lead[j] * cmd[N_BASE + j];
      else
        for (int j = 0; j < s.na; ++j) sp[j] = q_cmd[N_BASE + j];
      const double* out = r.arm.on ? r.arm.step(sp) : sp;
      for (int j = 0; j < s.na; ++j) ctrl_[r.ctrl_arm[j]] = out[j];
    }
    const double* base = r.base.on ? r.base.step(cmd) : cmd;
    for (int i = 0; i < N_BASE; ++i) ctrl_[r.ctrl_base[i]] = base[i];
  }

  // torso target = torso0 + plan_p(t) + lead * plan_v(t) (cocarry_env/world/human.py and path.py).
  void human_targets(double t) {
    double pos[3], vel[3];
    plan_at(t, pos, vel);
    for (int a = 0; a < 3; ++a) ctrl_[torso_act_[a]] = (torso0_[a] + pos[a]) + lead_[a] * vel[a];
    if (yaw_.actuator < 0) return;
    if (path_.samples.empty()) {
      ctrl_[yaw_.actuator] = 0.0;  // the paper's path faces +x throughout
      return;
    }
    long k;
    double w;
    sample_locate(t, k, w);
    const double* a = &path_.samples[8 * k];
    const double* b = a + 8;
    ctrl_[yaw_.actuator] = (a[3] + w * (b[3] - a[3])) + yaw_.lead * (a[7] + w * (b[7] - a[7]));
  }

  // The plan's offset [m] and velocity [m/s] at t: path.py's Path.position / velocity, or for a
  // sampled plan SampledPath's (free_path.py).
  void plan_at(double t, double* pos, double* vel) const {
    const auto& P = path_;
    if (!P.samples.empty()) {
      long k;
      double w;
      sample_locate(t, k, w);
      const double* a = &P.samples[8 * k];
      const double* b = a + 8;
      for (int i = 0; i < 3; ++i) {
        pos[i] = a[i] + w * (b[i] - a[i]);
        vel[i] = a[4 + i] + w * (b[4 + i] - a[4 + i]);
      }
      return;
    }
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
      pos[a] = P.start[3 * i + a] + s * P.disp[3 * i + a];
      vel[a] = ds * P.disp[3 * i + a];
    }
  }

  // SampledPath._locate: sample index k and weight w in [0, 1].
  void sample_locate(double t, long& k, double& w) const {
    const long n = static_cast<long>(path_.samples.size() / 8);
    const double u = t / path_.sample_dt;
    k = 0;
    w = 0.0;
    if (u > 0.0) {
      k = static_cast<long>(std::floor(u));
      if (k >= n - 1) {
        k = n - 2;
        w = 1.0;
      } else {
        w = u - static_cast<double>(k);
      }
    }
  }

  // v_h = weights @ qvel[vh_idx] (torso velocity plus the attachment points' mean motion).
  // With the yaw joint: the torso's slides plus, rotated into the world, the weighted mean of
  // each attachment point's own slides and the turn's omega x r (Human.mean_attachment_velocity).
  void true_v_h(double* out) {
    if (yaw_.actuator >= 0) {
      const double c = std::cos(qpos_[yaw_.qpos]), s = std::sin(qpos_[yaw_.qpos]);
      const double om = qvel_[yaw_.qvel];
      double ax = 0.0, ay = 0.0, az = 0.0;
      for (size_t e = 0; e + 1 < vh_w_.size(); ++e) {
        const double wgt = vh_w_[e + 1];
        const int* vi = &vh_idx_[3 * (e + 1)];
        const double rx = yaw_.eff_nominal[3 * e] + qpos_[yaw_.eff_qpos[3 * e]];
        const double ry = yaw_.eff_nominal[3 * e + 1] + qpos_[yaw_.eff_qpos[3 * e + 1]];
        const double lx = qvel_[vi[0]] - om * ry, ly = qvel_[vi[1]] + om * rx;
        ax += wgt * (c * lx - s * ly);
        ay += wgt * (s * lx + c * ly);
        az += wgt * qvel_[vi[2]];
      }
      out[0] = qvel_[vh_idx_[0]] + ax;
      out[1] = qvel_[vh_idx_[1]] + ay;
      out[2] = qvel_[vh_idx_[2]] + az;
      return;
    }
    for (int a = 0; a < 3; ++a) {
      double sum = 0.0;
      for (size_t k = 0; k < vh_w_.size(); ++k) sum += vh_w_[k] * qvel_[vh_idx_[3 * k + a]];
      out[a] = sum;
    }
  }

  // R_d <- exp([omega_d dt]_x) R_d, Rodrigues' formula term by term as
  // controllers/aci_rotation.py's integrate_orientation writes it.
  void rotate_reference(int row) {
    const double wx = omega_d_[3 * row] * dt_, wy = omega_d_[3 * row + 1] * dt_,
                 wz = omega_d_[3 * row + 2] * dt_;
    const double theta2 = wx * wx + wy * wy + wz * wz;
    if (theta2 == 0.0) return;
    const double theta = std::sqrt(theta2);
    const double s = std::sin(theta) / theta;
    const double h = 0.5 * theta;
    const double sh = std::sin(h) / h;
    const double c = 0.5 * sh * sh;
    const double E[9] = {1.0 - c * (wy * wy + wz * wz), c * wx * wy - s * wz, c * wx * wz + s * wy,
                         c * wx * wy + s * wz, 1.0 - c * (wx * wx + wz * wz), c * wy * wz - s * wx,
                         c * wx * wz - s * wy, c * wy * wz + s * wx, 1.0 - c * (wx * wx + wy * wy)};
    double* R = &R_d_[9 * row];
    double out[9];
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j)
        out[3 * i + j] = E[3 * i] * R[j] + E[3 * i + 1] * R[3 + j] + E[3 * i + 2] * R[6 + j];
    for (int i = 0; i < 9; ++i) R[i] = out[i];
  }

  // The turn rate of the line from the first attachment point to the last since the last
  // tick, yaw_line updated to now (Human.yaw_rate_since).
  double yaw_rate() {
    const int first = eff_site_.front(), last = eff_site_.back();
    const double px = yaw_line_[0], py = yaw_line_[1];
    const double rx = site_xpos_[3 * last] - site_xpos_[3 * first];
    const double ry = site_xpos_[3 * last + 1] - site_xpos_[3 * first + 1];
    yaw_line_[0] = rx;
    yaw_line_[1] = ry;
    const double cross = px * ry - py * rx, dot = px * rx + py * ry;
    return (cross != 0.0 || dot != 0.0) ? std::atan2(cross, dot) / dt_ : 0.0;
  }

  using Clock = std::chrono::steady_clock;
  static double seconds_since(Clock::time_point t0) {
    return std::chrono::duration<double>(Clock::now() - t0).count();
  }

  bool profile_ = false;
  bool handler_held_ = false;
  long long ticks_ = 0;
  double t_physics_ = 0.0, t_human_ = 0.0, t_other_ = 0.0, t_book_ = 0.0;
  Buffer site_xpos_, site_xmat_, sensordata_, actuator_force_, hold_;
  Buffer p_h_, v_h_, f_human_, f_regions_, f_regions_total_, f_ee_;
  std::vector<int> eff_site_, eff_act_;
  void (*mj_step_)(const void*, void*);
  ErrorHandler* error_slot_;
  double time_reached_ = 0.0;
  const void* m_;
  void* d_;
  Buffer qpos_, qvel_, ctrl_;
  double dt_;
  Buffer x_d_, R_d_, twist_d_, v_d_;
  bool angular_ = false;
  Buffer omega_d_, yaw_out_, yaw_line_;
  std::vector<Robot> robots_;
  std::vector<int> torso_act_, vh_idx_;
  double torso0_[3] = {0, 0, 0}, lead_[3] = {0, 0, 0};
  std::vector<double> vh_w_;
  PathTable path_;
  Yaw yaw_;
  Book book_;
};

// A persistent pool of worker threads: run(job) calls job() on the calling thread and on
// every worker that wakes while it runs, and returns when all of those have returned (the job
// shares out its own work, so whoever runs it takes what is left). A worker that wakes only
// after the calling thread finished its share does not join: on a machine with fewer free
// cores than threads the step does not wait for a worker to be scheduled.
class WorkerPool {
 public:
  explicit WorkerPool(int n_threads) {
    for (int k = 1; k < n_threads; ++k) threads_.emplace_back([this] { work(); });
  }
  ~WorkerPool() {
    {
      std::lock_guard<std::mutex> lock(mu_);
      stop_ = true;
      stop_flag_ = true;
    }
    start_.notify_all();
    for (auto& th : threads_) th.join();
  }
  WorkerPool(const WorkerPool&) = delete;
  WorkerPool& operator=(const WorkerPool&) = delete;

  int size() const { return static_cast<int>(threads_.size()) + 1; }

  void run(const std::function<void()>& job) {
    if (!threads_.empty()) {
      {
        std::lock_guard<std::mutex> lock(mu_);
        job_ = &job;
        open_ = true;
        generation_.fetch_add(1, std::memory_order_release);
      }
      start_.notify_all();
    }
    job();
    if (threads_.empty()) return;
    {
      std::lock_guard<std::mutex> lock(mu_);
      open_ = false;  // late workers stay out; wait for those that joined
    }
    spin_until([this] { return active_.load(std::memory_order_acquire) == 0; });
    std::unique_lock<std::mutex> lock(mu_);
    done_.wait(lock, [this] { return active_.load() == 0; });
    job_ = nullptr;
  }

 private:
  // A sleeping thread wakes tens to hundreds of microseconds after its notify on a VM: the
  // policy steps of a batch come back to back, so the threads poll a while before they sleep
  // (a worker that woke late would find the copies handed out already).
  static constexpr auto kSpin = std::chrono::microseconds(2000);

  template <class Ready>
  static void spin_until(Ready&& ready) {
    const auto t0 = std::chrono::steady_clock::now();
    while (!ready()) {
#if defined(__x86_64__) || defined(__i386__)
      __builtin_ia32_pause();
#endif
      if (std::chrono::steady_clock::now() - t0 > kSpin) return;
    }
  }

  void work() {
    long long seen = 0;
    for (;;) {
      spin_until([&] { return generation_.load(std::memory_order_acquire) != seen || stop_flag_.load(); });
      const std::function<void()>* job;
      {
        std::unique_lock<std::mutex> lock(mu_);
        start_.wait(lock, [&] { return stop_ || generation_.load() != seen; });
        if (stop_) return;
        seen = generation_.load();
        if (!open_) continue;
        active_.fetch_add(1);
        job = job_;
      }
      (*job)();  // the job catches its own exceptions
      {
        std::lock_guard<std::mutex> lock(mu_);
        if (active_.fetch_sub(1) == 1) done_.notify_one();
      }
    }
  }

  std::vector<std::thread> threads_;
  std::mutex mu_;
  std::condition_variable start_, done_;
  const std::function<void()>* job_ = nullptr;
  std::atomic<long long> generation_{0};
  std::atomic<int> active_{0};
  std::atomic<bool> stop_flag_{false};  // stop_, readable while spinning
  bool open_ = false;
  bool stop_ = false;
};

// Steps many FastLoops (one per env copy, each with its own MjData and Pinocchio data) for
// one policy step, with the GIL released, over a WorkerPool: each copy's run_ticks (its
// ticks into its own tick buffers), then, for the copies asked, read_sensors and
// read_states. Copies are handed out one at a time (an atomic counter), so a copy slowed by
// ProxQP ticks does not hold back a fixed share of the others. A copy that raises is
// recorded (rethrow(i) raises its exception) and the others go on.
class BatchStepper {
 public:
  BatchStepper(const py::list& loops, const py::list& times, const py::list& v_h, int n_threads)
      : pool_(std::max(1, n_threads)) {
    const auto n = static_cast<size_t>(py::len(loops));
    if (n == 0 || py::len(times) != n || py::len(v_h) != n)
      throw std::invalid_argument("BatchStepper: one loop and one pair of tick buffers per copy");
    for (size_t i = 0; i < n; ++i) {
      held_.push_back(loops[i]);
      loops_.push_back(loops[i].cast<FastLoop*>());
      times_.emplace_back(times[i], 1, "tick_times");
      v_h_.emplace_back(v_h[i], 3, "tick_v_h");
      if (v_h_.back().size != 3 * times_.back().size)
        throw std::invalid_argument("BatchStepper: tick_v_h must be (n_substeps, 3)");
    }
    errors_.resize(n);
  }

  int n_copies() const { return static_cast<int>(loops_.size()); }
  int n_threads() const { return pool_.size(); }

  // n ticks of every active copy from its time t[i] (t updated in place to the time reached,
  // also by a copy that failed). Returns the indices of the copies that failed.
  py::list run(int n, py::array_t<double> t, py::array_t<bool> active, bool twist_mode) {
    const auto count = check_masks(t, active);
    if (n < 0 || n > times_[0].size) throw std::invalid_argument("BatchStepper.run: n outside the tick buffers");
    double* tp = t.mutable_data();
    dispatch(count, active.data(), true, [&](int i) {
      tp[i] = loops_[i]->run_ticks(n, tp[i], twist_mode, times_[i].data, v_h_[i].data);
    }, tp);
    return failed(count);
  }

  // read_sensors then read_states of every active copy. Returns the indices that failed.
  py::list sense(py::array_t<bool> active) {
    const auto count = static_cast<int>(loops_.size());
    if (active.ndim() != 1 || active.shape(0) != count)
      throw std::invalid_argument("BatchStepper.sense: one flag per copy");
    dispatch(count, active.data(), false, [&](int i) {
      loops_[i]->read_sensors();
      loops_[i]->read_states();
    }, nullptr);
    return failed(count);
  }

  // One policy step of every active copy in one dispatch (FastLoop.book_step): actions
  // (n_copies, n_robots, action_width()), obs (n_copies, n_robots, obs_dim), rewards (n_copies, n_robots),
  // parts (n_copies, 3, n_robots), codes (n_copies,) int32, all C-contiguous. Returns the
  // indices of the copies that failed.
  py::list step(int n, py::array_t<double> t, py::array_t<bool> active, bool twist_mode,
                py::array_t<double, py::array::c_style> actions, py::array_t<double, py::array::c_style> obs,
                py::array_t<double, py::array::c_style> rewards, py::array_t<double, py::array::c_style> parts,
                py::array_t<int, py::array::c_style> codes, bool full_states) {
    const auto count = check_masks(t, active);
    if (n < 0 || n > times_[0].size) throw std::invalid_argument("BatchStepper.step: n outside the tick buffers");
    const auto n_rob = static_cast<py::ssize_t>(loops_[0]->n_robots());
    const auto width = static_cast<py::ssize_t>(loops_[0]->action_width());
    if (actions.ndim() != 3 || actions.shape(0) != count || actions.shape(1) != n_rob || actions.shape(2) != width ||
        obs.ndim() != 3 || obs.shape(0) != count || obs.shape(1) != n_rob || rewards.size() != count * n_rob ||
        parts.size() != 3 * count * n_rob || codes.size() != count)
      throw std::invalid_argument("BatchStepper.step: arrays misshapen");
    const py::ssize_t obs_dim = obs.shape(2);
    double* tp = t.mutable_data();
    const double* act = actions.data();
    double* ob = obs.mutable_data();
    double* rw = rewards.mutable_data();
    double* pt = parts.mutable_data();
    int* cd = codes.mutable_data();
    dispatch(count, active.data(), true, [&](int i) {
      tp[i] = loops_[i]->book_step(n, tp[i], twist_mode, full_states, act + width * n_rob * i, times_[i].data,
                                   v_h_[i].data, ob + obs_dim * n_rob * i, rw + n_rob * i, pt + 3 * n_rob * i, cd + i);
    }, tp);
    return failed(count);
  }

  // The batched env's action rule in one pass, before a step: raw (n_copies, n_robots, width)
  // clipped to [-bound, bound] into out (same shape), and each active copy's robots whose action
  // was clipped counted in counts (n_copies, n_robots) int64. A non-finite entry anywhere
  // changes nothing (the step is refused whole) and returns its flat index; else -1.
  py::ssize_t clip_actions(py::array_t<double, py::array::c_style> raw, py::array_t<double, py::array::c_style> bound,
                           py::array_t<bool> active, py::array_t<double, py::array::c_style> out,
                           py::array_t<long long, py::array::c_style> counts) const {
    const auto count = static_cast<py::ssize_t>(loops_.size());
    const auto n_rob = static_cast<py::ssize_t>(loops_[0]->n_robots());
    const auto width = bound.size();
    if (raw.ndim() != 3 || raw.shape(0) != count || raw.shape(1) != n_rob || raw.shape(2) != width ||
        out.size() != raw.size() || active.ndim() != 1 || active.shape(0) != count || counts.size() != count * n_rob)
      throw std::invalid_argument("BatchStepper.clip_actions: arrays misshapen");
    const double* a = raw.data();
    for (py::ssize_t k = 0; k < raw.size(); ++k)
      if (!std::isfinite(a[k])) return k;
    const double* b = bound.data();
    const bool* on = active.data();
    double* o = out.mutable_data();
    long long* c = counts.mutable_data();
    for (py::ssize_t i = 0; i < count; ++i)
      for (py::ssize_t j = 0; j < n_rob; ++j) {
        bool clipped = false;
        for (py::ssize_t w = 0; w < width; ++w) {
          const py::ssize_t k = (i * n_rob + j) * width + w;
          o[k] = std::min(std::max(a[k], -b[w]), b[w]);
          clipped = clipped || o[k] != a[k];
        }
        if (clipped && on[i]) ++c[i * n_rob + j];
      }
    return -1;
  }

  // Raise copy i's exception from the last run or sense.
  void rethrow(int i) {
    if (i < 0 || i >= n_copies() || !errors_[i]) throw std::invalid_argument("BatchStepper: copy did not fail");
    auto e = errors_[i];
    errors_[i] = nullptr;
    std::rethrow_exception(e);
  }

 private:
  int check_masks(const py::array_t<double>& t, const py::array_t<bool>& active) const {
    const auto count = static_cast<py::ssize_t>(loops_.size());
    if (t.ndim() != 1 || t.shape(0) != count || active.ndim() != 1 || active.shape(0) != count)
      throw std::invalid_argument("BatchStepper.run: one time and one flag per copy");
    if (!t.writeable()) throw std::invalid_argument("BatchStepper.run: t must be writeable");
    return static_cast<int>(count);
  }

  // body(i) for every active copy over the pool, with the GIL released; a copy that raises is
  // recorded (and its time set to how far it got, with t). With mujoco, MuJoCo's error handler
  // slot holds fast_loop_on_mujoco_error meanwhile, for all threads at once (see guarded_step).
  template <class Body>
  void dispatch(int count, const bool* on, bool mujoco, Body&& body, double* t) {
    for (int i = 0; i < count; ++i) errors_[i] = nullptr;
    ErrorHandler* slot = loops_[0]->error_slot();
    py::gil_scoped_release release;
    ErrorHandler previous = *slot;
    if (mujoco) {
      g_outer_error_handler.store(previous);
      *slot = fast_loop_on_mujoco_error;
      for (auto* loop : loops_) loop->set_handler_held(true);
    }
    std::atomic<int> next{0};
    std::function<void()> job = [&] {
      for (int i = next++; i < count; i = next++) {
        if (!on[i]) continue;
        try {
          body(i);
        } catch (...) {
          errors_[i] = std::current_exception();
          if (t) t[i] = loops_[i]->time_reached();
        }
      }
    };
    pool_.run(job);
    if (mujoco) {
      for (auto* loop : loops_) loop->set_handler_held(false);
      *slot = previous;
    }
  }

  py::list failed(int count) const {
    py::list out;
    for (int i = 0; i < count; ++i)
      if (errors_[i]) out.append(i);
    return out;
  }

  WorkerPool pool_;
  std::vector<py::object> held_;  // keeps the loops alive
  std::vector<FastLoop*> loops_;
  std::vector<Buffer> times_, v_h_;
  std::vector<std::exception_ptr> errors_;
};

// A law's parameter struct in Python: a default constructor, one read-write attribute per
// field of its X-macro list, and FIELDS, the names in that list's order.
#define COCARRY_BIND_FIELD(type, field)       \
  cls.def_readwrite(#field, &Params::field); \
  names.append(#field);

template <typename Params, typename AddFields>
void bind_parameters(py::module_& m, const char* name, AddFields add_fields) {
  py::class_<Params> cls(m, name);
  cls.def(py::init<>());
  py::list names;
  add_fields(cls, names);
  cls.attr("FIELDS") = py::tuple(names);
}

// The avoidance kernels on their own, for tests against avoidance.py over random problems:
// damper_rows(params, pose (3,), points (k, 2)) -> (A (m, 3), b (m,)), and the projection
// project_base_velocity(params, pose, points, v (3,)) -> v' (3,) on those rows.
struct AvoidanceProbe {
  cocarry::Avoidance avoid;
  std::vector<long long> count{0};
  std::vector<double> pts;
  int m = 0;

  AvoidanceProbe(cocarry::AvoidanceParams params, py::array_t<double, py::array::c_style | py::array::forcecast> pose,
                 py::array_t<double, py::array::c_style | py::array::forcecast> points) {
    if (pose.size() != 3 || (points.ndim() != 2 && points.size() > 0) || points.size() % 2 != 0)
      throw std::invalid_argument("avoidance probe: pose (3,) and points (k, 2)");
    const auto k = points.size() / 2;
    pts.assign(points.data(), points.data() + points.size());
    count[0] = k;
    avoid.init(std::move(params), std::max<long long>(k, 1));
    avoid.points = pts.data();
    avoid.count = count.data();
    m = avoid.rows(pose.data());
  }
};

py::tuple probe_damper_rows(cocarry::AvoidanceParams params, py::array_t<double> pose, py::array_t<double> points) {
  AvoidanceProbe probe(std::move(params), pose, points);
  py::array_t<double> A({probe.m, 3}), b(probe.m);
  std::copy(probe.avoid.A.begin(), probe.avoid.A.begin() + 3 * probe.m, A.mutable_data());
  std::copy(probe.avoid.b.begin(), probe.avoid.b.begin() + probe.m, b.mutable_data());
  return py::make_tuple(A, b);
}

py::array_t<double> probe_project(cocarry::AvoidanceParams params, py::array_t<double> pose, py::array_t<double> points,
                                  py::array_t<double, py::array::c_style | py::array::forcecast> v) {
  if (v.size() != 3) throw std::invalid_argument("avoidance probe: v (3,)");
  AvoidanceProbe probe(std::move(params), pose, points);
  py::array_t<double> out(3);
  std::copy(v.data(), v.data() + 3, out.mutable_data());
  probe.avoid.project(out.mutable_data(), probe.m);
  return out;
}

// The CLIK's exact QP on its own, for tests against controllers/wbc/dual_qp.py:
// solve_dual_qp(H (n, n), g, lb, ub, C (m, n), b (m,), max_steps) -> (x, status, steps, active).
py::tuple probe_dual_qp(const Eigen::MatrixXd& H, const Eigen::VectorXd& g, const Eigen::VectorXd& lb,
                        const Eigen::VectorXd& ub, const Eigen::MatrixXd& C, const Eigen::VectorXd& b,
                        int max_steps) {
  const auto n = g.size();
  if (H.rows() != n || H.cols() != n || lb.size() != n || ub.size() != n || C.rows() != b.size() ||
      (C.rows() > 0 && C.cols() != n))
    throw std::invalid_argument("solve_dual_qp: H (n, n), g, lb, ub (n,), C (m, n), b (m,)");
  cocarry::DualQP qp;
  const int status = qp.solve(H, g, lb, ub, C.rows() > 0 ? C : Eigen::MatrixXd(0, n), b, max_steps);
  return py::make_tuple(qp.x, status, qp.steps, qp.active);
}

}  // namespace

PYBIND11_MODULE(_fast_loop, m) {
  m.doc() = "Compiled 1 kHz inner loop of CoCarryEnv (see cocarry_env/loop/compiled.py).";
  // A reference kept for the process's lifetime (released, so never decremented at exit).
  static py::handle simulation_error =
      py::object(py::module_::import("cocarry_env.errors").attr("SimulationError")).release();
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const cocarry::SimulationFailure& e) {
      PyErr_SetString(simulation_error.ptr(), e.what());
    }
  });
  bind_parameters<cocarry::ImpedanceParams>(m, "ImpedanceParams", [](auto& cls, py::list& names) {
    using Params = cocarry::ImpedanceParams;
    COCARRY_IMPEDANCE_PARAMETERS(COCARRY_BIND_FIELD)
  });
  bind_parameters<cocarry::ClikParams>(m, "ClikParams", [](auto& cls, py::list& names) {
    using Params = cocarry::ClikParams;
    COCARRY_CLIK_PARAMETERS(COCARRY_BIND_FIELD)
  });
  bind_parameters<cocarry::AvoidanceParams>(m, "AvoidanceParams", [](auto& cls, py::list& names) {
    using Params = cocarry::AvoidanceParams;
    COCARRY_AVOIDANCE_PARAMETERS(COCARRY_BIND_FIELD)
  });
  m.def("damper_rows", &probe_damper_rows, "The compiled damper rows (tests: avoidance.damper_rows)");
  m.def("solve_dual_qp", &probe_dual_qp, "The compiled exact QP (tests: dual_qp.solve_dual_qp)");
  m.def("project_base_velocity", &probe_project,
        "The compiled projection on the damper rows of the points (tests: avoidance.project_base_velocity)");
  py::class_<FastLoop>(m, "FastLoop")
      .def(py::init<std::uintptr_t, std::uintptr_t, std::uintptr_t, std::uintptr_t, py::object,
                    py::object, py::object, double>())
      .def_property_readonly("time_reached", &FastLoop::time_reached)
      .def("set_references", &FastLoop::set_references)
      .def("set_rotation", &FastLoop::set_rotation)
      .def("add_moca", &FastLoop::add_moca)
      .def("add_kairos", &FastLoop::add_kairos)
      .def("set_avoidance", &FastLoop::set_avoidance)
      .def("set_human", &FastLoop::set_human)
      .def("set_path", &FastLoop::set_path)
      .def("set_plan_samples", &FastLoop::set_plan_samples)
      .def("set_yaw", &FastLoop::set_yaw)
      .def("control_tick", &FastLoop::control_tick)
      .def("run", &FastLoop::run)
      .def("read_states", &FastLoop::read_states)
      .def("read_poses", &FastLoop::read_poses)
      .def("set_book", &FastLoop::set_book)
      .def("book_wrist_state", &FastLoop::book_wrist_state)
      .def("book_mocap_state", &FastLoop::book_mocap_state)
      .def("book_safety_state", &FastLoop::book_safety_state)
      .def("set_book_scripted_faults", &FastLoop::set_book_scripted_faults)
      .def("set_sensors", &FastLoop::set_sensors)
      .def("read_sensors", &FastLoop::read_sensors)
      .def("set_profiling", &FastLoop::set_profiling)
      .def("timings", &FastLoop::timings)
      .def_property_readonly("n_robots", &FastLoop::n_robots);
  cocarry::bind_builtin_policies(m);
  py::class_<BatchStepper>(m, "BatchStepper")
      .def(py::init<const py::list&, const py::list&, const py::list&, int>())
      .def("run", &BatchStepper::run, py::arg("n"), py::arg("t").noconvert(), py::arg("active"),
           py::arg("twist_mode"))
      .def("sense", &BatchStepper::sense)
      // The arrays written in place are taken as they are (noconvert): a converted copy would
      // take the writes and drop them, so a wrong dtype or layout raises TypeError instead.
      .def("step", &BatchStepper::step, py::arg("n"), py::arg("t").noconvert(), py::arg("active"),
           py::arg("twist_mode"), py::arg("actions"), py::arg("obs").noconvert(), py::arg("rewards").noconvert(),
           py::arg("parts").noconvert(), py::arg("codes").noconvert(), py::arg("full_states"))
      .def("clip_actions", &BatchStepper::clip_actions, py::arg("raw"), py::arg("bound"), py::arg("active"),
           py::arg("out").noconvert(), py::arg("counts").noconvert())
      .def("rethrow", &BatchStepper::rethrow)
      .def_property_readonly("n_copies", &BatchStepper::n_copies)
      .def_property_readonly("n_threads", &BatchStepper::n_threads);
}
