// The batched env's motion capture and the ACI angular extension's observation entries, for
// the compiled bookkeeping (struct Book in _fast_loop.cpp; included from there, after Buffer).
//
// MocapBook is cocarry_env/sensing/mocap.py's MotionCapture, whole, function by function:
//   observe_ticks   <- MotionCapture.observe_ticks
//   observe         <- MotionCapture.observe
//   sample          <- MotionCapture._sample (dropouts, then freezes: FaultWindows)
//   store           <- MotionCapture._store
//   send            <- MotionCapture._send / _push (the latency's ring buffer)
//   advance_noise   <- MotionCapture._advance_noise (velocity and yaw-rate noise)
// A sample carries the velocity (3) and the human's yaw rate (1). Python fills it at every
// reset (MotionCapture.ring_state, noise_draws, yaw_noise_draws and fault_windows: the
// episode's randomness, drawn from the copy's own streams in the order the Python model takes
// it); running past what was drawn raises, never a silently different episode.
//
// AngularBook is TaskRules.angular_row with RobotIO.wrist_torque (cocarry_env/world/robot.py).
// Included inside _fast_loop.cpp's anonymous namespace (it uses Buffer and py from there), so it
// includes nothing itself.
#pragma once

// One fault kind's windows (sensing/mocap.py's _Faults): the random ones, sorted and disjoint,
// complete up to `horizon`; and the scripted ones. Active when t + tol lies in one, half-open.
struct FaultWindows {
  std::vector<double> start, end;        // random windows
  std::vector<double> s_start, s_end;    // scripted windows
  double horizon = HUGE_VAL;
  size_t next = 0;  // the first random window not over yet

  void load(const py::dict& w) {
    auto take = [](const py::object& a, std::vector<double>& lo, std::vector<double>& hi) {
      auto rows = a.cast<py::array_t<double, py::array::c_style | py::array::forcecast>>();
      if (rows.ndim() != 2 || rows.shape(1) != 2) throw std::invalid_argument("set_book: fault windows are (m, 2)");
      for (py::ssize_t i = 0; i < rows.shape(0); ++i) {
        lo.push_back(rows.at(i, 0));
        hi.push_back(rows.at(i, 1));
      }
    };
    take(w["random"], start, end);
    take(w["scripted"], s_start, s_end);
    horizon = w["horizon"].cast<double>();
  }

  // The scripted windows (k, 2) only, replacing these (faults scheduled after the reset).
  void set_scripted(const py::object& a) {
    auto rows = a.cast<py::array_t<double, py::array::c_style | py::array::forcecast>>();
    if (rows.ndim() != 2 || rows.shape(1) != 2) throw std::invalid_argument("scripted fault windows are (k, 2)");
    s_start.clear();
    s_end.clear();
    for (py::ssize_t i = 0; i < rows.shape(0); ++i) {
      s_start.push_back(rows.at(i, 0));
      s_end.push_back(rows.at(i, 1));
    }
  }

  // _Faults.active(t), with tt = t + tol.
  bool active(double tt) {
    while (next < start.size() && tt >= end[next]) ++next;
    if (tt >= horizon)
      throw std::runtime_error("motion capture: the episode's fault windows are used up");
    if (next < start.size() && tt >= start[next]) return true;
    for (size_t i = 0; i < s_start.size(); ++i)
      if (s_start[i] <= tt && tt < s_end[i]) return true;
    return false;
  }
};

struct MocapBook {
  static constexpr int W = 4;  // one sample: velocity (3), yaw rate (1)
  bool every_tick = false, sent_now = false;
  bool fresh = false;  // the last observe delivered a sample (MotionCapture.fresh)
  double period = 0.0, latency = 0.0, tol = 0.0, t0 = 0.0, t = 0.0, t_delivered = 0.0;
  long long k_next = 0;
  std::vector<double> ring_t, ring_x;  // (cap,), (cap, W)
  int head = 0, count = 0;
  double delivered[W] = {0, 0, 0, 0};
  double last[W] = {0, 0, 0, 0};  // the last measured sample: what a freeze keeps sending
  double yaw_true = 0.0;
  // Noise (Ornstein-Uhlenbeck, exact between samples): std > 0 draws from its draws in order.
  double noise_std = 0.0, noise_tau = 0.0, t_noise = 0.0;  // noise_tau 0: white per sample
  double noise[3] = {0, 0, 0};
  double yaw_std = 0.0, yaw_noise = 0.0;
  std::vector<double> draws, yaw_draws;  // (n, 3), (n,)
  size_t next_draw = 0, next_yaw = 0;
  FaultWindows dropouts, freezes;

