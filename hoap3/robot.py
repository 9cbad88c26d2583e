"""HOAP-3's numbers from ``robot.toml``, expressed in the pendulum's conventions."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover
    import tomli as tomllib

__all__ = ["Robot", "load_robot", "ROBOT_TOML"]

ROBOT_TOML = Path(__file__).resolve().parent / "robot.toml"


@dataclass(frozen=True)
class Robot:
    """HOAP-3 in the sagittal pendulum's terms (SI units, absolute/relative angles of conventions.md).

    theta_limits : (3, 2) rad, limits of the RELATIVE joint angles theta = (q1, q2 - q1, q3 - q2),
        already 1 deg inside the manual's ranges.  With the encoder signs of the data README,
        theta_i = -DH_i for ankle, knee and hip.
    torque_limit_avg, torque_limit_peak : (3,) N m, joint torque limits of the pendulum (both legs).
    support : (2,) m, sagittal support interval of the sole about the ankle axis [heel, toe].
    """

    mass: np.ndarray
    length: np.ndarray
    g: float
    ankle_height: float
    support: tuple
    theta_limits: np.ndarray
    torque_limit_avg: np.ndarray
    torque_limit_peak: np.ndarray
    counts_per_deg: float
    raw: dict

    def identified(self) -> tuple[np.ndarray, np.ndarray]:
        """(mass, length) of the recorded least-squares identification (robot.toml [pendulum.identified])."""
        ident = self.raw["pendulum"]["identified"]
        return np.array(ident["mass_kg"], dtype=float), np.array(ident["length_m"], dtype=float)

    def params(self, mass=None, length=None) -> dict:
        """Named parameters for :func:`derive.pack_params` (Table I unless given)."""
        return {"g": self.g, "h": self.ankle_height,
                "m": self.mass if mass is None else mass, "l": self.length if length is None else length}


def load_robot(path: str | Path = ROBOT_TOML) -> Robot:
    """HOAP-3's numbers from ``robot.toml`` in the pendulum's conventions."""
    path = Path(path)
    data = tomllib.loads(path.read_text())
    joints, torque, foot = data["joints"], data["torque"], data["foot"]
    margin = joints["margin_deg"]
    dh = [joints["ankle_pitch_deg"], joints["knee_deg"], joints["hip_pitch_deg"]]
    theta = np.radians([sorted((-hi + margin, -lo - margin)) for lo, hi in dh])
    legs = torque["legs"]
    avg = legs * np.array([torque[f"{j}_avg_Nm"] for j in ("ankle_pitch", "knee", "hip_pitch")])
    peak = legs * np.array([torque[f"{j}_peak_Nm"] for j in ("ankle_pitch", "knee", "hip_pitch")])
    t1 = data["pendulum"]["table1"]
    return Robot(mass=np.array(t1["mass_kg"]), length=np.array(t1["length_m"]), g=data["gravity"]["g_m_s2"],
                 ankle_height=foot["ankle_height_m"], support=(-foot["heel_from_ankle_m"], foot["toe_from_ankle_m"]),
                 theta_limits=theta, torque_limit_avg=avg, torque_limit_peak=peak,
                 counts_per_deg=data["encoder"]["counts_per_deg"], raw=data)
