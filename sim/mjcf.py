"""Build the sagittal HOAP-3 model as MJCF from a chain model (:class:`derive.Model`): a foot on the floor
(free in the sagittal plane: it may slide, lift or tip), the model's N links as nested bodies on N
hinges (each link's mass at its COM, its inertia about the COM about the hinge axis), position servos
with torque limits, a sole plate carrying the foot-force sensors, and a chair under the model's hip
joint (:attr:`derive.Model.hip_joint`).  For the paper's point-mass pendulum the masses are spheres at
the link tips (their small inertia regularises the model, as it always did).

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

__all__ = ["SimModel", "build_mjcf", "fsr_loads", "seated_posture", "link_inertials", "default_gains", "FSR_X",
           "PAD_CHANNELS", "R_HIP",
           "SOLE_PLATE_MASS"]

FSR_X = (0.0555, -0.0275)         # [m] sagittal FSR positions about the ankle axis (data README: LY - MY, -MY)
#: channel order of the calibration: ch0, ch1 in front (y = (q0 + q1) LY / F - MY), ch0, ch2 on one side
PAD_CHANNELS = (("front", +1), ("front", -1), ("back", +1), ("back", -1))
R_HIP = 0.03                      # [m] radius of the sphere that sits on the seat
SOLE_PLATE_MASS = 0.02            # [kg] the plate below the sensors (not seen by them)
SOLE_THICKNESS = 0.008            # [m]


@dataclass
class SimModel:
    """MJCF text and what it was built from (seated posture, seat height [m], parameters, model)."""
    xml: str
    q_start: np.ndarray
    chair_top: float
    params: np.ndarray
    model: object = None


def _model(model):
    from derive import Model
    return Model.load() if model is None else Model.load(model)


def _hip(params, q, model=None):
    """(x, z) [m] of the model's hip joint (the seat contact point) above the floor, the ankle at x = 0."""
    model = _model(model)
    x, z = model.joint_position(np.asarray(q, dtype=float), params, model.hip_joint)
    return np.array([float(x), float(model.ankle_height(params)) + float(z)])


def seated_posture(params, q_seated, dz: float, model=None) -> np.ndarray:
    """Absolute angles of the robot seated on a seat ``dz`` [m] higher (+) or lower than the one that
    carries it at ``q_seated``: the feet stay flat where they were, the hip stays above the same point
    of the seat, the links above the hip keep their angles; shank and thigh (the two links below the
    hip) follow by two-link inverse kinematics.  A model whose hip is not at the top of its second link
    can only sit on the seat it was planned for (``dz = 0``)."""
    model = _model(model)
    q = np.asarray(q_seated, dtype=float)
    if dz == 0.0:
        return q.copy()
    if model.hip_joint != 2:
        raise ValueError(f"chair offset {dz:+.3f} m: model {model.name} has {model.hip_joint} links below its hip "
                         "joint; the seated posture on another chair is solved for two (shank and thigh)")
    h, L = model.ankle_height(params), model.lengths(params)
    x, z = _hip(params, q, model)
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
    return np.r_[q0, q0 + rel, q[2:]]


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


def link_inertials(model, params) -> list[dict]:
    """Per link: mass [kg], COM (d, c) in the link's frame [m] (c along the link from its base joint, d
    perpendicular, forward positive; without COM offsets c = l, d = 0) and inertia about the COM about
    the hinge axis [kg m^2] (0 without inertias).  Parameters the model fixes are its constants."""
    have = set(model.param_names) | set(model.spec.fixed)

    def value(kind, i, default):
        name = f"{kind}_{i + 1}"
        return float(model.param(params, name)) if name in have else float(default)

    out = []
    for i, (m, l) in enumerate(zip(model.masses(params), model.lengths(params))):
        out.append({"mass": float(m), "length": float(l), "c": value("c", i, l), "d": value("d", i, 0.0),
                    "I": value("I", i, 0.0)})
    return out


def default_gains(model) -> tuple[np.ndarray, np.ndarray]:
    """Servo gains (kp [N m/rad], kd [N m s/rad]) per joint: the legs' (below the hip) 2000 / 25, the hip's
    and those above it 1200 / 15 (HOAP-3's hip servo carries less; they hold the seated posture within
    0.5 deg and track the plans of bench/bench_sim.py)."""
    below = np.arange(model.n) < model.hip_joint
    return np.where(below, 2000.0, 1200.0), np.where(below, 25.0, 15.0)


def _per_joint(name, v, n) -> np.ndarray:
    a = np.atleast_1d(np.asarray(v, dtype=float))
    if a.shape != (n,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} = {v!r}: need {n} finite values, one per joint")
    return a


