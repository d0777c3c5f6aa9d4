// The Book's safety monitor and step infos (included by _fast_loop.cpp before struct Book;
// uses its Buffer and Robot). Two parts, each the mirror of one Python piece:
//
//   SafetyBook  <- cocarry_env/sensing/safety.py, HumanSafetyMonitor.update (and the latched
//                  protective stop CoCarryEnv.judge_step acts on)
//   InfoBook    <- cocarry_env/envs/infos.py, StepInfos.agent_info's arrays: the sensing
//                  buffers, Eq. 1 on each wrist (controllers/admittance.py), the limit counts
//                  (cocarry_env/task/limits.py, LimitCounter.count), the ideal wrist sensor's
//                  saturated samples (sensing/wrist.py), the monitor's peaks and events, and
//                  StepInfos.obstacle_clearance (mj_geomDistance through its address)
//
// Python hands both over at every reset (HumanSafetyMonitor.compiled_book,
// cocarry_env/envs/info_arrays.py); tests/test_vector_infos.py checks them at 1e-9.
#pragma once

// An int64 numpy array written in place (the batched env's info arrays).
struct IntView {
  py::array array;
  long long* data = nullptr;
  py::ssize_t size = 0;

  IntView() = default;
  IntView(const py::object& obj, py::ssize_t size_needed, const char* name) {
    if (!py::isinstance<py::array>(obj))
      throw std::invalid_argument(std::string(name) + ": expected a numpy array");
    array = py::reinterpret_borrow<py::array>(obj);
    if (!array.dtype().is(py::dtype::of<long long>()) || !array.writeable() ||
        !(array.flags() & py::array::c_style) || array.size() != size_needed)
      throw std::invalid_argument(std::string(name) + ": expected a writeable C-contiguous int64 array of " +
                                  std::to_string(size_needed));
    data = static_cast<long long*>(array.mutable_data());
    size = array.size();
  }
  long long& operator[](py::ssize_t i) { return data[i]; }
};

// HumanSafetyMonitor.update on the regions' forces (magnitudes): peaks, the time above the
// quasi-static limit (backward rectangle rule), the violation kinds, the events (a region
// entering a kind it was not in) and the latched stop request.
struct SafetyBook {
  bool on = false;               // update at every step (infos on, or the protective stop)
  bool protective_stop = false;  // a violation latches the stop
  double duration = 0.5, tol = 0.0;
  std::vector<double> qs, tr;    // per region: quasi-static and transient limits [N]
  bool started = false;          // HumanSafetyMonitor._t is not None
  double t = 0.0;
  std::vector<double> peak, above, total_above;
  std::vector<int> kind;         // 0 none, 1 transient, 2 quasi_static, 3 invalid (VIOLATION_KINDS + 1)
  long long events = 0;
  // Each event (HumanSafetyMonitor.events): its time [s], region index, kind, force [N].
  std::vector<double> event_t, event_force;
  std::vector<int> event_region, event_kind;
  bool stop = false;

  void set(const py::dict& d, py::ssize_t n_regions) {
    on = d["on"].cast<bool>();
    protective_stop = d["protective_stop"].cast<bool>();
    duration = d["transient_duration"].cast<double>();
    tol = d["tol"].cast<double>();
    qs = d["quasi_static"].cast<std::vector<double>>();
    tr = d["transient"].cast<std::vector<double>>();
    if (static_cast<py::ssize_t>(qs.size()) != n_regions || static_cast<py::ssize_t>(tr.size()) != n_regions)
      throw std::invalid_argument("set_book: safety limits need one value per region");
    started = false;
    t = 0.0;
    peak.assign(n_regions, 0.0);
    above.assign(n_regions, 0.0);
    total_above.assign(n_regions, 0.0);
    kind.assign(n_regions, 0);
    events = 0;
    event_t.clear();
    event_force.clear();
    event_region.clear();
    event_kind.clear();
    stop = false;
  }

