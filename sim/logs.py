"""A MuJoCo stand-up (:class:`sim.closed_loop.SimResult`) written as the HOAP-3 logs of a real run
(:func:`hoap3.runs.write_run`): a simulated run with known parameters can then be identified like a
recorded one (``docs/identification.md``).

* the sequence file: the plan the controller played, sampled at the log's lines (held at its last
  posture while the run settles), the joints the plan does not drive at ``hold_counts``;
* ``readsequence.csv``: the simulated joint angles as encoder counts (rounded: the quantisation; the
  SimResult does not keep the encoder noise the controller saw);
* ``readsensors.csv``: each foot's raw FSR values from the simulated sensor rows' loads, split as
  :func:`sim.closed_loop.read_foot_sensors` splits them (each foot half of the lumped foot, each row's
  load shared by its two sensors) and turned into raw values by the inverse calibration
  (:func:`hoap3.fsr.raw_from_loads`), without noise.
"""
from __future__ import annotations

import numpy as np

__all__ = ["write_sim_run", "row_loads_to_raw"]


def row_loads_to_raw(front: float, back: float, cal: dict) -> tuple[np.ndarray, np.ndarray]:
    """(raw right (4,), raw left (4,)) for the lumped foot's front and back sensor-row loads [N]: the
    split of :func:`sim.closed_loop.read_foot_sensors` (per foot half, per row's two sensors half)."""
    loads = np.array([front / 4, front / 4, back / 4, back / 4])
    from hoap3.fsr import raw_from_loads
    return raw_from_loads(cal["right"], loads), raw_from_loads(cal["left"], loads)


def write_sim_run(folder, sim_result, plan, robot=None, model=None, hold_counts=None, **kw):
    """Write ``sim_result`` (a MuJoCo stand-up, 1 kHz) as a HOAP-3 run folder, one line every 2 ms.

    ``plan``: (t, q, ...) the plan the controller played (absolute angles q (K, N) of ``model``, a
    :class:`derive.Model` or name, default the default model); ``robot`` (default
    :func:`hoap3.load_robot`) maps joints to servos; ``hold_counts`` the 23 counts of the joints the
    plan does not drive (default: the recorded sequence's first line, as the simulation holds them);
    ``kw`` to :func:`hoap3.runs.write_run` (e.g. ``meta`` with the simulated parameters).  A sample
    whose sensor loads are unknown (NaN) or beyond the calibration's range keeps the last raw values,
    as the simulated controller did.  Returns the folder's :class:`hoap3.runs.RunFiles`."""
    from derive import Model
    from hoap3 import load_robot
    from hoap3.export import template_sequence
    from hoap3.files import q_to_joints
    from hoap3.fsr import load_calibration
    from hoap3.runs import write_run
    model = Model.load(model)
    robot = robot or load_robot()
    t = np.asarray(sim_result.t, dtype=float)
    t_plan, q_plan = np.asarray(plan[0], dtype=float), np.asarray(plan[1], dtype=float)
    if q_plan.ndim != 2 or q_plan.shape != (t_plan.size, model.n):
        raise ValueError(f"plan: q of shape {q_plan.shape}, need ({t_plan.size}, {model.n}) for model {model.name}")
    hold = template_sequence(robot).joints[0] if hold_counts is None else np.asarray(hold_counts, dtype=np.int64)
    q_cmd = np.column_stack([np.interp(t, t_plan, q_plan[:, j]) for j in range(model.n)])
    commanded = q_to_joints(q_cmd, model, robot, template=hold)
    measured = q_to_joints(sim_result.q, model, robot, template=hold)
    cal = {"right": load_calibration("right"), "left": load_calibration("left")}
    loads = np.asarray(sim_result.fsr_loads, dtype=float)
    right, left = np.empty((t.size, 4)), np.empty((t.size, 4))
    last = None
    for k, (front, back) in enumerate(loads):
        try:
            last = row_loads_to_raw(front, back, cal)
        except ValueError:
            if last is None:
                last = row_loads_to_raw(0.0, 0.0, cal)
        right[k], left[k] = last
    return write_run(folder, t, commanded, measured, left, right, robot=robot, **kw)
