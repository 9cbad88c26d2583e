"""Tutorial 7: your own stage-wise optimal control problem with the project's Riccati interior-point
solver (ocp/riccati.py, docs/solvers.md "riccati"): a pendulum swung up by a limited motor.

    python docs/tutorials/07_own_stagewise_ocp.py

You write one stage as CasADi SX functions; the solver is compiled once with them (C, cached on disk)
and called like a CasADi nlpsol.  The problem, N stages of h = T / N:

    x = (angle from hanging [rad], angular velocity [rad/s]),  u = motor torque [N m]
    min  sum_k h (u_k^2 + 0.1 w_k^2)
    s.t. x_k+1 = RK4 step of  m l^2 w' = u - m g l sin(angle) - b w   (nonlinear dynamics)
         |u_k| <= u_max (a bound), |u_k w_k| <= P_max (a path row: the motor's power)
         x_0 = (0, 0) hanging at rest, x_N = (pi, 0) upright at rest (fixed variables)
"""
import time

import casadi as ca
import numpy as np

from ocp import riccati

N = 60
# ---- one stage: (x, u, pk, pg) -> (cost, next state, path rows); pk: the stage's own numbers (none
# here but a weight), pg: the problem's (step h, mass, length, damping, gravity)
x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
pk, pg = ca.SX.sym("pk", 1), ca.SX.sym("pg", 5)
h, m, ell, b, g0 = (pg[i] for i in range(5))


def rate(x, u):
    return ca.vertcat(x[1], (u[0] - m * g0 * ell * ca.sin(x[0]) - b * x[1]) / (m * ell ** 2))


k1 = rate(x, u)
k2 = rate(x + h / 2 * k1, u)
k3 = rate(x + h / 2 * k2, u)
k4 = rate(x + h * k3, u)
x_next = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
stage = ca.Function("stage", [x, u, pk, pg], [pk[0] * h * (u[0] ** 2 + 0.1 * x[1] ** 2), x_next, u[0] * x[1]])
terminal = ca.Function("terminal", [x, pk, pg], [0 * x[0], x[1]])      # as many path rows as a stage (1)

# ---- compile once (a few seconds; a disk-cache hit afterwards)
library, note = riccati.compiled_library(stage, terminal)
if library is None:
    raise SystemExit(f"no solver library: {note}")
# the parameter vector p = (weights per point (N + 1), pg (5)) -> (PK (1 x N+1), pg)
p = ca.SX.sym("p", N + 1 + 5)
split = ca.Function("split", [p], [ca.reshape(p[:N + 1], 1, N + 1), p[N + 1:]])
solver = riccati.RiccatiSolver(library, N, 2, 1, 1, split, gap_pattern=riccati.gap_pattern(stage))

# ---- bounds in the stage-wise layout: w = (x_0, u_0, x_1, u_1, ..., x_N); rows: per stage the gap
# rows x_k+1 - F (bounds 0) then the path row; the last point's path row
T, u_max, P_max = 4.0, 3.0, 8.0
nw, nr = N * 3 + 2, N * 3 + 1
lbx, ubx = np.full(nw, -np.inf), np.full(nw, np.inf)
lbx[2:nw:3], ubx[2:nw:3] = -u_max, u_max                  # the torque's bound, every stage
lbx[0:2] = ubx[0:2] = (0.0, 0.0)                          # hanging at rest
lbx[-2:] = ubx[-2:] = (np.pi, 0.0)                        # upright at rest
lbg, ubg = np.zeros(nr), np.zeros(nr)
power_rows = np.r_[[k * 3 + 2 for k in range(N)]]
lbg[power_rows], ubg[power_rows] = -P_max, P_max
lbg[-1], ubg[-1] = -np.inf, np.inf                        # the last point's row: free
params = np.r_[np.ones(N + 1), T / N, 1.0, 0.5, 0.05, 9.81]
guess = np.zeros(nw)
guess[0:nw:3] = np.linspace(0, np.pi, N + 1)              # the angle rising linearly

t0 = time.perf_counter()
sol = solver(x0=guess, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, p=params)
wall = time.perf_counter() - t0
st = solver.stats()
print(f"riccati: {st['return_status']}, {st['iter_count']} iterations, cost {float(sol['f'][0]):.6f}, "
      f"{wall * 1e3:.1f} ms ({st['t_eval'] * 1e3:.1f} ms in your functions)")
