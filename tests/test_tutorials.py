"""The tutorials of docs/tutorials are executable scripts: run each as a user would and check what it
produces against independent values: a Newton-Euler chain written here (not derive/'s Lagrange
derivation), HOAP-3's recorded standing posture (robot.toml [postures], from levantate.csv), the
controller blob's documented header, and figures that decode to the expected size and are not blank."""
import os
import re
import runpy
import subprocess
import sys

import numpy as np
import pytest

from conftest import ROOT, assert_png, need_module

TUT = ROOT / "docs" / "tutorials"


def run(script, *args):
    env = dict(os.environ, MPLBACKEND="Agg")
    return subprocess.run([sys.executable, str(TUT / script), *map(str, args)], capture_output=True, text=True,
                          cwd=ROOT, env=env, timeout=600)


def run_inprocess(script, out, monkeypatch):
    """The script run as ``__main__`` in this process (its variables are returned for checking)."""
    monkeypatch.setenv("MPLBACKEND", "Agg")
    monkeypatch.setattr(sys, "argv", [str(TUT / script), str(out)])
    return runpy.run_path(str(TUT / script), run_name="__main__")


def chain_dynamics(q, qd, qdd, m, l, c=None, inertia=None, g=9.80665, h=0.0, hip_force=None, d=None):
    """Motor torques u (K, N) and the ZMP (K,) of a planar chain in absolute angles, by Newton-Euler
    (docs/conventions.md): link i's COM at c_i along it and d_i forward of it (perpendicular, default 0),
    rotational inertia I_i about the COM.
    tau_k = sum_{i >= k} m_i (a_i + g e_z) . dp_i/dq_k + I_k qdd_k, u_j = sum_{k >= j} tau_k,
    x_zmp = -(u_1 + h F_x) / F_z.  Independent of derive/ (which goes through Lagrange and SymPy).
    ``hip_force`` (K, 2): an external force (f_x, f_z) at the end of link 2 (the chair on the hip);
    it takes -f . dp_hip/dq_k off tau_k and off the floor's reaction."""
    q, qd, qdd = (np.atleast_2d(np.asarray(a, dtype=float)) for a in (q, qd, qdd))
    m, l = np.asarray(m, float), np.asarray(l, float)
    c = l if c is None else np.asarray(c, float)
    d = np.zeros_like(m) if d is None else np.asarray(d, float)
    inertia = np.zeros_like(m) if inertia is None else np.asarray(inertia, float)
    s, co = np.sin(q), np.cos(q)
    # acceleration of the joint at the start of each link, and of each COM
    ax_l, az_l = l * (co * qdd - s * qd**2), l * (-s * qdd - co * qd**2)
    ax_joint = np.cumsum(ax_l, axis=1) - ax_l
    az_joint = np.cumsum(az_l, axis=1) - az_l
    ax = ax_joint + c * (co * qdd - s * qd**2) - d * (s * qdd + co * qd**2)
    az = az_joint + c * (-s * qdd - co * qd**2) + d * (s * qd**2 - co * qdd)
    fx, fz = m * ax, m * (az + g)                               # what each mass needs
    n = q.shape[1]
    tau = np.zeros_like(q)
    for k in range(n):
        # masses above link k see it through l_k, link k's own mass through its COM offset (c_k, d_k):
        # dp/dq_k = c_k (cos, -sin) - d_k (sin, cos)
        tau[:, k] = (l[k] * (co[:, k] * fx[:, k + 1:].sum(1) - s[:, k] * fz[:, k + 1:].sum(1))
                     + c[k] * (co[:, k] * fx[:, k] - s[:, k] * fz[:, k])
                     - d[k] * (s[:, k] * fx[:, k] + co[:, k] * fz[:, k]) + inertia[k] * qdd[:, k])
    floor_x, floor_z = fx.sum(1), fz.sum(1)
    if hip_force is not None:
        f = np.atleast_2d(np.asarray(hip_force, dtype=float))
        for k in range(2):
            tau[:, k] -= l[k] * (co[:, k] * f[:, 0] - s[:, k] * f[:, 1])
        floor_x, floor_z = floor_x - f[:, 0], floor_z - f[:, 1]
    u = np.cumsum(tau[:, ::-1], axis=1)[:, ::-1]
    with np.errstate(divide="ignore", invalid="ignore"):
        zmp = -(u[:, 0] + h * floor_x) / floor_z
    return u, zmp


