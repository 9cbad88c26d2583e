"""The main job, stage by stage: cohort -> target profile -> identification -> OCP -> DE baseline ->
comparison -> export -> report, into one run folder written atomically."""
from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
import platform
import shutil
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hoap3.atomic import write_atomic
from . import interrupt
from .config import check_paths, config_model, dumps_toml

__all__ = ["RunContext", "InputError", "run_folder", "run_main_job", "failed_checks", "stage_cohort", "stage_identify", "stage_problem", "stage_solve",
           "stage_baseline", "stage_compare", "stage_likeness", "similarity_term", "stage_export", "SHARED_DEFAULT",
           "versions"]

PROJECT = Path(__file__).resolve().parents[1]
SHARED_DEFAULT = PROJECT.parent / "shared" / "data" / "hoap3"


class InputError(ValueError):
    """A file or folder given to the command line that cannot be used (the message names it)."""


@dataclass
class RunContext:
    cfg: dict
    out: Path
    say: callable = print
    verbose: bool = False
    data_dir: Path | None = None
    results: dict = field(default_factory=dict)
    files: dict = field(default_factory=dict)
    t0: float = field(default_factory=time.perf_counter)
    problem_compared: object = None     # the problem OCP and DE were compared on
    deploy_ocp: object = None           # the StandupOCP the deployed plan came from (for re-plans)
    target: object = None               # the human target profile

    @property
    def model(self):
        """The :class:`derive.Model` of the configuration ([model] name, root): the whole run uses it."""
        from .config import config_model
        return config_model(self.cfg)

    def step(self, msg: str) -> None:
        interrupt.check()
        self.say(f"[{time.perf_counter() - self.t0:6.1f} s] {msg}")

    def save_json(self, name: str, data) -> Path:
        interrupt.check()
        path = write_atomic(self.out / name, json.dumps(data, indent=2, default=_jsonable))
        self.files[name] = path
        return path

    def save(self, name: str, writer) -> Path:
        """``writer(path)`` writes the run folder's file ``name`` (atomically); recorded in ``files``."""
        interrupt.check()
        path = write_atomic(self.out / name, writer)
        self.files[name] = path
        return path


