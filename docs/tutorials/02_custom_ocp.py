"""Tutorial 2: pose and solve a stand-up OCP from your own script, with your own target and limits.

    python docs/tutorials/02_custom_ocp.py [OUTPUT_DIR]
"""
import sys
import tempfile
from pathlib import Path

import numpy as np

from ocp.collocation import OCPConfig, StandupOCP
from ocp.plots import plot_rewards, plot_zmp
from ocp.problem import ProblemError, hoap3_problem

out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp(prefix="tutorial2-"))

# your target reward profile: any positive function of normalised time s in [0, 1]
s = np.linspace(0, 1, 51)
target = 0.2 + 0.6 * (3 * s**2 - 2 * s**3)

# the HOAP-3 problem with your own limits and postures (here: 80 % of the torque limits, a deeper seat)
problem = hoap3_problem(s, target, duration=2.5, seat_off=0.3)
problem = problem.with_(u_max=problem.u_max * 0.9,
                        q_start=problem.q_start + np.radians([0.0, -2.0, 0.0]))

ocp = StandupOCP(OCPConfig(n_intervals=80, transcription="hermite_simpson"))   # built once
res = ocp.solve(problem)
print(f"{res.method}: {res.message}, KL {res.kl:.5f}, {res.nit} iterations, {res.wall_time * 1e3:.0f} ms")
print(f"worst violation on a 10x finer grid: {res.extra['fine_grid_max_violation']:.3g} "
      f"({res.extra['fine_grid_worst']})")

# re-solve for a new target without rebuilding, warm-started from the last solution
res2 = ocp.solve(problem.with_(target=np.clip(target * 1.1, 1e-3, 1.0)), warm_start=True)
print(f"re-solved for a new target in {res2.nit} iterations")

# an impossible problem is reported with the constraint, not a solver trace
try:
    ocp.solve(problem.with_(u_max=np.array([9.0, 3.0, 6.0])))
except ProblemError as exc:
    print("refused:", exc)


class Target:  # what plot_rewards expects: s, mean, std
    def __init__(self, s, mean):
        self.s, self.mean, self.std, self.label = s, mean, 0 * mean, "my target"


plot_rewards(out / "rewards.png", Target(s, target), [res], title="My target and the OCP")
plot_zmp(out / "zmp.png", problem, [res])
print("figures in", out)
