"""Export a planned trajectory as a HOAP-3 sequence file (the layout of ``levantate.csv``)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .files import COUNTS_PER_DEG, SAGITTAL, Sequence, q_to_counts, read_sequence, write_sequence
from .atomic import write_atomic
from .robot import Robot, load_robot

__all__ = ["ExportError", "trajectory_to_sequence", "export_sequence", "template_sequence"]


class ExportError(ValueError):
    """A command that the robot must not receive; the message names joint, time and value."""


def template_sequence(robot: Robot | None = None, path=None) -> Sequence:
    """The posture held by every joint the trajectory does not drive: a recorded file's first line
    (``path``) or ``[sequence_template]`` of robot.toml."""
    if path is not None:
        seq = read_sequence(path)
        return Sequence(seq.period[:1], seq.mode[:1], seq.joints[:1], seq.flags[:1], seq.separator, seq.path)
    robot = robot or load_robot()
    t = robot.raw["sequence_template"]
    return Sequence(np.array([0.002]), np.array([t["mode"]]), np.array([t["joints"]], dtype=np.int64),
                    [list(t["flags"])], ",", "robot.toml [sequence_template]")


def trajectory_to_sequence(t, q, period_ms: int = 2, max_step_deg: float = 1.0, robot: Robot | None = None,
                           template: Sequence | None = None, range_tolerance_deg: float = 0.0) -> Sequence:
    """Sample the absolute angles q(t) (K, 3) every ``period_ms`` and write the sagittal joints of both
    legs (right leg by the README's signs, left mirrored); hold every other joint at the template.

    Refused with :class:`ExportError`: a period under robot.toml's minimum (sendseq: 1 ms) or longer
    than the movement (fewer than 2 lines), a non-finite or non-increasing trajectory, a speed limit
    that is not a finite number > 0, any relative joint angle outside
    the manual's ranges less the 1 deg margin (give or take ``range_tolerance_deg``, which must stay
    below that margin), any step between lines above ``max_step_deg``.
    """
    robot = robot or load_robot()
    template = template or template_sequence(robot)
    min_ms = robot.raw["control"]["sequence_min_period_ms"]
    if not (isinstance(period_ms, (int, np.integer)) and not isinstance(period_ms, bool) and period_ms >= min_ms):
        raise ExportError(f"line period {period_ms!r} ms: sendseq needs an integer >= {min_ms} ms "
                          "(robot.toml [control] sequence_min_period_ms)")
    if not (isinstance(max_step_deg, (int, float)) and max_step_deg > 0 and np.isfinite(max_step_deg)):
        raise ExportError(f"max_step_deg = {max_step_deg!r}: the speed limit must be a finite number > 0 deg per line")
    t, q = np.asarray(t, dtype=float), np.asarray(q, dtype=float)
    if t.ndim != 1 or t.size < 2 or q.shape != (t.size, 3):
        raise ExportError(f"a trajectory is t (K,) and q (K, 3) with K >= 2 samples; got t {t.shape}, q {q.shape}")
    for name, a in (("t", t), ("q", q)):
        if not np.all(np.isfinite(a)):
            k = int(np.flatnonzero(~np.isfinite(a.reshape(t.size, -1)).all(axis=1))[0])
            raise ExportError(f"the trajectory's {name} is not finite at sample {k} (t = {t[k]:.3f} s): "
                              f"{a[k]}; nothing exported")
    if not np.all(np.diff(t) > 0):
        k = int(np.flatnonzero(~(np.diff(t) > 0))[0])
        raise ExportError(f"the trajectory's time must increase: t[{k + 1}] = {t[k + 1]:.6f} s after "
                          f"t[{k}] = {t[k]:.6f} s")
    tl = np.arange(0.0, t[-1] + 1e-9, period_ms / 1000.0)
    if tl.size < 2:
        raise ExportError(f"line period {period_ms} ms: the {t[-1]:.3f} s trajectory would be a "
                          f"{tl.size}-line sequence; the period must be at most the movement time")
    ql = np.column_stack([np.interp(tl, t, q[:, j]) for j in range(3)])
    theta = np.column_stack([ql[:, 0], np.diff(ql, axis=1)])
    names = ("ankle pitch", "knee", "hip pitch")
    margin = robot.raw["joints"]["margin_deg"]
    if not 0.0 <= range_tolerance_deg < margin:
        raise ExportError(f"range_tolerance_deg = {range_tolerance_deg} must be in [0, {margin}) deg: the manual's margin")
    tol = np.radians(range_tolerance_deg) + 1e-12
    lo, hi = robot.theta_limits[:, 0], robot.theta_limits[:, 1]
    bad = np.argwhere((theta < lo - tol) | (theta > hi + tol))
    if bad.size:
        k, j = bad[0]
        raise ExportError(f"{names[j]} at t = {tl[k]:.3f} s: {np.degrees(theta[k, j]):+.2f} deg is outside the "
                          f"joint range [{np.degrees(lo[j]):+.1f}, {np.degrees(hi[j]):+.1f}] deg (manual less 1 deg)")
    counts = q_to_counts(ql)                        # right hip pitch, knee, ankle pitch
    step = np.abs(np.diff(counts, axis=0)) / COUNTS_PER_DEG
    if not np.all(step <= max_step_deg):
        k, j = np.unravel_index(np.argmax(step), step.shape)
        joint = ("hip pitch", "knee", "ankle pitch")[j]
        raise ExportError(f"{joint} at t = {tl[k + 1]:.3f} s: a step of {step[k, j]:.3f} deg in one "
                          f"{period_ms} ms line exceeds the speed limit of {max_step_deg} deg per line")
    joints = np.repeat(template.joints[:1], tl.size, axis=0)
    for side, sign in (("r_", 1), ("l_", -1)):
        joints[:, SAGITTAL[side + "hip_pitch"]] = sign * counts[:, 0]
        joints[:, SAGITTAL[side + "knee"]] = sign * counts[:, 1]
        joints[:, SAGITTAL[side + "ankle_pitch"]] = sign * counts[:, 2]
    flags = [list(template.flags[0])] * tl.size if template.flags else []
    return Sequence(np.full(tl.size, period_ms / 1000.0), np.repeat(template.mode[:1], tl.size), joints, flags,
                    template.separator, "")


def export_sequence(path, t, q, **kw) -> Path:
    """:func:`trajectory_to_sequence` written to ``path`` (atomically)."""
    seq = trajectory_to_sequence(t, q, **kw)
    return write_atomic(path, lambda tmp: write_sequence(tmp, seq))
