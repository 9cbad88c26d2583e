"""``standup``: the command line of the toolchain.

Stages: ``derive`` (regenerate / check the C code), ``demonstrations`` (the built-in human cohort and
its target profile), ``identify`` (the pendulum from the HOAP-3 recording), ``solve`` (the OCP),
``baseline`` (the paper's DE method), ``compare`` (both, side by side), ``export`` (deployment files
from a run), ``simulate`` (a run's plan on the MuJoCo robot), ``report``, ``run`` (the main job: all of them, the export and the report).  Every stage takes ``--config FILE`` (TOML, see
``standup/default.toml``) and writes into a run folder under ``--runs`` (default ``runs/``).

Exit codes: 0 success; 1 a check failed or a problem is infeasible; 2 bad input or configuration;
130 interrupted.
"""
from __future__ import annotations

import argparse
import contextlib
import os
import shutil
import sys
import time
from pathlib import Path


def _say(args):
    return (lambda *a, **k: None) if args.quiet else (lambda *a, **k: print(*a, **k, flush=True))


def _cmd_derive(args) -> int:
    from derive.__main__ import DEFAULT_MODELS, default_out, run
    return run(args.models or DEFAULT_MODELS, args.out or default_out(), check=args.check, quiet=args.quiet,
               force=args.force)


@contextlib.contextmanager
def _context(args, name):
    """A run folder for one stage, written as ``.partial-*`` and renamed only when the stage succeeded:
    no half-written result ever looks complete."""
    from .config import dumps_toml, load_config
    from .pipeline import SHARED_DEFAULT, RunContext
    cfg = load_config(args.config)
    if getattr(args, "trials", None):
        cfg["cohort"]["folder"] = str(args.trials)
    runs = Path(args.runs)
    runs.mkdir(parents=True, exist_ok=True)
    final = runs / f"{time.strftime('%Y%m%d-%H%M%S')}-{name}"
    tmp = runs / f".partial-{final.name}"
    tmp.mkdir()
    data = Path(args.data) if getattr(args, "data", None) else (SHARED_DEFAULT if SHARED_DEFAULT.is_dir() else None)
    ctx = RunContext(cfg, tmp, _say(args), args.verbose, data)
    try:
        (tmp / "config.toml").write_text(dumps_toml(cfg))
        yield cfg, ctx
        os.replace(tmp, final)
        ctx.out = final
        ctx.say(f"wrote {final}")
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _cmd_demonstrations(args) -> int:
    from .pipeline import stage_cohort
    with _context(args, "demonstrations") as (cfg, ctx):
        cohort = stage_cohort(ctx)
        from ocp.plots import plot_rewards
        plot_rewards(ctx.out / "fig5_human_rewards.png", cohort.target, [], cohort.subjects,
                     title="Human reward profiles (paper Fig. 5)")
        ctx.save_json("results.json", ctx.results)
    return 0


def _cmd_identify(args) -> int:
    from .pipeline import SHARED_DEFAULT
    if not (Path(args.data) if args.data else SHARED_DEFAULT).is_dir():
        print(f"error: no HOAP-3 recording (looked in {args.data or SHARED_DEFAULT}); pass --data DIR",
              file=sys.stderr)
        return 2
    with _context(args, "identify") as (cfg, ctx):
        _identify(args, cfg, ctx)
    return 0


def _identify(args, cfg, ctx):
    from .pipeline import stage_identify
    if args.de:
        from hoap3.identify import identify_de, load_identification_data
        i = cfg["identification"]
        data = load_identification_data(ctx.data_dir, angles=i["angles"], combine=i["combine"],
                                        window="all" if i["whole_run"] else "after_seat_off")
        de = identify_de(data, zmp_mode=i["zmp"], maxiter=args.de_maxiter, seed=cfg["baseline"]["seed"])
        ctx.results["identification_de"] = de.as_dict()
        ctx.step(f"DE identification: RMSE {de.rmse * 1e3:.2f} mm, {de.nit} generations, {de.wall_time:.1f} s")
    stage_identify(ctx)
    ctx.save_json("results.json", ctx.results)