torque = sol["x"][2:nw:3]
power = sol["g"][power_rows]
print(f"peak torque {np.max(np.abs(torque)):.3f} N m (limit {u_max}), peak power {np.max(np.abs(power)):.3f} W "
      f"(limit {P_max})")

# ---- the same NLP through Ipopt (CasADi), for comparison
w, pp = ca.SX.sym("w", nw), ca.SX.sym("pp", params.size)
PK, PG = split(pp)
cost, rows = 0, []
for k in range(N):
    fk, Fk, gk = stage(w[3 * k:3 * k + 2], w[3 * k + 2], PK[:, k], PG)
    cost += fk
    rows += [w[3 * k + 3:3 * k + 5] - Fk, gk]
rows.append(terminal(w[-2:], PK[:, N], PG)[1])
ipopt = ca.nlpsol("ipopt", "ipopt", {"x": w, "p": pp, "f": cost, "g": ca.vertcat(*rows)},
                  {"print_time": False, "ipopt.print_level": 0, "ipopt.tol": 1e-8})
t0 = time.perf_counter()
ref = ipopt(x0=guess, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, p=params)
wall_ipopt = time.perf_counter() - t0
ref_cost = float(ref["f"])
print(f"Ipopt:   {ipopt.stats()['return_status']}, {ipopt.stats()['iter_count']} iterations, cost {ref_cost:.6f}, "
      f"{wall_ipopt * 1e3:.1f} ms (the virtual machine)")
# a swing-up has several local optima: from the same start the two solvers may end in different ones.
# riccati's point checked with CasADi's own derivatives of the NLP: the Lagrangian's gradient with its
# multipliers (stationarity), the rows and bounds (feasibility), the multipliers' signs at the bounds
lg_sym = ca.SX.sym("lg", nr)
grad_lag = ca.Function("grad_lag", [w, pp, lg_sym], [ca.gradient(cost + ca.dot(lg_sym, ca.vertcat(*rows)), w)])
stationarity = np.max(np.abs(np.asarray(grad_lag(sol["x"], params, sol["lam_g"])).ravel() + sol["lam_x"]))
violation = max(np.max(np.maximum(lbg - sol["g"], sol["g"] - ubg)), np.max(np.maximum(lbx - sol["x"], sol["x"] - ubx)))
free = (lbx < ubx) & (np.abs(sol["x"] - lbx) > 1e-6) & (np.abs(sol["x"] - ubx) > 1e-6)
print(f"KKT check of riccati's point: stationarity {stationarity:.1e}, violation {violation:.1e}, bound "
      f"multipliers of free variables at most {np.max(np.abs(sol['lam_x'][free])):.1e}")

# ---- a re-solve from the solution (its multipliers too) for a heavier pendulum, and 6 starts at once
warm = riccati.RiccatiSolver(library, N, 2, 1, 1, split, riccati.WARM_OPTIONS, warm=True,
                             gap_pattern=riccati.gap_pattern(stage))
heavier = params.copy()
heavier[N + 2] = 1.1
sol2 = warm(x0=sol["x"], lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, p=heavier, lam_x0=sol["lam_x"], lam_g0=sol["lam_g"])
print(f"warm re-solve, mass 1.1 kg: {warm.stats()['return_status']}, {warm.stats()['iter_count']} iterations, "
      f"cost {float(sol2['f'][0]):.6f}")
rng = np.random.default_rng(0)
starts = [guess] + [guess + np.r_[np.tile([0.0, 0.0, 0.0], N), 0.0, 0.0] + rng.normal(0, 0.3, nw) * (lbx != ubx)
                    for _ in range(5)]
batch = solver.solve_batch(starts, lbx, ubx, lbg, ubg, params)
costs = [float(s["f"][0]) for s, _ in batch]
print("6 starts (one C call, threads): costs " + ", ".join(f"{c:.4f}" for c in costs) +
      f"; {sum(st['success'] for _, st in batch)} converged; the best {min(costs):.6f} (Ipopt's one start "
      f"{ref_cost:.6f})")
