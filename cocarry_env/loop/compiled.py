"""The env's compiled inner loop (:class:`CompiledLoop`, one implementation of
:class:`cocarry_env.loop.reference.InnerLoop`): what runs every physics tick, in C++
(``_fast_loop.cpp``).

Per tick the env sets the human's leg targets, integrates each robot's ``x_d``, runs every
whole-body controller and steps MuJoCo. In Python that costs ~10x a raw ``mj_step`` (about
a hundred small numpy and Pinocchio calls per robot); the compiled loop does the same work
with Pinocchio's C++ algorithms and calls ``mj_step`` through MuJoCo's C library.

The same computation, not a shortcut: the loop evaluates the formulas of
:mod:`controllers.wbc.impedance`, :mod:`controllers.wbc.clik_qp` (transcribed into
``controllers/wbc/kernels.hpp``, MuJoCo-free like the rest of ``controllers/``),
:mod:`cocarry_env.world.human`, :mod:`cocarry_env.paths.paper` and :mod:`cocarry_env.paths.waypoints` (the
sampled plan of free paths) in the same order, on a Pinocchio model
copied joint by joint from the Python one (itself built from the MJCF in ``assets/``). The
numbers agree to round-off (Eigen's Cholesky and products instead of LAPACK's and BLAS's;
episodes to 1e-9), not bit for bit. Each law's parameters come from its Python parameter
dataclass (``ImpedanceLawParameters``, ``ClikLawParameters``: derived from the config in one
place) through a typed C++ struct with the same field list (:func:`kernel_parameters`
refuses a field either side lacks). A MuJoCo error (it would otherwise end the process:
the loop calls ``mj_step`` outside the bindings) raises
:class:`~cocarry_env.errors.SimulationError`, as the env does for the Python loop.
It owns no state: it reads and writes the numpy buffers of the env and of its controllers
in place (references, base admittance velocity, CLIK arm target, RobotState arrays), so the
Python objects stay current and either path can run any tick. Base obstacle avoidance
(``AvoidanceLawParameters``, ``AvoidanceParams``) runs in the kernels on the obstacle points
the env hands the controller (its ``ObstaclePoints`` buffer, read in place). ProxSuite stays
in Python: on ticks where a joint bound binds, the CLIK calls its controller's own
``solve_qp``, and where a velocity damper binds, its ``solve_dampers_in_buffers``.
``tests/test_fast_loop.py`` checks both paths against each other.

Choose with ``EnvConfig(backend=...)`` (:func:`make_inner_loop`): ``"auto"`` (compiled when
built and able to run every controller, else Python with a warning), ``"compiled"`` or
``"python"``.
"""

from __future__ import annotations

import ctypes
import dataclasses
import functools
import os
import warnings

import mujoco
import numpy as np

from cocarry_env.errors import ConfigError
from cocarry_env.loop.reference import InnerLoop, LoopParts, PythonLoop
from cocarry_env.paths.paper import PathPlan
from controllers.robot_model import RobotModel
from controllers.wbc.avoidance import AvoidanceLawParameters
from controllers.wbc.clik_law import ClikLawParameters
from controllers.wbc.clik_qp import ClikController
from controllers.wbc.impedance import ImpedanceController, ImpedanceLawParameters

try:
    from cocarry_env.loop import _fast_loop
except ImportError as _exc:  # not built (no compiler when installed)
    _fast_loop = None
    IMPORT_ERROR: str | None = str(_exc)
else:
    IMPORT_ERROR = None

__all__ = ["STEP_REASONS", "BatchRunner", "CompiledLoop", "available", "kernel_parameters", "kernel_struct",
           "make_inner_loop", "pinocchio_model_spec", "IMPORT_ERROR"]


#: :meth:`BatchRunner.step`'s codes, by value: the termination reason of each (None: running or
#: truncated).
STEP_REASONS: tuple[str | None, ...] = (None, None, "object_dropped", "physics_diverged", "protective_stop")


