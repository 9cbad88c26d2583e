"""The stand-up in MuJoCo with the C controller in the loop (issue 7): the OCP plan (chair model,
deployment margins) and the DE baseline's trajectory, their figures, and the robustness study.

    .venv/bin/python bench/bench_sim.py [--runs 5] [--out bench/out/sim] [--model hoap3seg]

Plans (identified pendulum, built-in target): the OCP with the chair model and a 25 mm ZMP margin
(what the main job deploys), the same with the 15 mm margin, the chair-less OCP, and the DE baseline
(spline + PD, the paper's method; short budget).  Perturbations of the simulated robot (the controller
and plan keep the nominal model): masses and lengths +-10 % (random per link, and all together), sensor noise x5, 1-5
cycles of command delay, the chair 1 cm higher or lower (nominal plan blended from the seated posture,
and re-planned from the posture the encoders measure), the feet's mass.  Success = seat contact lost,
final posture within 2 deg, no foot lift or tip, no fault.  Prints success rates and writes Fig. 2 and
Fig. 5-style figures of each plan's nominal run.

``--model NAME`` (a generated model other than the default, e.g. hoap3seg, with HOAP-3 parameters in
robot.toml [models.NAME]): until the OCP takes the model, its plan is :func:`sim.plans.posture_plan`
(minimum-jerk through a leaned trunk), run through the same perturbations (masses and lengths by the
model's parameter names; no re-planning); the MuJoCo robot, the controller and the verdicts are the model's.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from types import SimpleNamespace  # noqa: E402

from derive import DEFAULT_MODEL, Model, pack_params  # noqa: E402
from hoap3 import load_robot  # noqa: E402
from humans import build_cohort  # noqa: E402
from ocp.baseline import BaselineConfig, solve_baseline  # noqa: E402
from ocp.collocation import OCPConfig, StandupOCP, interpolate_solution  # noqa: E402
from ocp.problem import hoap3_problem  # noqa: E402
from derive import Model  # noqa: E402
SPEC = Model.load().spec  # the default model
from sim.closed_loop import measured_rewards, simulate_standup  # noqa: E402
from sim.plans import posture_plan  # noqa: E402
from sim.plots import plot_sim, plot_sim_rewards  # noqa: E402



def sampled(res):
    t = np.arange(0, res.duration + 1e-9, 0.001)
    if res.method.startswith("ocp"):
        return (t, *interpolate_solution(res.t, res.q, res.qd, res.qdd, res.method.replace("ocp_", ""), t))
    return res.t, res.q, res.qd, res.qdd


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=5, help="seeded runs per perturbation")
    ap.add_argument("--out", default=str(ROOT / "bench" / "out" / "sim"), help="folder for the figures and JSON")
    ap.add_argument("--de-maxiter", type=int, default=40, help="DE generations (the main job's short budget)")
    ap.add_argument("--model", default=DEFAULT_MODEL, help="the generated model to simulate (default: %(default)s)")
    ap.add_argument("--timing", type=int, default=3, metavar="N",
                    help="repeats of the loop timing (old Python loop vs C loop, one stand-up; 0: skip)")
    ap.add_argument("--timing-only", action="store_true", help="only the deployed plan's loop timing, then stop")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.model != DEFAULT_MODEL:
        return other_model(args, Model.load(args.model), out)
    r = load_robot()
    p = pack_params(SPEC, r.params(*r.identified()))
    tg = build_cohort().target
    probs = {m: hoap3_problem(tg.s, tg.mean, params=p, zmp_margin=m, torque_margin=0.85) for m in (0.015, 0.025)}
    chair_ocp = StandupOCP(OCPConfig(chair=True))
    plans = {}
    t0 = time.perf_counter()
    plans["OCP chair model, margin 25 mm"] = (probs[0.025], chair_ocp.solve(probs[0.025], verify=False))
    if args.timing:
        loop_timing(*plans["OCP chair model, margin 25 mm"], args.timing)
    if args.timing_only:
        return
    plans["OCP chair model, margin 15 mm"] = (probs[0.015], chair_ocp.solve(probs[0.015], verify=False))
    plans["OCP chair-less, margin 15 mm"] = (probs[0.015], StandupOCP().solve(probs[0.015], verify=False))
    plans["DE baseline, margin 15 mm"] = (probs[0.015], solve_baseline(probs[0.015], BaselineConfig(maxiter=args.de_maxiter)))
    print(f"plans in {time.perf_counter() - t0:.1f} s")
    report = {"plans": {}, "robustness": {}}

    def run(prob, res, traj=None, seed=0, **kw):
        t, q, qd, qdd = traj or sampled(res)
        return simulate_standup(t, q, qd, qdd, prob.params, prob.u_max, prob.support, prob.seat_off * res.duration,
                                seed=seed, **kw)

    curves = []
    for k, (name, (prob, res)) in enumerate(plans.items()):
        t1 = time.perf_counter()
        s = run(prob, res)
        wall = time.perf_counter() - t1
        mr = measured_rewards(s, prob, res.duration)
        sm = s.summary
        slug = name.split(",")[0].lower().replace(" ", "_").replace("-", "")
        slug += "_" + name.split("margin ")[1].replace(" ", "")
        plot_sim(out / f"sim_{slug}.png", s, res.t, res.zmp, prob.support, prob.u_max, prob.seat_off * res.duration,
                 title=name)
        curves.append((f"{name}: plan, KL {res.kl:.4f}", res.s, res.reward, ["k--", "b--", "g--", "m--"][k]))
        kl_txt = f"KL {mr['kl_model']:.4f}" if mr["complete"] else f"fell at {s.t[-1]:.2f} s (partial)"
        curves.append((f"{name}: MuJoCo (model of measured angles), {kl_txt}", mr["s"], mr["model"],
                       ["k-", "b-", "g-", "m-"][k]))
        report["plans"][name] = {"plan_kl": res.kl, "plan_message": res.message, "sim_kl_model": mr["kl_model"],
                                 "sim_kl_sensors": mr["kl_sensors"], "sim_wall_s": wall, **sm}
        print(f"{name:32s} plan KL {res.kl:.4f} ({res.message}); MuJoCo: "
              f"{'STOOD UP' if sm['stood_up'] else 'failed: ' + sm['why_not']}; seat-off {sm['seat_off_s']:.3f} s "
              f"(plan {prob.seat_off * res.duration:.2f}); final error {sm['final_error_deg']:.2f} deg; lift "
              f"{sm['foot_lift_mm']:.2f} mm, tip {sm['foot_tip_deg']:.2f} deg; measured ZMP after seat-off "
              f"{sm['zmp_measured_after_seat_off_mm']} mm; torque peaks "
              f"{', '.join(f'{v:.2f}' for v in sm['torque_peak_Nm'])} N m (limits 9, 9, 6); reward KL in MuJoCo "
              f"{mr['kl_model']:.4f} (model of measured angles) / {mr['kl_sensors']:.4f} (FSR ZMP + servo torques); "
              f"{wall:.1f} s wall")
    plot_sim_rewards(out / "sim_rewards.png", tg, [c for c in curves if "chair model, margin 25" in c[0]
                                                   or "DE" in c[0]])
    plot_sim_rewards(out / "sim_rewards_all.png", tg, curves)

    prob, plan = plans["OCP chair model, margin 25 mm"]
    prob15, plan15 = plans["OCP chair model, margin 15 mm"]
    traj, traj15 = sampled(plan), sampled(plan15)

    model = Model.load()
    ml = [model.index(n) for n in model.param_names if n[0] in "ml"]

    def masses(seed):
        g = np.random.default_rng(100 + seed)
        pp = prob.params.copy()
        pp[ml] *= 1 + g.uniform(-0.1, 0.1, len(ml))
        return pp

    def replan_for(pr_base):
        def replan(q_seated):
            pr = hoap3_problem(tg.s, tg.mean, params=p, zmp_margin=pr_base.zmp_margin, torque_margin=0.85,
                               q_start=q_seated)
            pl = chair_ocp.solve(pr, verify=False)
            return sampled(pl)
        return replan

    studies = {
        "nominal": lambda s: run(prob, plan, traj, s),
        "mass/length +-10 %": lambda s: run(prob, plan, traj, s, plant_params=masses(s)),
        "mass/length +-10 %, 15 mm margin": lambda s: run(prob15, plan15, traj15, s, plant_params=masses(s)),
        "sensor noise x5": lambda s: run(prob, plan, traj, s, encoder_noise=5, fsr_noise=5.0),
    }
    for what, sl in (("masses", [model.index(n) for n in model.param_names if n[0] == "m"]),
                     ("lengths", [model.index(n) for n in model.param_names if n[0] == "l"])):
        for sign in (+1, -1):
            def fn(seed, sl=sl, sign=sign):
                pp = prob.params.copy()
                pp[sl] *= 1 + sign * 0.1
                return run(prob, plan, traj, seed, plant_params=pp)
            studies[f"all {what} {sign * 10:+d} %"] = fn
    for dly in (1, 2, 3, 4, 5):
        studies[f"delay {dly} cycles"] = (lambda d: lambda s: run(prob, plan, traj, s, delay_cycles=d))(dly)
    for dz in (0.01, -0.01):
        studies[f"chair {dz * 100:+.0f} cm"] = (lambda z: lambda s: run(prob, plan, traj, s, chair_offset=z))(dz)
        studies[f"chair {dz * 100:+.0f} cm, re-planned"] = (
            lambda z: lambda s: run(prob, plan, traj, s, chair_offset=z, replan=replan_for(prob)))(dz)
    for fm in (0.6, 1.0, 2.0):
        studies[f"feet {fm} kg (default 1.5)"] = (lambda f: lambda s: run(prob, plan, traj, s, foot_mass=f))(fm)
    for name, fn in studies.items():
        t1 = time.perf_counter()
        res = [fn(s).summary for s in range(args.runs)]
        ok = sum(x["stood_up"] for x in res)
        why = sorted({x["why_not"].split(";")[0] for x in res if not x["stood_up"]})
        peaks = np.max([x["torque_peak_Nm"] for x in res], axis=0)
        worst = max(x["final_error_deg"] for x in res)
        report["robustness"][name] = {"stood_up": ok, "runs": len(res), "failures": why, "torque_peaks_Nm": peaks,
                                      "worst_final_error_deg": worst}
        print(f"{name:36s} stood up {ok}/{len(res)}; worst final error {worst:.2f} deg; torque peaks "
              f"{', '.join(f'{v:.2f}' for v in peaks)} N m; {time.perf_counter() - t1:.0f} s"
              + (f"; failures: {', '.join(why)}" if why else ""))
    (out / "bench_sim.json").write_text(json.dumps(report, indent=1, default=lambda o: np.asarray(o).tolist()))
    print(f"figures and JSON in {out}")


def loop_timing(prob, res, repeats: int) -> dict:
    """Wall time of one stand-up of the deployed plan (3 s + 0.5 s settling at 1 kHz): the Python loop
    (``loop="python"``, as before issue 15) against the C loop, alternated in one run (medians, ratio),
    beside MuJoCo's own steps alone (the floor: 10 mj_step per period); the software in the loop the
    same way.  Also the verdicts: the C loop equals the Python loop given the same noise (up-front
    draws), and the Python loop's own per-period noise gives the same verdicts within noise."""
    import mujoco
    from hoap3.export import template_sequence
    from hoap3.sil import run_sil
    from sim.mjcf import build_mjcf, default_gains
    t, q, qd, qdd = sampled(res)
    args = (t, q, qd, qdd, prob.params, prob.u_max, prob.support, prob.seat_off * res.duration)
    simulate_standup(*args)                    # builds (or loads) the C loop's library
    wall = {"python": [], "c": [], "mj_step only": []}
    cpu = {k: [] for k in wall}          # process time: what the run costs the CPU (the machine is shared)
    n = int(round((t[-1] + 0.5) / 0.001)) + 1
    kp, kd = default_gains(Model.load())
    m = mujoco.MjModel.from_xml_string(build_mjcf(prob.params, q[0], prob.support, u_max=prob.u_max, kp=kp, kd=kd,
                                                  foot_mass=1.5).xml)
    d = mujoco.MjData(m)
    out = {}
    for _ in range(repeats):
        for loop in ("python", "c"):
            t1, c1 = time.perf_counter(), time.process_time()
            out[loop] = simulate_standup(*args, loop=loop)
            wall[loop].append(time.perf_counter() - t1)
            cpu[loop].append(time.process_time() - c1)
        mujoco.mj_resetData(m, d)
        t1, c1 = time.perf_counter(), time.process_time()
        mujoco.mj_step(m, d, nstep=10 * n + 2000)      # the periods' steps and the 0.2 s of settling
        wall["mj_step only"].append(time.perf_counter() - t1)
        cpu["mj_step only"].append(time.process_time() - c1)
    for what, times in (("wall", wall), ("CPU", cpu)):
        med = {k: float(np.median(v)) for k, v in times.items()}
        print(f"one stand-up ({n} periods of 1 ms, {10 * n + 2000} MuJoCo steps), {what} time, medians of {repeats}: "
              f"Python loop {med['python']:.3f} s, C loop {med['c']:.3f} s ({med['python'] / med['c']:.1f}x faster), "
              f"MuJoCo's steps alone {med['mj_step only']:.3f} s (the C loop is {med['c'] / med['mj_step only']:.2f}x that)")
    same = simulate_standup(*args, loop="python", noise_upfront=True)
    exact = all(np.array_equal(getattr(same, f), getattr(out["c"], f), equal_nan=True)
                for f in ("theta", "u", "foot", "seat_force", "zmp_measured", "states", "faults"))
    a, b = out["python"].summary, out["c"].summary
    print(f"  C loop = Python loop with the same noise: {'identical' if exact else 'DIFFERENT'}; with its own "
          f"per-period noise the Python loop: stood up {a['stood_up']} / {b['stood_up']}, seat-off {a['seat_off_s']:.3f} / "
          f"{b['seat_off_s']:.3f} s, final error {a['final_error_deg']:.3f} / {b['final_error_deg']:.3f} deg, torque "
          f"peaks {', '.join(f'{v:.2f}' for v in a['torque_peak_Nm'])} / {', '.join(f'{v:.2f}' for v in b['torque_peak_Nm'])}"
          f" N m, tracking RMS {a['tracking_rms_deg']:.3f} / {b['tracking_rms_deg']:.3f} deg (Python / C)")
    sil_args = (*args, template_sequence().joints[0])
    sil = {"python": [], "c": []}
    sil_cpu = {"python": [], "c": []}
    for _ in range(repeats):
        for loop in ("python", "c"):
            t1, c1 = time.perf_counter(), time.process_time()
            out["sil_" + loop] = run_sil(*sil_args, loop=loop)
            sil[loop].append(time.perf_counter() - t1)
            sil_cpu[loop].append(time.process_time() - c1)
    ms = {k: float(np.median(v)) for k, v in sil.items()}
    mc = {k: float(np.median(v)) for k, v in sil_cpu.items()}
    sa, sb = out["sil_python"].summary(prob), out["sil_c"].summary(prob)
    print(f"software in the loop ({t.size + 300} periods, 10 plant steps each), medians of {repeats}: Python loop "
          f"{ms['python']:.3f} s, C loop {ms['c']:.3f} s ({ms['python'] / ms['c']:.0f}x faster; CPU {mc['python']:.3f} / "
          f"{mc['c']:.3f} s); success {sa['success']} / "
          f"{sb['success']}, final error {sa['final_error_deg']:.3f} / {sb['final_error_deg']:.3f} deg (Python / C)")
    return {"wall_s": wall, "cpu_s": cpu, "sil_wall_s": sil, "sil_cpu_s": sil_cpu}


