"""Build the sagittal HOAP-3 model as MJCF: a foot on the floor (free in the sagittal plane: it may slide,
lift or tip), shank, thigh and trunk with the pendulum's masses at the link tips, position servos with
torque limits, a sole plate carrying the foot-force sensors, and a chair under the hip.

Both legs are lumped (as in the pendulum): one foot of twice the sole's width, masses and torque
limits of both legs.  The foot stands on a rigid sole plate (108 mm x 2 x 73 mm, ``contact="sole"``:
the whole plate touches the floor).  The plate is welded to the foot through the force sensors; a
MuJoCo force/torque sensor at the plate's top measures the wrench it passes to the foot, and
:func:`fsr_loads` splits it onto the four FSRs of each foot at their real positions (+55.5 and -27.5 mm
from the ankle axis, data README) as a rigid plate on four preloaded load points does.  ``contact="sensors"``
makes the four FSR points the only contact with the floor (the alternative reading of HOAP-3's sole).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["SimModel", "build_mjcf", "fsr_loads", "seated_posture", "FSR_X", "PAD_CHANNELS", "R_HIP",
           "SOLE_PLATE_MASS"]

FSR_X = (0.0555, -0.0275)         # [m] sagittal FSR positions about the ankle axis (data README: LY - MY, -MY)
#: channel order of the calibration: ch0, ch1 in front (y = (q0 + q1) LY / F - MY), ch0, ch2 on one side
PAD_CHANNELS = (("front", +1), ("front", -1), ("back", +1), ("back", -1))
R_HIP = 0.03                      # [m] radius of the sphere that sits on the seat
SOLE_PLATE_MASS = 0.02            # [kg] the plate below the sensors (not seen by them)
SOLE_THICKNESS = 0.008            # [m]


@dataclass
class SimModel:
    """MJCF text and what it was built from (seated posture, seat height [m], parameters)."""
    xml: str
    q_start: np.ndarray
    chair_top: float
    params: np.ndarray


def _hip(params, q):
    h, L = params[1], params[5:8]
    return np.array([L[0] * np.sin(q[0]) + L[1] * np.sin(q[1]), h + L[0] * np.cos(q[0]) + L[1] * np.cos(q[1])])


def seated_posture(params, q_seated, dz: float) -> np.ndarray:
    """Absolute angles of the robot seated on a seat ``dz`` [m] higher (+) or lower than the one that
    carries it at ``q_seated``: the feet stay flat where they were, the hip stays above the same point
    of the seat, the trunk keeps its angle; shank and thigh follow by two-link inverse kinematics."""
    q = np.asarray(q_seated, dtype=float)
    if dz == 0.0:
        return q.copy()
    h, L = params[1], params[5:8]
    x, z = _hip(params, q)
    z = z + dz - h
    r2 = x * x + z * z
    c = (r2 - L[0] ** 2 - L[1] ** 2) / (2 * L[0] * L[1])
    if not -1.0 <= c <= 1.0:
        raise ValueError(f"chair offset {dz:+.3f} m: the hip cannot reach the seat with the feet on the floor")
    # knee angle between shank and thigh (relative, q1 - q0), with the sign of the seated posture's
    rel = np.sign(q[1] - q[0]) * np.arccos(c)
    # hip position angle from vertical; shank angle so that the chain reaches (x, z)
    phi = np.arctan2(x, z)
    beta = np.arctan2(L[1] * np.sin(rel), L[0] + L[1] * np.cos(rel))
    q0 = phi - beta
    return np.array([q0, q0 + rel, q[2]])


def fsr_loads(force_z: float, moment_y: float, x=FSR_X, clip: bool = False) -> tuple[float, float]:
    """Split the plate's normal force [N] and its moment about the ankle axis's sensor-plane point
    [N m, about +y] onto the front and back FSR rows (x[0], x[1] [m]) of a rigid plate.

    The plate is bolted to the foot through the sensors, which are preloaded: a row can read less
    than its zero-load value (a negative load), so the measured ZMP follows the centre of pressure
    beyond the sensors' span, as the recorded HOAP-3 run shows (per-foot ZMP up to +67 mm with the
    front row at +55.5 mm).  ``clip=True`` models sensors that only feel compression instead."""
    if force_z <= 0.0:
        return 0.0, 0.0
    xc = -moment_y / force_z
    front = force_z * (xc - x[1]) / (x[0] - x[1])
    back = force_z - front
    if clip:
        return max(front, 0.0), max(back, 0.0)
    return front, back


def build_mjcf(params, q_start, support=(-0.040, 0.068), sole_width=0.073, u_max=(9.0, 9.0, 6.0),
               kp=(2000.0, 2000.0, 1200.0), kd=(25.0, 25.0, 15.0), chair_top=None, timestep=0.0001,
               foot_mass=0.3, contact: str = "sole", seat_solref="0.004 1", solref="0.004 1") -> SimModel:
    """MJCF text of the robot at absolute angles ``q_start`` with a chair whose top is at ``chair_top``
    [m] (default: exactly carrying the hip sphere in that posture).

    params: fatip3 parameter vector (g, h, m1..m3, l1..l3).  ``foot_mass`` [kg]: both feet lumped,
    without the sole plate.  ``contact``: ``"sole"`` or ``"sensors"`` (see the module's text).
    """
    if contact not in ("sole", "sensors"):
        raise ValueError(f"contact must be 'sole' or 'sensors', not {contact!r}")
    if foot_mass <= 0:
        raise ValueError(f"foot_mass must be positive, got {foot_mass}")
    g, h = params[0], params[1]
    m, L = params[2:5], params[5:8]
    q = np.asarray(q_start, dtype=float)
    hip = _hip(params, q)
    if chair_top is None:
        chair_top = hip[1] - R_HIP
    w = sole_width          # lumped: two soles side by side
    sole_len = support[1] - support[0]
    sole_mid = (support[0] + support[1]) / 2
    tz = SOLE_THICKNESS
    if contact == "sole":
        plate = (f'<geom name="sole" type="box" size="{sole_len / 2:.4f} {w:.4f} {tz / 2:.4f}" '
                 f'pos="{sole_mid:.4f} 0 {tz / 2:.4f}" mass="{SOLE_PLATE_MASS}" rgba="0.2 0.2 0.6 1" '
                 f'friction="1.0 0.005 0.0001"/>')
    else:
        plate = (f'<geom name="sole" type="box" size="{sole_len / 2:.4f} {w:.4f} {tz / 4:.4f}" '
                 f'pos="{sole_mid:.4f} 0 {3 * tz / 4:.4f}" mass="{SOLE_PLATE_MASS}" rgba="0.2 0.2 0.6 1" '
                 f'contype="0" conaffinity="0"/>')
        for k, (fb, side) in enumerate(PAD_CHANNELS):
            x = FSR_X[0] if fb == "front" else FSR_X[1]
            plate += (f'<geom name="pad{k}" type="sphere" size="{tz / 2:.4f}" pos="{x:.4f} {side * w / 2:.4f} '
                      f'{tz / 2:.4f}" mass="0" rgba="1 0.3 0.3 1" friction="1.0 0.005 0.0001"/>')
    sensors = "".join(f'<site name="fsr{k}" pos="{FSR_X[0] if fb == "front" else FSR_X[1]:.4f} '
                      f'{side * w / 2:.4f} {tz:.4f}" size="0.003" rgba="1 0.3 0.3 1"/>'
                      for k, (fb, side) in enumerate(PAD_CHANNELS))
    xml = f"""<mujoco model="hoap3_sagittal">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{timestep}" gravity="0 0 {-g}" integrator="implicitfast"/>
  <default><geom contype="1" conaffinity="1" condim="3" solref="{solref}" solimp="0.95 0.99 0.001"/></default>
  <worldbody>
    <geom name="floor" type="plane" size="2 2 0.1" rgba="0.8 0.8 0.8 1"/>
    <body name="chair" pos="{hip[0] - 0.06:.4f} 0 {chair_top / 2:.4f}">
      <geom name="seat" type="box" size="0.09 0.1 {chair_top / 2:.4f}" rgba="0.5 0.35 0.2 1" contype="2" conaffinity="2" solref="{seat_solref}"/>
    </body>
    <body name="foot" pos="0 0 0">
      <joint name="foot_x" type="slide" axis="1 0 0"/>
      <joint name="foot_z" type="slide" axis="0 0 1"/>
      <joint name="foot_pitch" type="hinge" axis="0 1 0"/>
      <geom name="foot_mass" type="box" size="{sole_len / 2:.4f} {w:.4f} 0.006" pos="{sole_mid:.4f} 0 {tz + 0.006:.4f}"
            mass="{foot_mass}" contype="0" conaffinity="0" rgba="0.3 0.3 0.7 1"/>
      <body name="sole_plate" pos="0 0 0">
        <site name="ft" pos="0 0 {tz:.4f}" size="0.004"/>
        {plate}
        {sensors}
      </body>
      <body name="shank" pos="0 0 {h:.4f}">
        <joint name="ankle" type="hinge" axis="0 1 0" ref="0" damping="0.01"/>
        <geom type="capsule" fromto="0 0 0 0 0 {L[0]:.4f}" size="0.008" mass="0.001" contype="0" conaffinity="0"/>
        <geom name="knee_mass" type="sphere" size="0.02" pos="0 0 {L[0]:.4f}" mass="{m[0]:.5f}" contype="0" conaffinity="0"/>
        <body name="thigh" pos="0 0 {L[0]:.4f}">
          <joint name="knee" type="hinge" axis="0 1 0" damping="0.01"/>
          <geom type="capsule" fromto="0 0 0 0 0 {L[1]:.4f}" size="0.008" mass="0.001" contype="0" conaffinity="0"/>
          <geom name="hip_mass" type="sphere" size="{R_HIP}" pos="0 0 {L[1]:.4f}" mass="{m[1]:.5f}" contype="2" conaffinity="2"/>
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
  <sensor>
    <force name="sole_force" site="ft"/>
    <torque name="sole_torque" site="ft"/>
  </sensor>
</mujoco>"""
    return SimModel(xml, q.copy(), float(chair_top), np.asarray(params, float))
