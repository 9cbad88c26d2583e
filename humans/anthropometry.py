"""Anthropometry: from a participant's body mass and height to the pendulum (paper section II).

Segment masses (fraction of body mass) and joint heights (fraction of stature) are Dempster's, as
tabulated by Winter (Biomechanics and Motor Control of Human Movement, 4th ed., 2009, Table 4.1 and
Fig. 4.1), quoted in ``../shared/docs/domain.md``.  The paper used NASA-STD-3000; both are
published averages of the same kind.

Pendulum (both legs lumped, point masses at the link tips, paper section II):
  m1 = 2 (foot + shank) = 0.122 M at the knee, m2 = 2 thigh = 0.200 M at the hip,
  m3 = head-arms-trunk = 0.678 M at the middle of the chest;
  l1 = ankle-knee, l2 = knee-hip, l3 = hip-mid-chest (mid-chest: halfway between hip and shoulder).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Subject", "DEMPSTER_WINTER", "pendulum_from_subject", "COHORT", "cohort", "FOOT", "support_from_foot_length"]

#: where the foot's landmarks lie, as fractions of foot length: the heel 0.20 behind the lateral
#: malleolus and the toe tip 0.80 in front of it; the metatarsal heads (mean of MT1 and MT5 markers)
#: 0.525 in front.  Used both to place synthetic markers and to estimate a foot from real ones.
FOOT = {"heel": 0.20, "toe": 0.80, "metatarsals": 0.525}


def support_from_foot_length(foot_length: float) -> tuple[float, float]:
    """Sagittal support interval (heel, toe) [m] about the ankle of a foot of that length."""
    return (-FOOT["heel"] * foot_length, FOOT["toe"] * foot_length)

DEMPSTER_WINTER = {
    "source": "Dempster via Winter 2009, Table 4.1 / Fig. 4.1",
    "mass_fraction": {"foot": 0.0145, "shank": 0.0465, "thigh": 0.100, "hat": 0.678},
    "height_fraction": {"ankle": 0.039, "knee": 0.285, "hip": 0.530, "shoulder": 0.818},
    "foot_length_fraction": 0.152,
    "foot_width_fraction": 0.055,
}


@dataclass(frozen=True)
class Subject:
    """A participant: id, body mass [kg], stature [m]."""
    id: str
    mass: float
    height: float

    def __post_init__(self):
        if not (20.0 <= self.mass <= 250.0):
            raise ValueError(f"subject {self.id}: mass = {self.mass} kg is not a human body mass (20..250 kg)")
        if not (1.0 <= self.height <= 2.5):
            raise ValueError(f"subject {self.id}: height = {self.height} m is not a human stature (1.0..2.5 m)")


#: IJHR 2014, Table 2 (the 8 participants of the paper; their recordings are not public)
COHORT = tuple(Subject(f"P{i + 1}", m, h) for i, (m, h) in enumerate(
    [(68.3, 1.79), (60.9, 1.68), (78.1, 1.82), (75.2, 1.75), (83.4, 1.84), (99.0, 1.88), (81.0, 1.85),
     (67.8, 1.71)]))


def cohort() -> tuple[Subject, ...]:
    """The 8 participants of IJHR 2014, Table 2."""
    return COHORT


def pendulum_from_subject(subject: Subject, table=DEMPSTER_WINTER) -> dict:
    """Pendulum masses [kg] and lengths [m] of a subject, plus the foot length [m]."""
    mf, hf = table["mass_fraction"], table["height_fraction"]
    big_m, h = subject.mass, subject.height
    m = np.array([2 * (mf["foot"] + mf["shank"]), 2 * mf["thigh"], mf["hat"]]) * big_m
    mid_chest = (hf["hip"] + hf["shoulder"]) / 2
    l_ = np.array([hf["knee"] - hf["ankle"], hf["hip"] - hf["knee"], mid_chest - hf["hip"]]) * h
    return {"m": m, "l": l_, "foot_length": table["foot_length_fraction"] * h,
            "ankle_height": hf["ankle"] * h}
