"""A CREX-like hexapod as MJCF (thesis §3.3, Table 3.1), for MuJoCo C and MJX.

Body with head 850 × 210 × 180 mm; six legs, each with four actuated hinges (coxa yaw, femur and
tibia pitch, foot pitch) and a passive spring–damper slide in the lower leg (the "spring cylinder
immersion" sensor); a 2-DoF head carrying the camera. Mass ≈ 27 kg (body 9.4 kg, legs 2.6 kg each,
head ≈ 2 kg). Actuators are position servos limited to ±28 N·m.

The ground acts *only* through applied foot forces: every geom has contype = conaffinity = 0 and
no joint has limits (the servos' control ranges keep the legs in range), so the model has no
constraints and one solver iteration is exact (`opt.iterations = 1`). Each foot is a body of
its own whose centre of mass is its contact sphere's centre, so a force in `xfrc_applied` on it acts
there; `foot_wrench` adds the moment of a force acting at the contact point itself.
Units: m, kg, s, N, N·m, rad.
"""
from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

LEG_NAMES = ("lf", "lm", "lr", "rf", "rm", "rr")   # left/right × front/middle/rear
JOINTS = ("coxa", "femur", "tibia", "foot")


@dataclass(frozen=True)
class CrexGeometry:
    """Dimensions [m] and masses [kg] (defaults after Table 3.1)."""

    body_size: tuple = (0.85, 0.21, 0.18)
    body_mass: float = 9.4
    head_mass: float = 2.0
    leg_mass: float = 2.6
    leg_x: tuple = (0.30, 0.0, -0.30)        # hip positions along the body (front, middle, rear)
    coxa: float = 0.08
    femur: float = 0.25
    tibia: float = 0.25
    lower: float = 0.063                      # spring-cylinder lower leg (to the foot centre)
    foot_radius: float = 0.03
    spring_k: float = 4000.0                  # N/m
    spring_d: float = 60.0                    # N·s/m
    torque_limit: float = 28.0                # N·m
    kp: float = 600.0                         # servo gain N·m/rad
    joint_damping: float = 3.0                # N·m·s/rad (gearbox and motor; integrated implicitly)
    armature: float = 0.02                    # kg·m² reflected motor inertia
    timestep: float = 0.002                   # s