def test_chain_dynamics_against_hand_values():
    """The independent chain itself, on cases worked by hand: one upright point mass needs no
    torque; one horizontal link of 2 kg at 0.5 m needs -2 g 0.5 N m; two links leaning give
    u1 = -g (m1 x1 + m2 x2), u2 = -g m2 (x2 - x1); a link spun up about its COM needs I qdd."""
    u, zmp = chain_dynamics([[0.0]], [[0.0]], [[0.0]], [1.0], [1.0])
    assert u[0, 0] == 0.0 and zmp[0] == 0.0
    u, _ = chain_dynamics([[np.pi / 2]], [[0.0]], [[0.0]], [2.0], [0.5])
    assert np.isclose(u[0, 0], -2 * 9.80665 * 0.5)
    q = np.array([[0.3, -0.2]])
    x1, x2 = 0.4 * np.sin(0.3), 0.4 * np.sin(0.3) + 0.6 * np.sin(-0.2)
    u, zmp = chain_dynamics(q, 0 * q, 0 * q, [1.5, 3.0], [0.4, 0.6])
    assert np.allclose(u[0], [-9.80665 * (1.5 * x1 + 3.0 * x2), -9.80665 * 3.0 * (x2 - x1)])
    assert np.isclose(zmp[0], (1.5 * x1 + 3.0 * x2) / 4.5)           # static ZMP = COM
    u, _ = chain_dynamics([[0.0]], [[0.0]], [[2.0]], [1.0], [1.0], c=[0.0], inertia=[0.25], g=0.0)
    assert np.isclose(u[0, 0], 0.5)
    # a force f on the hip (x_h, z_h): the ankle's torque changes by x_h f_z - z_h f_x, the knee's by
    # (x_h - x_knee) f_z - (z_h - z_knee) f_x, the hip's not at all
    q3 = np.array([[0.3, -0.2, 0.1]])
    f = np.array([[2.0, 30.0]])
    xk, zk = 0.4 * np.sin(0.3), 0.4 * np.cos(0.3)
    xh, zh = xk + 0.6 * np.sin(-0.2), zk + 0.6 * np.cos(-0.2)
    free, _ = chain_dynamics(q3, 0 * q3, 0 * q3, [1.0, 2.0, 3.0], [0.4, 0.6, 0.5])
    held, _ = chain_dynamics(q3, 0 * q3, 0 * q3, [1.0, 2.0, 3.0], [0.4, 0.6, 0.5], hip_force=f)
    assert np.allclose(held - free, [[xh * 30 - zh * 2, (xh - xk) * 30 - (zh - zk) * 2, 0.0]])


def _check_plan(res, problem, tol_u=1e-6):
    """An OCP result against the problem, with torques and ZMP recomputed independently."""
    p = problem.params
    g, h, m, l = p[0], p[1], p[2:5], p[5:8]
    seat = res.extra.get("seat_force")
    u, zmp = chain_dynamics(res.q, res.qd, res.qdd, m, l, g=g, h=h, hip_force=seat)
    assert np.max(np.abs(u - res.u)) < 1e-6, np.max(np.abs(u - res.u))      # the plan's own torques are right
    assert np.all(np.abs(u) <= problem.u_max * problem.torque_margin + tol_u)
    # the chair model keeps the feet's centre of pressure in the sole throughout, the free OCP after seat-off
    after = res.t >= (0.0 if seat is not None else problem.seat_off * res.duration)
    lo, hi = problem.support[0] + problem.zmp_margin, problem.support[1] - problem.zmp_margin
    assert np.all((zmp[after] >= lo - 1e-6) & (zmp[after] <= hi + 1e-6)), (zmp[after].min(), zmp[after].max())
    assert np.allclose(res.q[0], problem.q_start, atol=1e-8) and np.allclose(res.q[-1], problem.q_end, atol=1e-8)
    assert np.allclose(res.qd[[0, -1]], 0.0, atol=1e-8)


