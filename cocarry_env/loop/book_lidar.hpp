// Each robot's laser scanner in the batched env's compiled bookkeeping (the Book's `lidar`):
// cocarry_env/sensing/lidar.py's LaserScanner.update / scan / points_world, and the part of
// ObservationWriter.write (cocarry_env/envs/observations.py) that hands a scan's near returns
// to the robot's base avoidance and its ranges to the robot's observation row. Same formulas
// in the same order, on the Python scanner's own buffers (ranges, origin, beam directions,
// due time: written in place) and the controller's obstacle buffers (the points the compiled
// Avoidance of controllers/wbc/kernels.hpp reads); the range noise comes from standard normal
// draws Python takes from each scanner's own stream at the reset (LaserScanner.noise_draws).
// tests/test_vector_lidar.py checks scans and episodes against the Python code.
//
// Included by _fast_loop.cpp inside its anonymous namespace, after Buffer and int_list.

// mj_multiRay's C signature (mujoco.h: model, data, pnt, vec, geomgroup, flg_static,
// bodyexclude, geomid, dist, normal, nray, cutoff), called through its address in the MuJoCo
// library the bindings loaded (loop/compiled.py), as the loop calls mj_step.
using MultiRay = void (*)(const void*, void*, const double*, const double*, const unsigned char*, bool,
                          int, int*, double*, double*, int, double);

struct LidarScanner {
  int body = -1, yaw_qpos = -1;
  Buffer due, ranges, origin, vec;  // (1,), (n_beams,), (3,), (n_beams, 3): the Python scanner's
  std::vector<double> draws;        // (scans, n_beams) standard normals, in order
  size_t next_draw = 0;
  double reach = -1.0;  // returns closer than this [m] become obstacle points (< 0: no avoidance)
  Buffer points;        // the controller's (capacity, 2) obstacle points (with reach >= 0)
  py::array_t<long long> count;  // and its (1,) count
};

struct Lidar {
  bool on = false;
  MultiRay multi_ray = nullptr;
  int n_beams = 0, start = 0;  // beams per robot; where they start in a row
  double range_min = 0.0, range_max = 0.0, noise_std = 0.0, rate = 0.0, height = 0.0;
  std::vector<double> angles;  // LaserConfig.angles [rad]
  std::vector<LidarScanner> scanners;  // one per robot row
  std::vector<int> geom;  // mj_multiRay's outputs (n_beams,)
  std::vector<double> dist;

  // The Book's "lidar" entry (ObservationWriter.compiled_lidar, with the library's
  // "multi_ray" address added by CompiledLoop.set_book).
  void set(const py::dict& d, int n_robots, int obs_dim, py::ssize_t nbody, py::ssize_t nq) {
    multi_ray = reinterpret_cast<MultiRay>(d["multi_ray"].cast<std::uintptr_t>());
    start = d["start"].cast<int>();
    auto entries = d["scanners"].cast<py::list>();
    if (multi_ray == nullptr || static_cast<int>(entries.size()) != n_robots)
      throw std::invalid_argument("set_book: lidar needs mj_multiRay and one scanner per robot");
    scanners.clear();
    for (const auto& item : entries) {
      auto e = item.cast<py::dict>();
      if (scanners.empty()) {  // every robot's scanner has the env's one LaserConfig
        n_beams = e["n_beams"].cast<int>();
        range_min = e["range_min"].cast<double>();
        range_max = e["range_max"].cast<double>();
        noise_std = e["noise_std"].cast<double>();
        rate = e["rate"].cast<double>();
        height = e["height"].cast<double>();
        angles = e["angles"].cast<std::vector<double>>();
      }
      if (n_beams < 1 || static_cast<int>(angles.size()) != n_beams || start < 0 || start + n_beams > obs_dim ||
          !(rate > 0.0))
        throw std::invalid_argument("set_book: lidar layout, beams or rate misshapen");
      LidarScanner s;
      s.body = e["body"].cast<int>();
      s.yaw_qpos = e["yaw_qpos"].cast<int>();
      if (s.body < 0 || s.body >= nbody || s.yaw_qpos < 0 || s.yaw_qpos >= nq)
        throw std::invalid_argument("set_book: lidar body or yaw joint out of range");
      s.due = Buffer(e["due"], 1, "lidar due");
      s.ranges = Buffer(e["ranges"], n_beams, "lidar ranges");
      s.origin = Buffer(e["origin"], 3, "lidar origin");
      s.vec = Buffer(e["vec"], 3 * static_cast<py::ssize_t>(n_beams), "lidar vec");
      auto draws = e["draws"].cast<py::array_t<double, py::array::c_style | py::array::forcecast>>();
      s.draws.assign(draws.data(), draws.data() + draws.size());
      if (s.draws.size() % static_cast<size_t>(n_beams) != 0)
        throw std::invalid_argument("set_book: lidar draws misshapen");
      s.reach = e["reach"].cast<double>();
      if (s.reach >= 0.0) {
        s.points = Buffer(e["obstacles"], 0, "obstacles");
        s.count = e["n_obstacles"].cast<py::array_t<long long>>();
        if (s.points.array.ndim() != 2 || s.points.array.shape(1) != 2 || s.count.size() != 1)
          throw std::invalid_argument("set_book: the controller's obstacle buffers misshapen");
      }
      scanners.push_back(std::move(s));
    }
    geom.assign(n_beams, -1);
    dist.assign(n_beams, 0.0);
    on = true;
  }