  // The state MotionCapture.ring_state describes, with the episode's draws and windows.
  void load(const py::dict& b) {
    every_tick = b["every_tick"].cast<bool>();
    sent_now = b["sent_now"].cast<bool>();
    period = b["period"].cast<double>();
    latency = b["latency"].cast<double>();
    tol = b["tol"].cast<double>();
    t0 = b["t0"].cast<double>();
    t = b["t"].cast<double>();
    t_delivered = b["t_delivered"].cast<double>();
    k_next = b["k_next"].cast<long long>();
    auto rt = b["ring_t"].cast<std::vector<double>>();  // oldest first
    auto rv = b["ring_v"].cast<std::vector<double>>();
    auto ry = b["ring_yaw"].cast<std::vector<double>>();
    auto dv = b["delivered"].cast<std::vector<double>>();
    auto ls = b["last"].cast<std::vector<double>>();
    if (rv.size() != 3 * rt.size() || ry.size() != rt.size() || dv.size() != 3 || ls.size() != W)
      throw std::invalid_argument("set_book: ring buffer or delivered sample misshapen");
    const size_t cap = std::max<size_t>(b["capacity"].cast<size_t>(), rt.size() + 1);
    ring_t.assign(cap, 0.0);
    ring_x.assign(W * cap, 0.0);
    for (size_t j = 0; j < rt.size(); ++j) {
      ring_t[j] = rt[j];
      for (int a = 0; a < 3; ++a) ring_x[W * j + a] = rv[3 * j + a];
      ring_x[W * j + 3] = ry[j];
    }
    head = 0;
    count = static_cast<int>(rt.size());
    for (int a = 0; a < 3; ++a) delivered[a] = dv[a];
    delivered[3] = b["delivered_yaw"].cast<double>();
    for (int a = 0; a < W; ++a) last[a] = ls[a];
    yaw_true = b["yaw_true"].cast<double>();
    noise_std = b["noise_std"].cast<double>();
    noise_tau = b["noise_tau"].cast<double>();
    t_noise = b["t_noise"].cast<double>();
    auto nz = b["noise"].cast<std::vector<double>>();
    if (nz.size() != 3) throw std::invalid_argument("set_book: noise state misshapen");
    for (int a = 0; a < 3; ++a) noise[a] = nz[a];
    auto d = b["draws"].cast<py::array_t<double, py::array::c_style | py::array::forcecast>>();
    draws.assign(d.data(), d.data() + d.size());
    if (draws.size() % 3 != 0) throw std::invalid_argument("set_book: noise draws misshapen");
    yaw_std = b["yaw_noise_std"].cast<double>();
    yaw_noise = b["yaw_noise"].cast<double>();
    auto yd = b["yaw_draws"].cast<py::array_t<double, py::array::c_style | py::array::forcecast>>();
    yaw_draws.assign(yd.data(), yd.data() + yd.size());
    next_draw = next_yaw = 0;
    auto faults = b["faults"].cast<py::dict>();
    dropouts = FaultWindows();
    freezes = FaultWindows();
    dropouts.load(faults["dropouts"].cast<py::dict>());
    freezes.load(faults["freezes"].cast<py::dict>());
  }

  double age() const { return t - t_delivered; }

  // MotionCapture.observe_ticks: n ticks at times (n,), true velocities vh (n, 3) and, when
  // not null, the human's yaw rates yaw (n,).
  void observe_ticks(int n, const double* times, const double* vh, const double* yaw) {
    if (n == 0) return;
    bool observed_last = false;
    for (int k = 0; k < n; ++k) {
      const double tk = times[k];
      const bool sample_due = every_tick || tk + tol >= t0 + static_cast<double>(k_next) * period;
      const bool delivery_due = count && ring_t[head] <= tk + tol - latency;
      observed_last = sample_due || delivery_due || tk < t - tol;
      if (observed_last) observe(tk, &vh[3 * k], yaw ? &yaw[k] : nullptr);
    }
    if (!observed_last) {
      t = times[n - 1];
      if (yaw) yaw_true = yaw[n - 1];
      sent_now = false;
      fresh = false;
    }
  }

