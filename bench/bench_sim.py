"""Robustness of the stand-up in MuJoCo with the C controller in the loop (issue: physics engine).

    .venv/bin/python bench/bench_sim.py [--runs 5]

The plan: the OCP with the chair model and the deployment margins, for the identified pendulum.
Perturbations of the simulated robot (the controller and plan keep the nominal model): masses and
lengths +-10 % (random per link), sensor noise x5, 1-5 cycles of command delay, the chair 1 cm higher
or lower.  Success = seat contact lost, final posture within 2 deg, no foot lift or tip, no fault.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from derive import pack_params  # noqa: E402
from hoap3 import load_robot  # noqa: E402
from hoap3.export import template_sequence  # noqa: E402
from humans import build_cohort  # noqa: E402
from ocp.collocation import OCPConfig, StandupOCP, interpolate_solution  # noqa: E402
from ocp.problem import SPEC, hoap3_problem  # noqa: E402
from sim.closed_loop import simulate_standup  # noqa: E402

IDENTIFIED = np.array([0.12703, 0.25715, 0.31582, 1.81358, 0.50000, 2.59247])


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--runs", type=int, default=5, help="seeded runs per perturbation")
    args = ap.parse_args()
    r = load_robot()
    p = pack_params(SPEC, r.params(mass=IDENTIFIED[3:], length=IDENTIFIED[:3]))
    tg = build_cohort().target
    prob = hoap3_problem(tg.s, tg.mean, params=p, zmp_margin=0.015, torque_margin=0.85)
    plan = StandupOCP(OCPConfig(chair=True)).solve(prob, verify=False)
    t = np.arange(0, plan.duration + 1e-9, 0.001)
    q, qd, qdd = interpolate_solution(plan.t, plan.q, plan.qd, plan.qdd, "trapezoidal", t)
    hold = template_sequence().joints[0]
    print(f"plan: {plan.message}, KL {plan.kl:.4f}")

    def run(seed, **kw):
        return simulate_standup(t, q, qd, qdd, p, prob.u_max, prob.support, prob.seat_off * plan.duration, hold,
                                contact="sole", foot_mass=1.5, seed=seed, **kw).summary

    studies = {"nominal": lambda s: run(s)}
    def masses(s):
        g = np.random.default_rng(100 + s)
        pp = p.copy()
        pp[2:8] *= 1 + g.uniform(-0.1, 0.1, 6)
        return run(s, plant_params=pp)
    studies["mass/length +-10 %"] = masses
    studies["sensor noise x5"] = lambda s: run(s, encoder_noise=5, fsr_noise=5.0)
    for dly in (1, 3, 5):
        studies[f"delay {dly} cycles"] = (lambda d: lambda s: run(s, delay_cycles=d))(dly)
    for dz in (-0.01, 0.01):
        studies[f"chair {dz * 100:+.0f} cm"] = (lambda z: lambda s: run(s, chair_offset=z))(dz)
    for name, fn in studies.items():
        t0 = time.perf_counter()
        res = [fn(s) for s in range(args.runs)]
        ok = sum(x["stood_up"] for x in res)
        seated = sum(x["seated_at_start"] for x in res)
        worst = max(x["final_error_deg"] for x in res)
        peaks = np.max([x["torque_peak_Nm"] for x in res], axis=0)
        print(f"{name:22s} stood up {ok}/{len(res)} (seated at the start {seated}/{len(res)}); worst final error "
              f"{worst:.2f} deg; torque peaks "
              f"{', '.join(f'{v:.2f}' for v in peaks)} N m; {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