def _jsonable(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    return str(o)


def versions(model=None) -> dict:
    """Tool versions, the git commit and the model (name, hash of its generated code) of a run."""
    import casadi
    import matplotlib
    import scipy
    import sympy
    from derive import Model
    model = Model.load(model)
    out = {"python": platform.python_version(), "numpy": np.__version__, "scipy": scipy.__version__,
           "casadi": casadi.__version__, "sympy": sympy.__version__, "matplotlib": matplotlib.__version__,
           "model": model.name, "model_hash": model.hash, "model_root": str(model.root)}
    try:
        out["git_commit"] = subprocess.run(["git", "rev-parse", "HEAD"], cwd=PROJECT, capture_output=True,
                                           text=True, timeout=5).stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        out["git_commit"] = "unknown"
    return out


def inputs_hash(cfg: dict, data_dir: Path | None) -> str:
    """SHA-256 of everything a run depends on: the configuration, the generated model, the HOAP-3
    recording (``data_dir``) and the human trials (``[cohort] folder``), file names and contents."""
    from .config import config_model
    # [compute] (where the sweeps run) changes no result: not an input
    h = hashlib.sha256(dumps_toml({k: v for k, v in cfg.items() if k != "compute"}).encode())
    h.update(config_model(cfg).hash.encode())
    for label, folder in (("data", data_dir), ("trials", cfg["cohort"]["folder"] or None)):
        if folder is None:
            continue
        h.update(label.encode())
        for p in sorted(Path(folder).rglob("*")):
            if p.is_file() and p.name != "README.md":
                h.update(os.fsencode(p.relative_to(folder)) + b"\0")      # any file name, UTF-8 or not
                try:
                    h.update(hashlib.sha256(p.read_bytes()).digest())
                except OSError as exc:
                    raise InputError(f"{p}: cannot read ({exc.strerror or exc})") from None
    return h.hexdigest()


def output_folder(path, option: str) -> Path:
    """The folder a command line option names for output, created if needed; refused (InputError
    naming the option) when a file is in the way or it cannot be created."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise InputError(f"{option} {path}: not a folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"{option} {path}: cannot create the folder ({exc.strerror or exc})") from None
    return path


def _runs_dir(runs_dir) -> Path:
    if not str(runs_dir).strip():
        raise InputError("--runs '': an empty folder name (the default is runs/)")
    runs_dir = output_folder(runs_dir, "--runs")
    if not os.access(runs_dir, os.W_OK | os.X_OK):
        raise InputError(f"--runs {runs_dir}: the folder is not writable")
    return runs_dir


def _new_partial(runs_dir: Path, base: str) -> tuple[Path, str]:
    """``runs_dir/.partial-<name>`` created, ``name`` = ``base`` or ``base-2``, ``base-3``, ... (the first
    free one: two runs started in the same second with the same inputs do not collide)."""
    for n in range(1, 10000):
        name = base if n == 1 else f"{base}-{n}"
        if (runs_dir / name).exists():
            continue
        try:
            (runs_dir / f".partial-{name}").mkdir()
        except FileExistsError:
            continue
        return runs_dir / f".partial-{name}", name
    raise InputError(f"{runs_dir}: no free run folder name for {base}")


def _rename_final(tmp: Path, runs_dir: Path, name: str) -> Path:
    base = name
    for n in range(1, 10000):
        final = runs_dir / (name if n == 1 else f"{base}-{n}")
        if final.exists():
            continue
        try:
            os.rename(tmp, final)           # fails if another run took the name meanwhile
            return final
        except OSError as exc:
            if exc.errno not in (errno.EEXIST, errno.ENOTEMPTY):
                raise
    raise InputError(f"{runs_dir}: no free run folder name for {base}")


@contextlib.contextmanager
def run_folder(cfg: dict, runs_dir, label: str | None = None, say=print, verbose=False, data_dir=None):
    """A :class:`RunContext` writing into ``runs_dir/.partial-<name>``, renamed ``<name>`` when the block
    ends without an exception (``<time>-<label>``, or ``<time>-<inputs hash>`` without a label) and
    removed on any exception or interrupt.  It starts with ``config.toml`` and ``versions.json``."""
    check_paths(cfg)
    runs_dir = _runs_dir(runs_dir)
    digest = inputs_hash(cfg, data_dir)
    tmp, name = _new_partial(runs_dir, time.strftime("%Y%m%d-%H%M%S") + f"-{label or digest[:8]}")
    ctx = RunContext(cfg, tmp, say, verbose, data_dir)
    try:
        ctx.save("config.toml", dumps_toml(cfg))
        ctx.save_json("versions.json", {**versions(config_model(cfg)), "inputs_sha256": digest,
                                        "data_dir": str(data_dir) if data_dir else None,
                                        "trials_dir": cfg["cohort"]["folder"] or None})
        yield ctx
        with interrupt.deferred():
            interrupt.check()
            ctx.out = _rename_final(tmp, runs_dir, name)
    except BaseException:
        with interrupt.deferred():
            shutil.rmtree(tmp, ignore_errors=True)
            if ctx.out != tmp and interrupt.interrupted():
                shutil.rmtree(ctx.out, ignore_errors=True)
        raise


# stages ---------------------------------------------------------------------------------------------
def stage_cohort(ctx: RunContext):
    from humans import build_cohort
    from humans.cohort import process_folder
    from humans.plots import plot_subject_zmp
    from ocp.reward import RewardWeights
    c = ctx.cfg["cohort"]

    def progress(subject, n):
        ctx.say(f"           {subject}: {n} trials processed")

    weights = RewardWeights(c["w_zmp"], c["halve"])
    if c["folder"]:
        ctx.step(f"reading the human trials in {c['folder']}")
        cohort = process_folder(c["folder"], weights=weights, progress=progress, table=c.get("markers") or None)
    else:
        ctx.step(f"building the SYNTHETIC human cohort: 8 participants x {c['trials']} trials as C3D files "
                 f"(seed {c['seed']}), read back")
        cohort = build_cohort(seed=c["seed"], n_trials=c["trials"], weights=weights,
                              progress=progress if ctx.verbose else None)
    for note in cohort.notes:                  # what the readers changed, e.g. a mirrored trial
        ctx.step(f"note: {note}")
    tg = cohort.target
    ctx.save("target_profile.csv", lambda p: np.savetxt(p, np.column_stack([tg.s, tg.mean, tg.std]), delimiter=",",
                                                        header=f"{tg.label}\ns,mean_reward,std_reward", comments="# "))
    ctx.save("subject_profiles.npz", lambda p: np.savez(
        p, s=tg.s, subjects=np.array([sp.subject for sp in cohort.subjects]),
        mean=np.array([sp.mean for sp in cohort.subjects]), std=np.array([sp.std for sp in cohort.subjects])))
    ctx.save("fig3_human_zmp.png", lambda p: plot_subject_zmp(
        p, cohort.subjects[-1], label="SYNTHETIC demonstrations" if "SYNTHETIC" in tg.label else tg.label[:50]))
    ctx.results["cohort"] = {"label": tg.label, "subjects": len(cohort.subjects), "wall_time_s": cohort.wall_time,
                             "notes": list(cohort.notes), "trials": len(cohort.trials)}
    _save_recording_figures(ctx, cohort)
    ctx.step(f"target reward profile from {len(cohort.subjects)} subjects in {cohort.wall_time:.1f} s")
    return cohort


def _save_recording_figures(ctx: RunContext, cohort) -> None:
    """Segmentation of recordings with several rises, and CoP vs ZMP where there were force plates."""
    from humans.plots import plot_cop_vs_zmp, plot_segmentation
    for name, seg in cohort.segmentation.items():
        if len(seg.rises) > 1 or seg.sit_downs:
            ctx.save(f"segmentation_{Path(name).stem}.png", lambda p, seg=seg, name=name: plot_segmentation(
                p, seg, f"{name}: {len(seg.rises)} rise(s) used as trials, {seg.sit_downs} sit-down(s) skipped"))
    if cohort.force_plates:
        fp = list(cohort.force_plates.values())
        ctx.save("fig3_cop_vs_zmp.png", lambda p: plot_cop_vs_zmp(p, fp, label=cohort.label[:40]))
        ctx.results["cohort"]["force_plates"] = {
            c.trial: {"rmse_mm": 1e3 * c.rmse, "rmse_after_seat_off_mm": 1e3 * c.rmse_after_seat_off} for c in fp}


def stage_identify(ctx: RunContext, files: dict | None = None, method: str = "lsq"):
    """:func:`_stage_identify`, identification's compiled functions in the configuration's compile cache
    (``[ocp] cache_dir``; $STANDUP_CACHE_DIR wins), as the OCP's."""
    from hoap3 import identify
    keep = identify.CACHE_DIR
    identify.CACHE_DIR = ctx.cfg["ocp"].get("cache_dir") or None
    try:
        return _stage_identify(ctx, files, method)
    finally:
        identify.CACHE_DIR = keep


def _stage_identify(ctx: RunContext, files: dict | None = None, method: str = "lsq"):
    """The model's parameters: identified from the HOAP-3 runs (``[identification] runs``, default the
    shared recording; ``files``: :func:`hoap3.runs.find_run`'s options naming a single run's files),
    jointly over the runs, starting from and holding what is not fitted at the robot's first parameter
    set for the model, cross-validated (``[identification] cv``), else that set (fatip3: the paper's
    Table I), or the set ``[robot] parameters`` names.  ``method``: ``lsq`` (Ipopt) or ``de`` (the
    paper's DE; its result is then the one used)."""
    from hoap3 import load_robot
    from hoap3.crossval import cross_validate, plot_cv
    from hoap3.identify import Prior, bootstrap, identifiability, identify_de, identify_lsq, plot_fit, rmse
    from hoap3.runs import load_runs
    robot = load_robot()
    model = ctx.model
    sets = robot.parameter_sets(model)
    icfg = ctx.cfg["identification"]
    use = ctx.cfg["robot"]["parameters"]
    ref_name = next(iter(sets)) if use == "identified" else use
    p_ref = robot.model_params(model, ref_name)
    label = "Table I" if ref_name == "table1" else f"robot.toml {model.name}.{ref_name}"
    folders = [Path(r) for r in icfg["runs"]] or ([ctx.data_dir] if ctx.data_dir is not None else [])
    if use != "identified" or not icfg["enabled"] or not folders:
        why = ("configured" if use != "identified" or not icfg["enabled"] else
               f"no HOAP-3 recording at {ctx.data_dir or SHARED_DEFAULT}")
        ctx.step(f"model {model.name}: parameters {label} ({why})")
        ctx.results["identification"] = {"used": ref_name, "reason": why, "model": model.name}
        return p_ref, label
    try:
        prior = Prior.parse(icfg["prior"])
        if prior is not None and prior.reference not in sets:
            raise ValueError(f"prior reference {prior.reference!r}: model {model.name}'s parameter sets "
                             f"(hoap3/robot.toml) are {', '.join(sets)}")
    except ValueError as exc:
        raise InputError(f"[identification] prior = {icfg['prior']!r}: {exc}") from None
    choice = icfg["fit"]
    if choice == "auto":
        choice = "masses" if model.spec.com_offset else "lengths_masses"
    fit = {"all": None, "lengths_masses": ("l", "m"), "masses": ("m",)}[choice]
    ctx.step(f"identifying {model.name}'s " + {"all": "parameters", "lengths_masses": "lengths and masses",
                                               "masses": "masses"}[choice]
             + f" from {len(folders)} run{'s' if len(folders) > 1 else ''} ({', '.join(map(str, folders))}; "
             + ("least squares, Ipopt" if method == "lsq" else "Differential Evolution") + f"; reference {label}"
             + (f"; prior {prior.describe()}" if prior else "") + ")")
    try:
        runs = load_runs(folders, robot=robot, model=model, angles=icfg["angles"], combine=icfg["combine"],
                         window="all" if icfg["whole_run"] else "after_seat_off", **(files or {}))
    except ValueError as exc:
        from hoap3.files import HoapFileError
        if isinstance(exc, HoapFileError):
            raise
        raise InputError(f"identification ([robot] parameters = \"identified\") of model {model.name}: {exc}; "
                         "set [robot] parameters to one of the model's parameter sets, or "
                         "[identification] enabled = false") from None
    for r in runs:                 # how each run's files were chosen, and files named like logs but not read
        for note in r.description.get("file_notes", []):
            ctx.step(f"note: {r.description.get('run')}: {note}")
    kw = dict(model=model, p_ref=p_ref, fit=fit)
    if method == "de":
        ls = identify_de(runs, zmp_mode=icfg["zmp"], seed=ctx.cfg["baseline"]["seed"], **kw)
    else:
        ls = identify_lsq(runs, zmp_mode=icfg["zmp"], prior=prior, **kw)
    info = identifiability(runs, ls.theta, icfg["zmp"], prior=ls.extra.get("prior"), **kw)
    # the bootstrap's refits through the configuration's executor when [compute] names a scheduler or a
    # number of workers (else here: ten small refits do not pay for a pool)
    from .executor import Executor
    auto = not ctx.cfg["compute"]["scheduler"].strip() and not ctx.cfg["compute"]["workers"]
    with (Executor(workers=1) if auto else Executor.from_config(ctx.cfg)) as ex:
        boot = bootstrap(runs, ls.theta, n=icfg["bootstrap"], zmp_mode=icfg["zmp"], prior=prior, map=ex.map, **kw)
    from hoap3.identify import _theta_ref   # the reference set in the fit's order (same total mass)
    theta_ref = _theta_ref(model, p_ref, model.total_mass(p_ref))
    ref = rmse(runs, theta_ref, icfg["zmp"], model=model, p_ref=p_ref)
    ctx.save("fig2_identification_zmp.png", lambda p: plot_fit(
        runs[0], {f"{label}" + (" (paper)" if label == "Table I" else ""): theta_ref,
                  ("least squares" if method == "lsq" else "DE") + " (this tool)": ls.theta},
        p, robot, icfg["zmp"], model=model, p_ref=p_ref))
    cv = None
    if icfg["cv"]:
        cv = cross_validate(runs, method, prior=prior, blocks=icfg["cv_blocks"], model=model, robot=robot, p_ref=p_ref,
                            zmp_mode=icfg["zmp"], fit=fit, reference=ref_name if ref_name in sets else None,
                            de_options={"seed": ctx.cfg["baseline"]["seed"]})
        ctx.save("identification_cv.png", lambda p: plot_cv(cv, p, robot))
        ctx.save("identification_cv.csv", cv.csv())
        ctx.step(f"cross-validation ({cv.kind}, {cv.wall_time:.1f} s): {cv.verdict()}")
    ctx.results["identification"] = {"used": "identified" if ls.success else ref_name, "model": model.name,
                                     "reference": label, "data": runs[0].description if len(runs) == 1 else
                                     [r.description for r in runs],
                                     "runs": [{"run": r.description.get("run"), "files": r.description.get("files"),
                                               "samples": int(r.window.sum()), "seat_off_s": r.seat_off_t}
                                              for r in runs],
                                     "method": method, "prior": prior.describe() if prior else None,
                                     "fit": ls.as_dict(), "names": list(ls.names),   # lsq or DE: "method"
                                     "table1_rmse_mm": ref * 1e3, "reference_rmse_mm": ref * 1e3,
                                     "identifiability": info, "bootstrap": boot,
                                     "cross_validation": cv.as_dict() if cv else None}
    ctx.step(f"identified: ZMP RMSE {ls.rmse * 1e3:.2f} mm ({label}: {ref * 1e3:.2f} mm) in {ls.wall_time:.2f} s")
    ctx.step(f"           {ls.summary()}")
    if not ls.success:
        ctx.step(f"identification failed ({ls.message}); using {label}")
        return p_ref, label
    return np.asarray(ls.p, dtype=float), "identified"


def stage_problem(ctx: RunContext, target, params, cohort=None):
    """The problem OCP and DE are compared on.  With ``[ocp] similarity_weight`` > 0 its objective is the
    reward KL + that weight x :func:`similarity_term` (needs ``cohort``, the humans); with 0 it is the
    reward KL alone, exactly as without the key.  (The DE baseline minimises the reward KL whatever the
    objective.)"""
    from dataclasses import replace
    from ocp.problem import hoap3_problem
    from ocp.reward import RewardWeights
    c = ctx.cfg
    problem = hoap3_problem(target.s, target.mean, params=params, torque=c["robot"]["torque_limits"], model=ctx.model,
                            q_start=np.radians(c["problem"]["q_start_deg"]), q_end=np.radians(c["problem"]["q_end_deg"]),
                            seat_off=c["problem"]["seat_off"], duration=c["problem"]["duration_s"],
                            weights=RewardWeights(c["cohort"]["w_zmp"], c["cohort"]["halve"]),
                            zmp_margin=c["problem"]["zmp_margin_m"], torque_margin=c["problem"]["torque_margin"])
    w = c["ocp"].get("similarity_weight", 0.0)
    if not w > 0:
        return problem
    if cohort is None:
        raise InputError("[ocp] similarity_weight > 0 needs the human demonstrations (the cohort) to track")
    from humans.likeness import human_kinematics
    from ocp.terms import RewardKL
    term = similarity_term(problem, human_kinematics(cohort), w)
    ctx.step(f"objective: reward KL + {w:g} x kinematic similarity to the humans' mean joint profile "
             f"({', '.join(n for n, jw in zip(problem.model.joint_names, term.joint_weights) if jw > 0)})")
    return replace(problem, objective=(RewardKL(), term))


def similarity_term(problem, humans, weight: float, min_excursion_deg: float = 5.0):
    """The kinematic-similarity term: ``ocp.terms.Tracking`` of the humans' mean joint-angle profile
    (``humans.likeness`` Motions, normalised time) mapped to ``problem``'s start and end postures.

    For each robot joint named like a human one (ankle, knee, hip): ref(s) = th_end + k (a(s) - a(1)) with
    k = (th_start - th_end) / (a(0) - a(1)), so the reference starts and ends at the robot's postures and
    has the humans' shape in between; a joint the humans hardly move end to end (|a(0) - a(1)| below
    ``min_excursion_deg``) keeps the humans' excursion unscaled (k = 1) plus the straight line from the
    robot's start to its end.  Other joints (e.g. a lumbar joint) get the straight line and weight 0."""
    from humans.likeness import ANGLES
    from humans.profiles import S_GRID
    from ocp.terms import Tracking
    human_joints = ANGLES[:3]              # ankle, knee, hip: the humans' pendulum's joints (then the trunk)
    model = problem.model
    s = np.asarray(S_GRID, float)          # every Motion's grid
    mean = np.mean([m.angles for m in humans], axis=0)[:, :len(human_joints)]      # (S, 3) relative [rad]
    th0 = np.asarray(model.relative_angles(problem.q_start), float).ravel()
    th1 = np.asarray(model.relative_angles(problem.q_end), float).ravel()
    ref = np.empty((s.size, model.n))
    jw = np.zeros(model.n)
    for i, name in enumerate(model.joint_names):
        line = th1[i] + (1.0 - s) * (th0[i] - th1[i])
        if name not in human_joints:
            ref[:, i] = line
            continue
        a = mean[:, human_joints.index(name)]
        span = a[0] - a[-1]
        if abs(span) >= np.radians(min_excursion_deg):
            ref[:, i] = th1[i] + (th0[i] - th1[i]) / span * (a - a[-1])
        else:
            ref[:, i] = line + (a - a[-1]) - (1.0 - s) * span
        jw[i] = 1.0
    return Tracking(theta_ref=ref, s_ref=s, joint_weights=jw, weight=float(weight), name="similarity")


def ocp_config(cfg: dict, verbose: bool = False, **overrides):
    """The OCPConfig of the configuration's [ocp] section (``overrides``: any OCPConfig field)."""
    from ocp.collocation import ENV_COMPILED, OCPConfig
    o = cfg["ocp"]
    kw = dict(n_intervals=o["n_intervals"], transcription=o["transcription"], free_time=o["free_time"],
              duration_bounds=tuple(o["duration_bounds_s"]), kl_variant=o["kl_variant"],
              regularisation=o["regularisation"], tol=o["tol"], max_iter=o["max_iter"],
              print_level=5 if verbose else 0, workers=o.get("workers", 0),
              compiled=os.environ.get(ENV_COMPILED) or o.get("compiled", "yes"),     # the environment wins, as for cache_dir
              cache_dir=o.get("cache_dir") or None, solver=o.get("solver", "ipopt"),
              coarse_intervals=o.get("coarse_intervals", 0))
    return OCPConfig(**{**kw, **overrides})


def stage_solve(ctx: RunContext, problem):
    from ocp.collocation import StandupOCP
    o = ctx.cfg["ocp"]
    cfg = ocp_config(ctx.cfg, verbose=ctx.verbose)
    ctx.step(f"building the OCP ({o['transcription']}, N = {o['n_intervals']}, model {problem.model.name})")
    ocp = StandupOCP.for_problem(problem, cfg)
    ctx.step(f"built in {ocp.build_time:.2f} s; solving with {ocp._stage_backend() or 'Ipopt'}"
             + ("" if cfg.compiled == "no" else f" (compiled NLP library: {ocp.library_note})")
             + (f" from {o['starts']} starting points" if o["starts"] > 1 else ""))
    res = _solve(ocp, problem, o)
    ctx.step(f"OCP: {res.message}; KL {res.kl:.5f}, {res.nit} iterations, {res.wall_time:.3f} s; worst violation "
             f"between nodes {res.extra['fine_grid_max_violation']:.3g}" + _starts_text(res) + _sequence_text(res)
             + _fallback_text(res))
    return res


def _fallback_text(res) -> str:
    """What solver "auto" did when its riccati solve failed ([ocp] solver = "auto"), for the step line."""
    fb = res.extra.get("fallback")
    if not fb:
        return ""
    what = f"{fb['solver']} failed ({fb['status'].split(' (')[0]}, {fb['wall_time_s']:.3f} s)"
    return f"; solved by Ipopt after {what}" if res.success else f"; Ipopt tried after {what}, and failed too"


def _sequence_text(res) -> str:
    """What mesh sequencing ([ocp] coarse_intervals) did for the answer, for the solve's step line."""
    seq = res.extra.get("sequence")
    if not seq:
        return ""
    if seq.get("fallback"):
        return f"; mesh sequencing fell back to the plain solve ({seq['fallback']})"
    return f"; by mesh sequencing from {seq['intervals']} intervals ({seq['iterations']} of the iterations there)"


def _solve(ocp, problem, o):
    if o["starts"] > 1:
        return ocp.solve_multistart(problem, starts=o["starts"], amplitude_deg=o["start_amplitude_deg"],
                                    seed=o["start_seed"])
    return ocp.solve(problem)


def _starts_text(res) -> str:
    runs = res.extra.get("multistart")
    if not runs:
        return ""
    kls = [r["kl"] for r in runs if r["success"]]
    return (f"; best of {len(runs)} starts ({len(kls)} converged; KL {min(kls):.4f}..{max(kls):.4f}, "
            f"first start {runs[0]['kl']:.4f})") if kls else ""


def stage_baseline(ctx: RunContext, problem, full: bool = False):
    from ocp.baseline import BaselineConfig, solve_baseline
    b = ctx.cfg["baseline"]
    maxiter = b["full_maxiter"] if full else b["maxiter"]
    cfg = BaselineConfig(kp=tuple(b["kp_Nm_per_rad"]), kd=tuple(b["kd_Nms_per_rad"]), feedforward=b["feedforward"],
                         kl_variant=ctx.cfg["ocp"]["kl_variant"], popsize=b["popsize"], maxiter=maxiter,
                         tol=b["tol"], seed=b["seed"])
    ctx.step(f"DE baseline (spline + PD, paper's method): up to {maxiter} generations"
             + ("" if full else " (short budget; --full for the full one)"))

    def progress(gen, r):
        if ctx.verbose or gen % 10 == 0:
            ctx.say(f"           DE generation {gen}: best KL {r.fun:.5f}")

    res = solve_baseline(problem, cfg, progress=progress)
    ctx.step(f"DE: {res.message}; KL {res.kl:.5f}, {res.nit} generations, {res.nfev} evaluations, "
             f"{res.wall_time:.1f} s")
    return res


def stage_compare(ctx: RunContext, problem, target, results, subjects=None):
    from ocp.plots import plot_angles, plot_rewards, plot_snapshots, plot_torques, plot_zmp
    rows = []
    for r in results:
        rows.append({"method": r.method, "kl": r.kl, "max_violation": r.max_violation,
                     "fine_grid_max_violation": r.extra.get("fine_grid_max_violation", r.max_violation),
                     "success": r.success, "wall_time_s": r.wall_time, "iterations": r.nit, "evaluations": r.nfev})
    header = "method,kl,max_violation,fine_grid_max_violation,success,wall_time_s,iterations,evaluations"
    ctx.save("comparison.csv", header + "\n" + "\n".join(
        ",".join(str(row[k]) for k in header.split(",")) for row in rows) + "\n")
    ctx.results["comparison"] = rows
    for name, fn in (("fig5_rewards.png", lambda p: plot_rewards(p, target, results, subjects)),
                     ("fig2_zmp.png", lambda p: plot_zmp(p, problem, results)),
                     ("fig4_torques.png", lambda p: plot_torques(p, problem, results)),
                     ("joint_angles.png", lambda p: plot_angles(p, problem, results)),
                     ("fig6_snapshots.png", lambda p: plot_snapshots(p, problem, results[0]))):
        ctx.save(name, fn)
    for r in results:
        ctx.save(f"trajectory_{r.method}.npz", lambda p, r=r: np.savez(
            p, t=r.t, q=r.q, qd=r.qd, qdd=r.qdd, u=r.u, zmp=r.zmp, s=r.s, reward=r.reward))
    return rows


def stage_likeness(ctx: RunContext, cohort, results, deployed=None):
    """How human each plan's motion is (``humans.likeness``): the compared plans (``results``) and the
    ``deployed`` one (skipped when it is one of them) against the cohort's rises.  A chair-model plan's
    seat-off is where its seat force first vanishes; the others' by the likeness rule.  Into
    results.json "likeness" and likeness.png."""
    from humans.likeness import human_kinematics, likeness, plan_kinematics, plot_likeness, seat_off_from_seat_force
    humans = human_kinematics(cohort)
    plans = list(results) + ([deployed] if deployed is not None and all(deployed is not r for r in results) else [])
    model = ctx.model
    out, lks = {}, {}
    for r in plans:
        seat_t, source = None, "rule: the trunk's largest lean before the hip is half way up"
        sf = r.extra.get("seat_force")
        if sf is not None:
            seat_t = seat_off_from_seat_force(r.t, sf, tol=SEAT_FORCE_ZERO_N)
            source = ("seat force" if seat_t is not None else
                      f"rule (the seat force never falls below {SEAT_FORCE_ZERO_N} N)")
        lk = likeness(plan_kinematics(r.t, r.q, model, seat_off_t=seat_t), humans)
        lks[r.method] = lk
        out[r.method] = {**lk.as_dict(), "seat_off_source": source,
                         "trunk_min_deg": float(np.degrees(np.min(np.asarray(r.q)[:, -1]))),
                         "trunk_max_deg": float(np.degrees(np.max(np.asarray(r.q)[:, -1])))}
    trunk = np.degrees([m.angles[:, 3] for m in humans])
    ctx.results["likeness"] = {"humans": {
        "trials": len(humans), "trunk_lean_at_seat_off_deg": out[plans[0].method]["human_trunk_lean_at_seat_off_deg"],
        "seat_off_fraction": out[plans[0].method]["human_seat_off_fraction"],
        "trunk_min_deg": float(trunk.min(axis=1).mean()), "trunk_max_deg": float(trunk.max(axis=1).mean())},
        "plans": out, "similarity_weight": float(ctx.cfg["ocp"].get("similarity_weight", 0.0))}
    ctx.save("likeness.png", lambda p: plot_likeness(p, lks))
    for name, d in out.items():
        ctx.step(f"likeness, {name}: trunk {d['trunk_lean_at_seat_off_deg']:+.0f} deg at seat-off "
                 f"{d['seat_off_fraction']:.2f} (humans {d['human_trunk_lean_at_seat_off_deg'][0]:+.0f} deg at "
                 f"{d['human_seat_off_fraction'][0]:.2f}), trunk min {d['trunk_min_deg']:+.0f} deg, RMSE vs humans "
                 + ", ".join(f"{k} {v:.0f}" for k, v in d["rmse_deg"].items()) + " deg")
    return out


SEAT_FORCE_ZERO_N = 1e-3    # a chair-model plan's seat force below this is "off the seat" (Ipopt's bound slack)


def stage_deploy_plan(ctx: RunContext, problem, comparison_res):
    """The plan to deploy: the OCP with the chair model and the deployment ZMP margin, or the
    compared (chair-less) OCP itself when [deploy] chair_model = false."""
    from dataclasses import replace
    from ocp.collocation import StandupOCP
    dep = ctx.cfg["deploy"]
    if not dep["chair_model"]:
        return problem, comparison_res
    o = ctx.cfg["ocp"]
    cfg = ocp_config(ctx.cfg, verbose=ctx.verbose, chair=True)
    prob = replace(problem, zmp_margin=dep["zmp_margin_m"])
    ctx.deploy_ocp = StandupOCP.for_problem(prob, cfg)
    res = _solve(ctx.deploy_ocp, prob, o)
    res.method = "ocp_chair_" + o["transcription"]
    ctx.step(f"deployable plan (OCP with the chair model, ZMP margin {dep['zmp_margin_m'] * 1e3:.0f} mm): "
             f"{res.message}; KL {res.kl:.5f}, {res.wall_time:.3f} s" + _starts_text(res))
    ctx.save(f"trajectory_{res.method}.npz", lambda p: np.savez(
        p, t=res.t, q=res.q, qd=res.qd, qdd=res.qdd, u=res.u, zmp=res.zmp, s=res.s, reward=res.reward,
        seat_force=res.extra.get("seat_force")))
    return prob, res


def _sampled(res):
    from ocp.collocation import interpolate_solution
    if not res.method.startswith("ocp"):
        return res.t, res.q, res.qd, res.qdd
    t = np.arange(0.0, res.duration + 1e-9, 0.001)
    method = res.method.replace("ocp_chair_", "").replace("ocp_", "")
    return (t, *interpolate_solution(res.t, res.q, res.qd, res.qdd, method, t))


def stage_mujoco(ctx: RunContext, problem, deployed, baseline=None):
    """The physics-engine check: the C controller plays the deployed plan (and the DE baseline's
    trajectory) on the MuJoCo robot with feet, sole-plate FSRs and a chair (sim/)."""
    c = ctx.cfg["mujoco"]
    try:
        import mujoco  # noqa: F401
    except ImportError:
        ctx.results["mujoco"] = {"skipped": "the optional package mujoco is not installed (pip install -e '.[sim]')"}
        ctx.step("MuJoCo check skipped: the optional package mujoco is not installed (pip install -e '.[sim]')")
        return None
    from sim.closed_loop import measured_rewards, simulate_standup
    from sim.plots import plot_sim, plot_sim_rewards
    out = {}
    curves = []
    plays = [("deployed", problem, deployed)]
    if baseline is not None and c["baseline"]:
        plays.append(("baseline", ctx.problem_compared, baseline))
    for key, prob, res in plays:
        t, q, qd, qdd = _sampled(res)
        sim = simulate_standup(t, q, qd, qdd, prob.params, prob.u_max, prob.support, prob.seat_off * res.duration,
                               delay_cycles=c["delay_cycles"], seed=c["seed"], model=prob.model)
        mr = measured_rewards(sim, prob, res.duration)
        label = "deployed OCP plan" if key == "deployed" else "DE baseline"
        ctx.save(f"mujoco_{key}.png", lambda p: plot_sim(p, sim, res.t, res.zmp, prob.support, prob.u_max,
                                                        prob.seat_off * res.duration, title=f"MuJoCo: {label}"))
        curves += [(f"{label}: plan, KL {res.kl:.4f}", res.s, res.reward, "--"),
                   (f"{label}: in MuJoCo, " + (f"KL {mr['kl_model']:.4f}" if mr["complete"] else
                                                f"fell at {sim.t[-1]:.2f} s (partial)"), mr["s"], mr["model"], "-")]
        out[key] = {"method": res.method, **sim.summary, "reward_kl_plan": res.kl,
                    "reward_kl_measured_model": mr["kl_model"], "reward_kl_measured_sensors": mr["kl_sensors"]}
        sm = sim.summary
        ctx.step(f"MuJoCo, {label}: {'STOOD UP' if sm['stood_up'] else 'FAILED (' + sm['why_not'] + ')'}; "
                 f"final error {sm['final_error_deg']:.2f} deg, foot lift {sm['foot_lift_mm']:.2f} mm, tip "
                 f"{sm['foot_tip_deg']:.2f} deg, reward KL "
                 + (f"{mr['kl_model']:.4f}" if mr["complete"] else "n/a (fell)") + f" (plan {res.kl:.4f})")
    ctx.save("mujoco_rewards.png", lambda p: plot_sim_rewards(p, ctx.target, curves))
    ctx.results["mujoco"] = out
    if c["robustness"]:
        out["robustness"] = _mujoco_robustness(ctx, problem, deployed)
    return out


def _mujoco_robustness(ctx: RunContext, problem, res):
    """A short robustness check of the deployed plan (``standup robustness`` has the Monte Carlo): the
    simulated robot off the model, slower commands, noisier sensors, and a chair of another height
    with the plan re-solved from the seated posture the encoders measure (sim/robustness.py
    :func:`check_cases`), run through the configuration's executor ([compute])."""
    from sim.robustness import ReplanSpec, RunItem, StudyPlan, check_cases, run_items
    from .executor import Executor
    c = ctx.cfg["mujoco"]
    t, q, qd, qdd = _sampled(res)
    ocp = ctx.deploy_ocp
    replan = ReplanSpec(problem, ocp.config) if ocp is not None else None
    plan = StudyPlan.from_plan(t, q, qd, qdd, problem, delay_cycles=c["delay_cycles"], replan=replan,
                               duration=res.duration)
    if replan is not None:
        replan.prime(ocp)              # a serial run re-plans on the deploy OCP already built
    cases = check_cases(replan=ocp is not None)
    # eight ~0.3 s runs: a process pool's start costs more than it saves (docs/scale.md), so serial
    # unless [compute] names a scheduler or a number of workers
    auto = not ctx.cfg["compute"]["scheduler"].strip() and not ctx.cfg["compute"]["workers"]
    with (Executor(workers=1) if auto else Executor.from_config(ctx.cfg)) as ex:
        out = run_items(plan, [RunItem(i, p, c["seed"]) for i, p in enumerate(cases)], ex)
    rows = {r["perturbation"]: {k: r[k] for k in ("stood_up", "why_not", "final_error_deg", "foot_tip_deg",
                                                   "torque_peak_Nm")} for r in out}
    ok = sum(r["stood_up"] for r in rows.values())
    ctx.step(f"MuJoCo robustness of the deployed plan: stood up in {ok} of {len(rows)} perturbed cases "
             f"({ex.describe()})" + "".join(f"; {n}: {r['why_not']}" for n, r in rows.items() if not r["stood_up"]))
    return rows


def stage_export(ctx: RunContext, res, config_key="export"):
    from hoap3.controller import write_trajectory_blob
    from hoap3.export import ExportError, export_sequence
    e = ctx.cfg[config_key]
    t, q, qd, qdd = _sampled(res)
    model = ctx.model
    path = export_sequence(ctx.out / "standup_sequence.csv", t, q, period_ms=e["line_period_ms"],
                           max_step_deg=e["max_step_deg"], range_tolerance_deg=e["range_tolerance_deg"], model=model)
    ctx.files["standup_sequence.csv"] = path
    try:
        ctx.save("standup_trajectory.bin", lambda p: write_trajectory_blob(p, t, q, qd, qdd, model=model))
    except ValueError as exc:           # the controller refuses the plan (too long, not finite)
        raise ExportError(f"controller blob: {exc}") from None
    ctx.step(f"exported the OCP trajectory: HOAP-3 sequence file ({e['line_period_ms']} ms per line) and the "
             "controller's 1 kHz trajectory blob")
    return path


def stage_sil(ctx: RunContext, problem, res):
    """Software in the loop: the compiled controller drives the simulated pendulum (hoap3/sil.py)."""
    from hoap3.export import template_sequence
    from hoap3.sil import run_sil, plot_sil
    c = ctx.cfg["sil"]
    t, q, qd, qdd = _sampled(res)
    ctx.step("software in the loop: the C controller drives the simulated robot (1 kHz, servo model, "
             f"{c['delay_cycles']} cycle delay, sensor noise)")
    sil = run_sil(t, q, qd, qdd, problem.params, problem.u_max, problem.support, problem.seat_off * res.duration,
                  template_sequence().joints[0], kp=tuple(c["servo_kp_Nm_per_rad"]),
                  kd=tuple(c["servo_kd_Nms_per_rad"]), delay_cycles=c["delay_cycles"], seed=c["seed"],
                  model=problem.model)
    summary = sil.summary(problem)
    ctx.results["sil"] = summary
    ctx.save("sil.png", lambda p: plot_sil(p, sil, problem))
    ctx.step(f"SIL: {'stood up' if summary['success'] else 'FAILED'}; final posture error "
             f"{summary['final_error_deg']:.2f} deg, tracking RMS {summary['tracking_rms_deg']:.2f} deg, torque peaks "
             f"{', '.join(f'{v:.2f}' for v in summary['torque_peak_Nm'])} N m, faults: {summary['fault']}")
    return sil


def _check(ctx: RunContext, name: str, passed: bool, detail: str) -> bool:
    """Record the verdict of one check in ``results["checks"]`` (a failed check exits 1, the run folder
    is still written: it is the result)."""
    ctx.results.setdefault("checks", {})[name] = {"passed": bool(passed), "detail": detail}
    if not passed:
        ctx.step(f"CHECK FAILED: {name}: {detail}")
    return bool(passed)


def failed_checks(results: dict) -> list[str]:
    """``name: detail`` of every failed check recorded in a run's results."""
    return [f"{k}: {v['detail']}" for k, v in results.get("checks", {}).items() if not v["passed"]]


def export_checked(ctx: RunContext, res) -> bool:
    """:func:`stage_export`, its refusal (the plan breaks a limit of the robot) recorded as a failed check."""
    from hoap3.export import ExportError
    try:
        stage_export(ctx, res)
    except ExportError as exc:
        return _check(ctx, "export", False, f"the plan cannot be sent to the robot: {exc}")
    return _check(ctx, "export", True, "sequence file and controller blob written")


def run_main_job(cfg: dict, runs_dir: Path, say=print, verbose=False, data_dir=None, full_baseline=False) -> Path:
    """Everything, into ``runs_dir/<time>-<inputs hash>``; returns that folder.  The verdicts of its
    checks (OCP, deployed plan, export, SIL, MuJoCo) are in ``results.json`` "checks"
    (:func:`failed_checks`)."""
    from .report import write_animation, write_report
    data_dir = Path(data_dir) if data_dir else (SHARED_DEFAULT if SHARED_DEFAULT.is_dir() else None)
    if data_dir is not None and not data_dir.is_dir():
        raise InputError(f"--data {data_dir}: " + ("not a folder" if data_dir.exists() else "no such data folder"))
    with run_folder(cfg, runs_dir, None, say, verbose, data_dir) as ctx:
        cohort = stage_cohort(ctx)
        params, source = stage_identify(ctx)
        problem = stage_problem(ctx, cohort.target, params, cohort)
        ocp_res = stage_solve(ctx, problem)
        _check(ctx, "ocp", ocp_res.success, f"the compared OCP: {ocp_res.message}")
        results = [ocp_res]
        if cfg["baseline"]["enabled"]:
            results.append(stage_baseline(ctx, problem, full=full_baseline))
        stage_compare(ctx, problem, cohort.target, results, cohort.subjects)
        ctx.problem_compared, ctx.target = problem, cohort.target
        dep_problem, dep_res = stage_deploy_plan(ctx, problem, ocp_res)
        ctx.results["deployed"] = {"method": dep_res.method, "kl": dep_res.kl, "success": dep_res.success,
                                   "message": dep_res.message, "zmp_margin_m": dep_problem.zmp_margin,
                                   "wall_time_s": dep_res.wall_time}
        stage_likeness(ctx, cohort, results, dep_res)
        if _check(ctx, "deployed plan", dep_res.success, f"{dep_res.method}: {dep_res.message}"):
            export_checked(ctx, dep_res)
            if cfg["sil"]["enabled"]:
                stage_sil(ctx, dep_problem, dep_res)
                sm = ctx.results["sil"]
                _check(ctx, "sil", sm["success"], f"final posture error {sm['final_error_deg']:.2f} deg, faults: "
                       f"{sm['fault']}, ZMP inside the sole: {sm['zmp_inside_sole']}, torques within the limits: "
                       f"{sm['torques_within_limits']}")
            if cfg["mujoco"]["enabled"]:
                mj = stage_mujoco(ctx, dep_problem, dep_res, results[1] if len(results) > 1 else None)
                if mj is not None:
                    d = mj["deployed"]
                    _check(ctx, "mujoco", d["stood_up"], "the deployed plan " + (
                        "stood up" if d["stood_up"] else f"did not stand up: {d['why_not']}"))
        else:
            ctx.step(f"the deployable plan failed ({dep_res.message}): nothing exported")
        ctx.results["model"] = problem.model.describe()
        ctx.results["problem"] = {"model": problem.model.name, "parameters_source": source,
                                  "params": problem.params, "param_names": problem.model.param_names,
                                  "u_max": problem.u_max,
                                  "support": problem.support, "seat_off": problem.seat_off,
                                  "duration_s": problem.duration, "q_start_deg": np.degrees(problem.q_start),
                                  "q_end_deg": np.degrees(problem.q_end)}
        ctx.results["ocp"] = {k: v for k, v in ocp_res.summary().items()}
        ctx.results["ocp"].update({k: v for k, v in ocp_res.extra.items() if k != "w"})
        if len(results) > 1:
            ctx.results["baseline"] = results[1].summary()
        ctx.save_json("results.json", ctx.results)
        ctx.save("animation.gif", lambda p: write_animation(p, problem, ocp_res))
        write_report(ctx)
    final = ctx.out
    ctx.say(f"[{time.perf_counter() - ctx.t0:6.1f} s] done: {final}")
    for key in ("report.html", "results.json", "comparison.csv", "standup_sequence.csv"):
        if key in ctx.files:
            ctx.say(f"           {key}: {final / key}")
    return final