 private:
  void observe(double tk, const double* v, const double* yaw) {
    if (tk < t - tol) throw cocarry::SimulationFailure("MotionCapture: time went backwards");
    t = tk;
    if (yaw) yaw_true = *yaw;
    if (every_tick) {
      sample(tk, v);
    } else if (tk + tol >= t0 + static_cast<double>(k_next) * period) {
      k_next = static_cast<long long>(std::floor((tk + tol - t0) / period)) + 1;
      sample(tk, v);
    }
    fresh = sent_now;  // zero latency: send delivered it already
    sent_now = false;
    const double deadline = tk + tol - latency;
    const int cap = static_cast<int>(ring_t.size());
    while (count && ring_t[head] <= deadline) {
      for (int a = 0; a < W; ++a) delivered[a] = ring_x[W * head + a];
      t_delivered = ring_t[head];
      head = (head + 1) % cap;
      --count;
      fresh = true;
    }
  }

  void sample(double tk, const double* v) {
    if (dropouts.active(tk + tol)) return;  // lost on the link: the delivered value is held
    if (freezes.active(tk + tol)) {  // stuck: the stream looks alive but repeats itself
      send(tk, last);
      return;
    }
    store(tk, v);
  }

  void store(double tk, const double* v) {
    if (noise_std > 0.0 || yaw_std > 0.0) advance_noise(tk);
    for (int a = 0; a < 3; ++a) last[a] = noise_std > 0.0 ? v[a] + noise[a] : v[a];
    last[3] = yaw_true + yaw_noise;
    send(tk, last);
  }

  void advance_noise(double tk) {
    const double dt = tk - t_noise;
    t_noise = tk;
    const double a = noise_tau == 0.0 ? 0.0 : std::exp(-dt / noise_tau);
    if (noise_std > 0.0) {  // (without it Python's draws are multiplied by 0: none kept)
      if (next_draw + 3 > draws.size())
        throw std::runtime_error("motion capture: the episode's noise draws are used up");
      const double gain = noise_std * std::sqrt(1.0 - a * a);
      for (int i = 0; i < 3; ++i) {
        noise[i] *= a;
        noise[i] += gain * draws[next_draw + i];
      }
      next_draw += 3;
    }
    if (yaw_std > 0.0) {
      if (next_yaw >= yaw_draws.size())
        throw std::runtime_error("motion capture: the episode's yaw-rate noise draws are used up");
      yaw_noise = a * yaw_noise + (yaw_std * std::sqrt(1.0 - a * a)) * yaw_draws[next_yaw++];
    }
  }

  void send(double tk, const double* x) {
    if (latency == 0.0) {  // MotionCapture._send's hot path: no ring buffer
      for (int a = 0; a < W; ++a) delivered[a] = x[a];
      t_delivered = tk;
      sent_now = true;
      return;
    }
    int cap = static_cast<int>(ring_t.size());
    if (count == cap) {  // grow, oldest first (only with irregular tick times)
      std::vector<double> rt(2 * cap), rx(2 * W * cap);
      for (int j = 0; j < cap; ++j) {
        const int h = (head + j) % cap;
        rt[j] = ring_t[h];
        for (int a = 0; a < W; ++a) rx[W * j + a] = ring_x[W * h + a];
      }
      ring_t.swap(rt);
      ring_x.swap(rx);
      head = 0;
      cap *= 2;
    }
    const int j = (head + count) % cap;
    ring_t[j] = tk;
    for (int a = 0; a < W; ++a) ring_x[W * j + a] = x[a];
    ++count;
  }
};

// The angular extension's entries of a robot's row (TaskRules.angular_row): the tared wrist
// torque about the grasp point (RobotIO.wrist_torque), the reported yaw rate, the ee-to-human
// lever and the wrist's force tare.
struct AngularBook {
  struct Robot {
    int ft_site = 0, force_adr = 0, torque_adr = 0, hand_body = 0, grasp_site = 0;
    double hand_weight[3], tau_tare[3], f_tare[3];
  };
  bool on = false;
  int s_tau = 0, s_omega = 0, s_r = 0, s_tare = 0;
  std::vector<Robot> robots;  // by row
  Buffer site_xpos, site_xmat, subtree_com, sensordata;

