"""``standup``: the command line of the toolchain.

Stages: ``derive`` (regenerate / check the C code), ``demonstrations`` (the built-in human cohort and
its target profile), ``identify`` (the pendulum from the HOAP-3 recording), ``solve`` (the OCP),
``baseline`` (the paper's DE method), ``compare`` (both, side by side), ``export`` (deployment files
from a run), ``simulate`` (a run's plan on the MuJoCo robot), ``robustness`` (its Monte Carlo), ``report``, ``run`` (the main job: all of them, the export and the report), ``cache`` (the compiled libraries).  Every stage takes ``--config FILE`` (TOML, see
``standup/default.toml``) and writes into a run folder under ``--runs`` (default ``runs/``).

Exit codes: 0 success; 1 a check failed or a problem is infeasible; 2 bad input or configuration;
130 interrupted.
"""
from __future__ import annotations

import argparse
import contextlib
import json
import math
import sys
from pathlib import Path


def _say(args):
    return (lambda *a, **k: None) if args.quiet else (lambda *a, **k: print(*a, **k, flush=True))


def _cmd_derive(args) -> int:
    from derive.__main__ import DEFAULT_MODELS, default_out, run
    return run(args.models or DEFAULT_MODELS, args.out or default_out(), check=args.check, quiet=args.quiet,
               force=args.force)


def _data_dir(args):
    """The HOAP-3 recording folder: ``--data`` (which must be a folder) or the shared default if present."""
    from .pipeline import SHARED_DEFAULT, InputError
    if getattr(args, "data", None):
        d = Path(args.data)
        if not d.is_dir():
            raise InputError(f"--data {d}: " + ("not a folder" if d.exists() else "no such data folder"))
        return d
    return SHARED_DEFAULT if SHARED_DEFAULT.is_dir() else None


@contextlib.contextmanager
def _context(args, name):
    """A run folder for one stage, written as ``.partial-*`` and renamed only when the stage succeeded:
    no half-written result ever looks complete (:func:`standup.pipeline.run_folder`)."""
    from .config import load_config
    from .pipeline import run_folder
    cfg = _compute(args, load_config(args.config))
    from .config import check_value
    if getattr(args, "trials", None):
        cfg["cohort"]["folder"] = check_value("cohort", "folder", str(args.trials), "--trials")
    if getattr(args, "markers", None):
        cfg["cohort"]["markers"] = check_value("cohort", "markers", str(args.markers), "--markers")
    with run_folder(cfg, args.runs, name, _say(args), args.verbose, _data_dir(args)) as ctx:
        yield cfg, ctx
    ctx.say(f"wrote {ctx.out}")


def _cmd_demonstrations(args) -> int:
    from .pipeline import stage_cohort
    with _context(args, "demonstrations") as (cfg, ctx):
        cohort = stage_cohort(ctx)
        from ocp.plots import plot_rewards
        ctx.save("fig5_human_rewards.png", lambda p: plot_rewards(p, cohort.target, [], cohort.subjects,
                                                                  title="Human reward profiles (paper Fig. 5)"))
        ctx.save_json("results.json", ctx.results)
    return 0


def _cmd_identify(args) -> int:
    from .pipeline import SHARED_DEFAULT, InputError
    run_dirs = list(args.run_dirs or [])
    files = {k: str(getattr(args, k)) for k in ("sequence", "encoders", "sensors") if getattr(args, k, None)}
    if files and len(run_dirs) != 1:
        raise InputError(f"--{', --'.join(files)}: name a file of one run: give exactly one RUN_DIR "
                         f"({len(run_dirs)} given)")
    for d in run_dirs:
        if not Path(d).is_dir():
            raise InputError(f"RUN_DIR {d}: " + ("not a folder" if Path(d).exists() else "no such folder"))
    if run_dirs and args.data:
        raise InputError("give RUN_DIR folders or --data DIR (the shared layout), not both")
    if not run_dirs and _data_dir(args) is None:
        print(f"error: no HOAP-3 recording (looked in {SHARED_DEFAULT}); pass RUN_DIR or --data DIR", file=sys.stderr)
        return 2
    with _context(args, "identify") as (cfg, ctx):
        i = cfg["identification"]
        if run_dirs:
            i["runs"] = [str(Path(d).resolve()) for d in run_dirs]
        for key, value in (("angles", args.angles), ("prior", args.prior)):
            if value is not None:
                i[key] = value
        if args.prior is not None:          # named as the option it came from, not as the config key
            from hoap3.identify import Prior
            try:
                Prior.parse(args.prior)
            except ValueError as exc:
                raise InputError(f"--prior {args.prior!r}: {exc}") from None
        if args.cv is not None:
            i["cv"] = args.cv
        if args.blocks is not None:
            i["cv_blocks"] = args.blocks
        cfg["robot"]["parameters"], i["enabled"] = "identified", True
        _identify(args, cfg, ctx, files)
    return 0


