"""Probe 13's results table: the generic ocp.riccati.RiccatiSolver against CasADi's Ipopt on the same
flat NLP (tests/test_probe13.py's problems): status, iterations, objective and point differences, and
the median wall of ``--reps`` solves of each (one process, same run); then the long horizons (time and
peak memory of the solve, each N in its own subprocess).

    .venv/bin/python bench/probe13_public_problems.py [--reps 10] [--horizons 100,1000,5000] [--jit]

``--jit``: Ipopt's NLP functions compiled by CasADi's jit (-O2) as riccati's are (the builds take up to
~75 s each for the RK4 swing-ups); without it they run in CasADi's virtual machine.
"""
from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
import test_probe13 as P  # noqa: E402


def problems():
    return [("cart-pole swing-up (N 50, RK4)", P.cartpole), ("acrobot swing-up (N 60, T 5)", lambda: P.acrobot(N=60, T=5.0)),
            ("acrobot swing-up (N 80, T 4)", P.acrobot),
            ("LQR nx 4 nu 2 (N 40)", lqr), ("linear MPC, state bounds", P.mpc), ("linear MPC, path rows", lambda: P.mpc(as_row=True)),
            ("Van der Pol, x1 >= -0.4 row", P.vdp), ("Van der Pol, x1 >= -0.4 bound", lambda: P.vdp(as_row=False)),
            ("min energy T 2.05 (bang-bang)", P.double_integrator), ("min fuel T 3 (linear cost)",
                                                                      lambda: P.double_integrator(T=3.0, mode="fuel")),
            ("singular arc", P.singular_arc), ("ng 6 > nz 3", P.many_rows), ("nu = 0", P.no_controls),
            ("N = 1", lambda: P.many_rows(N=1)), ("tank (sqrt)", P.tank),
            ("MPC x ~1e4, cost ~1e-6", lambda: P.mpc(S=1e4, c=1e-6)), ("MPC x ~1e-4, cost ~1e6", lambda: P.mpc(S=1e-4, c=1e6)),
            ("MPC cost 1e6, tol 1e-10", lambda: P.mpc(c=1e6, options={"tol": 1e-10}, ipopt_opts={"ipopt.tol": 1e-10})),
            ("cart-pole |u| <= 1 (infeasible)", lambda: P.cartpole(u_max=1.0))]


def lqr():
    import scipy.linalg as sl
    rng = np.random.default_rng(42)
    A = rng.normal(size=(4, 4))
    A = 1.1 * A / max(abs(np.linalg.eigvals(A)))
    B = rng.normal(size=(4, 2))
    Q, R = np.eye(4), 0.5 * np.eye(2)
    st, te = P.linear(A, B, Q, R, sl.solve_discrete_are(A, B, Q, R), name="lqr42b")
    o = P.StageOCP(st, te, 40)
    lbx, ubx, lbg, ubg = o.bounds()
    lbx[o.xi(0)] = ubx[o.xi(0)] = rng.normal(size=4)
    return o, np.zeros(o.nw), lbx, ubx, lbg, ubg, o.params([0.0])