def test_tutorial_01_change_the_model(tmp_path):
    # the chain's 2-D offset by hand: an upright link (q = 0) with its COM d = 0.1 m forward of the
    # link line needs u = -g m x_com = -g m d; leaning by q it is x_com = c sin q + d cos q
    u, _ = chain_dynamics([[0.0]], [[0.0]], [[0.0]], [2.0], [0.5], c=[0.3], d=[0.1])
    assert np.isclose(u[0, 0], -9.80665 * 2.0 * 0.1)
    u, _ = chain_dynamics([[0.4]], [[0.0]], [[0.0]], [2.0], [0.5], c=[0.3], d=[-0.1])
    assert np.isclose(u[0, 0], -9.80665 * 2.0 * (0.3 * np.sin(0.4) - 0.1 * np.cos(0.4)))
    proc = run("01_change_model.py", tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "chain4i" / "chain4i.h").is_file() and (tmp_path / "CMakeLists.txt").is_file()
    # the C it generated, against the Newton-Euler chain with COM offsets and inertias
    import generated
    from derive import ModelSpec, pack_params
    lib = generated.load("chain4i", root=tmp_path, out_dir=tmp_path / "build")
    spec = ModelSpec(name="chain4i", n_links=4, com_offset=True, inertia=True)
    rng = np.random.default_rng(1)
    vals = {"g": 9.80665, "h": 0.04, "m": rng.uniform(0.3, 3, 4), "l": rng.uniform(0.1, 0.3, 4),
            "I": rng.uniform(0, 0.02, 4)}
    vals["c"] = rng.uniform(-0.2, 0.8, 4) * vals["l"]
    vals["d"] = rng.uniform(-0.3, 0.3, 4) * vals["l"]
    p = pack_params(spec, vals)
    for _ in range(5):
        q, qd, qdd = rng.uniform(-1, 1, 4), rng.uniform(-3, 3, 4), rng.uniform(-20, 20, 4)
        status, (tau, u) = lib.call("id", q, qd, qdd, p)
        ref, zref = chain_dynamics(q, qd, qdd, vals["m"], vals["l"], vals["c"], vals["I"], h=0.04, d=vals["d"])
        assert status == 0 and np.allclose(u, ref[0], rtol=1e-10, atol=1e-10), (u, ref)
        status, (x_zmp, force) = lib.call("zmp", q, qd, qdd, p)
        assert status == 0 and np.isclose(x_zmp[0], zref[0], rtol=1e-9, atol=1e-12)
    # and the torques the tutorial printed for its own numbers
    printed = [line for line in proc.stdout.splitlines() if line.startswith("static joint torques u =")]
    u_txt = printed[0].split("[")[1].split("]")[0]
    ref, zref = chain_dynamics(np.radians([27.5, -53.3, 11.5, 5.0]), np.zeros(4), np.zeros(4), [0.5, 0.5, 3.0, 0.9],
                               [0.17, 0.26, 0.2, 0.1], [0.09, 0.13, 0.1, 0.05], [1e-3, 2e-3, 1e-2, 1e-3], h=0.04,
                               d=[0.01, 0.0, -0.05, 0.02])
    assert np.allclose([float(v) for v in u_txt.split()], ref[0], atol=6e-5)
    assert f"ZMP = {round(zref[0] * 1000, 1)} mm" in printed[0]


def test_tutorial_2_own_ocp(tmp_path, monkeypatch):
    ns = run_inprocess("02_custom_ocp.py", tmp_path, monkeypatch)
    res, problem = ns["res"], ns["problem"]
    assert res.success and ns["res2"].success
    _check_plan(res, problem)
    assert np.allclose(problem.u_max, [9.0 * 0.9, 9.0 * 0.9, 6.0 * 0.9])       # manual Table 6.5-1 peak x2 legs
    # the new target is met at least as well as the old one met it (warm start, same constraints)
    _check_plan(ns["res2"], problem.with_(target=np.clip(ns["target"] * 1.1, 1e-3, 1.0)))
    assert_png(tmp_path / "rewards.png")
    assert_png(tmp_path / "zmp.png")