def available() -> bool:
    """True when the compiled loop was built with the package."""
    return _fast_loop is not None


@functools.cache
def _mujoco_library() -> ctypes.CDLL:
    """The MuJoCo library the Python bindings already loaded."""
    pkg = os.path.dirname(mujoco.__file__)
    names = [n for n in os.listdir(pkg) if n.startswith("libmujoco.so")]
    if not names:
        raise ConfigError(f"libmujoco.so not found next to the mujoco bindings in {pkg}")
    return ctypes.CDLL(os.path.join(pkg, sorted(names)[-1]))


def _mujoco_addresses() -> tuple[int, int]:
    """Addresses of ``mj_step`` and of the ``mju_user_error`` handler slot in the MuJoCo
    library (the loop installs its own handler there while it steps, so a MuJoCo error raises
    SimulationError instead of ending the process)."""
    lib = _mujoco_library()
    slot = ctypes.c_void_p.in_dll(lib, "mju_user_error")
    return ctypes.cast(lib.mj_step, ctypes.c_void_p).value, ctypes.addressof(slot)


def pinocchio_model_spec(model: RobotModel) -> dict:
    """Everything the C++ side needs to rebuild ``model.pin_model`` joint by joint."""
    pm = model.pin_model
    joints = []
    for i in range(1, pm.njoints):
        jm = pm.joints[i]
        placement = pm.jointPlacements[i]
        inertia = pm.inertias[i]
        entry = {
            "name": pm.names[i],
            "type": jm.shortname(),
            "parent": int(pm.parents[i]),
            "rotation": np.array(placement.rotation),
            "translation": np.array(placement.translation),
            "mass": float(inertia.mass),
            "lever": np.array(inertia.lever),
            "inertia": np.array(inertia.inertia),
        }
        if entry["type"].endswith("Unaligned"):
            entry["axis"] = np.array(jm.extract().axis)
        joints.append(entry)
    frame = pm.frames[model.ee_frame_id]
    return {
        "joints": joints,
        "armature": np.array(pm.armature),
        "gravity": np.array(pm.gravity.linear),
        "ee_parent": int(frame.parentJoint),
        "ee_rotation": np.array(frame.placement.rotation),
        "ee_translation": np.array(frame.placement.translation),
    }


def _state_buffers(state) -> dict:
    return {name: getattr(state, name) for name in
            ("q", "v", "p_world_ee", "R_world_ee", "twist_ee_world", "J_ee_world", "M", "nle", "g")}


def kernel_struct(law_type: type):
    """The compiled kernel's typed parameter struct for a Python law's parameter dataclass
    (``ImpedanceLawParameters`` -> ``ImpedanceParams``, ``ClikLawParameters`` -> ``ClikParams``;
    a subclass maps to its base's struct)."""
    if _fast_loop is None:
        raise ConfigError(f"the compiled loop is not built ({IMPORT_ERROR}); use backend='python'")
    structs = {ImpedanceLawParameters: _fast_loop.ImpedanceParams, ClikLawParameters: _fast_loop.ClikParams,
               AvoidanceLawParameters: _fast_loop.AvoidanceParams}
    for base in law_type.__mro__:
        if base in structs:
            return structs[base]
    raise ConfigError(f"the compiled loop has no kernel for {law_type.__name__}")


