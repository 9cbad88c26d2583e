"""Two versions of the riccati C core against each other in one process (docs/solvers.md, "Per
iteration"): the same problems solved by each, alternating, so both see the same machine load.

    .venv/bin/python bench/bench_core_ab.py OLD_C_DIR [NEW_C_DIR] [--reps 40] [--out bench/out/bench_core_ab.json]

OLD_C_DIR, NEW_C_DIR: folders holding ``riccati_kkt.c`` and ``riccati_ip.c`` (NEW default: this
checkout's ``ocp/c``), e.g. ``git worktree add /tmp/old COMMIT`` then ``/tmp/old/ocp/c``.  Each is
compiled with this checkout's stage functions into its own library (the disk cache keys by the
core's source).  Per problem (the default, the built-in subjects' targets, torque limits x0.9 / 1.2 /
1.5, seat-off 0.15 / 0.35, T = 2.5 s, a target x1.03): both versions' success, iterations, core time
and the KL difference; then ``--reps`` alternating cold solves of the default problem: the medians of
the cores' own ``t_total`` and their ratio.  The C API (sip_solve's arguments) must be the same in both.
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import ocp.riccati as riccati  # noqa: E402
from hoap3.atomic import write_atomic  # noqa: E402
from humans import build_cohort  # noqa: E402
from ocp.collocation import OCPConfig, StandupOCP  # noqa: E402
from ocp.fatrop import fatrop_for  # noqa: E402
from ocp.problem import hoap3_problem  # noqa: E402


def core_dir(arg: str) -> Path:
    d = Path(arg).resolve()
    missing = [n for n in ("riccati_kkt.c", "riccati_ip.c") if not (d / n).is_file()]
    if missing:
        raise SystemExit(f"{d}: no {', '.join(missing)} (give a folder with the core's two files)")
    return d


def build(d: Path, prob):
    """A StandupOCP whose riccati library is made of core ``d`` (the module's CORE is read at the build)."""
    keep = riccati.CORE
    riccati.CORE = tuple(d / n for n in ("riccati_kkt.c", "riccati_ip.c"))
    try:
        o = StandupOCP.for_problem(prob, OCPConfig(solver="riccati"))
        o.solve(prob, verify=False)
        fo = fatrop_for(o, prob, "riccati")
    finally:
        riccati.CORE = keep
    if fo.backend != "riccati" or fo._library is None:
        raise SystemExit(f"{d}: no riccati library ({fo.library_note})")
    return o, fo.solver


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("old", help="the folder of one core version (riccati_kkt.c, riccati_ip.c)")
    ap.add_argument("new", nargs="?", default=str(ROOT / "ocp" / "c"), help="the other (default: ocp/c)")
    ap.add_argument("--reps", type=int, default=40)
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "out" / "bench_core_ab.json")
    args = ap.parse_args(argv)
    if args.reps < 1:
        ap.error("--reps must be >= 1")
    dirs = [core_dir(args.old), core_dir(args.new)]
    cohort = build_cohort()
    prob = hoap3_problem(cohort.target.s, cohort.target.mean)
    (oa, sa), (ob, sb) = build(dirs[0], prob), build(dirs[1], prob)
    problems = [("default", prob)] + [(f"target {sp.subject}", prob.with_(target=sp.mean)) for sp in cohort.subjects]
    problems += [(f"u_max x{f}", prob.with_(u_max=prob.u_max * f)) for f in (0.9, 1.2, 1.5)]
    problems += [(f"seat-off {so}", prob.with_(seat_off=so)) for so in (0.15, 0.35)]
    problems += [("T = 2.5 s", prob.with_(duration=2.5)),
                 ("target x1.03", prob.with_(target=np.clip(prob.target * 1.03, 1e-3, 1)))]
    rows = []
    print(f"old: {dirs[0]}\nnew: {dirs[1]}")
    for name, p in problems:
        ra, ta = oa.solve(p, verify=False), sa.stats()["t_total"]
        rb, tb = ob.solve(p, verify=False), sb.stats()["t_total"]
        rows.append({"problem": name, "old": [ra.success, ra.nit, ta], "new": [rb.success, rb.nit, tb],
                     "dkl": rb.kl - ra.kl})
        print(f"  {name:14s} old {ra.success!s:5s} {ra.nit:3d} it {ta * 1e3:6.2f} ms | new {rb.success!s:5s} "
              f"{rb.nit:3d} it {tb * 1e3:6.2f} ms | dKL {rb.kl - ra.kl:+.1e}")
    times = {"old": [], "new": []}
    for _ in range(args.reps):
        oa.solve(prob, verify=False)
        times["old"].append(sa.stats()["t_total"])
        ob.solve(prob, verify=False)
        times["new"].append(sb.stats()["t_total"])
    med = {k: statistics.median(v) for k, v in times.items()}
    report = {"old": str(dirs[0]), "new": str(dirs[1]), "reps": args.reps, "problems": rows,
              "core_median_s": med, "ratio_old_over_new": med["old"] / med["new"],
              "max_abs_dkl": max(abs(r["dkl"]) for r in rows)}
    print(f"default problem, {args.reps} alternating cold solves: core median old {med['old'] * 1e3:.2f} ms, new "
          f"{med['new'] * 1e3:.2f} ms: old / new {report['ratio_old_over_new']:.2f}; max |dKL| "
          f"{report['max_abs_dkl']:.1e}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(args.out, json.dumps(report, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