def _identify(args, cfg, ctx, files=None):
    from .pipeline import stage_identify
    from .runfiles import identification_fit
    kw = {**({"files": files} if files else {}), **({"method": args.method} if args.method != "lsq" else {})}
    stage_identify(ctx, **kw)
    ident = ctx.results.get("identification", {})
    ctx.save_json("identification.json", ident)
    ctx.save_json("results.json", ctx.results)
    say = ctx.say
    ls, iv = identification_fit(ident), ident.get("identifiability", {}).get("intervals", {})
    if iv:
        say(f"parameters of {ident['model']} ({ls.get('method')}; ZMP RMSE {ls.get('rmse_mm', float('nan')):.2f} mm; "
            f"interval: RMSE +{100 * ident['identifiability'].get('interval_rise', 0.01):g} %):")
        for k, v in iv.items():
            se = ""
            if isinstance(v.get("se"), float):
                se = f"  se {v['se']:.4f}" + (f" ({v['se_unconstrained']:.4f} without the bounds)"
                                               if v["se_unconstrained"] > 1.5 * v["se"] + 1e-12 else "")
            say(f"  {k:>4} = {v['value']:9.4f}  [{v['lo']:9.4f}, {v['hi']:9.4f}]  ({v['method']}){se}  "
                + ("identified" + (f" {v['why']}" if v["why"] else "") if v["identified"] else f"NOT IDENTIFIED: {v['why']}"))
        say(f"  mass scale: NOT IDENTIFIED: {ident['identifiability']['mass_scale']['why']}")
        se = ident["identifiability"].get("standard_errors")
        if se:
            say(f"  se: linearised standard error, {se['effective_samples']:.0f} effective of {se['samples']} samples "
                "(the total mass fixed, the active bounds held; without them: what the data alone determine)")
    cv = ident.get("cross_validation")
    if cv:
        say("")
        say(_cv_markdown(cv))


