"""The robustness Monte Carlo of a plan in MuJoCo: perturbations of the simulated robot drawn per run,
every run through one executor (:mod:`standup.executor`: serial, local processes or a Dask cluster),
success rates with confidence intervals (Wilson or Clopper-Pearson, ``scipy.stats``), a table, a JSON
and a figure.

A :class:`Perturbation` is a set of ranges (a factor on the masses, on the lengths, the command delay,
the sensor noise, the chair's height, the feet's mass); each run draws its values uniformly from them
with its own seed (:class:`RunItem`), so a study gives the same rows on any executor and in any order.
A range whose ends are equal is a fixed perturbation (the main job's eight cases, :func:`check_cases`).
The controller and the plan keep the nominal model; only the simulated robot differs.  A chair of
another height is re-planned (when the perturbation says so) from the seated posture the encoders
measure: the worker rebuilds the OCP from :class:`ReplanSpec` (a problem and an OCP configuration:
plain data) once per process.

    plan = StudyPlan.from_plan(t, q, qd, qdd, problem, replan=ReplanSpec(problem, ocp_config))
    study = run_study(plan, monte_carlo_perturbations(), runs=1000, executor=Executor(workers=2))
    write_study(out_dir, study)        # robustness.csv, robustness.json, robustness.png
"""
from __future__ import annotations

import math
import re
import time
from dataclasses import dataclass, field

import numpy as np

__all__ = ["Perturbation", "ReplanSpec", "StudyPlan", "RunItem", "Study", "run_one", "run_items", "run_study",
           "study_items", "run_seed", "success_rates", "check_cases", "monte_carlo_perturbations", "write_study",
           "plot_study", "INTERVALS"]

#: the confidence intervals of a success rate: name -> scipy.stats.binomtest(...).proportion_ci method
INTERVALS = {"wilson": "wilson", "clopper-pearson": "exact"}
#: what a row keeps of a run's summary (sim.closed_loop.simulate_standup)
ROW_KEYS = ("stood_up", "why_not", "fell", "final_error_deg", "foot_lift_mm", "foot_tip_deg", "faults",
            "torque_peak_Nm", "tracking_rms_deg", "seat_off_s")