  // The monitor's state for HumanSafetyMonitor.adopt_book_state: the last update's time (NaN
  // before the first), per region the peak, the time above the quasi-static limit now and in
  // all, the kind (0 none, 1 transient, 2 quasi_static, 3 invalid), the events and the stop.
  py::dict state() const {
    py::dict out;
    out["t"] = started ? t : std::nan("");
    out["peak"] = peak;
    out["above"] = above;
    out["total_above"] = total_above;
    out["kind"] = kind;
    out["event_t"] = event_t;
    out["event_region"] = event_region;
    out["event_kind"] = event_kind;
    out["event_force"] = event_force;
    out["stop"] = stop;
    return out;
  }

  // One update at time t [s] with the regions' forces f [N]; returns the stop request.
  bool update(double time, const double* f) {
    if (!std::isfinite(time)) throw cocarry::SimulationFailure("HumanSafetyMonitor.update: time must be finite");
    if (started && time < t) throw cocarry::SimulationFailure("HumanSafetyMonitor.update: time went backwards");
    const double dt = started ? time - t : 0.0;
    started = true;
    t = time;
    bool any = false;
    for (size_t i = 0; i < qs.size(); ++i) {
      const double fi = f[i];
      int k = 0;
      if (!std::isfinite(fi)) {
        k = 3;  // fail safe: an unknown force counts as above
        above[i] += dt;
        total_above[i] += dt;
      } else {
        peak[i] = std::max(peak[i], fi);
        if (fi > qs[i]) {
          above[i] += dt;
          total_above[i] += dt;
        } else {
          above[i] = 0.0;
        }
        if (fi > tr[i]) k = 1;
        else if (fi > qs[i] && above[i] >= duration - tol) k = 2;
      }
      if (k != 0) {
        any = true;
        if (k != kind[i]) {
          ++events;
          event_t.push_back(time);
          event_region.push_back(static_cast<int>(i));
          event_kind.push_back(k);
          event_force.push_back(fi);
        }
      }
      kind[i] = k;
    }
    if (any && protective_stop) stop = true;
    return stop;
  }
};

// One robot's wrist sensor counts (WristSensor's saturated_samples, spikes, drift_magnitude).
struct WristCounts {
  long long saturated_samples = 0, spikes = 0;
  double drift = 0.0;  // [N]
};

// One copy's step infos, written into its rows of the batched env's info arrays (views,
// (n_robots, ...) each, agent order = robot row).
struct InfoBook {
  bool on = false;
  // Eq. 1 per robot row: a, b, deadband (3 each) and the filter state.
  std::vector<double> adm_a, adm_b, adm_db, adm_v;
  std::vector<char> adm_use_db;
  // LimitCounter's tables: per robot row, its joints' bounds (q within [lo, hi], |v| <= v_hi),
  // its force-limited actuators and their bounds, and the torque-clip counts already seen.
  std::vector<std::vector<double>> q_lo, q_hi, v_hi, f_hi;
  std::vector<std::vector<int>> act;
  std::vector<long long> sat_seen;
  double ee_speed_sq = 0.0;
  std::vector<int> base_qpos;  // (n_robots, 3) x, y, yaw
  // Destinations (the batched env's rows for this copy).
  Buffer time, v_adm, f_ee, f_human, f_regions, p_ee, p_h, v_h, f_regions_total, base_pose, peaks, drift;
  IntView obs_clipped, torque_saturated, limits, events, saturated_samples, spikes;
  IntView ctrl_saturated;  // the source: the env's MOCA torque-clip tick counts (LoopBuffers.ctrl_saturated)
  // StepInfos.obstacle_clearance: per robot row its (base geom, obstacle geom) pairs, the cap
  // [m], MuJoCo's mj_geomDistance (through its address, as mj_multiRay) and the destination.
  using GeomDistance = double (*)(const void*, void*, int, int, double, double*);
  GeomDistance geom_distance = nullptr;
  std::vector<std::vector<std::pair<int, int>>> clearance_pairs;
  double clearance_cap = 0.0;
  Buffer clearance, geom_xpos, geom_xmat, geom_aabb;  // MjData's poses, MjModel's local boxes
  std::vector<int> geom_bounded;  // per geom: 1 if its box bounds it (not a plane)

