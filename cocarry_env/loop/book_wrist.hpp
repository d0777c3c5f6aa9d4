// The batched env's compiled bookkeeping (_fast_loop.cpp's Book), its wrist sensors and turning
// offsets:
//   WristBook::measure  <- cocarry_env/sensing/wrist.py's WristSensor.measure (bias drift,
//                          noise, spikes, saturation with its counts, the median3 filter)
//   TurnBook::offset    <- cocarry_env/envs/observations.py's ObservationWriter.turned_offsets
// The sensors' randomness is drawn by Python at each reset (WristSensor.compiled_state, from
// each sensor's own child streams, in the order measure draws it, already scaled), so the
// arithmetic here is measure's, in its order (raw += bias; raw += noise; raw += spike), to
// the bit. tests/test_vector_wrist.py checks the episodes against CoCarryEnv's.
#pragma once

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

#include "controllers/wbc/kernels.hpp"

namespace cocarry_book {

namespace py = pybind11;

// One robot's sensor: WristSensor's fields of the same names, and its episode's draws.
struct WristChannel {
  double bias[3] = {0, 0, 0};  // [N]
  double hist[9] = {0, 0, 0, 0, 0, 0, 0, 0, 0};  // the filter's last three samples, oldest first
  int n_hist = 0;
  long long samples = 0, saturated_samples = 0, saturated_axis_samples = 0, spikes = 0;
  double max_drift = 0.0;  // [N]
  long long horizon = 0;  // samples the draws cover, from the reset's next one (0: draws nothing)
  std::vector<double> drift, noise;  // (horizon, 3) scaled draws [N], empty when off
  std::vector<long long> spike_at;  // the samples (from the reset's next) with a spike
  std::vector<double> spike;  // (spike_at.size(), 3) [N]
  long long next = 0;  // this episode's samples taken here
  size_t next_spike = 0;

  double drift_magnitude() const {  // WristSensor.drift_magnitude
    return std::sqrt(bias[0] * bias[0] + bias[1] * bias[1] + bias[2] * bias[2]);
  }
};

inline std::vector<double> flat_rows(const py::handle& obj, const char* what) {
  auto a = obj.cast<py::array_t<double, py::array::c_style | py::array::forcecast>>();
  if (a.size() % 3 != 0) throw std::invalid_argument(std::string("set_book: wrist ") + what + " misshapen");
  return std::vector<double>(a.data(), a.data() + a.size());
}

struct WristBook {
  double saturation[3] = {0, 0, 0};  // [N] per axis
  bool median = false;
  std::vector<WristChannel> robots;  // by row

  // From TaskRules.compiled_book's "saturation" and ObservationWriter.compiled_book's
  // "wrist_median" and "wrist" (one WristSensor.compiled_state per robot).
  void set(const py::dict& b, size_t n_robots) {
    auto sat = b["saturation"].cast<std::vector<double>>();
    if (sat.size() != 3) throw std::invalid_argument("set_book: saturation has 3 axes");
    for (int a = 0; a < 3; ++a) saturation[a] = sat[a];
    median = b["wrist_median"].cast<bool>();
    auto states = b["wrist"].cast<py::list>();
    if (states.size() != n_robots) throw std::invalid_argument("set_book: one wrist sensor per robot");
    robots.assign(n_robots, WristChannel());
    for (size_t i = 0; i < n_robots; ++i) {
      auto s = states[i].cast<py::dict>();
      WristChannel& c = robots[i];
      auto bias = s["bias"].cast<std::vector<double>>();
      auto hist = s["hist"].cast<std::vector<double>>();
      if (bias.size() != 3 || hist.size() != 9) throw std::invalid_argument("set_book: wrist state misshapen");
      std::copy(bias.begin(), bias.end(), c.bias);
      std::copy(hist.begin(), hist.end(), c.hist);
      c.n_hist = s["n_hist"].cast<int>();
      c.samples = s["samples"].cast<long long>();
      c.saturated_samples = s["saturated_samples"].cast<long long>();
      c.saturated_axis_samples = s["saturated_axis_samples"].cast<long long>();
      c.spikes = s["spikes"].cast<long long>();
      c.max_drift = s["max_drift"].cast<double>();
      c.horizon = s["horizon"].cast<long long>();
      c.drift = flat_rows(s["drift"], "drift");
      c.noise = flat_rows(s["noise"], "noise");
      c.spike = flat_rows(s["spike"], "spike");
      c.spike_at = s["spike_at"].cast<std::vector<long long>>();
      const auto rows = static_cast<size_t>(3 * c.horizon);
      if ((!c.drift.empty() && c.drift.size() != rows) || (!c.noise.empty() && c.noise.size() != rows) ||
          c.spike.size() != 3 * c.spike_at.size())
        throw std::invalid_argument("set_book: wrist draws do not cover the horizon");
    }
  }