def _range(name, value, kind=float, positive=False):
    if value is None:
        return None
    try:
        lo, hi = (kind(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"perturbation {name}: expected (low, high), got {value!r}") from None
    if kind is int and any(float(v) != int(v) for v in value):
        raise ValueError(f"perturbation {name} = {value!r}: whole numbers")
    if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
        raise ValueError(f"perturbation {name} = {value!r}: finite, low <= high")
    if positive and not lo > 0:
        raise ValueError(f"perturbation {name} = {value!r}: must be > 0")
    return (lo, hi)


@dataclass(frozen=True)
class Perturbation:
    """Ranges each run draws from (uniformly; integers inclusive); ``None``: the simulation's default.

    mass, length : factor on every link's mass (and inertia) / length (and COM offsets)
        (:meth:`derive.Model.scaled`); ``per_link``: one factor drawn per link (else one for all)
    delay_cycles : command delay [1 ms periods] (None: the plan's)
    encoder_noise : [counts], fsr_noise : [raw units] (None: the simulation's defaults)
    chair_cm : the seat higher (+) or lower than planned [cm]; ``replan``: re-solve the OCP from the
        seated posture the encoders measure (needs the plan's :class:`ReplanSpec`)
    foot_mass_kg : both feet lumped (None: robot.toml's)
    """
    name: str
    mass: tuple = (1.0, 1.0)
    length: tuple = (1.0, 1.0)
    per_link: bool = False
    delay_cycles: tuple | None = None
    encoder_noise: tuple | None = None
    fsr_noise: tuple | None = None
    chair_cm: tuple = (0.0, 0.0)
    replan: bool = False
    foot_mass_kg: tuple | None = None

    def __post_init__(self):
        if not (isinstance(self.name, str) and self.name.strip()):
            raise ValueError(f"perturbation name {self.name!r}: a non-empty text")
        for key, kind, positive in (("mass", float, True), ("length", float, True), ("delay_cycles", int, True),
                                    ("encoder_noise", int, False), ("fsr_noise", float, False),
                                    ("chair_cm", float, False), ("foot_mass_kg", float, True)):
            r = _range(f"{self.name!r} {key}", getattr(self, key), kind, positive)
            if r is not None and key in ("encoder_noise", "fsr_noise") and not r[0] >= 0:
                raise ValueError(f"perturbation {self.name!r} {key} = {getattr(self, key)!r}: must be >= 0")
            object.__setattr__(self, key, r)

    def sample(self, rng, n_links: int) -> dict:
        """One run's values: {"mass": (N,) factors, "length": (N,), "delay_cycles", "encoder_noise",
        "fsr_noise", "chair_cm", "foot_mass_kg"} (None where the default applies)."""
        def uni(r, size=None):
            return rng.uniform(r[0], r[1], size) if r[1] > r[0] else (np.full(size, r[0]) if size else r[0])

        def ints(r):
            return None if r is None else int(rng.integers(r[0], r[1] + 1)) if r[1] > r[0] else int(r[0])
        k = n_links if self.per_link else None
        mass, length = uni(self.mass, k), uni(self.length, k)
        return {"mass": np.broadcast_to(mass, (n_links,)).astype(float).tolist(),
                "length": np.broadcast_to(length, (n_links,)).astype(float).tolist(),
                "delay_cycles": ints(self.delay_cycles), "encoder_noise": ints(self.encoder_noise),
                "fsr_noise": None if self.fsr_noise is None else float(uni(self.fsr_noise)),
                "chair_cm": float(uni(self.chair_cm)),
                "foot_mass_kg": None if self.foot_mass_kg is None else float(uni(self.foot_mass_kg))}


@dataclass(frozen=True)
class ReplanSpec:
    """What a worker needs to re-solve the plan from a measured seated posture: the problem (plain
    data; its model re-loaded on the worker by name and root, :func:`standup.executor.worker_problem`),
    the OCP configuration and, for a fixed-time re-plan, the duration [s]."""
    problem: object
    config: object
    duration: float | None = None

    def _key(self, problem):
        import pickle
        return ("replan-ocp", pickle.dumps((self.config, problem.model.name, str(problem.model.root),
                                            problem.objective, problem.constraints)))

    def ocp(self):
        """The OCP of this spec, built once per worker process."""
        from ocp.collocation import StandupOCP
        from standup.executor import worker_cache, worker_problem
        problem = worker_problem(self.problem)
        return problem, worker_cache(self._key(problem), lambda: StandupOCP.for_problem(problem, self.config))

    def prime(self, ocp) -> None:
        """Use ``ocp`` (built in this process for this spec's problem and configuration) for the re-plans
        run in this process (a serial executor), instead of building another."""
        from standup.executor import worker_cache
        worker_cache(self._key(self.problem), lambda: ocp)

    def replanner(self, dt: float = 0.001):
        """``f(q_seated) -> (t, q, qd, qdd)`` at ``dt`` (:func:`sim.closed_loop.simulate_standup`'s
        ``replan``); a re-plan that fails raises ValueError (the run counts as not standing up)."""
        from ocp.collocation import interpolate_solution
        problem, ocp = self.ocp()

        def replan(q_seated):
            kw = {"q_start": np.asarray(q_seated, float)}
            if self.duration is not None:
                kw["duration"] = self.duration
            res = ocp.solve(problem.with_(**kw), verify=False)
            if not res.success:
                raise ValueError(f"re-plan from the measured seated posture failed: {res.message}")
            t = np.arange(0.0, res.duration + 1e-9, dt)
            return (t, *interpolate_solution(res.t, res.q, res.qd, res.qdd, self.config.transcription, t))
        return replan


@dataclass(frozen=True)
class StudyPlan:
    """What every run of a study shares (sent once per chunk of runs): the plan at 1 kHz (absolute
    angles, the model's joints), the controller's model parameters, torque limits, sole, seat-off time,
    the model by name, root and hash, the nominal command delay and sensor seed-independent settings,
    and how to re-plan (None: perturbations that re-plan are refused)."""
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    params: np.ndarray
    u_max: np.ndarray
    support: tuple
    seat_off_s: float
    model_name: str
    model_root: str
    model_hash: str
    delay_cycles: int = 1
    replan: ReplanSpec | None = None
    settle_s: float = 0.5

    @classmethod
    def from_plan(cls, t, q, qd, qdd, problem, delay_cycles: int = 1, replan: ReplanSpec | None = None,
                  settle_s: float = 0.5, duration: float | None = None) -> "StudyPlan":
        """A plan sampled at 1 kHz and its problem (params, u_max, support, seat_off x duration, model)."""
        duration = float(t[-1]) if duration is None else duration
        m = problem.model
        return cls(*(np.asarray(a, float) for a in (t, q, qd, qdd)), np.asarray(problem.params, float),
                   np.asarray(problem.u_max, float), tuple(map(float, problem.support)),
                   float(problem.seat_off * duration), m.name, str(m.root), m.hash, int(delay_cycles), replan,
                   float(settle_s))

    def model(self):
        from derive import Model
        model = Model.load(self.model_name, self.model_root)
        if model.hash != self.model_hash:
            raise ValueError(f"model {self.model_name!r}: this worker's generated code in {model.root} has hash "
                             f"{model.hash[:16]}, the plan was made with {self.model_hash[:16]}: install the same "
                             "version of the project on every worker")
        return model


@dataclass(frozen=True)
class RunItem:
    """One run: its index in the study, its perturbation and its seed (sensor noise and the draw)."""
    index: int
    perturbation: Perturbation
    seed: int


def run_seed(seed: int, index: int) -> int:
    """The seed of run ``index`` of a study seeded ``seed`` (independent streams, any order)."""
    return int(np.random.SeedSequence([int(seed), int(index)]).generate_state(1)[0])


def _plant(model, params, mass, length):
    """The simulated robot's parameters: :meth:`derive.Model.scaled` link by link (one factor per link)."""
    p = np.asarray(params, float)
    if len(set(mass)) == 1 and len(set(length)) == 1:
        return model.scaled(p, mass=mass[0], length=length[0])
    out = p.copy()
    for i in range(model.n):
        # the entries of link i are those that scaling link i's factors alone changes
        one = model.scaled(p, mass=mass[i], length=length[i])
        mine = [k for k, name in enumerate(model.param_names) if name.rsplit("_", 1)[-1] == str(i + 1)]
        out[mine] = one[mine]
    return out


def run_one(plan: StudyPlan, item: RunItem) -> dict:
    """One perturbed stand-up in MuJoCo: a row (the perturbation's name, the run's index, seed and draw,
    :data:`ROW_KEYS` of its summary, ``error`` when the run could not be simulated, its ``wall_s`` and
    ``cpu_s``: the only fields that differ between executors)."""
    from sim.closed_loop import simulate_standup
    t0, c0 = time.perf_counter(), time.process_time()
    pert = item.perturbation
    model = plan.model()
    draw = pert.sample(np.random.default_rng([item.seed, 1]), model.n)
    kw = {"seed": item.seed, "model": model, "settle_s": plan.settle_s,
          "delay_cycles": draw["delay_cycles"] or plan.delay_cycles, "chair_offset": draw["chair_cm"] / 100}
    if draw["mass"] != [1.0] * model.n or draw["length"] != [1.0] * model.n:
        kw["plant_params"] = _plant(model, plan.params, draw["mass"], draw["length"])
    for key in ("encoder_noise", "fsr_noise", "foot_mass_kg"):
        if draw[key] is not None:
            kw[key.replace("_kg", "")] = draw[key]
    row = {"index": item.index, "perturbation": pert.name, "seed": item.seed, "draw": draw}
    try:
        if pert.replan:
            if plan.replan is None:
                raise ValueError(f"perturbation {pert.name!r} re-plans, but the study's plan has no ReplanSpec")
            kw["replan"] = plan.replan.replanner()
        sm = simulate_standup(plan.t, plan.q, plan.qd, plan.qdd, plan.params, plan.u_max, plan.support,
                              plan.seat_off_s, **kw).summary
        row.update({k: sm[k] for k in ROW_KEYS})
        row["error"] = None
    except ValueError as exc:            # refused (the hip cannot reach the seat) or the re-plan failed
        row.update({k: None for k in ROW_KEYS})
        row.update({"stood_up": False, "why_not": str(exc), "error": str(exc)})
    row["wall_s"], row["cpu_s"] = time.perf_counter() - t0, time.process_time() - c0
    return row


def study_items(perturbations, runs: int, seed: int = 0) -> list[RunItem]:
    """``runs`` runs in total, spread over the perturbations in turn (run i: perturbation i mod P)."""
    perturbations = list(perturbations)
    if not perturbations:
        raise ValueError("a robustness study needs at least one perturbation")
    names = [p.name for p in perturbations]
    if len(set(names)) != len(names):
        raise ValueError(f"perturbation names must differ: {names}")
    if not (isinstance(runs, int) and runs >= 1):
        raise ValueError(f"runs = {runs!r}: an integer >= 1")
    return [RunItem(i, perturbations[i % len(perturbations)], run_seed(seed, i)) for i in range(runs)]


def run_items(plan: StudyPlan, items, executor=None, progress=None) -> list[dict]:
    """The rows of ``items`` in order, through ``executor`` (default: serial in this process)."""
    if executor is None:
        from standup.executor import Executor
        with Executor(workers=1) as ex:
            return ex.map(run_one, items, common=plan, progress=progress)
    return executor.map(run_one, items, common=plan, progress=progress)


@dataclass
class Study:
    """A finished study: its rows (one per run, in run order), the success rates per perturbation, and
    how it ran (executor, wall time)."""
    rows: list
    rates: list
    confidence: float
    interval: str
    seed: int
    executor: str = ""
    wall_s: float = 0.0
    perturbations: list = field(default_factory=list)

    def to_json(self) -> dict:
        from dataclasses import asdict
        return {"runs": len(self.rows), "seed": self.seed, "confidence": self.confidence, "interval": self.interval,
                "executor": self.executor, "wall_s": self.wall_s,
                "run_wall_s_median": float(np.median([r["wall_s"] for r in self.rows])) if self.rows else None,
                "run_cpu_s_total": float(sum(r["cpu_s"] for r in self.rows)),
                "perturbations": [asdict(p) for p in self.perturbations], "rates": self.rates, "rows": self.rows}


def run_study(plan: StudyPlan, perturbations, runs: int, seed: int = 0, executor=None, confidence: float = 0.95,
              interval: str = "wilson", progress=None) -> Study:
    """``runs`` perturbed stand-ups (:func:`study_items`) and their success rates (:func:`success_rates`)."""
    perturbations = list(perturbations)
    items = study_items(perturbations, runs, seed)
    if interval not in INTERVALS:
        raise ValueError(f"interval {interval!r}: one of {', '.join(INTERVALS)}")
    if not (0 < confidence < 1):
        raise ValueError(f"confidence = {confidence!r}: in (0, 1)")
    t0 = time.perf_counter()
    rows = run_items(plan, items, executor, progress)
    wall = time.perf_counter() - t0
    return Study(rows, success_rates(rows, confidence, interval), confidence, interval, seed,
                 executor.describe(len(items)) if executor is not None else "serial (this process)", wall, perturbations)


def success_rates(rows, confidence: float = 0.95, interval: str = "wilson") -> list[dict]:
    """Per perturbation (in the order they first appear): runs, stood_up, rate, ci_low, ci_high (the
    ``interval`` at ``confidence``: "wilson" or "clopper-pearson", :func:`scipy.stats.binomtest`), and
    the failures by their reasons (``why_not`` with its numbers as ``#``)."""
    from scipy.stats import binomtest
    if interval not in INTERVALS:
        raise ValueError(f"interval {interval!r}: one of {', '.join(INTERVALS)}")
    groups: dict = {}
    for r in rows:
        groups.setdefault(r["perturbation"], []).append(r)
    out = []
    for name, rs in groups.items():
        n, k = len(rs), sum(bool(r["stood_up"]) for r in rs)
        ci = binomtest(k, n).proportion_ci(confidence_level=confidence, method=INTERVALS[interval])
        why: dict = {}
        for r in rs:
            if not r["stood_up"]:
                reason = re.sub(r"[-+]?\d+(\.\d+)?", "#", (r["why_not"] or "?").strip())   # numbers vary per run
                why[reason] = why.get(reason, 0) + 1
        out.append({"perturbation": name, "runs": n, "stood_up": k, "rate": k / n, "ci_low": float(ci.low),
                    "ci_high": float(ci.high), "failures": dict(sorted(why.items(), key=lambda kv: -kv[1]))})
    return out


# the perturbation sets ------------------------------------------------------------------------------
def check_cases(replan: bool = True) -> list[Perturbation]:
    """The main job's short check (fixed perturbations): masses and lengths +-10 % (all links), five
    cycles of command delay, sensor noise x5, and (``replan``) the chair +-1 cm, re-planned."""
    cases = [Perturbation("all masses +10 %", mass=(1.1, 1.1)), Perturbation("all masses -10 %", mass=(0.9, 0.9)),
             Perturbation("all lengths +10 %", length=(1.1, 1.1)),
             Perturbation("all lengths -10 %", length=(0.9, 0.9)),
             Perturbation("command delay 5 cycles", delay_cycles=(5, 5)),
             Perturbation("sensor noise x5", encoder_noise=(5, 5), fsr_noise=(5.0, 5.0))]
    if replan:
        cases += [Perturbation("chair +1 cm, re-planned", chair_cm=(1.0, 1.0), replan=True),
                  Perturbation("chair -1 cm, re-planned", chair_cm=(-1.0, -1.0), replan=True)]
    return cases


def monte_carlo_perturbations(replan: bool = True) -> list[Perturbation]:
    """The Monte Carlo's perturbations, each drawn per run: sensor noise only; masses, lengths and both
    +-10 % per link; command delay 1-5 cycles; sensor noise x1-x5; the chair +-1 cm with the nominal plan
    and (``replan``) re-planned; the feet 0.6-2 kg; and all of them at once."""
    out = [Perturbation("nominal (sensor noise)"),
           Perturbation("masses +-10 % per link", mass=(0.9, 1.1), per_link=True),
           Perturbation("lengths +-10 % per link", length=(0.9, 1.1), per_link=True),
           Perturbation("masses and lengths +-10 % per link", mass=(0.9, 1.1), length=(0.9, 1.1), per_link=True),
           Perturbation("command delay 1-5 cycles", delay_cycles=(1, 5)),
           Perturbation("sensor noise x1-x5", encoder_noise=(1, 5), fsr_noise=(1.0, 5.0)),
           Perturbation("chair +-1 cm, nominal plan", chair_cm=(-1.0, 1.0))]
    if replan:
        out.append(Perturbation("chair +-1 cm, re-planned", chair_cm=(-1.0, 1.0), replan=True))
    out.append(Perturbation("feet 0.6-2 kg", foot_mass_kg=(0.6, 2.0)))
    out.append(Perturbation("all at once" + ("" if replan else " (chair not re-planned)"), mass=(0.9, 1.1),
                            length=(0.9, 1.1), per_link=True, delay_cycles=(1, 5), encoder_noise=(1, 5),
                            fsr_noise=(1.0, 5.0), chair_cm=(-1.0, 1.0), replan=replan, foot_mass_kg=(0.6, 2.0)))
    return out


# outputs -------------------------------------------------------------------------------------------
def _csv(study: Study) -> str:
    lines = [f"# robustness study: {len(study.rows)} runs, seed {study.seed}, {study.interval} intervals at "
             f"{study.confidence:g}, {study.executor}, {study.wall_s:.1f} s wall",
             "perturbation,runs,stood_up,rate,ci_low,ci_high,failures"]
    for r in study.rates:
        fails = "; ".join(f"{k} ({v})" for k, v in r["failures"].items()).replace('"', "'")
        lines.append(f"\"{r['perturbation']}\",{r['runs']},{r['stood_up']},{r['rate']:.4f},{r['ci_low']:.4f},"
                     f"{r['ci_high']:.4f},\"{fails}\"")
    return "\n".join(lines) + "\n"


def plot_study(path, study: Study, title: str = "Robustness in MuJoCo") -> None:
    """Success rate per perturbation with its confidence interval (and k/n beside it)."""
    from hoap3.atomic import save_figure
    from ocp.plots import _plt
    plt = _plt()
    rates = study.rates
    fig, ax = plt.subplots(figsize=(8.5, 0.45 * len(rates) + 1.6))
    y = np.arange(len(rates))[::-1]
    rate = np.array([r["rate"] for r in rates])
    lo = rate - np.array([r["ci_low"] for r in rates])
    hi = np.array([r["ci_high"] for r in rates]) - rate
    ax.errorbar(rate * 100, y, xerr=[lo * 100, hi * 100], fmt="o", color="tab:blue", capsize=4)
    for yi, r in zip(y, rates):
        ax.text(104, yi, f"{r['stood_up']}/{r['runs']}", va="center", fontsize=8)
    ax.set_yticks(y, [r["perturbation"] for r in rates], fontsize=8)
    ax.set_xlim(-2, 116)
    ax.set_xlabel(f"stood up [%] ({study.confidence * 100:g} % {study.interval} interval)")
    ax.set_title(f"{title}: {len(study.rows)} runs", fontsize=10)
    ax.grid(axis="x", alpha=0.3)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)


def write_study(out, study: Study, title: str = "Robustness in MuJoCo") -> dict:
    """``robustness.csv`` (the rates), ``robustness.json`` (rates, every run) and ``robustness.png`` in
    the folder ``out``, each written atomically; returns their paths."""
    import json
    from pathlib import Path
    from hoap3.atomic import write_atomic
    out = Path(out)
    paths = {"csv": write_atomic(out / "robustness.csv", _csv(study)),
             "json": write_atomic(out / "robustness.json", json.dumps(study.to_json(), indent=1, default=float))}
    plot_study(out / "robustness.png", study, title)
    paths["png"] = out / "robustness.png"
    return paths