def other_model(args, model, out):
    """The posture plan of ``model`` in MuJoCo, nominal and perturbed (see the module's text)."""
    r = load_robot()
    p, u_max, support = r.model_params(model), r.torque_limits(model, "peak"), r.support
    traj = posture_plan(model)
    seat_off = 1.4
    ml = {k: [model.index(n) for n in model.param_names if n[0] == k] for k in "ml"}

    def run(seed=0, **kw):
        return simulate_standup(*traj, p, u_max, support, seat_off, seed=seed, model=model, **kw)

    t1 = time.perf_counter()
    s = run()
    wall = time.perf_counter() - t1
    zmp = np.asarray(model.functions["zmp"].map(traj[0].size)(traj[1].T, traj[2].T, traj[3].T,
                                                              np.tile(p[:, None], (1, traj[0].size)))[0]).ravel()
    plot_sim(out / f"sim_{model.name}_posture_plan.png", s, traj[0], zmp, support, u_max, seat_off,
             title=f"{model.name}: posture plan")
    sm = s.summary
    print(f"{model.name} posture plan in MuJoCo: {'STOOD UP' if sm['stood_up'] else 'failed: ' + sm['why_not']}; "
          f"seat-off {sm['seat_off_s']:.3f} s; final error {sm['final_error_deg']:.2f} deg; measured ZMP after "
          f"seat-off {sm['zmp_measured_after_seat_off_mm']} mm; torque peaks "
          f"{', '.join(f'{v:.2f}' for v in sm['torque_peak_Nm'])} N m (limits {', '.join(f'{v:g}' for v in u_max)}); "
          f"{wall:.1f} s wall")
    report = {"model": model.describe(), "nominal": sm, "robustness": {}}

    def scaled(seed, idx, sign=None):
        pp = p.copy()
        g = np.random.default_rng(100 + seed)
        pp[idx] *= 1 + (sign * 0.1 if sign else g.uniform(-0.1, 0.1, len(idx)))
        return pp

    studies = {"nominal": lambda s: run(s),
               "mass/length +-10 %": lambda s: run(s, plant_params=scaled(s, ml["m"] + ml["l"])),
               "sensor noise x5": lambda s: run(s, encoder_noise=5, fsr_noise=5.0)}
    for what, k in (("masses", "m"), ("lengths", "l")):
        for sign in (+1, -1):
            studies[f"all {what} {sign * 10:+d} %"] = (lambda k, sg: lambda s: run(s, plant_params=scaled(s, ml[k], sg)))(k, sign)
    for dly in (1, 3, 5):
        studies[f"delay {dly} cycles"] = (lambda d: lambda s: run(s, delay_cycles=d))(dly)
    for dz in (0.01, -0.01):
        studies[f"chair {dz * 100:+.0f} cm"] = (lambda z: lambda s: run(s, chair_offset=z))(dz)
    for name, fn in studies.items():
        t1 = time.perf_counter()
        res = [fn(s).summary for s in range(args.runs)]
        ok = sum(x["stood_up"] for x in res)
        why = sorted({x["why_not"].split(";")[0] for x in res if not x["stood_up"]})
        report["robustness"][name] = {"stood_up": ok, "runs": len(res), "failures": why}
        print(f"{name:36s} stood up {ok}/{len(res)}; {time.perf_counter() - t1:.0f} s"
              + (f"; failures: {', '.join(why)}" if why else ""))
    (out / f"bench_sim_{model.name}.json").write_text(json.dumps(report, indent=1, default=lambda o: np.asarray(o).tolist()))
    print(f"figures and JSON in {out}")
    return SimpleNamespace(report=report)


if __name__ == "__main__":
    main()