def table(reps: int) -> None:
    print("| problem | riccati status | it | Ipopt status | it | rel. objective diff | max point diff | riccati ms | Ipopt ms | speed-up |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for name, make in problems():
        o, x0, lbx, ubx, lbg, ubg, p = make()
        r = o.solve(x0, lbx, ubx, lbg, ubg, p)
        i = o.solve_ipopt(x0, lbx, ubx, lbg, ubg, p)
        tr = statistics.median(o.solve(x0, lbx, ubx, lbg, ubg, p)["wall"] for _ in range(reps))
        ti = statistics.median(o.solve_ipopt(x0, lbx, ubx, lbg, ubg, p)["wall"] for _ in range(reps))
        df = abs(r["f"] - i["f"]) / max(1e-300, abs(i["f"]))
        dx = np.max(np.abs(r["x"] - i["x"]))
        print(f"| {name} | {r['status'].split(' ')[0]} | {r['iter']} | {i['status']} | {i['iter']} | {df:.1e} | {dx:.1e} | "
              f"{tr * 1e3:.2f} | {ti * 1e3:.2f} | {ti / tr:.1f}x |", flush=True)


def robustness(n: int) -> None:
    """Each nonconvex problem from n starts perturbed around its guess (normal, sigma 0.3, on the free
    variables, seeded): how often each solver converges, and to the same optimum."""
    rng = np.random.default_rng(0)
    print(f"\n| problem | starts | riccati successes | Ipopt successes | same optimum (both succeeded) |")
    print("| --- | --- | --- | --- | --- |")
    for name, make in [("cart-pole", P.cartpole), ("acrobot N 60 T 5", lambda: P.acrobot(N=60, T=5.0)), ("Van der Pol", P.vdp)]:
        o, x0, lbx, ubx, lbg, ubg, p = make()
        free = lbx != ubx
        rs = ris = same = 0
        for _ in range(n):
            z0 = x0 + rng.normal(0, 0.3, o.nw) * free
            r, i = o.solve(z0, lbx, ubx, lbg, ubg, p), o.solve_ipopt(z0, lbx, ubx, lbg, ubg, p)
            rs, ris = rs + r["success"], ris + i["success"]
            same += bool(r["success"] and i["success"] and abs(r["f"] - i["f"]) <= 1e-6 * max(1, abs(i["f"])))
        print(f"| {name} | {n} | {rs} | {ris} | {same} |", flush=True)


def horizon_child(kind: str, solver: str, N: int, reps: int) -> None:
    """One process: build, then the peak RSS before and after ``reps`` solves, and the median wall."""
    if kind == "mpc":
        o, x0, lbx, ubx, lbg, ubg, p = P.mpc(N=N)
    else:
        o, x0, lbx, ubx, lbg, ubg, p = P.vdp(N=N, T=N * 0.5)
    solve = o.solve if solver == "riccati" else o.solve_ipopt
    if solver == "ipopt":
        o.ipopt()
    solve(x0, lbx, ubx, lbg, ubg, p)                      # a first solve: lazy set-ups out of the figures
    with open("/proc/self/clear_refs", "w") as fh:        # reset the peak RSS (VmHWM) to the current RSS
        fh.write("5")
    before = _status_kb("VmRSS")
    walls, out = [], None
    for _ in range(reps):
        out = solve(x0, lbx, ubx, lbg, ubg, p)
        walls.append(out["wall"])
    peak = _status_kb("VmHWM")
    print(json.dumps({"status": out["status"].split(" ")[0], "iter": out["iter"], "f": out["f"],
                      "wall": statistics.median(walls), "peak_kb": peak - before, "rss_kb": peak}))


def _status_kb(field: str) -> int:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(field + ":"):
            return int(line.split()[1])
    raise KeyError(field)


def horizons(ns, reps: int) -> None:
    print("\n| problem | N | riccati status / it | ms | ms per stage-iteration (us) | solve's extra peak RSS (MB) | Ipopt status / it | ms | Ipopt extra peak RSS (MB) | rel. objective diff |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for kind in ("mpc", "vdp"):
        for N in ns:
            res = {}
            for solver in ("riccati", "ipopt"):
                cmd = [sys.executable, __file__, "--child", kind, solver, str(N), str(reps)]
                out = subprocess.run(cmd, capture_output=True, text=True, timeout=1200)
                res[solver] = json.loads(out.stdout.strip().splitlines()[-1])
            r, i = res["riccati"], res["ipopt"]
            print(f"| {kind} | {N} | {r['status']} / {r['iter']} | {r['wall'] * 1e3:.1f} | "
                  f"{r['wall'] / max(1, r['iter']) / N * 1e6:.2f} | {r['peak_kb'] / 1024:.1f} | {i['status']} / {i['iter']} | "
                  f"{i['wall'] * 1e3:.1f} | {i['peak_kb'] / 1024:.1f} | {abs(r['f'] - i['f']) / abs(i['f']):.1e} |", flush=True)


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        horizon_child(sys.argv[2], sys.argv[3], int(sys.argv[4]), int(sys.argv[5]))
        sys.exit(0)
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=10)
    ap.add_argument("--horizons", default="100,1000,5000")
    ap.add_argument("--no-table", action="store_true")
    ap.add_argument("--jit", action="store_true", help="Ipopt's NLP compiled (CasADi jit, -O2)")
    a = ap.parse_args()
    if a.jit:
        P.IPOPT_EXTRA.update({"jit": True, "compiler": "shell", "jit_options": {"flags": ["-O2"]}})
    if not a.no_table:
        table(a.reps)
        robustness(20)
    horizons([int(n) for n in a.horizons.split(",") if n], max(3, a.reps // 3))
