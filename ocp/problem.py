"""The numbers of one stand-up problem: postures, limits, model parameters and the target profile.

Everything here may change between solves of a built :class:`ocp.collocation.StandupOCP` (they are
NLP parameters); structure (mesh, transcription, free time) lives in :class:`ocp.collocation.OCPConfig`.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from derive import ModelSpec, pack_params
from .reward import RewardWeights

__all__ = ["StandupProblem", "hoap3_problem", "relative_angles", "absolute_angles", "SPEC", "ProblemError"]

SPEC = ModelSpec(name="fatip3", n_links=3)


class ProblemError(ValueError):
    """A problem that cannot be posed or cannot be feasible; the message names the constraint."""


def relative_angles(q):
    """theta = (q1, q2 - q1, q3 - q2) (the joints' own angles) from absolute angles q (..., 3)."""
    q = np.asarray(q, dtype=float)
    return np.concatenate([q[..., :1], np.diff(q, axis=-1)], axis=-1)


def absolute_angles(theta):
    """q = cumulative sum of theta (inverse of :func:`relative_angles`)."""
    return np.cumsum(np.asarray(theta, dtype=float), axis=-1)


@dataclass(frozen=True)
class StandupProblem:
    """A stand-up from ``q_start`` (seated, at rest) to ``q_end`` (standing, at rest).

    q_start, q_end : (3,) absolute link angles [rad]
    params : (8,) pendulum parameters (g, h, m1..m3, l1..l3), see ``derive.ModelSpec.param_names``
    u_max : (3,) joint torque limits |u_i| <= u_max_i [N m] (ankle, knee, hip)
    support : (heel, toe) sagittal support interval about the ankle [m]
    theta_limits : (3, 2) limits of the relative joint angles [rad]
    target_s, target : the target reward profile p(s) on normalised time s in [0, 1]
    seat_off : fraction of the movement from which the ZMP must lie inside the sole (the chair
        carries weight before; the pendulum does not model it)
    duration : movement time T [s] (for a fixed-time problem; the initial guess for a free one)
    zmp_margin : [m] the plan keeps its ZMP this far inside the sole (constraints only; the reward
        uses the whole sole)
    torque_margin : the plan's torques stay within this fraction of u_max (constraints only), leaving
        the servos headroom for feedback
    """
    q_start: np.ndarray
    q_end: np.ndarray
    params: np.ndarray
    u_max: np.ndarray
    support: tuple
    theta_limits: np.ndarray
    target_s: np.ndarray
    target: np.ndarray
    seat_off: float = 0.25
    duration: float = 3.0
    weights: RewardWeights = field(default_factory=RewardWeights)
    name: str = "standup"
    zmp_margin: float = 0.0
    torque_margin: float = 1.0

    def __post_init__(self):
        for name, shape in (("q_start", (3,)), ("q_end", (3,)), ("params", (SPEC.n_params,)), ("u_max", (3,)),
                            ("theta_limits", (3, 2))):
            val = np.asarray(getattr(self, name), dtype=float)
            if val.shape != shape or not np.all(np.isfinite(val)):
                raise ProblemError(f"{self.name}: {name} must be {shape} finite numbers, got {val.shape}")
            object.__setattr__(self, name, val)
        if np.any(self.u_max <= 0):
            raise ProblemError(f"{self.name}: u_max = {self.u_max} must be > 0 for every joint")
        lo, hi = self.support
        if not lo < hi:
            raise ProblemError(f"{self.name}: support interval ({lo}, {hi}) is empty")
        if np.any(self.theta_limits[:, 0] >= self.theta_limits[:, 1]):
            raise ProblemError(f"{self.name}: theta_limits rows must be (lower, upper) with lower < upper")
        s, p = np.asarray(self.target_s, dtype=float), np.asarray(self.target, dtype=float)
        if s.ndim != 1 or s.shape != p.shape or s[0] > 0 or s[-1] < 1 or np.any(np.diff(s) <= 0):
            raise ProblemError(f"{self.name}: the target profile must be sampled on increasing s covering [0, 1]")
        if np.any(p <= 0) or not np.all(np.isfinite(p)):
            raise ProblemError(f"{self.name}: the target reward profile must be finite and > 0")
        object.__setattr__(self, "target_s", s)
        object.__setattr__(self, "target", p)
        if not 0.0 <= self.seat_off < 1.0:
            raise ProblemError(f"{self.name}: seat_off = {self.seat_off} must be in [0, 1)")
        if not self.duration > 0:
            raise ProblemError(f"{self.name}: duration = {self.duration} s must be > 0")
        if not 0.0 <= self.zmp_margin < (hi - lo) / 2:
            raise ProblemError(f"{self.name}: zmp_margin = {self.zmp_margin} m must be >= 0 and leave part of the sole")
        if not 0.0 < self.torque_margin <= 1.0:
            raise ProblemError(f"{self.name}: torque_margin = {self.torque_margin} must be in (0, 1]")

    @property
    def support_planned(self) -> tuple:
        """The sole less the ZMP margin: what the plan's ZMP constraint uses."""
        return (self.support[0] + self.zmp_margin, self.support[1] - self.zmp_margin)

    @property
    def u_max_planned(self) -> np.ndarray:
        """u_max times the torque margin: what the plan's torque constraint uses."""
        return self.u_max * self.torque_margin

    def with_(self, **kw) -> "StandupProblem":
        return replace(self, **kw)

    def target_at(self, s) -> np.ndarray:
        return np.interp(s, self.target_s, self.target)

    @property
    def total_mass(self) -> float:
        return float(np.sum(self.params[2:5]))


def hoap3_problem(target_s, target, robot=None, params=None, q_start=None, q_end=None, torque: str = "peak",
                  **kw) -> StandupProblem:
    """The default problem for HOAP-3: Table I pendulum (or ``params``), manual limits, and the real
    seated and standing postures of ``levantate.csv`` (first and last line) when not given."""
    from hoap3 import load_robot
    robot = robot or load_robot()
    if q_start is None or q_end is None:
        seated, standing = robot_postures(robot)
        q_start = seated if q_start is None else q_start
        q_end = standing if q_end is None else q_end
    p = pack_params(SPEC, robot.params()) if params is None else np.asarray(params, dtype=float)
    u_max = {"peak": robot.torque_limit_peak, "average": robot.torque_limit_avg}[torque]
    return StandupProblem(q_start=q_start, q_end=q_end, params=p, u_max=u_max, support=robot.support,
                          theta_limits=robot.theta_limits, target_s=target_s, target=target, **kw)


def robot_postures(robot) -> tuple[np.ndarray, np.ndarray]:
    """HOAP-3's seated and standing postures: first and last line of levantate.csv.

    The counts are copied in ``robot.toml`` ([postures]) so the default problem needs no shared data;
    a test checks them against the recording.
    """
    from hoap3.files import counts_to_q
    post = robot.raw["postures"]
    seated = counts_to_q(*post["seated_counts_hip_knee_ankle"])
    standing = counts_to_q(*post["standing_counts_hip_knee_ankle"])
    return seated, standing