  void set(const py::dict& d, int n_rob, py::ssize_t n_regions) {
    on = true;
    const auto lists = [&](const char* key) {
      auto v = d[key].cast<std::vector<std::vector<double>>>();
      if (static_cast<int>(v.size()) != n_rob) throw std::invalid_argument(std::string("set_book: ") + key);
      return v;
    };
    const auto flat = [&](const char* key, size_t n) {
      auto v = d[key].cast<std::vector<double>>();
      if (v.size() != n) throw std::invalid_argument(std::string("set_book: ") + key + " misshapen");
      return v;
    };
    adm_a = flat("adm_a", 3 * n_rob);
    adm_b = flat("adm_b", 3 * n_rob);
    adm_db = flat("adm_deadband", 3 * n_rob);
    adm_v = flat("adm_v", 3 * n_rob);
    adm_use_db.assign(n_rob, 0);
    for (int i = 0; i < n_rob; ++i)
      for (int k = 0; k < 3; ++k) adm_use_db[i] = adm_use_db[i] || adm_db[3 * i + k] > 0.0;
    q_lo = lists("q_lo");
    q_hi = lists("q_hi");
    v_hi = lists("v_hi");
    f_hi = lists("f_hi");
    act = d["act"].cast<std::vector<std::vector<int>>>();
    if (static_cast<int>(act.size()) != n_rob) throw std::invalid_argument("set_book: act");
    for (int i = 0; i < n_rob; ++i)
      if (act[i].size() != f_hi[i].size() || q_lo[i].size() != q_hi[i].size() || q_lo[i].size() != v_hi[i].size())
        throw std::invalid_argument("set_book: limit tables misshapen");
    sat_seen = d["sat_seen"].cast<std::vector<long long>>();
    if (static_cast<int>(sat_seen.size()) != n_rob) throw std::invalid_argument("set_book: sat_seen");
    ee_speed_sq = d["ee_speed_limit"].cast<double>();
    ee_speed_sq *= ee_speed_sq;
    base_qpos = d["base_qpos"].cast<std::vector<int>>();
    if (static_cast<int>(base_qpos.size()) != 3 * n_rob) throw std::invalid_argument("set_book: base_qpos");
    const py::ssize_t n3 = 3 * n_rob, nr = n_rob * n_regions;
    time = Buffer(d["time"], n_rob, "infos.time");
    v_adm = Buffer(d["v_adm"], n3, "infos.v_adm");
    f_ee = Buffer(d["f_ee"], n3, "infos.f_ee");
    f_human = Buffer(d["f_human"], n3, "infos.f_human");
    f_regions = Buffer(d["f_human_regions"], nr, "infos.f_human_regions");
    p_ee = Buffer(d["p_ee"], n3, "infos.p_ee");
    p_h = Buffer(d["p_h"], n3, "infos.p_h");
    v_h = Buffer(d["v_h_true"], n3, "infos.v_h_true");
    f_regions_total = Buffer(d["f_human_regions_total"], nr, "infos.f_human_regions_total");
    base_pose = Buffer(d["base_pose"], n3, "infos.base_pose");
    peaks = Buffer(d["safety_peaks"], nr, "infos.safety_peaks");
    obs_clipped = IntView(d["obs_clipped"], n_rob, "infos.obs_clipped");
    torque_saturated = IntView(d["torque_saturated_ticks"], n_rob, "infos.torque_saturated_ticks");
    limits = IntView(d["limit_violations"], 4 * n_rob, "infos.limit_violations");
    events = IntView(d["safety_events"], n_rob, "infos.safety_events");
    saturated_samples = IntView(d["wrist_saturated_samples"], n_rob, "infos.wrist_saturated_samples");
    spikes = IntView(d["wrist_spikes"], n_rob, "infos.wrist_spikes");
    drift = Buffer(d["wrist_drift"], n_rob, "infos.wrist_drift");
    ctrl_saturated = IntView(d["ctrl_saturated"], n_rob, "infos.ctrl_saturated");
    clearance_pairs.clear();
    geom_distance = nullptr;
    if (d.contains("geom_distance")) {  // a scene with obstacles ("clearance_pairs", by robot row)
      geom_distance = reinterpret_cast<GeomDistance>(d["geom_distance"].cast<std::uintptr_t>());
      clearance_pairs = d["clearance_pairs"].cast<std::vector<std::vector<std::pair<int, int>>>>();
      clearance_cap = d["clearance_cap"].cast<double>();
      clearance = Buffer(d["obstacle_clearance"], n_rob, "infos.obstacle_clearance");
      geom_xpos = Buffer(d["geom_xpos"], 3, "infos.geom_xpos");
      geom_xmat = Buffer(d["geom_xmat"], 9, "infos.geom_xmat");
      geom_aabb = Buffer(d["geom_aabb"], 6, "infos.geom_aabb");
      geom_bounded = d["geom_bounded"].cast<std::vector<int>>();
      const auto n_geom = static_cast<int>(geom_bounded.size());
      if (geom_xpos.size != 3 * n_geom || geom_xmat.size != 9 * n_geom || geom_aabb.size != 6 * n_geom)
        throw std::invalid_argument("set_book: one pose, box and flag per geom");
      for (const auto& pairs : clearance_pairs)
        for (const auto& [g, o] : pairs)
          if (g < 0 || o < 0 || g >= n_geom || o >= n_geom)
            throw std::invalid_argument("set_book: a clearance pair's geom is out of range");
      if (geom_distance == nullptr || static_cast<int>(clearance_pairs.size()) != n_rob)
        throw std::invalid_argument("set_book: one list of clearance pairs per robot, and mj_geomDistance");
    }
  }