def kernel_parameters(law_parameters):
    """The compiled kernel's typed parameter struct (:func:`kernel_struct`) filled from the
    Python law's parameter dataclass, field by field.

    The two field lists must be the same (the C++ list is ``kernels.hpp``'s X-macro): a field
    only one side has would be a parameter one loop ignores, so it is refused.

    Raises:
        ConfigError: the field lists differ, or a field is None (no tick length yet).
    """
    struct_type = kernel_struct(type(law_parameters))
    names = tuple(f.name for f in dataclasses.fields(law_parameters))
    cpp = tuple(struct_type.FIELDS)
    if set(names) != set(cpp):
        raise ConfigError(
            f"{type(law_parameters).__name__} and the compiled {struct_type.__name__} differ: "
            f"only in Python {sorted(set(names) - set(cpp))}, only in C++ {sorted(set(cpp) - set(names))}; "
            "a parameter must reach both loops (rebuild the extension after changing kernels.hpp)")
    struct = struct_type()
    for name in cpp:
        value = getattr(law_parameters, name)
        if value is None:
            raise ConfigError(f"{type(law_parameters).__name__}.{name} is not set (build it with a dt)")
        setattr(struct, name, value)
    return struct


def make_inner_loop(backend: str, parts: LoopParts) -> InnerLoop:
    """The inner loop ``backend`` asks for: ``"python"``, ``"compiled"`` (a ConfigError if it
    is not built or has no kernel for a controller) or ``"auto"`` (compiled when it can run
    this env, else Python with a warning)."""
    if backend == "python":
        return PythonLoop(parts)
    if _fast_loop is None:
        if backend == "compiled":
            raise ConfigError(f"backend='compiled' but the compiled loop is not built "
                              f"({IMPORT_ERROR}); reinstall with a C++ compiler")
        warnings.warn(f"the compiled inner loop is not built ({IMPORT_ERROR}); "
                      "running the ~4x slower Python loop (EnvConfig(backend='python') "
                      "silences this)", stacklevel=4)
        return PythonLoop(parts)
    try:
        return CompiledLoop(parts)
    except (ConfigError, ValueError) as exc:  # a robot or controller it has no kernel for
        if backend == "compiled":
            raise ConfigError(f"backend='compiled' cannot run this env: {exc}") from None
        warnings.warn(f"the compiled inner loop cannot run this env ({exc}); running the "
                      "Python loop", stacklevel=4)
        return PythonLoop(parts)