def test_tutorial_3_firmware_build(tmp_path):
    proc = run("03_embed_in_firmware.py", tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert (tmp_path / "firmware").is_file()
    assert (tmp_path / "trajectory.bin").is_file() and (tmp_path / "config.bin").is_file()
    # the firmware ended DONE on HOAP-3's recorded standing posture (levantate.csv's last line) and the
    # model knee torque there is the static one of the Table I pendulum
    from derive import Model
    from hoap3 import load_robot
    robot, model = load_robot(), Model.load()
    knee_counts = robot.raw["postures"]["standing_counts_hip_knee_ankle"][1]
    lines = proc.stdout.strip().splitlines()
    assert re.search(rf"firmware \(model {model.name}, {model.n} joints\): \d+ steps, state 2 \(done\)", "\n".join(lines))
    knee = model.joint_names.index("knee")
    line = next(ln for ln in lines if ln.startswith(f"joint {knee}: "))
    m = re.match(rf"joint {knee}: servo column 3, final command (-?\d+) counts, model torque (\S+) N m", line)
    assert m, line
    assert abs(int(m.group(1)) - knee_counts) <= 1, line
    q_end = np.radians([27.68421053, -17.60287081, -0.6794258373])
    u, _ = chain_dynamics(q_end, np.zeros(3), np.zeros(3), robot.mass, robot.length, g=robot.g)
    assert abs(float(m.group(2)) - u[0, 1]) < 2e-3, (m.group(2), u[0, 1])


def test_tutorial_4_check_in_mujoco_and_replan(tmp_path, monkeypatch):
    need_module("mujoco", "the optional extra [sim], installed with [test]")
    ns = run_inprocess("04_check_in_mujoco.py", tmp_path, monkeypatch)
    plan, problem, sim = ns["plan"], ns["problem"], ns["sim"]
    assert plan.success
    _check_plan(plan, problem)
    # the simulated robot ends on the plan's last posture, feet flat, seat left
    theta_end = np.r_[problem.q_end[0], np.diff(problem.q_end)]
    assert np.degrees(np.abs(sim.theta[-1] - theta_end)).max() < 2.0
    assert np.degrees(np.abs(sim.foot[:, 2])).max() < 1.0 and np.isfinite(sim.seat_off_t)
    assert ns["sm"]["stood_up"] and not ns["high"]["stood_up"] and ns["again"]["stood_up"]
    assert_png(tmp_path / "mujoco.png")
    # another model (hoap3seg: COM offsets, inertias) on its own MuJoCo robot and controller
    seg, seg_sim = ns["seg"], ns["seg_sim"]
    assert ns["seg_sm"]["stood_up"], ns["seg_sm"]
    assert seg_sim.theta.shape[1] == seg.n and seg_sim.joint_names == seg.joint_names


def test_tutorial_5_min_effort_squat(tmp_path, monkeypatch):
    """The squat-to-stand of hoap3seg (2-D COM offsets, inertias) against independent values: the
    postures asked for (hand values), the plan's torques and ZMP recomputed by the Newton-Euler
    recursion of tests/test_ocp_independent.py from the numbers of robot.toml, the effort integrated
    here from those torques, the limits and the knee-speed constraint (active: the plan runs at its
    bound), and a lower effort than the minimum-jerk motion between the same postures."""
    import tomllib

    import casadi as ca
    from test_ocp_independent import newton_euler
    ns = run_inprocess("05_min_effort_squat.py", tmp_path, monkeypatch)
    res, problem = ns["res"], ns["problem"]
    assert res.success, res.message
    assert np.allclose(res.q[0], np.cumsum(np.radians([40.0, -90.0, 70.0])), atol=1e-9)
    assert np.allclose(res.q[-1], 0.0, atol=1e-9) and np.allclose(res.qd[[0, -1]], 0.0, atol=1e-9)
    rt = tomllib.loads((ROOT / "hoap3" / "robot.toml").read_text())
    est = rt["models"]["hoap3seg"]["estimate"]
    g, h = rt["gravity"]["g_m_s2"], rt["foot"]["ankle_height_m"]

    def torques(q, qd, qdd):
        out = [newton_euler(ca.DM(q[k]), ca.DM(qd[k]), ca.DM(qdd[k]), est["m"], est["l"], est["c"], est["d"],
                            est["I"], g, h) for k in range(q.shape[0])]
        return np.array([np.asarray(o[0]).ravel() for o in out]), np.array([float(o[1]) for o in out])

    u, zmp = torques(res.q, res.qd, res.qdd)
    assert np.max(np.abs(u - res.u)) < 1e-9 and np.max(np.abs(zmp - res.zmp)) < 1e-9
    assert np.all(np.abs(u) <= problem.u_max + 1e-6)
    assert np.all((zmp >= problem.support[0] - 1e-6) & (zmp <= problem.support[1] + 1e-6))     # seat_off = 0
    w = np.diff(res.t)
    integrand = np.sum((u / problem.u_max) ** 2, axis=1)
    effort = float(np.sum(w * (integrand[1:] + integrand[:-1]) / 2))
    assert res.extra["terms"]["ControlEffort"] == pytest.approx(effort, rel=1e-9)
    knee = res.qd[:, 1] - res.qd[:, 0]
    assert np.max(np.abs(knee)) == pytest.approx(2.0, abs=1e-6)             # the constraint holds and is active
    # minimum jerk between the postures over the same time (10 s^3 - 15 s^4 + 6 s^5), same quadrature
    s, T = res.s, res.duration
    d = res.q[-1] - res.q[0]
    mj = [res.q[0] + d * (10 * s**3 - 15 * s**4 + 6 * s**5)[:, None],
          d * ((30 * s**2 - 60 * s**3 + 30 * s**4) / T)[:, None], d * ((60 * s - 180 * s**2 + 120 * s**3) / T**2)[:, None]]
    u_mj, zmp_mj = torques(*mj)
    # ... which is feasible (so the optimum must not spend more), yet spends more than 5 % more
    assert np.all(np.abs(u_mj) <= problem.u_max) and np.all(np.abs(mj[1][:, 1] - mj[1][:, 0]) <= 2.0)
    assert np.all((zmp_mj >= problem.support[0]) & (zmp_mj <= problem.support[1]))
    i_mj = np.sum((u_mj / problem.u_max) ** 2, axis=1)
    assert effort < 0.95 * float(np.sum(w * (i_mj[1:] + i_mj[:-1]) / 2))
    assert_png(tmp_path / "torques.png")
    assert_png(tmp_path / "angles.png")


def test_tutorial_7_own_stagewise_ocp(tmp_path, monkeypatch):
    """The user's own stage-wise problem (a pendulum swing-up, nonlinear RK4 dynamics, a power limit
    as a path row): riccati's point is a KKT point by CasADi's own derivatives of the NLP (the
    Lagrangian's gradient with its multipliers), the best of its starts is no worse than Ipopt's cold
    solve, the ends are met, the limits hold."""
    from ocp.cache import compiler
    if compiler() is None:
        pytest.skip("no C compiler: the riccati solver is compiled C")
    ns = run_inprocess("07_own_stagewise_ocp.py", tmp_path, monkeypatch)
    st, sol = ns["st"], ns["sol"]
    assert st["success"] and ns["ipopt"].stats()["success"]
    assert ns["stationarity"] < 1e-6 and ns["violation"] < 1e-7
    assert np.max(np.abs(sol["lam_x"][ns["free"]])) < 1e-6
    assert min(ns["costs"]) <= ns["ref_cost"] + 1e-6 * max(1.0, abs(ns["ref_cost"]))
    assert sol["x"][-2] == pytest.approx(np.pi, abs=0) and sol["x"][-1] == 0.0
    assert np.max(np.abs(ns["power"])) <= ns["P_max"] + 1e-6
    assert np.max(np.abs(ns["torque"])) <= ns["u_max"] + 1e-9
    assert ns["warm"].stats()["success"] and ns["warm"].stats()["iter_count"] < st["iter_count"]
    assert all(s["success"] for _, s in ns["batch"])


def test_api_reference_is_up_to_date_and_complete():
    proc = subprocess.run([sys.executable, str(ROOT / "docs" / "make_api.py"), "--check"], capture_output=True,
                          text=True, cwd=ROOT)
    assert proc.returncode == 0, proc.stdout
    text = (ROOT / "docs" / "api.md").read_text()
    assert "(no docstring)" not in text and "### `solve_baseline(" in text