  // StepInfos.obstacle_clearance for every robot: the least distance of its base's geoms to
  // an obstacle, capped (m, d: MuJoCo's model and data; the caller catches MuJoCo's errors).
  // The same minimum, with fewer mj_geomDistance calls: the pairs in the order of their
  // bounding boxes' gap (world-aligned boxes around each geom's own box: a lower bound of
  // their distance where it is positive), stopping once a positive gap is no less than the
  // best distance found (overlapping boxes and a plane, unbounded, are always measured).
  void write_clearance(const void* m, void* d) {
    double fromto[6];
    for (size_t i = 0; i < clearance_pairs.size(); ++i) {
      const auto& pairs = clearance_pairs[i];
      gaps_.clear();
      for (size_t k = 0; k < pairs.size(); ++k) gaps_.emplace_back(box_gap(pairs[k].first, pairs[k].second), k);
      std::sort(gaps_.begin(), gaps_.end());
      double best = clearance_cap;
      for (const auto& [gap, k] : gaps_) {
        // Overlapping boxes (gap 0) bound nothing once best < 0 (a penetration): measure them all.
        if (gap > 0.0 && gap >= best) break;
        best = std::min(best, geom_distance(m, d, pairs[k].first, pairs[k].second, clearance_cap, fromto));
      }
      clearance[i] = best;
    }
  }

  // The gap between two geoms' world-aligned bounding boxes [m] (0 if they overlap; -inf for
  // a plane). Geom g's box: centre xpos + R c, half sizes |R| h (c, h: geom_aabb, local).
  double box_gap(int g, int o) const {
    if (!geom_bounded[g] || !geom_bounded[o]) return -HUGE_VAL;
    double sq = 0.0;
    for (int a = 0; a < 3; ++a) {
      double centre[2], half[2];
      const int ids[2] = {g, o};
      for (int j = 0; j < 2; ++j) {
        const double* R = geom_xmat.data + 9 * ids[j] + 3 * a;  // row a of the geom's rotation
        const double* box = geom_aabb.data + 6 * ids[j];
        centre[j] = geom_xpos.data[3 * ids[j] + a] + R[0] * box[0] + R[1] * box[1] + R[2] * box[2];
        half[j] = std::fabs(R[0]) * box[3] + std::fabs(R[1]) * box[4] + std::fabs(R[2]) * box[5];
      }
      const double gap = std::fabs(centre[0] - centre[1]) - half[0] - half[1];
      if (gap > 0.0) sq += gap * gap;
    }
    return std::sqrt(sq);
  }
  std::vector<std::pair<double, size_t>> gaps_;  // write_clearance's scratch