def _solve_common(args, name, with_ocp=True, with_de=False):
    from .pipeline import stage_baseline, stage_cohort, stage_compare, stage_export, stage_identify, stage_problem, \
        stage_solve
    with _context(args, name) as (cfg, ctx):
        cohort = stage_cohort(ctx)
        params, _ = stage_identify(ctx)
        problem = stage_problem(ctx, cohort.target, params)
        results = []
        if with_ocp:
            results.append(stage_solve(ctx, problem))
        if with_de:
            results.append(stage_baseline(ctx, problem, full=getattr(args, "full", False)))
        stage_compare(ctx, problem, cohort.target, results, cohort.subjects)
        if with_ocp and results[0].success and getattr(args, "export", False):
            stage_export(ctx, results[0])
        ctx.results["summaries"] = [r.summary() for r in results]
        ctx.save_json("results.json", ctx.results)
    return 0 if all(r.success for r in results) else 1


def _cmd_solve(args) -> int:
    return _solve_common(args, "solve", True, False)


def _cmd_baseline(args) -> int:
    return _solve_common(args, "baseline", False, True)


def _cmd_compare(args) -> int:
    return _solve_common(args, "compare", True, True)


def _cmd_run(args) -> int:
    from .config import load_config
    from .pipeline import run_main_job
    cfg = load_config(args.config)
    say = _say(args)
    say("standup: the main job on built-in defaults (see standup/default.toml)")
    run_main_job(cfg, Path(args.runs), say=say, verbose=args.verbose, data_dir=args.data, full_baseline=args.full)
    return 0


def _run_trajectory(run: Path):
    """The run's deployed OCP trajectory file (results.json "deployed", else the only OCP one) and its
    transcription."""
    import json
    method = None
    if (run / "results.json").is_file():
        method = json.loads((run / "results.json").read_text()).get("deployed", {}).get("method")
    path = run / f"trajectory_{method}.npz" if method else None
    if path is None or not path.is_file():
        trajs = sorted(run.glob("trajectory_ocp_*.npz"))
        if not trajs:
            raise FileNotFoundError(f"{run} holds no OCP trajectory (trajectory_ocp_*.npz); run `standup solve` first")
        path = trajs[0]
    return path, path.stem.replace("trajectory_ocp_", "").replace("chair_", "")


def _replanner(run: Path, params, duration: float, say=print):
    """f(q_seated) -> 1 kHz plan: the run's deployed OCP (its config, target profile and pendulum)
    re-solved from the seated posture the encoders measure; None (with a message) if the run lacks
    what it needs."""
    import numpy as np
    from ocp.collocation import StandupOCP, interpolate_solution
    from .config import load_config
    from .pipeline import RunContext, ocp_config, stage_problem
    from dataclasses import replace
    tp = run / "target_profile.csv"
    if not tp.is_file() or not (run / "config.toml").is_file():
        print(f"error: {run} lacks target_profile.csv or config.toml, needed to re-plan", file=sys.stderr)
        return None
    cfg = load_config(run / "config.toml")
    tab = np.loadtxt(tp, delimiter=",", comments="#")

    class _Target:
        s, mean = tab[:, 0], tab[:, 1]

    problem = stage_problem(RunContext(cfg, run, say), _Target, np.asarray(params, float))
    if cfg["deploy"]["chair_model"]:
        problem = replace(problem, zmp_margin=cfg["deploy"]["zmp_margin_m"])
    ocp = StandupOCP(ocp_config(cfg, transcription="trapezoidal", free_time=False, chair=cfg["deploy"]["chair_model"]))

    def replan(q_seated):
        res = ocp.solve(problem.with_(q_start=q_seated, duration=duration), verify=False)
        say(f"re-planned from the measured seated posture {np.degrees(q_seated).round(2).tolist()} deg: "
            f"{res.message}, KL {res.kl:.4f}, {res.wall_time:.2f} s")
        if not res.success:
            raise ValueError(f"re-plan from the measured seated posture failed: {res.message}")
        t = np.arange(0.0, res.duration + 1e-9, 0.001)
        return (t, *interpolate_solution(res.t, res.q, res.qd, res.qdd, "trapezoidal", t))
    return replan