  void load(const py::dict& b, size_t n_robots) {
    on = b["angular"].cast<bool>();
    if (!on) return;
    auto s = b["angular_slices"].cast<std::vector<int>>();
    if (s.size() != 4) throw std::invalid_argument("set_book: 4 angular layout entries");
    s_tau = s[0], s_omega = s[1], s_r = s[2], s_tare = s[3];
    site_xpos = Buffer(b["site_xpos"], 3, "site_xpos");
    site_xmat = Buffer(b["site_xmat"], 9, "site_xmat");
    subtree_com = Buffer(b["subtree_com"], 3, "subtree_com");
    sensordata = Buffer(b["sensordata"], 1, "sensordata");
    auto list = b["wrist_torque"].cast<py::list>();
    if (list.size() != n_robots) throw std::invalid_argument("set_book: one wrist_torque entry per robot");
    robots.assign(n_robots, Robot());
    for (auto item : list) {
      auto d = item.cast<py::dict>();
      const int row = d["row"].cast<int>();
      if (row < 0 || row >= static_cast<int>(n_robots)) throw std::invalid_argument("set_book: robot row out of range");
      Robot& r = robots[row];
      r.ft_site = d["ft_site"].cast<int>();
      r.force_adr = d["force_adr"].cast<int>();
      r.torque_adr = d["torque_adr"].cast<int>();
      r.hand_body = d["hand_body"].cast<int>();
      r.grasp_site = d["grasp_site"].cast<int>();
      if (r.ft_site < 0 || 9 * (r.ft_site + 1) > site_xmat.size || r.grasp_site < 0 ||
          3 * (r.grasp_site + 1) > site_xpos.size || r.hand_body < 0 || 3 * (r.hand_body + 1) > subtree_com.size ||
          r.force_adr < 0 || r.force_adr + 3 > sensordata.size || r.torque_adr < 0 || r.torque_adr + 3 > sensordata.size)
        throw std::invalid_argument("set_book: a wrist_torque index is out of range");
      auto w = d["hand_weight"].cast<std::vector<double>>();
      auto tt = d["tau_tare"].cast<std::vector<double>>();
      auto ft = d["f_tare"].cast<std::vector<double>>();
      if (w.size() != 3 || tt.size() != 3 || ft.size() != 3) throw std::invalid_argument("set_book: wrist_torque vectors have 3 axes");
      for (int a = 0; a < 3; ++a) r.hand_weight[a] = w[a], r.tau_tare[a] = tt[a], r.f_tare[a] = ft[a];
    }
  }

  // RobotIO.wrist_torque: tau = (c - p_site) x w - R tau_sensor + (p_site - p_grasp) x f_raw - tare,
  // f_raw = w - R f_sensor (RobotIO.raw_wrist_force).
  void wrist_torque(const Robot& r, double* out) {
    const double* R = &site_xmat[9 * r.ft_site];
    const double* p = &site_xpos[3 * r.ft_site];
    const double* g = &site_xpos[3 * r.grasp_site];
    const double* c = &subtree_com[3 * r.hand_body];
    const double* fs = &sensordata[r.force_adr];
    const double* ts = &sensordata[r.torque_adr];
    const double* w = r.hand_weight;
    double f[3], lc[3] = {c[0] - p[0], c[1] - p[1], c[2] - p[2]}, lg[3] = {p[0] - g[0], p[1] - g[1], p[2] - g[2]};
    for (int a = 0; a < 3; ++a) f[a] = w[a] - (R[3 * a] * fs[0] + R[3 * a + 1] * fs[1] + R[3 * a + 2] * fs[2]);
    for (int a = 0; a < 3; ++a) {
      const int b = (a + 1) % 3, e = (a + 2) % 3;
      const double lever = lc[b] * w[e] - lc[e] * w[b];
      const double rt = R[3 * a] * ts[0] + R[3 * a + 1] * ts[1] + R[3 * a + 2] * ts[2];
      out[a] = ((lever - rt) + (lg[b] * f[e] - lg[e] * f[b])) - r.tau_tare[a];
    }
  }

  // TaskRules.angular_row: the angular extension's entries of robot_row's row o (omega_h: the
  // reported yaw rate [rad/s]; p_ee, p_h: the hand's and the human's positions [m]).
  void angular_row(double* o, int robot_row, double omega_h, const double* p_ee, const double* p_h) {
    const Robot& r = robots[robot_row];
    double tau[3];
    wrist_torque(r, tau);
    for (int a = 0; a < 3; ++a) {
      o[s_tau + a] = tau[a];
      o[s_r + a] = p_ee[a] - p_h[a];
      o[s_tare + a] = r.f_tare[a];
    }
    o[s_omega] = omega_h;
  }
};