def _cv_markdown(cv: dict) -> str:
    """The cross-validation table of results.json as markdown (one row per held-out run or block)."""
    rows = cv["rows"]
    keys = list(rows[0])
    lines = [f"cross-validation ({cv['kind']}, {cv['method']}; reference {cv['reference']}): held-out ZMP RMSE [mm]",
             "| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    for r in rows:
        lines.append("| " + " | ".join(str(v) if isinstance(v, (str, int)) else f"{v:.2f}" for v in r.values()) + " |")
    return "\n".join(lines + [cv["verdict"]])


def _solve_common(args, name, with_ocp=True, with_de=False):
    from .pipeline import _check, export_checked, failed_checks, stage_baseline, stage_cohort, stage_compare, \
        stage_identify, stage_likeness, stage_problem, stage_solve
    with _context(args, name) as (cfg, ctx):
        cohort = stage_cohort(ctx)
        params, _ = stage_identify(ctx)
        problem = stage_problem(ctx, cohort.target, params, cohort)
        results = []
        if with_ocp:
            results.append(stage_solve(ctx, problem))
        if with_de:
            results.append(stage_baseline(ctx, problem, full=getattr(args, "full", False)))
        stage_compare(ctx, problem, cohort.target, results, cohort.subjects)
        stage_likeness(ctx, cohort, results)
        if with_ocp:       # as in the main job: the DE baseline running out its budget is reported, not a failed check
            _check(ctx, results[0].method, results[0].success, results[0].message)
        if with_ocp and results[0].success and getattr(args, "export", False):
            export_checked(ctx, results[0])
        ctx.results["summaries"] = [r.summary() for r in results]
        ctx.save_json("results.json", ctx.results)
    return _verdict(failed_checks(ctx.results))


def _verdict(failed) -> int:
    """Exit 1 naming every failed check (the run folder is written all the same), else 0."""
    for f in failed:
        print(f"FAILED check: {f}", file=sys.stderr)
    return 1 if failed else 0


def _cmd_solve(args) -> int:
    return _solve_common(args, "solve", True, False)


def _cmd_baseline(args) -> int:
    return _solve_common(args, "baseline", False, True)


def _cmd_compare(args) -> int:
    return _solve_common(args, "compare", True, True)


def _cmd_run(args) -> int:
    from .config import load_config
    from .pipeline import failed_checks, run_main_job
    cfg = _compute(args, load_config(args.config))
    say = _say(args)
    say(f"standup: the main job on {args.config} over the built-in defaults (standup/default.toml)" if args.config
        else "standup: the main job on built-in defaults (see standup/default.toml)")
    final = run_main_job(cfg, Path(args.runs), say=say, verbose=args.verbose, data_dir=_data_dir(args),
                         full_baseline=args.full)
    return _verdict(failed_checks(json.loads((final / "results.json").read_text())))


def _replanner(run: Path, params, duration: float, say=print):
    """f(q_seated) -> 1 kHz plan: the run's deployed OCP (its config, target profile and pendulum)
    re-solved from the seated posture the encoders measure; None (with a message) if the run lacks
    what it needs."""
    import numpy as np
    from ocp.collocation import StandupOCP, interpolate_solution
    spec = _replan_problem(run, params, say)
    if spec is None:
        print(f"error: {run} lacks target_profile.csv or config.toml, needed to re-plan", file=sys.stderr)
        return None
    problem, ocp_cfg = spec
    ocp = StandupOCP.for_problem(problem, ocp_cfg)

    def replan(q_seated):
        res = ocp.solve(problem.with_(q_start=q_seated, duration=duration), verify=False)
        say(f"re-planned from the measured seated posture {np.degrees(q_seated).round(2).tolist()} deg: "
            f"{res.message}, KL {res.kl:.4f}, {res.wall_time:.2f} s")
        if not res.success:
            raise ValueError(f"re-plan from the measured seated posture failed: {res.message}")
        t = np.arange(0.0, res.duration + 1e-9, 0.001)
        return (t, *interpolate_solution(res.t, res.q, res.qd, res.qdd, "trapezoidal", t))
    return replan


def _replan_problem(run: Path, params, say=print):
    """(problem, OCPConfig) of a run's deployed OCP re-solved from a measured seated posture (its
    config, target profile and pendulum; fixed time, trapezoidal); None if the run lacks
    target_profile.csv or config.toml."""
    import numpy as np
    from .config import load_config
    from .pipeline import RunContext, ocp_config, stage_problem
    from dataclasses import replace
    tp = run / "target_profile.csv"
    if not tp.is_file() or not (run / "config.toml").is_file():
        return None
    cfg = load_config(run / "config.toml")
    from .pipeline import InputError
    try:
        tab = np.loadtxt(tp, delimiter=",", comments="#", ndmin=2)
    except ValueError as exc:
        raise InputError(f"{tp}: not a table of numbers ({exc})") from None
    if tab.shape[0] < 2 or tab.shape[1] < 2 or not np.all(np.isfinite(tab[:, :2])):
        raise InputError(f"{tp}: expected finite rows s,mean_reward[,std], got shape {tab.shape}")

    class _Target:
        s, mean = tab[:, 0], tab[:, 1]

    problem = stage_problem(RunContext(cfg, run, say), _Target, np.asarray(params, float))
    if cfg["deploy"]["chair_model"]:
        problem = replace(problem, zmp_margin=cfg["deploy"]["zmp_margin_m"])
    return problem, ocp_config(cfg, transcription="trapezoidal", free_time=False, chair=cfg["deploy"]["chair_model"])


def _cmd_simulate(args) -> int:
    """Play a run's deployed trajectory through the C controller on the MuJoCo robot."""
    import numpy as np
    from hoap3.atomic import write_atomic
    from ocp.collocation import interpolate_solution
    from .runfiles import load_problem, load_results, load_trajectory, run_dir
    run = run_dir(args.run_dir)
    try:
        import mujoco  # noqa: F401
    except ImportError:
        print("error: the physics-engine check needs the optional package mujoco: pip install -e '.[sim]'",
              file=sys.stderr)
        return 2
    res = load_results(run)
    path, transcription, data = load_trajectory(run, res)
    pr = load_problem(run, res)
    from sim.closed_loop import simulate_standup
    from sim.plots import plot_sim
    t = np.arange(0.0, float(data["t"][-1]) + 1e-9, 0.001)
    q, qd, qdd = interpolate_solution(data["t"], data["q"], data["qd"], data["qdd"], transcription, t)
    seat_off = pr["seat_off"] * float(data["t"][-1])
    params, model = pr["params"], pr["model"]
    plant = model.scaled(params, mass=1 + args.mass_error / 100, length=1 + args.length_error / 100)
    replan = None
    if args.replan:
        replan = _replanner(run, params, float(data["t"][-1]), say=_say(args))
        if replan is None:
            return 2
    try:
        sim = simulate_standup(t, q, qd, qdd, params, pr["u_max"], tuple(pr["support"]), seat_off,
                               chair_offset=args.chair_offset_cm / 100, delay_cycles=args.delay_cycles,
                               seed=args.seed, plant_params=plant, replan=replan, model=model)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    out = _out_dir(args.out, run)
    fig = write_atomic(out / "mujoco_simulate.png", lambda p: plot_sim(
        p, sim, data["t"], data["zmp"], pr["support"], pr["u_max"], seat_off, title=f"MuJoCo: {path.stem}"))
    sm = sim.summary
    write_atomic(out / "mujoco_simulate.json", json.dumps(sm, indent=1, default=float))
    _say(args)(f"{'STOOD UP' if sm['stood_up'] else 'FAILED: ' + sm['why_not']}; final error "
               f"{sm['final_error_deg']:.2f} deg, foot lift {sm['foot_lift_mm']:.2f} mm, tip {sm['foot_tip_deg']:.2f} "
               f"deg, torque peaks {', '.join(f'{v:.2f}' for v in sm['torque_peak_Nm'])} N m; {fig}")
    return 0 if sm["stood_up"] else 1


def _compute(args, cfg: dict) -> dict:
    """The command line's ``--scheduler`` / ``--workers`` over the configuration's [compute] table; a
    scheduler is reached once here, before any stage runs (SchedulerError, exit 2, naming it)."""
    from .config import check_paths, check_value
    from .executor import Executor
    # the folders the configuration names, with the file that names them (before any stage runs)
    check_paths(cfg, source=str(args.config) if getattr(args, "config", None) else "configuration")
    for key in ("scheduler", "workers"):
        value = getattr(args, key, None)
        if value is not None:
            cfg["compute"][key] = check_value("compute", key, value, f"--{key}")
    if cfg["compute"]["scheduler"].strip():
        Executor.from_config(cfg).close()
    else:                   # more local processes than this machine can use: refused here (exit 2)
        from .config import ConfigError
        from .executor import check_workers
        src = "--workers" if getattr(args, "workers", None) is not None else \
            f"{args.config if getattr(args, 'config', None) else 'configuration'}: [compute] workers ="
        try:
            check_workers(cfg["compute"]["workers"], src)
        except ValueError as exc:
            raise ConfigError(str(exc)) from None
    return cfg


def _cmd_robustness(args) -> int:
    """The robustness Monte Carlo of a run folder's deployed plan on the MuJoCo robot (sim/robustness.py):
    ``--runs`` perturbed stand-ups through the executor, success rates with confidence intervals."""
    import time
    import numpy as np
    from ocp.collocation import interpolate_solution
    from sim.robustness import ReplanSpec, StudyPlan, monte_carlo_perturbations, run_study, write_study
    from .config import load_config
    from .executor import Executor
    from .runfiles import load_problem, load_results, load_trajectory, run_dir
    say = _say(args)
    run = run_dir(args.run_dir)
    try:
        import mujoco  # noqa: F401
    except ImportError:
        print("error: the robustness study needs the optional package mujoco: pip install -e '.[sim]'", file=sys.stderr)
        return 2
    res = load_results(run)
    path, transcription, data = load_trajectory(run, res)
    pr = load_problem(run, res)
    cfg = _compute(args, load_config(run / "config.toml") if (run / "config.toml").is_file() else load_config(None))
    duration = float(data["t"][-1])
    t = np.arange(0.0, duration + 1e-9, 0.001)
    q, qd, qdd = interpolate_solution(data["t"], data["q"], data["qd"], data["qdd"], transcription, t)
    spec = _replan_problem(run, pr["params"], say)
    if spec is None:
        say(f"note: {run} lacks target_profile.csv or config.toml: the chair is not re-planned")
    model = pr["model"]
    plan = StudyPlan(t, q, qd, qdd, pr["params"], pr["u_max"], tuple(pr["support"]), pr["seat_off"] * duration,
                     model.name, str(model.root), model.hash, cfg["mujoco"]["delay_cycles"],
                     ReplanSpec(*spec, duration=duration) if spec else None)
    perts = monte_carlo_perturbations(replan=spec is not None)
    out = _out_dir(args.out, run)
    t0, shown = time.perf_counter(), [0]

    def progress(done, total):
        if done * 10 // total > shown[0] or done == total:
            shown[0] = done * 10 // total
            el = time.perf_counter() - t0
            say(f"  {done}/{total} runs, {el:.0f} s" + (f", ~{el / done * (total - done):.0f} s to go" if done < total else ""))
    with Executor.from_config(cfg) as ex:
        say(f"robustness of {path.name}: {args.runs} runs over {len(perts)} perturbations on {ex.describe(args.runs)}")
        study = run_study(plan, perts, args.runs, seed=args.seed, executor=ex, confidence=args.confidence,
                          interval=args.interval, progress=progress)
    paths = write_study(out, study, title=f"Robustness of {path.stem.replace('trajectory_', '')}")
    for r in study.rates:
        say(f"  {r['perturbation']:38s} {r['stood_up']:4d}/{r['runs']:<4d} {r['rate'] * 100:5.1f} %  "
            f"[{r['ci_low'] * 100:5.1f}, {r['ci_high'] * 100:5.1f}]" + (
                "  " + "; ".join(f"{k} ({v})" for k, v in r["failures"].items()) if r["failures"] else ""))
    say(f"{study.wall_s:.1f} s wall ({ex.describe(args.runs)}); {paths['csv']}, {paths['json'].name}, {paths['png'].name}")
    return 0


def _out_dir(out, run: Path) -> Path:
    from .pipeline import output_folder
    return output_folder(out if out else run, "--out")


def _cmd_export(args) -> int:
    """Deployment files from a run folder's OCP trajectory: the HOAP-3 sequence file and the
    controller's trajectory blob."""
    import numpy as np
    from hoap3.atomic import write_atomic
    from hoap3.controller import trajectory_blob
    from hoap3.export import ExportError, trajectory_to_sequence
    from hoap3.files import write_sequence
    from ocp.collocation import interpolate_solution
    from .config import load_config
    from .pipeline import InputError
    from .runfiles import load_results, load_trajectory, run_dir
    run = run_dir(args.run_dir)
    from .runfiles import run_model
    res = load_results(run, required=False)
    model = run_model(run, res)
    path, transcription, data = load_trajectory(run, res, model)
    cfg = load_config(run / "config.toml") if (run / "config.toml").is_file() else load_config(None)
    e = cfg["export"]
    period = e["line_period_ms"] if args.period_ms is None else args.period_ms
    t = np.arange(0.0, float(data["t"][-1]) + 1e-9, 0.001)
    q, qd, qdd = interpolate_solution(data["t"], data["q"], data["qd"], data["qdd"], transcription, t)
    out = _out_dir(args.out, run)
    # both files are made in memory first and written only when both are good: a refused plan never
    # leaves a new sequence file beside an old blob
    try:
        sequence = trajectory_to_sequence(t, q, period_ms=period, max_step_deg=e["max_step_deg"],
                                          range_tolerance_deg=e["range_tolerance_deg"], model=model)
    except ExportError as exc:
        if args.period_ms is not None and "line period" in str(exc):
            raise InputError(f"--period-ms {args.period_ms}: {exc}") from None
        raise
    try:
        blob_bytes = trajectory_blob(t, q, qd, qdd, dt=0.001, model=model)
    except ValueError as exc:           # the controller refuses the plan (too long, not finite)
        raise ExportError(f"controller blob: {exc}") from None
    for target in (out / "standup_sequence.csv", out / "standup_trajectory.bin"):
        if target.is_dir():
            raise InputError(f"{target}: is a folder; the export writes a file there")
    seq = write_atomic(out / "standup_sequence.csv", lambda tmp: write_sequence(tmp, sequence))
    blob = write_atomic(out / "standup_trajectory.bin", blob_bytes)
    _say(args)(f"wrote {seq} (sendseq) and {blob} (controller, 1 kHz, model {model.name}, {blob.stat().st_size} bytes)")
    return 0


def _cmd_report(args) -> int:
    from .config import load_config
    from .pipeline import InputError, RunContext
    from .report import write_report
    from .runfiles import load_results, run_dir
    run = run_dir(args.run_dir)
    results = load_results(run)
    if "cohort" not in results and "identification" in results:    # an `identify` stage folder: its own figure and results.json are the record
        raise InputError(f"{run}: the report covers runs with human demonstrations (run, demonstrations, solve, "
                         "baseline, compare); this is an identify folder: see its results.json "
                         "and figures")
    # the report shows what the run folder holds: a damaged record (params of another length, a plan
    # file that is truncated or does not end standing) is refused as export and simulate refuse it
    from .runfiles import load_problem, load_trajectory, run_model
    model = run_model(run, results)
    if "problem" in results:
        load_problem(run, results, model)
    if "deployed" in results or any(run.glob("trajectory_ocp_*.npz")):
        load_trajectory(run, results, model)
    ctx = RunContext(load_config(run / "config.toml"), run, _say(args))
    ctx.results = results
    try:
        path = write_report(ctx)
    except (KeyError, TypeError, ValueError, AttributeError, IndexError) as exc:
        raise InputError(f"{run / 'results.json'}: a field the report needs is missing or malformed "
                         f"({type(exc).__name__}: {exc})") from None
    ctx.say(f"wrote {path}")
    return 0


def _cmd_cache(args) -> int:
    """The compile cache (ocp/cache.py): where it is, its libraries and their size; ``--clear`` removes
    them (only the cache's own files), ``--older-than DAYS`` those not used for that long."""
    import datetime
    import os
    from ocp.cache import ENV_DIR, cache_dir, clear, entries
    from .config import load_config
    from .pipeline import InputError
    configured = load_config(args.config)["ocp"].get("cache_dir") or None
    folder = cache_dir(configured)
    source = f"${ENV_DIR}" if os.environ.get(ENV_DIR) else ("[ocp] cache_dir" if configured else "the default")
    if folder.exists() and not folder.is_dir():
        raise InputError(f"compile cache {folder} ({source}): not a folder")

    def mb(n):
        return f"{n / 1e6:.1f} MB"

    def day(t):
        return datetime.datetime.fromtimestamp(t).strftime("%Y-%m-%d %H:%M")

    if args.clear:
        older = None if args.older_than is None else args.older_than * 86400.0
        removed, busy = clear(folder, older)
        kept = entries(folder)
        print(f"compile cache {folder} ({source}): removed {len(removed)} libraries ({mb(sum(e.size for e in removed))})"
              + (f"; {len(busy)} being built, kept" if busy else "")
              + f"; {len(kept)} left ({mb(sum(e.size for e in kept))})")
        return 0
    es = entries(folder)
    if not es:
        print(f"compile cache {folder} ({source}): empty" + ("" if folder.is_dir() else " (no such folder yet)"))
        return 0
    print(f"compile cache {folder} ({source}): {len(es)} libraries, {mb(sum(e.size for e in es))}; last used "
          f"{day(es[0].last_used)} (least recently) to {day(es[-1].last_used)}")
    if args.older_than is not None:
        old = [e for e in es if datetime.datetime.now().timestamp() - e.last_used >= args.older_than * 86400.0]
        print(f"  not used for {args.older_than:g} days: {len(old)} ({mb(sum(e.size for e in old))}); "
              f"remove them with --clear --older-than {args.older_than:g}")
    return 0


def _number(lo=None, hi=None, kind=float, what=""):
    """An argparse type: a finite ``kind`` in [lo, hi] (NaN and inf refused)."""
    def conv(text):
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {'an integer' if kind is int else 'a number'}") from None
        if not (math.isfinite(v) and (lo is None or v >= lo) and (hi is None or v <= hi)):
            rng = f"[{lo if lo is not None else '-inf'}, {hi if hi is not None else 'inf'}]"
            raise argparse.ArgumentTypeError(f"{text} is not a finite number in {rng}{what}")
        return v
    return conv


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="standup", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("-q", "--quiet", action="store_true", help="print only errors")
    ap.add_argument("-v", "--verbose", action="store_true", help="print solver iterations and every DE generation")
    scheduler_help = ("run the sweeps (robustness, bootstrap) on the Dask cluster of this scheduler (tcp://host:port; "
                      "pip install -e '.[cluster]'); default: [compute] scheduler, empty: this machine")
    workers_help = "local worker processes for the sweeps (0: one per core, 1: serial); default: [compute] workers"
    ap.add_argument("--scheduler", metavar="ADDRESS", help=scheduler_help)
    ap.add_argument("--workers", type=_number(0, None, int), help=workers_help)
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
    s.add_argument("--trials", type=Path, help="folder of C3D, TRC or marker CSV recordings <id>_*.c3d/.trc/.csv "
                                              "(one or several stand-ups each; GRF <stem>.mot beside a TRC) plus "
                                              "subjects.csv (id,mass_kg,height_m)")
    s.add_argument("--markers", help="marker table: a preset (paper, plugin_gait, opensim, auto: labels matched by name) or a TOML file "
                                     "(default: markers.toml in --trials, else auto)")
    s.set_defaults(func=_cmd_demonstrations)
    s = common(sub.add_parser("identify", help="identify the pendulum from HOAP-3 runs (Table I), cross-validated"))
    s.add_argument("run_dirs", nargs="*", metavar="RUN_DIR", help="run folders as the robot's tools write them "
                   "(sequence file, readsequence encoder log, readsensors raw log; ZMP files optional), fitted "
                   "jointly (default: --data, the shared layout)")
    s.add_argument("--sequence", type=Path, help="the run's sequence file (one RUN_DIR)")
    s.add_argument("--encoders", type=Path, help="the run's encoder log (readsequence layout; one RUN_DIR)")
    s.add_argument("--sensors", type=Path, help="the run's raw sensor log (readsensors layout; one RUN_DIR)")
    s.add_argument("--angles", choices=("commanded", "encoders"), help="joint angles fitted (default: the config's)")
    s.add_argument("--method", choices=("lsq", "de"), default="lsq",
                   help="least squares (Ipopt, default) or Differential Evolution (the paper's)")
    s.add_argument("--prior", help="none, or a robot.toml parameter set with a spread: table1, table1:10%%, table1:0.2")
    s.add_argument("--cv", action=argparse.BooleanOptionalAction, default=None,
                   help="cross-validate (leave-one-run-out; one run: contiguous blocks); default: the config's")
    s.add_argument("--blocks", type=_number(2, 50, kind=int), help="blocks of a single run's cross-validation")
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
    s.add_argument("--period-ms", type=_number(1, kind=int), help="sequence line period (default: [export] "
                   "line_period_ms; >= robot.toml's minimum, at most the movement time)")
    s.set_defaults(func=_cmd_export)
    s = sub.add_parser("simulate", help="play a run's deployed trajectory on the MuJoCo robot (C controller "
                                        "in the loop); exit 1 if it does not stand up")
    s.add_argument("run_dir", help="a run folder (standup run / solve)")
    s.add_argument("--out", help="folder for mujoco_simulate.png/.json (default: the run folder)")
    s.add_argument("--chair-offset-cm", type=_number(-100, 100), default=0.0, help="seat higher (+) or lower than "
                   "planned [-100, 100]")
    s.add_argument("--delay-cycles", type=_number(1, 1000, int), default=1, help="command delay in 1 ms periods (>= 1)")
    s.add_argument("--mass-error", type=_number(-90, 100, what=" % (masses stay > 0)"), default=0.0,
                   help="simulated robot's masses off by this many %% [-90, 100]")
    s.add_argument("--length-error", type=_number(-90, 100, what=" % (lengths stay > 0)"), default=0.0,
                   help="simulated robot's lengths off by this many %% [-90, 100]")
    s.add_argument("--seed", type=_number(0, kind=int), default=0, help="sensor noise seed (>= 0)")
    s.add_argument("--replan", action="store_true",
                   help="once seated, re-solve the run's OCP from the posture the encoders measure (what to do "
                        "on a chair of another height)")
    s.set_defaults(func=_cmd_simulate)
    s = sub.add_parser("robustness", help="the robustness Monte Carlo of a run's deployed plan on the MuJoCo robot: "
                                          "success rates with confidence intervals (robustness.csv/.json/.png)")
    s.add_argument("run_dir", help="a run folder (standup run / solve)")
    s.add_argument("--runs", type=_number(1, 10**6, int), default=100, help="stand-ups in total, spread evenly "
                   "over the perturbations (default: %(default)s)")
    s.add_argument("--seed", type=_number(0, kind=int), default=0, help="the study's seed (each run's own seed "
                   "derives from it and the run's index; >= 0)")
    s.add_argument("--confidence", type=_number(0.5, 0.999), default=0.95, help="of the intervals [0.5, 0.999]")
    s.add_argument("--interval", choices=("wilson", "clopper-pearson"), default="wilson")
    s.add_argument("--out", help="folder for robustness.csv/.json/.png (default: the run folder)")
    s.add_argument("--scheduler", metavar="ADDRESS", default=argparse.SUPPRESS, help=scheduler_help)
    s.add_argument("--workers", type=_number(0, None, int), default=argparse.SUPPRESS, help=workers_help)
    s.set_defaults(func=_cmd_robustness)
    s = sub.add_parser("report", help="re-write the HTML report of a run folder")
    s.add_argument("run_dir")
    s.set_defaults(func=_cmd_report)
    s = sub.add_parser("cache", help="the compiled-library cache: where, how many, how big; --clear removes them")
    s.add_argument("--config", type=Path, help="TOML overriding standup/default.toml (its [ocp] cache_dir)")
    s.add_argument("--clear", action="store_true", help="remove the cache's libraries (only its own files; "
                                                        "they are rebuilt when next needed)")
    s.add_argument("--older-than", type=_number(0, None, float), metavar="DAYS",
                   help="with --clear: only those not used for DAYS days (without: list how many)")
    s.set_defaults(func=_cmd_cache)
    return ap


def main(argv=None) -> int:
    from . import interrupt
    previous = interrupt.install()
    try:
        rc = _main(argv)
    finally:
        interrupt.restore(previous)
    if interrupt.interrupted() and rc != 130:     # an interrupt swallowed somewhere (CasADi, ctypes)
        print("interrupted: no run folder was left behind", file=sys.stderr)
        return 130
    return rc


def _main(argv) -> int:
    from . import interrupt
    try:
        ap = build_parser()
        try:
            args = ap.parse_args(argv)
        except SystemExit as exc:          # argparse: usage error (2, message printed) or --help (0)
            return exc.code if isinstance(exc.code, int) else 2
        if not getattr(args, "func", None):
            ap.print_help()
            return 2
        from derive.spec import SpecError
        from hoap3.export import ExportError
        from hoap3.files import HoapFileError
        from humans.c3d import C3DError
        from derive import ModelError
        from ocp.problem import ProblemError
        from .config import ConfigError
        from .pipeline import InputError
        from .executor import ExecutorError, SchedulerError
        try:
            rc = args.func(args)
            interrupt.check()
            return rc
        except SchedulerError as exc:          # a scheduler that cannot be reached: bad input
            print(f"error: {exc}", file=sys.stderr)
            return 2
        except ExecutorError as exc:           # a run that raised, a worker that died
            print(f"error: {exc}", file=sys.stderr)
            return 1
        except (ConfigError, SpecError, ModelError, InputError, FileNotFoundError, HoapFileError, C3DError) as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        except (ProblemError, ExportError) as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 1
        except ValueError as exc:
            if _is_reader_error(exc):
                print(f"error: {exc}", file=sys.stderr)
                return 2
            raise
        except OSError as exc:     # a folder given as a file, an unreadable file, a full disk
            if interrupt.interrupted():
                raise KeyboardInterrupt from None
            where = f"{exc.filename}: " if exc.filename else ""
            print(f"error: {where}{exc.strerror or exc}", file=sys.stderr)
            return 2
    except KeyboardInterrupt:
        print("interrupted: no run folder was left behind", file=sys.stderr)
        return 130
    except BaseException:
        if interrupt.interrupted():            # the interrupt surfaced as another exception (CasADi)
            print("interrupted: no run folder was left behind", file=sys.stderr)
            return 130
        raise


def _is_reader_error(exc) -> bool:
    """The readers of humans/ and hoap3's files raise ValueError subclasses whose message names the file
    and line: bad input (exit 2)."""
    mod = type(exc).__module__
    return type(exc) is not ValueError and (mod.startswith("humans") or mod in ("hoap3.files", "hoap3.identify",
                                                                                "hoap3.fsr"))


if __name__ == "__main__":
    sys.exit(main())
