"""``standup``: the command line of the toolchain.

Stages grow with the project; today: ``derive`` (regenerate / check the C code) and ``run`` (the main
job on built-in defaults).  Exit codes: 0 success, 1 a check failed, 2 bad input or configuration.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path


def _cmd_derive(args) -> int:
    from derive.__main__ import DEFAULT_MODELS, default_out, run
    return run(args.models or DEFAULT_MODELS, args.out or default_out(), check=args.check, quiet=args.quiet)


def _cmd_run(args) -> int:
    import numpy as np

    import generated
    from derive import load_specs, pack_params
    from derive.__main__ import DEFAULT_MODELS
    from derive.codegen import check_generated
    from hoap3 import load_robot

    say = (lambda *a: None) if args.quiet else print
    specs = load_specs(DEFAULT_MODELS)
    report = check_generated(specs, generated.ROOT)
    if not report.ok:
        print(f"error: {report}", file=sys.stderr)
        return 1
    say(f"[1/2] generated C code is up to date with derive/ ({', '.join(s.name for s in specs)})")
    t0 = time.perf_counter()
    lib = generated.load("fatip3")
    say(f"[2/2] compiled generated/fatip3 with gcc -O2 in {time.perf_counter() - t0:.2f} s")
    robot = load_robot()
    spec = next(s for s in specs if s.name == "fatip3")
    p = pack_params(spec, robot.params(), where="hoap3/robot.toml [pendulum.table1]")
    q = np.radians([27.5, -53.3, 11.5])     # HOAP-3 seated (first line of levantate.csv)
    _, (tau, u) = lib.call("id", q, np.zeros(3), np.zeros(3), p)
    status, (xz, _f) = lib.call("zmp", q, np.zeros(3), np.zeros(3), p)
    say("HOAP-3 pendulum (paper Table I), seated posture q = (27.5, -53.3, 11.5) deg, at rest:")
    say(f"  joint torques u = ({', '.join(f'{v:+.3f}' for v in u)}) N m  "
        f"(limits +-{', +-'.join(f'{v:.1f}' for v in robot.torque_limit_peak)})")
    say(f"  ZMP = {xz[0] * 1000:+.1f} mm from the ankle (sole: {robot.support[0] * 1000:+.0f} .. "
        f"{robot.support[1] * 1000:+.0f} mm)")
    say("The OCP, the demonstrations and the report are not implemented yet (see `issues`).")
    return 0


def _shared_data(args) -> Path | None:
    d = Path(args.data) if getattr(args, "data", None) else Path(__file__).resolve().parents[1].parent / "shared" / "data" / "hoap3"
    return d if d.is_dir() else None


def _cmd_identify(args) -> int:
    import json

    import numpy as np

    from hoap3 import load_robot
    from hoap3.files import HoapFileError
    from hoap3.identify import (bootstrap, identifiability, identify_de, identify_lsq, load_identification_data,
                                plot_fit, rmse)

    say = (lambda *a: None) if args.quiet else print
    data_dir = _shared_data(args)
    if data_dir is None:
        print(f"error: no HOAP-3 recording found (looked in {args.data or '../shared/data/hoap3'}); "
              "pass --data DIR", file=sys.stderr)
        return 2
    robot = load_robot()
    try:
        data = load_identification_data(data_dir, robot, angles=args.angles, combine=args.combine,
                                        window="all" if args.whole_run else "after_seat_off")
    except (HoapFileError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    table1 = np.r_[robot.length, robot.mass]
    say(f"identification data: {data.description}")
    ls = identify_lsq(data, zmp_mode=args.zmp)
    say(f"least squares (Ipopt): RMSE {ls.rmse * 1e3:.2f} mm in {ls.wall_time:.2f} s; {ls.message}")
    results = {"data": data.description, "zmp_mode": args.zmp,
               "table1": {"theta": table1.tolist(), "rmse_mm": rmse(data, table1, args.zmp) * 1e3},
               "least_squares": ls.as_dict()}
    if args.de:
        def progress(r):
            if args.verbose:
                print(f"  DE generation: best RMSE {r.fun:.3f} mm", flush=True)
        de = identify_de(data, zmp_mode=args.zmp, maxiter=args.de_maxiter, seed=args.seed, progress=progress)
        say(f"differential evolution: RMSE {de.rmse * 1e3:.2f} mm in {de.wall_time:.1f} s ({de.nit} generations)")
        results["differential_evolution"] = de.as_dict()
    results["identifiability"] = identifiability(data, ls.theta, args.zmp)
    results["bootstrap"] = bootstrap(data, ls.theta, n=args.bootstrap, seed=args.seed, zmp_mode=args.zmp)
    fig = plot_fit(data, {"Table I (paper)": table1, "least squares (this tool)": ls.theta}, out / "fig2_zmp.png",
                   robot, args.zmp)
    tmp = out / "identification.json.tmp"
    tmp.write_text(json.dumps(results, indent=2))
    tmp.replace(out / "identification.json")
    say(f"Table I: RMSE {results['table1']['rmse_mm']:.2f} mm on the same window")
    std = results["bootstrap"].get("std", {})
    say("parameters (bootstrap std): " + ", ".join(f"{k} = {v:.3f} (+-{std.get(k, float('nan')):.3f})"
                                                   for k, v in zip(("l1", "l2", "l3", "m1", "m2", "m3"), ls.theta)))
    say(f"wrote {out / 'identification.json'} and {fig}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="standup", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("-q", "--quiet", action="store_true", help="print only errors")
    sub = ap.add_subparsers(dest="command", metavar="COMMAND")
    d = sub.add_parser("derive", help="regenerate generated/ from derive/models.toml (or --check it)")
    d.add_argument("--models", type=Path, help="model definitions (default: derive/models.toml)")
    d.add_argument("--out", type=Path, help="output folder (default: the generated/ package)")
    d.add_argument("--check", action="store_true", help="write nothing; exit 1 naming stale files")
    d.set_defaults(func=_cmd_derive)
    i = sub.add_parser("identify", help="identify the pendulum from the shared HOAP-3 recording (Table I)")
    i.add_argument("--data", help="folder of the HOAP-3 recordings (default: ../shared/data/hoap3)")
    i.add_argument("--out", default="runs/identify", help="output folder (default: %(default)s)")
    i.add_argument("--angles", choices=["commanded", "encoders"], default="commanded")
    i.add_argument("--combine", choices=["force_weighted", "mean"], default="force_weighted",
                   help="how the two feet's ZMP combine (default: %(default)s)")
    i.add_argument("--zmp", choices=["eq1", "paper"], default="eq1",
                   help="eq1 (default) or the author's MATLAB formula ('paper')")
    i.add_argument("--whole-run", action="store_true", help="fit the seated part too (default: after seat-off)")
    i.add_argument("--de", action="store_true", help="also run Differential Evolution (the paper's method)")
    i.add_argument("--de-maxiter", type=int, default=300)
    i.add_argument("--bootstrap", type=int, default=10, help="bootstrap refits (default: %(default)s)")
    i.add_argument("--seed", type=int, default=1)
    i.add_argument("-v", "--verbose", action="store_true")
    i.set_defaults(func=_cmd_identify)
    r = sub.add_parser("run", help="the main job on built-in defaults")
    r.set_defaults(func=_cmd_run)
    return ap


def main(argv=None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    if not getattr(args, "func", None):
        ap.print_help()
        return 2
    try:
        return args.func(args)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