class CompiledLoop:
    """The inner loop in C++ (:class:`~cocarry_env.loop.reference.InnerLoop`), over the env's
    model, data, robots, controllers, human and buffers.

    Raises:
        ConfigError: the loop is not built, or a controller has no compiled kernel.
    """

    name = "compiled"

    def __init__(self, parts: LoopParts) -> None:
        if _fast_loop is None:
            raise ConfigError(f"the compiled loop is not built ({IMPORT_ERROR}); use backend='python'")
        m, d, b = parts.model, parts.data, parts.buffers
        step, error_slot = _mujoco_addresses()
        loop = _fast_loop.FastLoop(step, error_slot, m._address, d._address, d.qpos, d.qvel, d.ctrl,
                                   parts.physics_dt)
        loop.set_references(b.x_d, b.R_d, b.twist_d, b.v_d)
        for i, (io, ctrl) in enumerate(zip(parts.robots, parts.controllers, strict=True)):
            io_spec = {"qpos_idx": io.qpos_idx.tolist(), "qvel_idx": io.qvel_idx.tolist(),
                       "ctrl_base_idx": io.ctrl_base_idx.tolist(), "ctrl_arm_idx": io.ctrl_arm_idx.tolist(),
                       "row": i, "ft_site": io.ft_site_id, "ft_adr": io.ft_adr.start,
                       "hand_weight_world": io.hand_weight_world.tolist(), "f_tare_world": io.f_tare_world}
            if io.servo_lead is not None:
                io_spec["servo_lead"] = io.servo_lead.tolist()
            if io.channels is not None:  # the command path, on the channels' own state buffers
                io_spec["channels"] = {
                    key: {"n": ch.params.n, "hold_ticks": ch.params.hold_ticks,
                          "delay_ticks": ch.params.delay_ticks, "rate_step": ch.params.rate_step.tolist(),
                          "gain": ch.params.gain, "state": ch.state}
                    for key, ch in io.channels.channels().items()}
            name, spec, state = parts.agent_names[i], pinocchio_model_spec(io.model), _state_buffers(io.state)
            # exact types: a subclass may change the law, which the kernel would not follow
            if type(ctrl) is ImpedanceController:
                params = kernel_parameters(ctrl.law_parameters(parts.physics_dt))
                buffers = {**ctrl.state_buffers(), "saturated": b.ctrl_saturated}
                loop.add_moca(name, spec, io_spec, params, buffers, state)
            elif type(ctrl) is ClikController:
                params = kernel_parameters(ctrl.law_parameters(parts.physics_dt))
                loop.add_kairos(name, spec, io_spec, params, ctrl.state_buffers(),
                                ctrl.solve_problem_in_buffers, state)
            else:
                raise ConfigError(f"the compiled loop has no kernel for {type(ctrl).__name__}")
            if ctrl.avoidance is not None:  # the dampers on the controller's own obstacle points
                avoid = kernel_parameters(AvoidanceLawParameters.build(ctrl.avoidance))
                solve = ctrl.solve_dampers_in_buffers if type(ctrl) is ClikController else None
                loop.set_avoidance(avoid, ctrl.state_buffers(), solve)
        human = parts.human
        loop.set_human(human.torso_actuators.tolist(), human.torso0, human.lead,
                       human.velocity_index.ravel().tolist(), human.velocity_weights)
        if human.yaw_spec is not None:  # the torso turns: its yaw target, v_h and f_human in the world
            y = human.yaw_spec
            loop.set_yaw(y["actuator"], y["lead"], y["qpos"], y["qvel"], y["eff_qpos"], y["eff_nominal"])
        loop.set_sensors(d.site_xpos, d.site_xmat, d.sensordata, d.actuator_force,
                         human.attachment_sites.tolist(), human.attachment_actuators.ravel().tolist(),
                         human.hold, b.p_h, b.v_h, b.f_human, b.f_regions, b.f_regions_total, b.f_ee)
        if parts.angular:
            loop.set_rotation(b.omega_d, b.tick_yaw_rate, b.yaw_line)
        self._loop = loop
        self._parts = parts
        self.controllers = tuple(parts.controllers)
        self.buffers = b
        self.set_path(human.path)

    @property
    def time_reached(self) -> float:
        return self._loop.time_reached

    def control_tick(self) -> None:
        self._loop.control_tick()

    def run(self, n: int, t: float, twist_mode: bool) -> float:
        self.prepare_run()
        b = self.buffers
        return self._loop.run(n, t, twist_mode, b.tick_times, b.tick_v_h)

    def prepare_run(self) -> None:
        """What :meth:`run` does in Python before its ticks (:class:`BatchRunner` calls it
        per copy): the human's hold targets, constant over the step."""
        self._parts.human.write_hold_targets(self._parts.data)

    def read_sensors(self) -> None:
        self._loop.read_sensors()

    def read_states(self) -> None:
        self._loop.read_states()

    def read_poses(self) -> None:
        """Every robot's hand pose and twist into the loop's own state (no M, nle, g; not the
        RobotStates): what the batched env's compiled bookkeeping reads."""
        self._loop.read_poses()

    def set_book(self, book: dict) -> None:
        """The batched env's per-step bookkeeping for this episode (``_fast_loop.cpp``'s Book;
        cocarry_env/envs/batched.py fills it at every reset); the human's hold targets, constant over
        the episode, written once here."""
        self.prepare_run()
        if "lidar" in book:  # the scanners cast their rays with the library's mj_multiRay
            # book_lidar.hpp calls it with the 12 arguments of MuJoCo's that return normals; an
            # older library would take them shifted and cast nothing: refuse it by name.
            if "normal" not in (mujoco.mj_multiRay.__doc__ or ""):
                raise ConfigError(f"EnvConfig.lidar: the compiled scan needs a MuJoCo whose mj_multiRay "
                                  f"returns normals (this one is {mujoco.__version__}); upgrade mujoco")
            multi_ray = ctypes.cast(_mujoco_library().mj_multiRay, ctypes.c_void_p).value
            book = {**book, "lidar": {**book["lidar"], "multi_ray": multi_ray}}
        if "clearance_pairs" in book.get("infos", {}):  # the infos' obstacle clearances
            geom_distance = ctypes.cast(_mujoco_library().mj_geomDistance, ctypes.c_void_p).value
            book = {**book, "infos": {**book["infos"], "geom_distance": geom_distance}}
        self._loop.set_book(book)

    def book_mocap_state(self) -> dict:
        """The compiled bookkeeping's motion capture readouts: its time ``t``, the delivered
        sample's time ``t_delivered``, velocity ``delivered`` and yaw rate ``delivered_yaw``,
        and ``fresh`` (``book_mocap.hpp``; :meth:`MotionCapture.adopt_readout` takes them).
        Raises RuntimeError before :meth:`set_book`."""
        return dict(self._loop.book_mocap_state())

    def book_safety_state(self) -> dict:
        """The compiled bookkeeping's safety monitor (``book_safety.hpp``'s SafetyBook:
        :meth:`HumanSafetyMonitor.adopt_book_state` takes it). Raises RuntimeError before
        :meth:`set_book`."""
        return dict(self._loop.book_safety_state())

    def set_book_scripted_faults(self, dropouts: np.ndarray, freezes: np.ndarray) -> None:
        """Replace the compiled bookkeeping's scripted motion-capture dropouts and freezes, (k, 2)
        [s] each (start, end): faults scheduled after the reset
        (:meth:`MotionCapture.scripted_windows`)."""
        self._loop.set_book_scripted_faults(np.asarray(dropouts, dtype=float),
                                            np.asarray(freezes, dtype=float))

    def book_wrist_state(self) -> dict[str, np.ndarray]:
        """The compiled bookkeeping's wrist sensor counts in this episode, one entry per robot:
        ``samples``, ``saturated_samples``, ``saturated_axis_samples``, ``spikes`` (int64) and
        ``drift_magnitude``, ``max_drift_magnitude`` [N] (``WristSensor``'s attributes of the
        same names; ``book_wrist.hpp``). Raises RuntimeError before :meth:`set_book`."""
        return dict(self._loop.book_wrist_state())

    def set_path(self, path: PathPlan) -> None:
        table = path.plan_table()
        if table.segments is not None:  # the paper's minimum-jerk schedule, evaluated as in path.py
            seg = table.segments
            self._loop.set_path(seg["t0"], seg["T"], seg["moving"], np.ravel(seg["start"]).tolist(),
                                np.ravel(seg["disp"]).tolist())
        else:  # a sampled plan (free_path.SampledPath), interpolated as there
            self._loop.set_plan_samples(table.sample_dt, np.ascontiguousarray(table.samples, dtype=float))
        self.path = path

    def set_profiling(self, on: bool) -> None:
        """Time the loop's parts (physics, each controller, the human, the rest) from now on."""
        self._loop.set_profiling(on)

    def timings(self) -> dict:
        """The parts' times since the last call [s] and the ticks they cover (then zeroed)."""
        return self._loop.timings()