def _cmd_simulate(args) -> int:
    """Play a run's deployed trajectory through the C controller on the MuJoCo robot."""
    import json
    import numpy as np
    from ocp.collocation import interpolate_solution
    run = Path(args.run_dir)
    try:
        import mujoco  # noqa: F401
    except ImportError:
        print("error: the physics-engine check needs the optional package mujoco: pip install -e '.[sim]'",
              file=sys.stderr)
        return 2
    try:
        path, transcription = _run_trajectory(run)
        res = json.loads((run / "results.json").read_text())
    except FileNotFoundError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    from sim.closed_loop import simulate_standup
    from sim.plots import plot_sim
    pr = res["problem"]
    data = np.load(path)
    t = np.arange(0.0, float(data["t"][-1]) + 1e-9, 0.001)
    q, qd, qdd = interpolate_solution(data["t"], data["q"], data["qd"], data["qdd"], transcription, t)
    seat_off = pr["seat_off"] * float(data["t"][-1])
    params = np.array(pr["params"])
    plant = params.copy()
    plant[2:5] *= 1 + args.mass_error / 100
    plant[5:8] *= 1 + args.length_error / 100
    replan = None
    if args.replan:
        replan = _replanner(run, params, float(data["t"][-1]), say=_say(args))
        if replan is None:
            return 2
    try:
        sim = simulate_standup(t, q, qd, qdd, params, np.array(pr["u_max"]), tuple(pr["support"]), seat_off,
                               chair_offset=args.chair_offset_cm / 100, delay_cycles=args.delay_cycles,
                               seed=args.seed, plant_params=plant, replan=replan)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out) if args.out else run
    out.mkdir(parents=True, exist_ok=True)
    fig = plot_sim(out / "mujoco_simulate.png", sim, data["t"], data["zmp"], pr["support"], pr["u_max"], seat_off,
                   title=f"MuJoCo: {path.stem}")
    sm = sim.summary
    (out / "mujoco_simulate.json").write_text(json.dumps(sm, indent=1, default=float))
    _say(args)(f"{'STOOD UP' if sm['stood_up'] else 'FAILED: ' + sm['why_not']}; final error "
               f"{sm['final_error_deg']:.2f} deg, foot lift {sm['foot_lift_mm']:.2f} mm, tip {sm['foot_tip_deg']:.2f} "
               f"deg, torque peaks {', '.join(f'{v:.2f}' for v in sm['torque_peak_Nm'])} N m; {fig}")
    return 0 if sm["stood_up"] else 1


def _cmd_export(args) -> int:
    """Deployment files from a run folder's OCP trajectory: the HOAP-3 sequence file and the
    controller's trajectory blob."""
    import numpy as np
    from hoap3.controller import write_trajectory_blob
    from hoap3.export import export_sequence
    from ocp.collocation import interpolate_solution
    from .config import load_config
    run = Path(args.run_dir)
    try:
        path, transcription = _run_trajectory(run)
    except FileNotFoundError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    cfg = load_config(run / "config.toml") if (run / "config.toml").is_file() else load_config(None)
    e = cfg["export"]
    data = np.load(path)
    t = np.arange(0.0, float(data["t"][-1]) + 1e-9, 0.001)
    q, qd, qdd = interpolate_solution(data["t"], data["q"], data["qd"], data["qdd"], transcription, t)
    out = Path(args.out) if args.out else run
    out.mkdir(parents=True, exist_ok=True)
    seq = export_sequence(out / "standup_sequence.csv", t, q, period_ms=args.period_ms or e["line_period_ms"],
                          max_step_deg=e["max_step_deg"], range_tolerance_deg=e["range_tolerance_deg"])
    blob = write_trajectory_blob(out / "standup_trajectory.bin", t, q, qd, qdd, dt=0.001)
    _say(args)(f"wrote {seq} (sendseq) and {blob} (controller, 1 kHz, model {blob.stat().st_size} bytes)")
    return 0


