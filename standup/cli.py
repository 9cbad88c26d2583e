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