  // LimitCounter.count for robot r (its q, v and twist read at this step).
  void count_limits(const Robot& r, const double* actuator_force) {
    const int i = r.row;
    const auto& s = r.terms;
    bool over_q = false, over_v = false, at_force = false;
    for (size_t j = 0; j < q_lo[i].size(); ++j) {
      over_q = over_q || s.q[j] < q_lo[i][j] || s.q[j] > q_hi[i][j];
      over_v = over_v || std::fabs(s.v[j]) > v_hi[i][j];
    }
    for (size_t j = 0; j < act[i].size(); ++j) at_force = at_force || std::fabs(actuator_force[act[i][j]]) >= f_hi[i][j];
    const long long sat = ctrl_saturated[i];
    const bool torque_clipped = sat != sat_seen[i];
    sat_seen[i] = sat;
    const double sp = (s.twist[0] * s.twist[0] + s.twist[1] * s.twist[1]) + s.twist[2] * s.twist[2];
    limits[4 * i] += over_q;
    limits[4 * i + 1] += over_v;
    limits[4 * i + 2] += at_force || torque_clipped;
    limits[4 * i + 3] += sp > ee_speed_sq;
  }

  // This step's infos: what StepInfos.agent_info reads, after the step's sensing (sensed:
  // false after a divergence, when the env's judge_step does not run and the robots' states,
  // Eq. 1 and the limit counts stay as they were); wrist(row) gives a robot's WristCounts
  // (whichever wrist model the Book runs).
  template <class Wrist>
  void write(double t, bool sensed, const std::vector<Robot>& robots, const double* f_ee_now,
             const double* f_human_now, const double* f_regions_now, const double* f_total_now,
             py::ssize_t n_regions, const double* p_h_now, const double* v_h_now, const double* qpos,
             const double* actuator_force, const long long* obs_clips, const SafetyBook& safety,
             const Wrist& wrist) {
    for (const Robot& r : robots) {
      const int i = r.row;
      if (sensed) {
        cocarry::admittance_step(&adm_a[3 * i], &adm_b[3 * i], &adm_db[3 * i], adm_use_db[i], f_ee_now + 3 * i,
                        &adm_v[3 * i]);
        for (int a = 0; a < 3; ++a) p_ee[3 * i + a] = r.terms.p[a];
        count_limits(r, actuator_force);
      }
      time[i] = t;
      for (int a = 0; a < 3; ++a) {
        v_adm[3 * i + a] = adm_v[3 * i + a];
        f_ee[3 * i + a] = f_ee_now[3 * i + a];
        f_human[3 * i + a] = f_human_now[a];
        p_h[3 * i + a] = p_h_now[a];
        v_h[3 * i + a] = v_h_now[a];
        base_pose[3 * i + a] = qpos[base_qpos[3 * i + a]];
      }
      for (py::ssize_t e = 0; e < n_regions; ++e) {
        f_regions[n_regions * i + e] = f_regions_now[e];
        f_regions_total[n_regions * i + e] = f_total_now[e];
        peaks[n_regions * i + e] = safety.peak[e];
      }
      obs_clipped[i] = obs_clips[i];
      torque_saturated[i] = ctrl_saturated[i];
      events[i] = safety.events;
      const WristCounts w = wrist(i);
      saturated_samples[i] = w.saturated_samples;
      spikes[i] = w.spikes;
      drift[i] = w.drift;
    }
  }
};
