"""Build the sagittal HOAP-3 model as MJCF: a foot on the floor (free in the sagittal plane: it may slide,
lift or tip), shank, thigh and trunk with the pendulum's masses at the link tips, position servos with
torque limits, four foot-force pads at the FSR positions, and a chair under the hip.

Both legs are lumped (as in the pendulum): one foot of twice the sole's width, masses and torque
limits of both legs.  Each FSR is a small pad under the foot at the real sagittal positions (+55.5 and
-27.5 mm from the ankle axis) and +-(foot width / 4) laterally; the foot touches the floor only
through them, as HOAP-3's sole does.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["SimModel", "build_mjcf", "FSR_X", "PAD_CHANNELS"]

FSR_X = (0.0555, -0.0275)         # [m] sagittal FSR positions about the ankle axis (data README)
CONTACT_X = FSR_X                 # where the foot touches the floor (build_mjcf(contact="sole") uses the sole corners)
#: channel order of the calibration: ch0, ch1 in front (y = (q0 + q1) ...), ch0, ch2 on one side
PAD_CHANNELS = (("front", +1), ("front", -1), ("back", +1), ("back", -1))


@dataclass
class SimModel:
    """MJCF text and what it was built from (seated posture, seat height [m], parameters)."""
    xml: str
    q_start: np.ndarray
    chair_top: float
    params: np.ndarray


def build_mjcf(params, q_start, support=(-0.040, 0.068), sole_width=0.073, u_max=(9.0, 9.0, 6.0),
               kp=(2000.0, 2000.0, 1200.0), kd=(25.0, 25.0, 15.0), chair_offset=0.0, timestep=0.0005,
               foot_mass=0.3, contact: str = "fsr") -> SimModel:
    """MJCF text of the robot seated on the chair at absolute angles ``q_start``.

    params: fatip3 parameter vector (g, h, m1..m3, l1..l3).  ``chair_offset`` raises (+) or lowers the
    seat [m] from the height at which it exactly carries the hip in the seated posture.
    """
    g, h = params[0], params[1]
    m, L = params[2:5], params[5:8]
    q = np.asarray(q_start, dtype=float)
    hip = np.array([L[0] * np.sin(q[0]) + L[1] * np.sin(q[1]), h + L[0] * np.cos(q[0]) + L[1] * np.cos(q[1])])
    r_hip = 0.03
    chair_top = hip[1] - r_hip + chair_offset
    w = sole_width          # lumped: two soles side by side -> pads at +-w/2
    pads = []
    for k, (fb, side) in enumerate(PAD_CHANNELS):
        xs = FSR_X if contact == "fsr" else (support[1], support[0])
        x = xs[0] if fb == "front" else xs[1]
        pads.append(f'<geom name="fsr{k}" type="sphere" size="0.004" pos="{x:.4f} {side * w / 2:.4f} 0.004" '
                    f'rgba="1 0.3 0.3 1" friction="1.0 0.005 0.0001"/>')
    sole_len = support[1] - support[0]
    sole_mid = (support[0] + support[1]) / 2
    xml = f"""<mujoco model="hoap3_sagittal">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{timestep}" gravity="0 0 {-g}" integrator="implicitfast"/>
  <default><geom contype="1" conaffinity="1" condim="3" solref="0.004 1" solimp="0.95 0.99 0.001"/></default>
  <worldbody>
    <geom name="floor" type="plane" size="2 2 0.1" rgba="0.8 0.8 0.8 1"/>
    <body name="chair" pos="{hip[0] - 0.06:.4f} 0 {chair_top / 2:.4f}">
      <geom name="seat" type="box" size="0.09 0.1 {chair_top / 2:.4f}" rgba="0.5 0.35 0.2 1" contype="2" conaffinity="2"/>
    </body>
    <body name="foot" pos="0 0 0">
      <joint name="foot_x" type="slide" axis="1 0 0"/>
      <joint name="foot_z" type="slide" axis="0 0 1"/>
      <joint name="foot_pitch" type="hinge" axis="0 1 0"/>
      <geom name="sole" type="box" size="{sole_len / 2:.4f} {w:.4f} 0.004" pos="{sole_mid:.4f} 0 0.012" mass="{foot_mass}"
            contype="0" conaffinity="0" rgba="0.2 0.2 0.6 1"/>
      {''.join(pads)}
      <body name="shank" pos="0 0 {h:.4f}">
        <joint name="ankle" type="hinge" axis="0 1 0" ref="0" damping="0.01"/>
        <geom type="capsule" fromto="0 0 0 0 0 {L[0]:.4f}" size="0.008" mass="0.001" contype="0" conaffinity="0"/>
        <geom name="knee_mass" type="sphere" size="0.02" pos="0 0 {L[0]:.4f}" mass="{m[0]:.5f}" contype="0" conaffinity="0"/>
        <body name="thigh" pos="0 0 {L[0]:.4f}">
          <joint name="knee" type="hinge" axis="0 1 0" damping="0.01"/>
          <geom type="capsule" fromto="0 0 0 0 0 {L[1]:.4f}" size="0.008" mass="0.001" contype="0" conaffinity="0"/>
          <geom name="hip_mass" type="sphere" size="{r_hip}" pos="0 0 {L[1]:.4f}" mass="{m[1]:.5f}" contype="2" conaffinity="2"/>
          <body name="trunk" pos="0 0 {L[1]:.4f}">
            <joint name="hip" type="hinge" axis="0 1 0" damping="0.01"/>
            <geom type="capsule" fromto="0 0 0 0 0 {L[2]:.4f}" size="0.01" mass="0.001" contype="0" conaffinity="0"/>
            <geom name="trunk_mass" type="sphere" size="0.04" pos="0 0 {L[2]:.4f}" mass="{m[2]:.5f}" contype="0" conaffinity="0"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position name="ankle_servo" joint="ankle" kp="{kp[0]}" kv="{kd[0]}" forcerange="{-u_max[0]} {u_max[0]}"/>
    <position name="knee_servo" joint="knee" kp="{kp[1]}" kv="{kd[1]}" forcerange="{-u_max[1]} {u_max[1]}"/>
    <position name="hip_servo" joint="hip" kp="{kp[2]}" kv="{kd[2]}" forcerange="{-u_max[2]} {u_max[2]}"/>
  </actuator>
</mujoco>"""
    return SimModel(xml, q.copy(), float(chair_top), np.asarray(params, float))
