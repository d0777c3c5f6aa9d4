"""Compose the co-carrying scene with ``mujoco.MjSpec``: floor, one object, the human, N robots.

``build_scene(config)`` returns the spec and a :class:`SceneLayout` saying where everything
starts and how the grasps are made. Robots are placed from the object's grasp points: each
robot's base is put so that its arm, near its home configuration, holds its grasp point.
Grasps start inactive; :func:`grasp` (called by the env after placing everything) turns the
welds on with the current relative pose, so there is no violation at the start.

Contacts: only the object collides (with the floor), so a dropped object lands. Robots and
the person are not collision-checked against each other or the object (a documented
simplification: the paper's path keeps them apart).

Run ``python -m cocarry_env.scene --scenario straps --team moca,kairos --image scene.png``
(with ``MUJOCO_GL=egl``) for a picture.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass

import mujoco
import numpy as np
import pinocchio as pin

from assets import ASSETS_DIR
from cocarry_env.config import SceneConfig, parse_team
from cocarry_env.errors import SimulationError
from cocarry_env.robot import (
    ARM_PREFIX,
    grasp_pose_in_base,
    load_robot_model,
    mujoco_joint_names,
    robot_spec,
    solve_arm_ik,
)

OBJECT_FILES = {"closet": ASSETS_DIR / "objects" / "closet.xml", "straps": ASSETS_DIR / "objects" / "box.xml"}
OBJECT_BODY = {"closet": "closet", "straps": "box"}
HUMAN_FILE = ASSETS_DIR / "human" / "human.xml"
HUMAN_PREFIX = "human/"
OBJECT_PREFIX = "object/"

# Default sizes of the object files; configured sizes scale the site positions.
_FILE_SIZE = {"closet": np.array([0.30, 0.80, 1.70]), "straps": np.array([1.20, 1.10, 0.90])}
# How far the torso stands behind the object's face: hands reach 0.35 m forward (closet);
# the shoulders stand 0.15 m behind the box's face so the straps hang against it.
_TORSO_BEHIND_FACE = {"closet": 0.35, "straps": 0.15}
_HAND_OUT_OF_FACE = 0.10  # strap ends are held 0.10 m outside the box's face [m]
# Robot grasp sites used for a team of N robots; the N == 1 robot stands in the middle.
_GRASPS = {1: ("robot_c",), 2: ("robot_0", "robot_1"), 3: ("robot_0", "robot_1", "robot_2"),
           4: ("robot_0", "robot_1", "robot_2", "robot_3")}
# Two robots on one face splay out by this yaw so their 0.61 m wide bases do not overlap.
_FRONT_SPLAY = math.radians(30.0)


@dataclass(frozen=True)
class RobotPlacement:
    """Where one robot starts.

    Attributes:
        agent: agent name, also the MuJoCo name prefix without the slash (``"moca_0"``).
        robot_type: ``"moca"`` or ``"kairos"``.
        grasp_site: the object site it holds (closet) or the strap end points it holds (box).
        q0: initial joint positions ``[x, y, yaw, arm...]``.
        p_world_hand: where its grasp site starts [m].
    """

    agent: str
    robot_type: str
    grasp_site: str
    q0: np.ndarray
    p_world_hand: np.ndarray

    @property
    def prefix(self) -> str:
        return self.agent + "/"


@dataclass(frozen=True)
class SceneLayout:
    """How the compiled scene starts and is connected.

    Attributes:
        config: the scene config.
        object_body: name of the carried object's body.
        object_pos: its initial centre [m].
        robots: one placement per robot, in team order.
        torso0: initial torso position [m] (the human's x, y, z joints).
        effectors: names of the human's attachment bodies (hands or shoulders).
        welds: names of the grasp welds (closet only), activated by :func:`grasp`.
        straps: names of the strap tendons (straps only).
    """

    config: SceneConfig
    object_body: str
    object_pos: np.ndarray
    robots: tuple[RobotPlacement, ...]
    torso0: np.ndarray
    effectors: tuple[str, ...]
    welds: tuple[str, ...]
    straps: tuple[str, ...]


def _yaw_quat(yaw: float) -> np.ndarray:
    return np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])


def _site_normal(site: mujoco.MjsSite) -> np.ndarray:
    """Outward approach normal of a robot grasp site (its x axis), horizontal unit vector."""
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, np.asarray(site.quat, dtype=float))
    n = R.reshape(3, 3)[:, 0].copy()
    n[2] = 0.0
    return n / np.linalg.norm(n)


def _rotate_z(v: np.ndarray, angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]])


def _place_robot(agent: str, robot: str, grasp_site: str, p_hand: np.ndarray,
                 normal: np.ndarray) -> RobotPlacement:
    """Put the base along ``normal`` from the hand so the arm holds ``p_hand`` at home pose."""
    model = load_robot_model(robot)
    home = grasp_pose_in_base(robot, model.q_home)
    yaw = math.atan2(-normal[1], -normal[0])  # the base faces the object
    target = pin.SE3(home.rotation, np.array([home.translation[0], home.translation[1], p_hand[2]]))
    q_arm = solve_arm_ik(robot, target)
    offset = _rotate_z(np.array([home.translation[0], home.translation[1], 0.0]), yaw)
    base_xy = p_hand[:2] - offset[:2]
    q0 = np.concatenate([[base_xy[0], base_xy[1], yaw], q_arm])
    return RobotPlacement(agent=agent, robot_type=robot, grasp_site=grasp_site, q0=q0,
                          p_world_hand=p_hand.copy())


def _add_effector(torso: mujoco.MjsBody, spec: mujoco.MjSpec, name: str, pos: np.ndarray,
                  mass: float, stiffness: float, damping: float, max_force: float) -> None:
    """A small mass on the torso pulled to its nominal place by an impedance (3 slides)."""
    body = torso.add_body(name=name, pos=pos, gravcomp=1.0)
    body.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.045, 0, 0], mass=mass,
                  rgba=[0.9, 0.75, 0.6, 1], contype=0, conaffinity=0)
    body.add_site(name=name, size=[0.02, 0, 0])
    for axis, vec in zip("xyz", np.eye(3), strict=True):
        body.add_joint(name=f"{name}_{axis}", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=vec)
        act = spec.add_actuator(name=f"{name}_{axis}", target=f"{name}_{axis}",
                                trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=stiffness, kv=damping)
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.forcerange = [-max_force, max_force]
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE


def _human_spec(cfg: SceneConfig, spec: mujoco.MjSpec, effector_world: dict[str, np.ndarray],
                torso0: np.ndarray) -> mujoco.MjSpec:
    """Complete the human file's spec: attachment points and the legs' actuators."""
    h = cfg.human
    torso = spec.body("torso")
    torso.mass = h.torso_mass
    closet = cfg.scenario == "closet"
    for name, p_world in effector_world.items():
        _add_effector(
            torso, spec, name, p_world - torso0,
            mass=h.hand_mass if closet else h.shoulder_mass,
            stiffness=h.hand_stiffness if closet else h.shoulder_stiffness,
            damping=h.hand_damping if closet else h.shoulder_damping,
            max_force=h.max_force,
        )
    # The legs: an impedance pulling the torso to the intended path (targets set per tick).
    for joint in ("x", "y", "z"):
        act = spec.add_actuator(name=f"torso_{joint}", target=joint, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=h.body_stiffness, kv=h.body_damping)
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
    return spec


def _object_spec(cfg: SceneConfig) -> tuple[mujoco.MjSpec, np.ndarray]:
    """The object spec with sites moved to the configured size, and its initial centre."""
    spec = mujoco.MjSpec.from_file(str(OBJECT_FILES[cfg.scenario]))
    body = spec.body(OBJECT_BODY[cfg.scenario])
    part = cfg.closet if cfg.scenario == "closet" else cfg.box
    size = np.asarray(part.size, dtype=float)
    scale = size / _FILE_SIZE[cfg.scenario]
    shell = spec.geom("shell")
    shell.size = size / 2
    shell.mass = part.mass
    if cfg.scenario == "closet":
        centre = np.array([0.0, 0.0, cfg.closet.clearance + size[2] / 2])
        spec.geom("door_line").pos = [-size[0] / 2 - 0.001, 0, 0]
        spec.geom("door_line").size = [0.002, 0.003, size[2] / 2 - 0.02]
    else:
        centre = np.array([0.0, 0.0, cfg.box.anchor_height - cfg.box.strap_drop - size[2] / 2])
    for site in body.sites:
        pos = np.asarray(site.pos, dtype=float) * scale
        if cfg.scenario == "closet":
            pos[2] = cfg.closet.handle_height - centre[2]
        site.pos = pos
    return spec, centre


def _strap_plan(n_robots: int) -> list[tuple[int, int]]:
    """(strap index, robot index) pairs: two straps at least, one per robot beyond that."""
    if n_robots == 1:
        return [(0, 0), (1, 0)]
    return [(i, i) for i in range(n_robots)]


def build_scene(cfg: SceneConfig) -> tuple[mujoco.MjSpec, SceneLayout]:
    """Compose the scene for ``cfg``. Compile it once with ``spec.compile()``."""
    spec = mujoco.MjSpec()
    spec.modelname = f"cocarry_{cfg.scenario}"
    spec.option.timestep = cfg.timestep
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.compiler.degree = False
    spec.visual.global_.offwidth = 1280
    spec.visual.global_.offheight = 960
    world = spec.worldbody
    world.add_light(pos=[0, 0, 4], dir=[0, 0, -1], diffuse=[0.7, 0.7, 0.7])
    world.add_light(pos=[-3, -3, 3], dir=[1, 1, -1], diffuse=[0.3, 0.3, 0.3])
    world.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[6, 6, 0.05],
                   rgba=[0.82, 0.84, 0.86, 1], contype=1, conaffinity=1)
    # Follows the whole team (the centre of mass of everything), looking from the side.
    world.add_camera(name="overview", pos=[-1.0, -3.6, 2.4], xyaxes=[1, 0, 0, 0, 0.5, 0.866],
                     mode=mujoco.mjtCamLight.mjCAMLIGHT_TRACKCOM)

    obj_spec, centre = _object_spec(cfg)
    obj_name = OBJECT_BODY[cfg.scenario]
    obj_body = obj_spec.body(obj_name)
    site_pos = {s.name: centre + np.asarray(s.pos, dtype=float) for s in obj_body.sites}
    site_normal = {s.name: _site_normal(s) for s in obj_body.sites if s.name.startswith("robot_")}
    spec.attach(obj_spec, prefix=OBJECT_PREFIX, frame=world.add_frame(pos=centre))

    # The human stands behind the object's face; hands hold the closet's handles, shoulders
    # carry the straps at the anchor height.
    human = mujoco.MjSpec.from_file(str(HUMAN_FILE))
    face_x = -np.asarray(cfg.closet.size if cfg.scenario == "closet" else cfg.box.size)[0] / 2
    torso0 = np.array([face_x - _TORSO_BEHIND_FACE[cfg.scenario], 0.0, 0.0])
    if cfg.scenario == "closet":
        effector_world = {"left_hand": site_pos["human_left"], "right_hand": site_pos["human_right"]}
    else:
        effector_world = {}
        for side in ("left", "right"):
            nominal = np.asarray(human.site(f"{side}_shoulder_nominal").pos, dtype=float)
            effector_world[f"{side}_shoulder"] = torso0 + [nominal[0], nominal[1], cfg.box.anchor_height]
    spec.attach(_human_spec(cfg, human, effector_world, torso0), prefix=HUMAN_PREFIX,
                frame=world.add_frame())

    # Robots, placed from the grasp points.
    n = len(cfg.team)
    placements: list[RobotPlacement] = []
    for i, (robot, grasp_site) in enumerate(zip(cfg.team, _GRASPS[n], strict=True)):
        normal = site_normal[grasp_site]
        if grasp_site in ("robot_0", "robot_1") and n >= 2:
            normal = _rotate_z(normal, -_FRONT_SPLAY if grasp_site == "robot_0" else _FRONT_SPLAY)
        p_hand = site_pos[grasp_site].copy()
        if cfg.scenario == "straps":  # strap ends held outside the face, at the anchor height
            p_hand += _HAND_OUT_OF_FACE * site_normal[grasp_site]
            p_hand[2] = cfg.box.anchor_height
        placement = _place_robot(f"{robot}_{i}", robot, grasp_site, p_hand, normal)
        placements.append(placement)
        spec.attach(robot_spec(robot), prefix=placement.prefix, frame=world.add_frame())

    welds: list[str] = []
    straps: list[str] = []
    if cfg.scenario == "closet":
        for p in placements:
            welds.append(_add_weld(spec, p.prefix + ARM_PREFIX + "hand", OBJECT_PREFIX + obj_name,
                                   f"grasp_{p.agent}"))
        for eff in effector_world:
            welds.append(_add_weld(spec, HUMAN_PREFIX + eff, OBJECT_PREFIX + obj_name, f"grasp_human_{eff}"))
    else:
        straps = _add_straps(spec, cfg, placements, site_pos, effector_world)
    layout = SceneLayout(
        config=cfg, object_body=OBJECT_PREFIX + obj_name, object_pos=centre, robots=tuple(placements),
        torso0=torso0, effectors=tuple(effector_world), welds=tuple(welds), straps=tuple(straps),
    )
    return spec, layout


def _add_weld(spec: mujoco.MjSpec, body1: str, body2: str, name: str) -> str:
    spec.add_equality(name=name, type=mujoco.mjtEq.mjEQ_WELD, objtype=mujoco.mjtObj.mjOBJ_BODY,
                      name1=body1, name2=body2, active=False)
    return name


def _add_straps(spec: mujoco.MjSpec, cfg: SceneConfig, placements: list[RobotPlacement],
                site_pos: dict[str, np.ndarray], shoulders: dict[str, np.ndarray]) -> list[str]:
    """Each strap as two one-sided tendons pinned to the box (NOTES.md: no sliding)."""
    names = []
    solref = [cfg.box.strap_stiffness_time, 1.0]
    for strap, robot in _strap_plan(len(placements)):
        top_h, bottom_h = site_pos[f"human_top_{strap}"], site_pos[f"human_bottom_{strap}"]
        # Crisscross: a strap from the robots' right (y < 0) reaches the human's left shoulder.
        shoulder = "left_shoulder" if top_h[1] > 0 else "right_shoulder"
        p_sh = shoulders[shoulder]
        hand = placements[robot]
        top_r, bottom_r = site_pos[f"robot_top_{strap}"], site_pos[f"robot_bottom_{strap}"]
        o = OBJECT_PREFIX
        segments = {
            f"strap_{strap}_human": (
                [HUMAN_PREFIX + shoulder, o + f"human_top_{strap}", o + f"human_bottom_{strap}"],
                np.linalg.norm(p_sh - top_h) + np.linalg.norm(top_h - bottom_h)),
            f"strap_{strap}_robot": (
                [o + f"robot_bottom_{strap}", o + f"robot_top_{strap}", hand.prefix + ARM_PREFIX + "grasp"],
                np.linalg.norm(bottom_r - top_r) + np.linalg.norm(top_r - hand.p_world_hand)),
        }
        for name, (sites, length) in segments.items():
            tendon = spec.add_tendon(name=name, limited=mujoco.mjtLimited.mjLIMITED_TRUE,
                                     range=[0.0, length + cfg.box.strap_slack], width=0.012,
                                     rgba=[0.95, 0.75, 0.1, 1], solref_limit=solref)
            for s in sites:
                tendon.wrap_site(s)
            names.append(name)
    return names


def initial_state(model: mujoco.MjModel, data: mujoco.MjData, layout: SceneLayout) -> None:
    """Reset ``data`` to the layout's start: robots placed, human upright, object at rest."""
    mujoco.mj_resetData(model, data)
    for p in layout.robots:
        for j, q in zip(mujoco_joint_names(p.robot_type, p.prefix), p.q0, strict=True):
            data.qpos[model.jnt_qposadr[model.joint(j).id]] = q
    for joint, value in zip(("x", "y", "z"), layout.torso0, strict=True):
        data.qpos[model.jnt_qposadr[model.joint(HUMAN_PREFIX + joint).id]] = value
        data.ctrl[model.actuator(HUMAN_PREFIX + f"torso_{joint}").id] = value
    mujoco.mj_forward(model, data)


def grasp(model: mujoco.MjModel, data: mujoco.MjData, layout: SceneLayout) -> None:
    """Turn the grasp welds on, holding the current relative poses exactly."""
    for name in layout.welds:
        eq = model.equality(name)
        b1, b2 = eq.obj1id[0], eq.obj2id[0]
        # MuJoCo's weld data: anchor (3), relpose pos (3), relpose quat (4), torquescale.
        # relpose is body2's pose in body1's frame.
        p1, q1 = data.xpos[b1], data.xquat[b1]
        p2, q2 = data.xpos[b2], data.xquat[b2]
        q1_inv = np.zeros(4)
        mujoco.mju_negQuat(q1_inv, q1)
        rel_pos = np.zeros(3)
        mujoco.mju_rotVecQuat(rel_pos, p2 - p1, q1_inv)
        rel_quat = np.zeros(4)
        mujoco.mju_mulQuat(rel_quat, q1_inv, q2)
        model.eq_data[eq.id, 0:3] = 0.0
        model.eq_data[eq.id, 3:6] = rel_pos
        model.eq_data[eq.id, 6:10] = rel_quat
        model.eq_data[eq.id, 10] = 1.0
        data.eq_active[eq.id] = 1
    mujoco.mj_forward(model, data)


def render_image(model: mujoco.MjModel, data: mujoco.MjData, width: int = 960, height: int = 720,
                 camera: str = "overview") -> np.ndarray:
    """An RGB picture (H x W x 3, uint8); needs an offscreen GL (``MUJOCO_GL=egl``)."""
    with mujoco.Renderer(model, height=height, width=width) as renderer:
        renderer.update_scene(data, camera=camera)
        return renderer.render().copy()


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description="Build a co-carrying scene and render a picture.")
    parser.add_argument("--scenario", default="straps", help="straps or closet")
    parser.add_argument("--team", default="moca,kairos", help="comma-separated robot types")
    parser.add_argument("--image", default="scene.png", help="output PNG path")
    args = parser.parse_args(argv)
    import imageio.v3 as iio

    cfg = SceneConfig(scenario=args.scenario, team=parse_team(args.team))
    spec, layout = build_scene(cfg)
    model = spec.compile()
    data = mujoco.MjData(model)
    initial_state(model, data, layout)
    grasp(model, data, layout)
    iio.imwrite(args.image, render_image(model, data))
    print(f"wrote {args.image}: {cfg.scenario} with {', '.join(p.agent for p in layout.robots)}")


if __name__ == "__main__":
    try:
        main()
    except SimulationError as err:  # out-of-reach grasp points and the like
        raise SystemExit(f"error: {err}") from None
