"""The numbers of one stand-up problem: postures, limits, model parameters and the target profile.

Everything here may change between solves of a built :class:`ocp.collocation.StandupOCP` (they are
NLP parameters); structure (mesh, transcription, free time) lives in :class:`ocp.collocation.OCPConfig`.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from derive import Model
from .reward import RewardWeights

__all__ = ["StandupProblem", "hoap3_problem", "relative_angles", "absolute_angles", "ProblemError", "limits_key",
           "cached", "MAX_DURATION_S"]


#: [s] the longest movement a problem (and a free-time OCP's duration bounds) may have: a stand-up takes
#: seconds; the solution's check (``StandupOCP.verify``) re-simulates it at 1 kHz, measured at 600 s
#: (fatip3): 0.9 s and 190 MB more peak memory, growing in proportion
MAX_DURATION_S = 600.0


class ProblemError(ValueError):
    """A problem that cannot be posed or cannot be feasible; the message names the constraint."""


def _real(value) -> float:
    """``value`` as a float if it is a real number (not a bool, not a string), else NaN."""
    if isinstance(value, (bool, np.bool_, str, bytes)):
        return float("nan")
    try:
        return float(value)
    except (TypeError, ValueError):
        return float("nan")


def relative_angles(q):
    """theta = (q1, q2 - q1, ..., qN - qN-1) (the joints' own angles) from absolute angles q (..., N)."""
    return Model.relative_angles(q)


def absolute_angles(theta):
    """q = cumulative sum of theta (inverse of :func:`relative_angles`)."""
    return Model.absolute_angles(theta)


@dataclass(frozen=True)
class StandupProblem:
    """A stand-up of ``model`` (N links) from ``q_start`` (seated, at rest) to ``q_end`` (standing, at rest).

    q_start, q_end : (N,) absolute link angles [rad]
    params : (model.n_params,) the model's parameters, laid out as ``model.param_names``
    u_max : (N,) joint torque limits |u_i| <= u_max_i [N m], in ``model.joint_names`` order
    support : (heel, toe) sagittal support interval about the ankle [m]
    theta_limits : (N, 2) limits of the relative joint angles [rad]
    target_s, target : the target reward profile p(s) on normalised time s in [0, 1]; may be None
        when no term of ``objective`` uses it (then the result's ``kl`` is NaN)
    seat_off : fraction of the movement from which the ZMP must lie inside the sole (the chair
        carries weight before; the pendulum does not model it)
    duration : movement time T [s] (for a fixed-time problem; the initial guess for a free one), in
        (0, :data:`MAX_DURATION_S`]
    zmp_margin : [m] the plan keeps its ZMP this far inside the sole (constraints only; the reward
        uses the whole sole)
    torque_margin : the plan's torques stay within this fraction of u_max (constraints only), leaving
        the servos headroom for feedback
    model : the chain (:class:`derive.Model`); default ``Model.load()`` (``derive.DEFAULT_MODEL``)
    objective : the terms minimised, a weighted sum (``ocp.terms``); default the reward KL alone
    constraints : extra path constraints (``ocp.terms.PathConstraint``), on top of eq. 19's
    """
    q_start: np.ndarray
    q_end: np.ndarray
    params: np.ndarray
    u_max: np.ndarray
    support: tuple
    theta_limits: np.ndarray
    target_s: np.ndarray | None = None
    target: np.ndarray | None = None
    seat_off: float = 0.25
    duration: float = 3.0
    weights: RewardWeights = field(default_factory=RewardWeights)
    name: str = "standup"
    zmp_margin: float = 0.0
    torque_margin: float = 1.0
    model: Model = field(default_factory=Model.load)
    objective: tuple = None
    constraints: tuple = ()

    def __post_init__(self):
        from .terms import RewardKL, check_terms
        if not isinstance(self.model, Model):
            raise ProblemError(f"{self.name}: model must be a derive.Model, got {type(self.model).__name__}")
        n = self.model.n
        for name, shape in (("q_start", (n,)), ("q_end", (n,)), ("params", (self.model.n_params,)), ("u_max", (n,)),
                            ("theta_limits", (n, 2))):
            try:
                val = np.asarray(getattr(self, name), dtype=float)
            except (TypeError, ValueError):
                val = np.full(0, np.nan)
            if val.shape != shape or not np.all(np.isfinite(val)):
                got = f"shape {val.shape}" if val.shape != shape else f"{val.tolist()} (not all finite)"
                raise ProblemError(f"{self.name}: {name} must be {shape} finite numbers for model "
                                   f"{self.model.name} ({n} joints: {', '.join(self.model.joint_names)}), got {got}")
            object.__setattr__(self, name, val)
        objective = (RewardKL(),) if self.objective is None else tuple(self.objective)
        object.__setattr__(self, "objective", objective)
        object.__setattr__(self, "constraints", tuple(self.constraints))
        try:
            check_terms(self.objective, self.constraints, self.model)
        except ValueError as exc:
            raise ProblemError(f"{self.name}: {exc}") from None
        if not np.all(self.u_max > 0):
            raise ProblemError(f"{self.name}: u_max = {self.u_max} must be > 0 for every joint")
        try:
            sup = np.asarray(self.support, dtype=float)
        except (TypeError, ValueError):
            sup = np.full(0, np.nan)
        if sup.shape != (2,) or not np.all(np.isfinite(sup)):
            raise ProblemError(f"{self.name}: support must be (heel, toe) [m] about the ankle, two finite numbers, "
                               f"got {self.support!r}")
        lo, hi = (float(v) for v in sup)
        if not lo < hi:
            raise ProblemError(f"{self.name}: support interval ({lo}, {hi}) is empty")
        object.__setattr__(self, "support", (lo, hi))
        self.check_params()
        if not np.all(self.theta_limits[:, 0] < self.theta_limits[:, 1]):
            raise ProblemError(f"{self.name}: theta_limits rows must be (lower, upper) with lower < upper")
        if (self.target_s is None) != (self.target is None):
            raise ProblemError(f"{self.name}: give both target_s and target, or neither")
        if self.target is not None:
            s, p = np.asarray(self.target_s, dtype=float), np.asarray(self.target, dtype=float)
            if s.shape != p.shape:
                raise ProblemError(f"{self.name}: target_s and target must be of the same length, one reward per "
                                   f"sample: got target_s of shape {s.shape} and target of shape {p.shape}")
            if s.ndim != 1 or not (s[0] <= 0 and s[-1] >= 1 and np.all(np.diff(s) > 0)):
                raise ProblemError(f"{self.name}: the target profile must be sampled on increasing s covering [0, 1]")
            if not (np.all(p > 0) and np.all(np.isfinite(p))):
                raise ProblemError(f"{self.name}: the target reward profile must be finite and > 0")
            object.__setattr__(self, "target_s", s)
            object.__setattr__(self, "target", p)
        elif any(t.needs_target for t in self.objective):
            raise ProblemError(f"{self.name}: the objective's reward KL needs a target profile (target_s, target)")
        if not 0.0 <= self.seat_off < 1.0:
            raise ProblemError(f"{self.name}: seat_off = {self.seat_off} must be in [0, 1)")
        dur = _real(self.duration)
        if not 0 < dur <= MAX_DURATION_S:           # NaN and inf fail
            raise ProblemError(f"{self.name}: duration = {self.duration!r} s: need a number > 0 and at most "
                               f"{MAX_DURATION_S:g} s (ocp.problem.MAX_DURATION_S)")
        object.__setattr__(self, "duration", dur)
        if not 0.0 <= self.zmp_margin < (hi - lo) / 2:
            raise ProblemError(f"{self.name}: zmp_margin = {self.zmp_margin} m must be >= 0 and leave part of the sole")
        if not 0.0 < self.torque_margin <= 1.0:
            raise ProblemError(f"{self.name}: torque_margin = {self.torque_margin} must be in (0, 1]")

    def check_params(self) -> None:
        """The model's parameter rules (derive.spec.PARAM_RULES: e.g. no negative mass or length) on
        ``params``; a ProblemError naming the parameter.  Made at construction, and again by
        :func:`ocp.precheck.precheck` (the array may have been changed in place since)."""
        try:
            self.model.pack(self.model.unpack(self.params), where=f"{self.name}: params (model {self.model.name})")
        except ValueError as exc:
            raise ProblemError(str(exc)) from None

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
        """The target profile at normalised times s (ones when the problem has none)."""
        if self.target is None:
            return np.ones_like(np.asarray(s, dtype=float))
        return np.interp(s, self.target_s, self.target)

    @property
    def total_mass(self) -> float:
        return float(self.model.total_mass(self.params))

    @property
    def gravity(self) -> float:
        return float(self.model.gravity(self.params))


#: the array fields the bounds, the prechecks and the starting point read (mutable in place although
#: the dataclass is frozen)
_LIMIT_ARRAYS = ("q_start", "q_end", "params", "u_max", "theta_limits")


def limits_key(problem: StandupProblem):
    """A key of what ``problem``'s bounds, prechecks and starting point depend on: every field but the
    target profile, the reward weights, the objective terms and the name (those reach a solve only
    through the NLP parameters, ``StandupOCP.parameters``, which callers key by their bytes).  The
    arrays by their bytes as they are now (an array changed in place gives another key), the other
    fields themselves (compared by equality, not by a hash of them); for :func:`cached`.  ~3 us."""
    arrays = tuple((a.shape, a.tobytes()) for a in (getattr(problem, name) for name in _LIMIT_ARRAYS))
    return (problem.model, arrays, problem.support, problem.seat_off, problem.duration, problem.zmp_margin,
            problem.torque_margin, problem.constraints)


def cached(kept: dict, key, make, size: int = 64):
    """``kept[key]``, else ``make()`` kept under ``key`` (all dropped when ``size`` are kept); a key
    that cannot be a dictionary key (a term holding something unhashable) is made afresh every time."""
    try:
        value = kept.get(key)
    except TypeError:
        return make()
    if value is None:
        value = make()
        if len(kept) >= size:
            kept.clear()
        kept[key] = value
    return value


def hoap3_problem(target_s, target, robot=None, params=None, q_start=None, q_end=None, torque: str = "peak",
                  model=None, **kw) -> StandupProblem:
    """The default problem for HOAP-3 and ``model`` (default ``Model.load()``): the model's first
    parameter set of robot.toml (``Robot.model_params``; or ``params``), the manual's joint ranges and
    torque limits of the model's joints, and the real seated and standing postures of
    ``levantate.csv`` (first and last line, :func:`robot_postures`) when not given.  ``u_max`` and
    ``theta_limits`` may be given (in ``kw``) instead of the manual's."""
    from hoap3 import load_robot
    robot = robot or load_robot()
    model = Model.load(model)
    if q_start is None or q_end is None:
        seated, standing = robot_postures(robot, model)
        q_start = seated if q_start is None else q_start
        q_end = standing if q_end is None else q_end
    try:        # what HOAP-3's robot.toml lacks for the model (its parameters, a joint's range or limit)
        p = robot.model_params(model) if params is None else np.asarray(params, dtype=float)
        if "u_max" not in kw:
            kw["u_max"] = robot.torque_limits(model, torque)
        if "theta_limits" not in kw:
            kw["theta_limits"] = robot.joint_limits(model)
    except ProblemError:
        raise
    except ValueError as exc:
        given = {"params": params is not None, "u_max": "u_max" in kw, "theta_limits": "theta_limits" in kw}
        raise ProblemError(f"hoap3_problem for model {model.name} ({', '.join(model.joint_names)}): {exc}; or give "
                           + ", ".join(k for k, v in given.items() if not v) + " yourself") from None
    return StandupProblem(q_start=q_start, q_end=q_end, params=p, support=robot.support, target_s=target_s,
                          target=target, model=model, **kw)


def robot_postures(robot, model=None) -> tuple[np.ndarray, np.ndarray]:
    """HOAP-3's seated and standing postures as absolute angles of ``model``'s links: first and last line
    of levantate.csv.

    The counts are copied in ``robot.toml`` ([postures]) so the default problem needs no shared data;
    a test checks them against the recording.  The recording has the ankle, knee and hip; a model joint
    of another name (e.g. a lumbar joint between pelvis and torso) is held straight (relative angle 0),
    so the links above it keep the orientation of the link below.
    """
    from hoap3.files import counts_to_q
    model = Model.load(model)
    recorded = ("ankle", "knee", "hip")
    if not set(model.joint_names) & set(recorded):
        raise ProblemError(f"HOAP-3's recorded postures (levantate.csv) have the joints {', '.join(recorded)}; "
                           f"model {model.name} has none of them ({', '.join(model.joint_names)}): give q_start and "
                           f"q_end (absolute link angles [rad]) yourself")
    post = robot.raw["postures"]
    out = []
    for key in ("seated_counts_hip_knee_ankle", "standing_counts_hip_knee_ankle"):
        q = counts_to_q(*post[key])                     # (shank, thigh, trunk) = joints (ankle, knee, hip)
        if tuple(model.joint_names) == ("ankle", "knee", "hip"):
            out.append(q)
            continue
        rec = dict(zip(recorded, relative_angles(q)))
        out.append(absolute_angles(np.array([rec.get(j, 0.0) for j in model.joint_names])))
    return out[0], out[1]