def crex_mjcf(g: CrexGeometry = CrexGeometry()) -> str:
    """MJCF text of the hexapod (loadable by mujoco.MjModel.from_xml_string and the viewer)."""
    bx, by, bz = (v / 2 for v in g.body_size)
    m_coxa, m_femur, m_tibia, m_lower, m_foot = (g.leg_mass * f for f in (0.15, 0.35, 0.3, 0.05, 0.15))
    legs = []
    for name in LEG_NAMES:
        side = 1.0 if name[0] == "l" else -1.0
        x = g.leg_x["fmr".index(name[1])]
        # the leg points outward (+y on the left, −y on the right); pitch axes are along x, signed so
        # that positive femur angles raise the leg on both sides
        ax = f"{side:g} 0 0"
        legs.append(f"""
      <body name="{name}_coxa" pos="{x:g} {side * by:g} 0">
        <joint name="{name}_coxa" type="hinge" axis="0 0 1"/>
        <geom type="capsule" fromto="0 0 0 0 {side * g.coxa:g} 0" size="0.03" mass="{m_coxa:g}"/>
        <body name="{name}_femur" pos="0 {side * g.coxa:g} 0">
          <joint name="{name}_femur" type="hinge" axis="{ax}"/>
          <geom type="capsule" fromto="0 0 0 0 {side * g.femur:g} 0" size="0.025" mass="{m_femur:g}"/>
          <body name="{name}_tibia" pos="0 {side * g.femur:g} 0">
            <joint name="{name}_tibia" type="hinge" axis="{ax}"/>
            <geom type="capsule" fromto="0 0 0 0 {side * g.tibia:g} 0" size="0.022" mass="{m_tibia:g}"/>
            <body name="{name}_lower" pos="0 {side * g.tibia:g} 0">
              <joint name="{name}_foot" type="hinge" axis="{ax}"/>
              <geom type="capsule" fromto="0 0 0 0 0 {-g.lower + g.foot_radius:g}" size="0.018" mass="{m_lower:g}"/>
              <body name="{name}_foot" pos="0 0 {-g.lower:g}">
                <joint name="{name}_spring" type="slide" axis="0 0 1" stiffness="{g.spring_k:g}" damping="{g.spring_d:g}"/>
                <inertial pos="0 0 0" mass="{m_foot:g}" diaginertia="2e-5 2e-5 2e-5"/>
                <geom name="{name}_foot" type="sphere" size="{g.foot_radius:g}" mass="0"/>
              </body>
            </body>
          </body>
        </body>
      </body>""")
    acts = "\n".join(
        f'    <position name="{leg}_{j}" joint="{leg}_{j}" kp="{g.kp:g}" forcerange="{-g.torque_limit:g} '
        f'{g.torque_limit:g}" forcelimited="true" ctrlrange="-2.6 2.6" ctrllimited="true"/>'
        for leg in LEG_NAMES for j in JOINTS)
    return f"""<mujoco model="crex_like">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{g.timestep:g}" iterations="1" ls_iterations="1" gravity="0 0 -9.81">
    <flag contact="disable"/>
  </option>
  <default>
    <geom contype="0" conaffinity="0" rgba="0.6 0.6 0.65 1"/>
    <joint damping="{g.joint_damping:g}" armature="{g.armature:g}"/>
  </default>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1"/>
    <body name="body" pos="0 0 0.35">
      <freejoint name="root"/>
      <geom name="body" type="box" size="{bx:g} {by:g} {bz * 0.5:g}" mass="{g.body_mass:g}"/>
      <body name="head" pos="{bx + 0.05:g} 0 0.02">
        <joint name="head_pan" type="hinge" axis="0 0 1"/>
        <joint name="head_tilt" type="hinge" axis="0 1 0"/>
        <geom type="box" size="0.05 0.06 0.05" mass="{g.head_mass:g}"/>
        <camera name="head_cam" pos="0.05 0 0" xyaxes="0 -1 0 0 0 1"/>
      </body>{"".join(legs)}
    </body>
  </worldbody>
  <actuator>
{acts}
    <position name="head_pan" joint="head_pan" kp="20" forcerange="-5 5"/>
    <position name="head_tilt" joint="head_tilt" kp="20" forcerange="-5 5"/>
  </actuator>
</mujoco>
"""


def load_model(g: CrexGeometry = CrexGeometry()) -> mujoco.MjModel:
    """The hexapod as a MuJoCo C model."""
    return mujoco.MjModel.from_xml_string(crex_mjcf(g))


def foot_body_ids(model: mujoco.MjModel) -> np.ndarray:
    """Body ids of the six feet, in LEG_NAMES order."""
    return np.array([model.body(f"{n}_foot").id for n in LEG_NAMES])


def foot_wrench(force, contact_point, foot_com, xp=np):
    """6-vector for `xfrc_applied` (force [N], torque [N·m] about the body's COM) equivalent to
    `force` (..., 3) acting at `contact_point` (..., 3) [m] on a body whose COM is at `foot_com`."""
    torque = xp.cross(contact_point - foot_com, force)
    return xp.concatenate([force, torque], axis=-1)


def stand_ctrl(model: mujoco.MjModel, femur: float = 0.3, tibia: float = -1.5) -> np.ndarray:
    """Servo targets of the normal posture: femur up, tibia down, lower leg vertical [rad] (nu,)."""
    ctrl = np.zeros(model.nu)
    for leg in LEG_NAMES:
        ctrl[model.actuator(f"{leg}_femur").id] = femur
        ctrl[model.actuator(f"{leg}_tibia").id] = tibia
        ctrl[model.actuator(f"{leg}_foot").id] = -(femur + tibia)
    return ctrl


def stand_qpos(model: mujoco.MjModel, femur: float = 0.3, tibia: float = -1.5, g: CrexGeometry = CrexGeometry(),
               clearance: float = 0.0) -> np.ndarray:
    """qpos of the normal posture with the feet's lowest points `clearance` [m] above z = 0."""
    q = model.qpos0.copy()
    for leg in LEG_NAMES:
        q[model.jnt_qposadr[model.joint(f"{leg}_femur").id]] = femur
        q[model.jnt_qposadr[model.joint(f"{leg}_tibia").id]] = tibia
        q[model.jnt_qposadr[model.joint(f"{leg}_foot").id]] = -(femur + tibia)
    drop = g.femur * np.sin(femur) + g.tibia * np.sin(femur + tibia) - g.lower - g.foot_radius
    q[2] = -drop + clearance
    return q