  // LaserScanner.update's schedule: whether robot `row`'s scan is due at t [s] (then the due
  // time moves on: a fixed schedule, no catch-up bursts).
  bool due_now(int row, double t) {
    double& due = scanners[row].due[0];
    if (t + 1e-12 < due) return false;
    const double period = 1.0 / rate;
    due += period;
    if (due <= t) due = t + period;
    return true;
  }

  // LaserScanner.scan's rays (no allocation: MuJoCo errors jump out of here; see guarded()).
  void cast(int row, const void* m, void* d, const double* xpos, const double* qpos) {
    LidarScanner& s = scanners[row];
    s.origin[0] = xpos[3 * s.body];
    s.origin[1] = xpos[3 * s.body + 1];
    s.origin[2] = height;
    const double yaw = qpos[s.yaw_qpos];
    for (int k = 0; k < n_beams; ++k) {
      const double heading = angles[k] + yaw;
      s.vec[3 * k] = std::cos(heading);
      s.vec[3 * k + 1] = std::sin(heading);
      s.vec[3 * k + 2] = 0.0;
    }
    multi_ray(m, d, s.origin.data, s.vec.data, nullptr, true, s.body, geom.data(), dist.data(), nullptr, n_beams,
              range_max);
  }

  // The rest of LaserScanner.scan (a miss reads range_max, the noise, the clip), then what
  // ObservationWriter.write gives the avoidance: points_world(reach) into the controller's buffer.
  void finish(int row) {
    LidarScanner& s = scanners[row];
    const bool noisy = noise_std > 0.0;
    if (noisy && s.next_draw + n_beams > s.draws.size())
      throw std::runtime_error("laser scanner: the episode's noise draws are used up");
    for (int k = 0; k < n_beams; ++k) {
      double r = geom[k] >= 0 ? dist[k] : range_max;
      if (noisy) r += noise_std * s.draws[s.next_draw + k];
      s.ranges[k] = std::min(std::max(r, range_min), range_max);
    }
    if (noisy) s.next_draw += n_beams;
    if (s.reach < 0.0) return;
    const double below = std::min(s.reach, range_max - 1e-9);
    const long long capacity = s.points.array.shape(0);
    long long n = 0;
    for (int k = 0; k < n_beams; ++k) {
      const double r = s.ranges[k];
      if (!(r < below)) continue;
      if (n == capacity) throw std::runtime_error("obstacle points: more returns than the controller holds");
      s.points[2 * n] = s.origin[0] + r * s.vec[3 * k];
      s.points[2 * n + 1] = s.origin[1] + r * s.vec[3 * k + 1];
      ++n;
    }
    s.count.mutable_at(0) = n;
  }

  // ObservationWriter.write: the held ranges into the row's lidar slots.
  void write(int row, double* o) {
    const LidarScanner& s = scanners[row];
    for (int k = 0; k < n_beams; ++k) o[start + k] = s.ranges.data[k];
  }
};