class BatchRunner:
    """Many env copies' compiled loops stepped together (``_fast_loop.BatchStepper``): for one
    policy step, every active copy's ticks, then the sensing of the copies asked, in C++ with
    the GIL released, over ``num_threads`` threads (a persistent pool; the calling thread is
    one of them). Each copy keeps its own MjData, Pinocchio data and buffers; the numbers are
    those of :meth:`CompiledLoop.run` and :meth:`CompiledLoop.read_sensors` /
    :meth:`CompiledLoop.read_states` copy by copy, whatever the thread count.

    Args:
        loops: one compiled loop per copy.
        num_threads: worker threads, >= 1.

    Raises:
        ConfigError: a loop is not compiled, or num_threads < 1.
    """

    def __init__(self, loops: list[InnerLoop], num_threads: int) -> None:
        if isinstance(num_threads, bool) or not isinstance(num_threads, (int, np.integer)) or num_threads < 1:
            raise ConfigError(f"num_threads must be an integer >= 1, got {num_threads!r}")
        for i, loop in enumerate(loops):
            if not isinstance(loop, CompiledLoop):
                raise ConfigError(f"copy {i} runs the {loop.name} loop; batching needs the compiled one")
        self.loops = list(loops)
        self.num_threads = int(num_threads)
        self._stepper = _fast_loop.BatchStepper([loop._loop for loop in loops],
                                                [loop.buffers.tick_times for loop in loops],
                                                [loop.buffers.tick_v_h for loop in loops], self.num_threads)

    def run(self, n: int, times: np.ndarray, active: np.ndarray,
            twist_mode: bool) -> dict[int, BaseException]:
        """``n`` ticks of every active copy from ``times`` (float64 (n_copies,), updated in
        place to the time each reached). Returns the copies that raised, with their errors."""
        for loop, on in zip(self.loops, active, strict=True):
            if on:
                loop.prepare_run()
        return self._errors(self._stepper.run(n, times, active, twist_mode))

    def sense(self, active: np.ndarray) -> dict[int, BaseException]:
        """``read_sensors`` then ``read_states`` of every active copy; the copies that raised."""
        return self._errors(self._stepper.sense(active))

    def step(self, n: int, times: np.ndarray, active: np.ndarray, actions: np.ndarray, obs: np.ndarray,
             rewards: np.ndarray, parts: np.ndarray, codes: np.ndarray,
             twist_mode: bool = True, full_states: bool = False) -> dict[int, BaseException]:
        """One policy step of every active copy in one C++ dispatch, ticks and bookkeeping
        (:meth:`CompiledLoop.set_book` first, at every reset): the twist actions (n_copies, n_robots,
        3), or (n_copies, n_robots, 6) ``[v_d, omega_d]`` with the angular extension, in; observations
        (n_copies, n_robots, obs_dim), rewards (n_copies, n_robots), reward parts (n_copies, 3,
        n_robots: alignment, force, smoothness) and codes (n_copies,) int32 (0 running, 1 truncated, 2
        object dropped, 3 physics diverged, 4 protective stop) out, in place. Returns the copies
        that raised, with their errors. ``twist_mode=False`` (``action_mode="joint"``: the
        actuator commands already in MjData, the actions zero) runs the ticks without the
        whole-body controllers. ``full_states`` also writes every robot's dynamics terms (``M``,
        ``nle``, ``g``) into its ``RobotState``, in the same Pinocchio pass; without it the states
        get the kinematics only (joints, hand pose, twist, Jacobian)."""
        failed = self._stepper.step(n, times, active, twist_mode, actions, obs, rewards, parts, codes,
                                    full_states)
        return self._errors(failed) if failed else {}

    def clip_actions(self, raw: np.ndarray, bound: np.ndarray, active: np.ndarray, out: np.ndarray,
                     counts: np.ndarray) -> int:
        """The batched env's action rule in one C++ pass: ``raw`` (n_copies, n_robots, width)
        float64 clipped to ``[-bound, bound]`` into ``out``, and every active copy's robots whose
        action was clipped counted in ``counts`` (n_copies, n_robots) int64. Returns -1, or the
        flat index of the first entry of ``raw`` that is not finite (nothing is then written)."""
        return self._stepper.clip_actions(raw, bound, active, out, counts)

    def _errors(self, failed: list[int]) -> dict[int, BaseException]:
        errors = {}
        for i in failed:
            try:
                self._stepper.rethrow(i)
            except Exception as exc:  # noqa: BLE001 - handed to the caller, copy by copy
                errors[i] = exc
        return errors