def _cmd_report(args) -> int:
    import json
    from .config import load_config
    from .pipeline import RunContext
    from .report import write_report
    run = Path(args.run_dir)
    if not (run / "results.json").is_file():
        print(f"error: {run} is not a run folder (no results.json)", file=sys.stderr)
        return 2
    ctx = RunContext(load_config(run / "config.toml"), run, _say(args))
    ctx.results = json.loads((run / "results.json").read_text())
    path = write_report(ctx)
    ctx.say(f"wrote {path}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="standup", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("-q", "--quiet", action="store_true", help="print only errors")
    ap.add_argument("-v", "--verbose", action="store_true", help="print solver iterations and every DE generation")
    sub = ap.add_subparsers(dest="command", metavar="COMMAND")

    d = sub.add_parser("derive", help="regenerate generated/ from derive/models.toml (or --check it)")
    d.add_argument("--models", type=Path, help="model definitions (default: derive/models.toml)")
    d.add_argument("--out", type=Path, help="output folder (default: the generated/ package)")
    d.add_argument("--check", action="store_true", help="write nothing; exit 1 naming stale files")
    d.add_argument("--force", action="store_true",
                   help="write into a folder that also holds other files (kept: derive removes only its own)")
    d.set_defaults(func=_cmd_derive)

    def common(p):
        p.add_argument("--config", type=Path, help="TOML overriding standup/default.toml")
        p.add_argument("--runs", default="runs", help="folder of run folders (default: %(default)s)")
        p.add_argument("--data", help="HOAP-3 recordings (default: ../shared/data/hoap3 when present)")
        return p

    s = common(sub.add_parser("demonstrations", help="human trials -> target reward profile (built-in SYNTHETIC "
                                                     "cohort unless --trials)"))
    s.add_argument("--trials", type=Path, help="folder of C3D (or marker CSV) trials <id>_*.c3d plus subjects.csv "
                                              "(id,mass_kg,height_m); labels mapped by humans/markers.toml")
    s.set_defaults(func=_cmd_demonstrations)
    s = common(sub.add_parser("identify", help="identify the pendulum from the HOAP-3 recording (Table I)"))
    s.add_argument("--de", action="store_true", help="also run Differential Evolution (the paper's method)")
    s.add_argument("--de-maxiter", type=int, default=300)
    s.set_defaults(func=_cmd_identify)
    s = common(sub.add_parser("solve", help="the reward-matching OCP (Ipopt)"))
    s.add_argument("--export", action="store_true", help="also write the HOAP-3 sequence file")
    s.set_defaults(func=_cmd_solve)
    s = common(sub.add_parser("baseline", help="the paper's method: spline + PD + Differential Evolution"))
    s.add_argument("--full", action="store_true", help="the full DE budget ([baseline] full_maxiter)")
    s.set_defaults(func=_cmd_baseline)
    s = common(sub.add_parser("compare", help="OCP and DE on the same problem: table and figures"))
    s.add_argument("--full", action="store_true", help="the full DE budget")
    s.set_defaults(func=_cmd_compare)
    s = common(sub.add_parser("run", help="the main job: every stage, the export and the report"))
    s.add_argument("--full", action="store_true", help="the full DE budget")
    s.set_defaults(func=_cmd_run)
    s = sub.add_parser("export", help="deployment files from a run folder: HOAP-3 sequence + controller blob")
    s.add_argument("run_dir")
    s.add_argument("--out", help="output folder (default: the run folder)")
    s.add_argument("--period-ms", type=int, help="sequence line period (default: [export] line_period_ms)")
    s.set_defaults(func=_cmd_export)
    s = sub.add_parser("simulate", help="play a run's deployed trajectory on the MuJoCo robot (C controller "
                                        "in the loop); exit 1 if it does not stand up")
    s.add_argument("run_dir", help="a run folder (standup run / solve)")
    s.add_argument("--out", help="folder for mujoco_simulate.png/.json (default: the run folder)")
    s.add_argument("--chair-offset-cm", type=float, default=0.0, help="seat higher (+) or lower than planned")
    s.add_argument("--delay-cycles", type=int, default=1, help="command delay in 1 ms periods (>= 1)")
    s.add_argument("--mass-error", type=float, default=0.0, help="simulated robot's masses off by this many %%")
    s.add_argument("--length-error", type=float, default=0.0, help="simulated robot's lengths off by this many %%")
    s.add_argument("--seed", type=int, default=0, help="sensor noise seed")
    s.add_argument("--replan", action="store_true",
                   help="once seated, re-solve the run's OCP from the posture the encoders measure (what to do "
                        "on a chair of another height)")
    s.set_defaults(func=_cmd_simulate)
    s = sub.add_parser("report", help="re-write the HTML report of a run folder")
    s.add_argument("run_dir")
    s.set_defaults(func=_cmd_report)
    return ap


def main(argv=None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    if not getattr(args, "func", None):
        ap.print_help()
        return 2
    from derive.spec import SpecError
    from hoap3.export import ExportError
    from hoap3.files import HoapFileError
    from humans.c3d import C3DError
    from ocp.problem import ProblemError
    from .config import ConfigError
    try:
        return args.func(args)
    except (ConfigError, SpecError, FileNotFoundError, HoapFileError, C3DError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except (ProblemError, ExportError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("interrupted: no run folder was left behind", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