def build_mjcf(params, q_start, support=(-0.040, 0.068), sole_width=0.073, u_max=None,
               kp=None, kd=None, chair_top=None, timestep=0.0001,
               foot_mass=0.3, contact: str = "sole", seat_solref="0.004 1", solref="0.004 1", model=None) -> SimModel:
    """MJCF text of the robot at absolute angles ``q_start`` with a chair whose top is at ``chair_top``
    [m] (default: exactly carrying the hip sphere in that posture).

    params: the model's parameter vector p (``model``: a :class:`derive.Model` or its name, default the
    default model).  Link i is a body on the hinge named after joint i, placed at the tip of link i - 1
    (link 1 at the ankle, h above the sole); its mass sits at its COM (:func:`link_inertials`) with
    ``diaginertia`` I_i about the hinge axis (the other two axes get the same value; no motion sees
    them).  A model without inertias gets, as the paper's pendulum always had, a sphere at each COM
    (radius 2 cm, the hip's R_HIP, the last link's 4 cm) whose inertia (2/5 m r^2) regularises it, plus
    1 g capsules along the links.  The seat carries a sphere of radius R_HIP at the hip joint.
    ``u_max``, ``kp``, ``kd``: per joint (default: robot.toml's peak torques, :func:`default_gains`).
    ``foot_mass`` [kg]: both feet lumped, without the sole plate.  ``contact``: ``"sole"`` or
    ``"sensors"`` (see the module's text).
    """
    model = _model(model)
    if contact not in ("sole", "sensors"):
        raise ValueError(f"contact must be 'sole' or 'sensors', not {contact!r}")
    if not foot_mass > 0:
        raise ValueError(f"foot_mass must be positive, got {foot_mass}")
    if model.hip_joint < 1:
        raise ValueError(f"model {model.name}: its hip joint (the seat contact) is the ankle; a chair needs links below it")
    n = model.n
    params = model.check_p(params, "params")
    if u_max is None:
        from hoap3 import load_robot
        u_max = load_robot().torque_limits(model, "peak")
    kp0, kd0 = default_gains(model)
    u_max = _per_joint("u_max", u_max, n)
    kp = _per_joint("kp", kp0 if kp is None else kp, n)
    kd = _per_joint("kd", kd0 if kd is None else kd, n)
    g, h = float(model.gravity(params)), float(model.ankle_height(params))
    links = link_inertials(model, params)
    q = np.asarray(q_start, dtype=float)
    if q.shape != (n,):
        raise ValueError(f"q_start: {q.shape}, model {model.name} has {n} joints")
    hip = _hip(params, q, model)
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
    chain = _links_xml(model, links, "      ")
    actuators = "\n".join(f'    <position name="{jn}_servo" joint="{jn}" kp="{kp[i]}" kv="{kd[i]}" '
                          f'forcerange="{-u_max[i]} {u_max[i]}"/>' for i, jn in enumerate(model.joint_names))
    # island="disable": one island (the foot carries everything); MuJoCo's island bookkeeping then only
    # costs time (~7 % of a step), the trajectories are bit for bit the same (docs/simulation.md)
    xml = f"""<mujoco model="hoap3_sagittal_{model.name}">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{timestep}" gravity="0 0 {-g}" integrator="implicitfast"><flag island="disable"/></option>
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
{chain.replace("@H@", f"{h:.4f}" if not model.spec.inertia else repr(h))}
    </body>
  </worldbody>
  <actuator>
{actuators}
  </actuator>
  <sensor>
    <force name="sole_force" site="ft"/>
    <torque name="sole_torque" site="ft"/>
  </sensor>
</mujoco>"""
    return SimModel(xml, q.copy(), float(chair_top), np.asarray(params, float), model)


def _links_xml(model, links, indent) -> str:
    """The nested link bodies (the first at "0 0 @H@", the ankle above the sole)."""
    n, hip = model.n, model.hip_joint
    point = not model.spec.inertia
    lines, close = [], []
    for i, (link, jn) in enumerate(zip(links, model.joint_names)):
        pad = indent + "  " * i
        # a point-mass chain keeps the 0.1 mm of the MJCF it always had; one with inertias is written
        # at full precision (its MJCF is the model to 1e-8 N m, tests/test_sim.py)
        num = (lambda v: f"{v:.4f}") if point else (lambda v: repr(float(v)))
        pos = "0 0 @H@" if i == 0 else f"0 0 {num(links[i - 1]['length'])}"
        lines.append(f'{pad}<body name="{model.link_names[i]}" pos="{pos}">')
        ref = ' ref="0"' if i == 0 else ""
        lines.append(f'{pad}  <joint name="{jn}" type="hinge" axis="0 1 0"{ref} damping="0.01"/>')
        L = link["length"]
        com = f'{link["d"]:.6g} 0 {link["c"]:.6g}' if point else f'{num(link["d"])} 0 {num(link["c"])}'
        if not point:
            ii = num(max(link["I"], _MIN_INERTIA))
            lines.append(f'{pad}  <inertial pos="{com}" mass="{num(link["mass"])}" diaginertia="{ii} {ii} {ii}"/>')
        radius = 0.008 if i < hip else 0.01
        lines.append(f'{pad}  <geom type="capsule" fromto="0 0 0 0 0 {L:.4f}" size="{radius}" mass="0.001" '
                     'contype="0" conaffinity="0"/>')
        tip_is_hip = i + 1 == hip
        at_tip = point and not model.spec.com_offset
        if point:
            name = (model.joint_names[i + 1] if i + 1 < n else model.link_names[i]) + "_mass"
            r = R_HIP if tip_is_hip else (0.04 if i == n - 1 else 0.02)
            seat = ' contype="2" conaffinity="2"' if tip_is_hip and at_tip else ' contype="0" conaffinity="0"'
            where = f"0 0 {L:.4f}" if at_tip else com
            lines.append(f'{pad}  <geom name="{name if at_tip else model.link_names[i] + "_com"}" type="sphere" '
                         f'size="{r}" pos="{where}" mass="{link["mass"]:.5f}"{seat}/>')
        if tip_is_hip and not (point and at_tip):
            lines.append(f'{pad}  <geom name="hip_mass" type="sphere" size="{R_HIP}" pos="0 0 {L:.4f}" mass="0" '
                         'contype="2" conaffinity="2"/>')
        close.append(f"{pad}</body>")
    return "\n".join(lines + close[::-1])


#: [kg m^2] the smallest inertia a link of a model with inertias gets (MuJoCo refuses a body without one)
_MIN_INERTIA = 1e-7