  // WristSensor.measure on robot `row`'s tared force f [N], in place.
  void measure(int row, double* f) {
    WristChannel& c = robots[row];
    if (!(std::isfinite(f[0]) && std::isfinite(f[1]) && std::isfinite(f[2])))
      throw cocarry::SimulationFailure("WristSensor.measure: the true force is not finite");
    const long long k = c.next++;
    if (c.horizon > 0 && k >= c.horizon)
      throw std::runtime_error("wrist sensor: the episode's draws are used up");
    double raw[3] = {f[0], f[1], f[2]};
    if (!c.drift.empty()) {
      for (int a = 0; a < 3; ++a) c.bias[a] += c.drift[3 * k + a];
      for (int a = 0; a < 3; ++a) raw[a] += c.bias[a];
      c.max_drift = std::max(c.max_drift, c.drift_magnitude());
    }
    if (!c.noise.empty())
      for (int a = 0; a < 3; ++a) raw[a] += c.noise[3 * k + a];
    if (c.next_spike < c.spike_at.size() && c.spike_at[c.next_spike] == k) {
      for (int a = 0; a < 3; ++a) raw[a] += c.spike[3 * c.next_spike + a];
      ++c.next_spike;
      ++c.spikes;
    }
    int n_clip = 0;
    for (int a = 0; a < 3; ++a) {
      if (raw[a] > saturation[a]) {
        raw[a] = saturation[a];
        ++n_clip;
      } else if (raw[a] < -saturation[a]) {
        raw[a] = -saturation[a];
        ++n_clip;
      }
    }
    if (n_clip) {
      ++c.saturated_samples;
      c.saturated_axis_samples += n_clip;
    }
    ++c.samples;
    if (!median) {
      for (int a = 0; a < 3; ++a) f[a] = raw[a];
      return;
    }
    double* h = c.hist;
    if (c.n_hist == 0) {  // the history starts filled with the first sample
      for (int j = 0; j < 3; ++j)
        for (int a = 0; a < 3; ++a) h[3 * j + a] = raw[a];
      c.n_hist = 3;
    } else {
      for (int a = 0; a < 3; ++a) {
        h[a] = h[3 + a];
        h[3 + a] = h[6 + a];
        h[6 + a] = raw[a];
      }
    }
    for (int a = 0; a < 3; ++a) {  // median(x, y, z) = max(min(x, y), min(max(x, y), z))
      const double lo = std::min(h[a], h[3 + a]), hi = std::min(std::max(h[a], h[3 + a]), h[6 + a]);
      f[a] = std::max(lo, hi);
    }
  }

  // The sensors' counts (WristSensor's attributes of the same names), one entry per robot row.
  py::dict state() const {
    const auto n = static_cast<py::ssize_t>(robots.size());
    py::array_t<long long> samples(n), saturated(n), axes(n), spikes(n);
    py::array_t<double> drift(n), max_drift(n);
    for (py::ssize_t i = 0; i < n; ++i) {
      const WristChannel& c = robots[i];
      samples.mutable_at(i) = c.samples;
      saturated.mutable_at(i) = c.saturated_samples;
      axes.mutable_at(i) = c.saturated_axis_samples;
      spikes.mutable_at(i) = c.spikes;
      drift.mutable_at(i) = c.drift_magnitude();
      max_drift.mutable_at(i) = c.max_drift;
    }
    py::dict d;
    d["samples"] = samples;
    d["saturated_samples"] = saturated;
    d["saturated_axis_samples"] = axes;
    d["spikes"] = spikes;
    d["drift_magnitude"] = drift;
    d["max_drift_magnitude"] = max_drift;
    return d;
  }
};

// The start offsets turned with the torso's heading since the reset (scenes with its yaw joint).
struct TurnBook {
  bool on = false;
  double heading0 = 0.0;  // [rad] at the reset

  // ObservationWriter.turned_offsets for one robot: offset0 (3,) [m] turned by the torso's yaw
  // (its joint's qpos [rad]) since the reset, as frames.rotate_z does, into out; or offset0
  // itself without the joint.
  const double* offset(const double* offset0, double heading, double* out) const {
    if (!on) return offset0;
    const double yaw = heading - heading0;
    const double c = std::cos(yaw), s = std::sin(yaw);
    out[0] = c * offset0[0] - s * offset0[1];
    out[1] = s * offset0[0] + c * offset0[1];
    out[2] = offset0[2];
    return out;
  }
};

}  // namespace cocarry_book
