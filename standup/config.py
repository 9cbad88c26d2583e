"""The main job's configuration: ``default.toml`` merged with a user's TOML, checked key by key.

:data:`SCHEMA` is the one place where each key's type, allowed range and meaning are defined; the
defaults live in ``default.toml``.  :func:`load_config` checks a user's file against it and
:func:`validate` checks a whole configuration (every table and key present, every value in range)
before the first stage runs, so a bad value is refused naming its ``[table] key`` and its range.
"""
from __future__ import annotations

import copy
import math
import os
import re
from dataclasses import dataclass
from pathlib import Path

from hoap3.userfiles import read_user_text
from ocp import SOLVERS, coarse_intervals_problem

try:
    import tomllib
except ModuleNotFoundError:  # pragma: no cover
    import tomli as tomllib

__all__ = ["ConfigError", "Field", "SCHEMA", "load_config", "validate", "check_paths", "check_value", "check_model",
           "config_model", "check_solver", "DEFAULT_TOML", "dumps_toml"]

DEFAULT_TOML = Path(__file__).resolve().parent / "default.toml"


class ConfigError(ValueError):
    """A configuration key that is unknown, missing, of the wrong type or out of range."""


@dataclass(frozen=True)
class Field:
    """One configuration key: ``kind`` is bool, int, float, str, choice, folder (a string naming a
    folder, or empty) or folders (a list of them); numbers must lie in [lo, hi] (``lo_open`` / ``hi_open``: the bound itself is
    excluded); ``length``: a list of that many numbers (``increasing``: strictly)."""
    kind: str
    meaning: str
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    choices: tuple = ()
    length: int = 0
    increasing: bool = False
    per_joint: bool = False     # a list of one number per joint of the configured model ([model] name)

    def range_text(self) -> str:
        if self.kind == "choice":
            return "one of " + ", ".join(self.choices)
        if self.lo is not None and self.hi is not None:
            return f"in {'(' if self.lo_open else '['}{self.lo:g}, {self.hi:g}{')' if self.hi_open else ']'}"
        if self.lo is not None:
            return f"{'>' if self.lo_open else '>='} {self.lo:g}"
        if self.hi is not None:
            return f"{'<' if self.hi_open else '<='} {self.hi:g}"
        return "any finite number"


def _robot_numbers():
    """The bounds that come from the robot's data (hoap3/robot.toml), not from this module."""
    raw = tomllib.loads((Path(__file__).resolve().parents[1] / "hoap3" / "robot.toml").read_text())
    return float(raw["control"]["sequence_min_period_ms"]), float(raw["joints"]["margin_deg"])


_MIN_PERIOD_MS, _JOINT_MARGIN_DEG = _robot_numbers()

_F = Field
#: every key of default.toml: type, range, meaning (one place)
SCHEMA: dict[tuple[str, str], Field] = {
    ("model", "name"): _F("str", "the generated model the whole chain uses (derive/models.toml, generated/<name>)"),
    ("model", "root"): _F("folder", "folder of the generated code (python -m derive --out DIR); empty: generated/"),
    ("robot", "torque_limits"): _F("choice", "HOAP-3 manual Table 6.5-1 limits", choices=("peak", "average")),
    ("robot", "parameters"): _F("str", "the model's parameters: \"identified\" (from the recording) or a set of "
                                "hoap3/robot.toml [models.<name>.<set>] (fatip3: table1)"),
    ("cohort", "folder"): _F("folder", "a folder of C3D/TRC/CSV trials + subjects.csv; empty: the SYNTHETIC cohort"),
    ("cohort", "markers"): _F("str", "marker table: a preset (paper, plugin_gait, opensim, auto: labels matched by name) or a TOML file; empty: "
                                     "markers.toml in the folder, else auto"),
    ("cohort", "seed"): _F("int", "seed of the SYNTHETIC cohort", lo=0),
    ("cohort", "trials"): _F("int", "SYNTHETIC trials per participant", lo=1, hi=1000),
    ("cohort", "w_zmp"): _F("choice", "ZMP weight over time", choices=("cubic", "one")),
    ("cohort", "halve"): _F("bool", "eq. 17 divided by 2"),
    ("problem", "q_start_deg"): _F("float", "seated absolute link angles [deg]", lo=-180, hi=180, per_joint=True),
    ("problem", "q_end_deg"): _F("float", "standing absolute link angles [deg]", lo=-180, hi=180, per_joint=True),
    ("problem", "duration_s"): _F("float", "movement time T [s]", lo=0, hi=60, lo_open=True),
    ("problem", "seat_off"): _F("float", "fraction of T from which the ZMP lies in the sole", lo=0, hi=1, hi_open=True),
    ("problem", "zmp_margin_m"): _F("float", "ZMP margin inside the sole [m]", lo=0, hi=0.05, hi_open=True),
    ("problem", "torque_margin"): _F("float", "fraction of the torque limits the plan may use", lo=0, hi=1,
                                     lo_open=True),
    ("ocp", "n_intervals"): _F("int", "collocation intervals", lo=2, hi=5000),
    ("ocp", "transcription"): _F("choice", "collocation scheme", choices=("trapezoidal", "hermite_simpson")),
    ("ocp", "free_time"): _F("bool", "the movement time is a decision variable"),
    ("ocp", "duration_bounds_s"): _F("float", "bounds of a free movement time [s]", lo=0, hi=60, lo_open=True,
                                     length=2, increasing=True),
    ("ocp", "kl_variant"): _F("choice", "KL variant of eq. 18", choices=("literal", "normalised", "generalised")),
    ("ocp", "regularisation"): _F("float", "weight of the jerk regularisation", lo=0),
    ("ocp", "tol"): _F("float", "Ipopt tolerance", lo=0, hi=1, lo_open=True),
    ("ocp", "max_iter"): _F("int", "Ipopt iterations", lo=1),
    ("ocp", "starts"): _F("int", "multi-start: number of starting points", lo=1, hi=1000),
    ("ocp", "start_amplitude_deg"): _F("float", "multi-start: bump of each joint [deg]", lo=0, hi=90),
    ("ocp", "start_seed"): _F("int", "multi-start: seed", lo=0),
    ("ocp", "workers"): _F("int", "multi-start: threads (0: one per CPU core)", lo=0, hi=256),
    ("ocp", "compiled"): _F("choice", "the NLP's functions compiled to C and cached on disk",
                            choices=("no", "yes", "cached")),
    ("ocp", "solver"): _F("choice", "the NLP solver: ipopt; fatrop or riccati (the project's own Riccati interior-point "
                          "method; both the default structure only: trapezoidal, fixed time, no chair, the reward KL "
                          "alone); auto (riccati where it applies, ipopt elsewhere and where riccati fails)",
                          choices=SOLVERS),
    ("ocp", "coarse_intervals"): _F("int", "riccati: a cold solve first on this coarser grid (mesh sequencing; 0: off; "
                                    "else 2 .. n_intervals - 1)", lo=0),
    ("ocp", "cache_dir"): _F("str", "folder of the compiled NLPs (empty: $STANDUP_CACHE_DIR or ~/.cache/standup/ocp)"),
    ("ocp", "similarity_weight"): _F("float", "weight of the kinematic-similarity term (0: off; the objective "
                                     "is the reward KL alone)", lo=0),
    ("baseline", "enabled"): _F("bool", "run the DE baseline"),
    ("baseline", "popsize"): _F("int", "scipy DE population = popsize x 4 parameters", lo=2, hi=1000),
    ("baseline", "maxiter"): _F("int", "DE generations (short budget)", lo=1),
    ("baseline", "full_maxiter"): _F("int", "DE generations (--full)", lo=1),
    ("baseline", "tol"): _F("float", "scipy DE convergence criterion", lo=0),
    ("baseline", "seed"): _F("int", "DE seed", lo=0),
    ("baseline", "kp_Nm_per_rad"): _F("float", "PD gains [N m/rad]", lo=0, per_joint=True),
    ("baseline", "kd_Nms_per_rad"): _F("float", "PD gains [N m s/rad]", lo=0, per_joint=True),
    ("baseline", "feedforward"): _F("bool", "inverse-dynamics feedforward"),
    ("identification", "enabled"): _F("bool", "identify the pendulum when the recording exists"),
    ("identification", "angles"): _F("choice", "joint angles used", choices=("commanded", "encoders")),
    ("identification", "combine"): _F("choice", "how both feet's ZMP combine", choices=("force_weighted", "mean")),
    ("identification", "zmp"): _F("choice", "ZMP formula", choices=("eq1", "paper")),
    ("identification", "whole_run"): _F("bool", "fit the whole run (false: after seat-off)"),
    ("identification", "fit"): _F("choice", "what is fitted (the rest held at the robot's parameter set for the "
                                  "model): auto = lengths and masses of a point-mass model, masses of a model with "
                                  "COM offsets (its geometry is the robot's)", choices=("auto", "lengths_masses", "masses", "all")),
    ("identification", "bootstrap"): _F("int", "bootstrap refits", lo=2, hi=10000),
    ("identification", "runs"): _F("folders", "HOAP-3 run folders fitted jointly (empty: the shared recording, --data)"),
    ("identification", "prior"): _F("str", "Gaussian prior of the fit: \"none\" or a robot.toml parameter set with a "
                                    "spread, e.g. \"table1:10%\""),
    ("identification", "cv"): _F("bool", "cross-validate the identification (leave-one-run-out; one run: blocks)"),
    ("identification", "cv_blocks"): _F("int", "contiguous blocks of a single run's cross-validation", lo=2, hi=50),
    ("sil", "enabled"): _F("bool", "software-in-the-loop check"),
    ("sil", "servo_kp_Nm_per_rad"): _F("float", "joint servo stiffness [N m/rad]", lo=0, lo_open=True, per_joint=True),
    ("sil", "servo_kd_Nms_per_rad"): _F("float", "joint servo damping [N m s/rad]", lo=0, per_joint=True),
    ("sil", "delay_cycles"): _F("int", "command delay [1 ms periods]", lo=1, hi=1000),
    ("sil", "seed"): _F("int", "sensor noise seed", lo=0),
    ("deploy", "chair_model"): _F("bool", "deploy the OCP with the chair model"),
    ("deploy", "zmp_margin_m"): _F("float", "deployed plan's ZMP margin [m]", lo=0, hi=0.05, hi_open=True),
    ("mujoco", "enabled"): _F("bool", "the MuJoCo check"),
    ("mujoco", "baseline"): _F("bool", "also play the DE baseline in MuJoCo"),
    ("mujoco", "robustness"): _F("bool", "the short robustness check in MuJoCo"),
    ("mujoco", "delay_cycles"): _F("int", "command delay [1 ms periods]", lo=1, hi=1000),
    ("mujoco", "seed"): _F("int", "sensor noise seed", lo=0),
    ("export", "line_period_ms"): _F("int", "HOAP-3 sequence line period [ms] (robot.toml [control])",
                                     lo=_MIN_PERIOD_MS, hi=1000),
    ("export", "max_step_deg"): _F("float", "largest step between lines [deg]", lo=0, hi=180, lo_open=True),
    ("export", "range_tolerance_deg"): _F("float", "joint-range tolerance between nodes [deg] (below the "
                                          "manual's margin, robot.toml [joints])", lo=0, hi=_JOINT_MARGIN_DEG,
                                          hi_open=True),
    ("compute", "scheduler"): _F("str", "a Dask scheduler address for the sweeps (tcp://host:port); empty: this "
                                 "machine"),
    ("compute", "workers"): _F("int", "local worker processes for the sweeps (0: one per core, 1: serial)", lo=0,
                               hi=1024),
}
del _F


def _where(source, section, key) -> str:
    return f"{source}: [{section}] {key}"


def _check_number(f: Field, where: str, value, shown) -> None:
    if f.kind == "int":
        if not (isinstance(value, int) and not isinstance(value, bool)):
            raise ConfigError(f"{where} = {shown!r}: expected int {f.range_text()} ({f.meaning})")
    elif not (isinstance(value, (int, float)) and not isinstance(value, bool)):
        raise ConfigError(f"{where} = {shown!r}: expected float {f.range_text()} ({f.meaning})")
    if not math.isfinite(value):
        raise ConfigError(f"{where} = {shown!r}: must be a finite number {f.range_text()} ({f.meaning})")
    # written so that NaN fails every comparison (it is refused above anyway)
    ok_lo = f.lo is None or (value > f.lo if f.lo_open else value >= f.lo)
    ok_hi = f.hi is None or (value < f.hi if f.hi_open else value <= f.hi)
    if not (ok_lo and ok_hi):
        raise ConfigError(f"{where} = {shown!r}: must be {f.range_text()} ({f.meaning})")


def _check_utf8(where: str, value: str) -> None:
    """A name that is not UTF-8 (e.g. a Latin-1 file name from the command line: Python holds its bytes
    as surrogates) cannot be written into the run's config.toml; say so instead of a traceback."""
    try:
        value.encode("utf-8")
    except UnicodeEncodeError:
        shown = value.encode("utf-8", "surrogateescape").decode("latin-1")
        raise ConfigError(f"{where} = {shown!r}: not valid UTF-8 (a Latin-1 or other legacy file name?); the run "
                          f"records its configuration as UTF-8 TOML: rename it, or use a link with a UTF-8 name") from None


def check_value(section: str, key: str, value, source="configuration"):
    """``value`` checked against :data:`SCHEMA`; returns it (ints given for floats as floats)."""
    f = SCHEMA.get((section, key))
    where = _where(source, section, key)
    if f is None:
        known = ", ".join(k for s, k in SCHEMA if s == section)
        raise ConfigError(f"{source}: unknown key [{section}] {key}; known: {known}")
    if f.kind == "bool":
        if not isinstance(value, bool):
            raise ConfigError(f"{where} = {value!r}: expected bool (true or false) ({f.meaning})")
        return value
    if f.kind == "folders":
        if not (isinstance(value, list) and all(isinstance(v, str) and v for v in value)):
            raise ConfigError(f"{where} = {value!r}: expected a list of folder names ({f.meaning})")
        for v in value:
            _check_utf8(where, v)
        return list(value)
    if f.kind in ("str", "choice", "folder"):
        if not isinstance(value, str):
            raise ConfigError(f"{where} = {value!r}: expected str ({f.meaning})")
        _check_utf8(where, value)
        if f.kind == "choice" and value not in f.choices:
            raise ConfigError(f"{where} = {value!r}: choose one of {', '.join(f.choices)}")
        return value
    if f.per_joint:
        if not (isinstance(value, list) and value):
            raise ConfigError(f"{where} = {value!r}: expected a list of {f.kind}, one per joint of the model "
                              f"([model] name) ({f.meaning})")
        for v in value:
            _check_number(f, where, v, value)
        return [float(v) if f.kind == "float" else v for v in value]
    if f.length:
        if not (isinstance(value, list) and len(value) == f.length):
            raise ConfigError(f"{where} = {value!r}: expected a list of {f.length} {f.kind} ({f.meaning})")
        for v in value:
            _check_number(f, where, v, value)
        if f.increasing and not all(a < b for a, b in zip(value, value[1:])):
            raise ConfigError(f"{where} = {value!r}: must be increasing (lower, upper) ({f.meaning})")
        return [float(v) if f.kind == "float" else v for v in value]
    _check_number(f, where, value, value)
    return float(value) if f.kind == "float" else value


def validate(cfg: dict, source="configuration") -> dict:
    """Every table and key of :data:`SCHEMA` present in ``cfg``, nothing else, every value in range."""
    if not isinstance(cfg, dict):
        raise ConfigError(f"{source}: a configuration is a set of tables, got {type(cfg).__name__}")
    sections = list(dict.fromkeys(s for s, _ in SCHEMA))
    for section, table in cfg.items():
        if section not in sections:
            raise ConfigError(f"{source}: unknown section [{section}]; known: {', '.join(sections)}")
        if not isinstance(table, dict):
            raise ConfigError(f"{source}: {section} must be a table [{section}]")
        for key, value in table.items():
            check_value(section, key, value, source)
    for section, key in SCHEMA:
        if section not in cfg:
            raise ConfigError(f"{source}: missing table [{section}]")
        if key not in cfg[section]:
            raise ConfigError(f"{source}: missing key [{section}] {key}")
    check_model(cfg, source)
    check_solver(cfg, source)
    return cfg


def check_solver(cfg: dict, source="configuration") -> None:
    """[ocp] solver "fatrop" / "riccati" take the default structure only: refuse, naming both keys, a
    configuration whose main job would pose them another (the chair model, free time, a KL variant but
    'generalised', a similarity term, a model with COM offsets or inertias; fatrop: also
    Hermite-Simpson), instead of failing mid-run; [ocp] coarse_intervals (mesh sequencing) only with
    solver riccati or auto, the trapezoidal rule, and fewer intervals than n_intervals."""
    solver, coarse = cfg["ocp"]["solver"], cfg["ocp"]["coarse_intervals"]
    why = coarse_intervals_problem(coarse, cfg["ocp"]["n_intervals"], solver, cfg["ocp"]["transcription"])
    if why:
        raise ConfigError(f"{_where(source, 'ocp', 'coarse_intervals')} = {coarse}: {why}")
    if solver not in ("fatrop", "riccati"):
        return
    clash = []
    if cfg["deploy"]["chair_model"]:
        clash.append(f"{_where(source, 'deploy', 'chair_model')} = true (the deployed plan's chair model)")
    if cfg["ocp"]["free_time"]:
        clash.append(f"{_where(source, 'ocp', 'free_time')} = true")
    if solver == "fatrop" and cfg["ocp"]["transcription"] != "trapezoidal":
        clash.append(f"{_where(source, 'ocp', 'transcription')} = {cfg['ocp']['transcription']!r} (fatrop: trapezoidal "
                     f"only)")
    if cfg["ocp"]["kl_variant"] != "generalised":
        clash.append(f"{_where(source, 'ocp', 'kl_variant')} = {cfg['ocp']['kl_variant']!r} (only 'generalised': a sum "
                     f"over the points)")
    if cfg["ocp"]["similarity_weight"] > 0:
        clash.append(f"{_where(source, 'ocp', 'similarity_weight')} = {cfg['ocp']['similarity_weight']} (a tracking term "
                     f"in the objective; only the reward KL alone)")
    from ocp.config_checks import lifts_by_default
    model = config_model(cfg, source)
    if lifts_by_default(model):
        clash.append(f"{_where(source, 'model', 'name')} = {model.name!r} (a model with COM offsets or inertias: its OCP "
                     f"is lifted, joint torques and ZMP as variables; only point-mass models)")
    if clash:
        raise ConfigError(f"{_where(source, 'ocp', 'solver')} = {solver!r} takes the default structure only, but "
                          + "; ".join(clash) + ": use solver = \"auto\" (riccati where it applies, Ipopt elsewhere)")


def config_model(cfg: dict, source="configuration"):
    """The :class:`derive.Model` the configuration names ([model] name and root), or ConfigError."""
    from derive import Model, ModelError
    import generated
    name, root = cfg["model"]["name"], cfg["model"]["root"] or None
    if root is not None and not Path(root).is_dir():
        raise ConfigError(f"{_where(source, 'model', 'root')} = {root!r}: no such folder")
    try:
        return Model.load(name, root)
    except ModelError as exc:
        have = ", ".join(generated.models(Path(root) if root else generated.ROOT)) or "none"
        raise ConfigError(f"{_where(source, 'model', 'name')} = {name!r}: {exc} (generated models: {have})") from None


def check_model(cfg: dict, source="configuration") -> None:
    """The keys that depend on the model: one value per joint, a parameter set the robot has for it."""
    model = config_model(cfg, source)
    for (section, key), f in SCHEMA.items():
        if f.per_joint and len(cfg[section][key]) != model.n:
            raise ConfigError(f"{_where(source, section, key)} = {cfg[section][key]!r}: {len(cfg[section][key])} values; "
                              f"model {model.name} has {model.n} joints ({', '.join(model.joint_names)}): "
                              f"give one per joint ({f.meaning})")
    use = cfg["robot"]["parameters"]
    from hoap3 import load_robot
    robot = load_robot()
    try:                                  # every planning stage needs the joints' ranges and torque limits
        robot.joint_limits(model)
        robot.torque_limits(model, cfg["robot"]["torque_limits"])
    except ValueError as exc:
        raise ConfigError(f"{_where(source, 'model', 'name')} = {model.name!r}: HOAP-3 lacks data for this model's "
                          f"joints: {exc}") from None
    sets = robot.parameter_sets(model)
    if use != "identified" and use not in sets:
        raise ConfigError(f"{_where(source, 'robot', 'parameters')} = {use!r}: model {model.name} has "
                          + (f"the parameter sets {', '.join(sets)} (hoap3/robot.toml) and \"identified\"" if sets else
                             "no parameter set in hoap3/robot.toml [models." + model.name + ".<set>]"))
    if not sets:
        raise ConfigError(f"{_where(source, 'model', 'name')} = {model.name!r}: hoap3/robot.toml has no HOAP-3 "
                          f"parameters for it: add a [models.{model.name}.<set>] table (m, l, ... one value per link)")


def check_paths(cfg: dict, source="configuration") -> None:
    """The folders the configuration names exist (checked when a run starts, not when a finished run's
    ``config.toml`` is read back)."""
    for (section, key), f in SCHEMA.items():
        value = cfg[section][key]
        for v in (value if f.kind == "folders" else [value] if f.kind == "folder" else []):
            if v and not Path(v).is_dir():
                what = "no such folder" if not Path(v).exists() else "not a folder"
                rel = "" if Path(v).is_absolute() else f"; a relative path is taken from the working directory {os.getcwd()}"
                raise ConfigError(f"{_where(source, section, key)} = {v!r}: {what} ({f.meaning}){rel}")


#: a configuration is a few kB; anything far larger is not one (and /dev/zero must not fill memory)
_MAX_CONFIG_BYTES = 1 << 20


def _read_toml(path: Path) -> dict:
    text = read_user_text(path, "configuration file", ConfigError, max_bytes=_MAX_CONFIG_BYTES)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        msg = str(exc)
        m = re.search(r"\(at line (\d+), column (\d+)\)", msg)
        if m:
            raise ConfigError(f"{path}:{m.group(1)}: not valid TOML: {msg[:m.start()].strip()} "
                              f"(column {m.group(2)})") from None
        raise ConfigError(f"{path}: not valid TOML: {msg}") from None


def load_config(path: str | Path | None = None) -> dict:
    """``default.toml`` with the keys of ``path`` (a TOML file) replacing its values; every value
    checked (:func:`validate`)."""
    cfg = tomllib.loads(DEFAULT_TOML.read_text())
    validate(cfg, str(DEFAULT_TOML))
    if path is None:
        return cfg
    path = Path(path)
    user = _read_toml(path)
    out = copy.deepcopy(cfg)
    for section, table in user.items():
        if section not in cfg:
            raise ConfigError(f"{path}: unknown section [{section}]; known: {', '.join(cfg)}")
        if not isinstance(table, dict):
            raise ConfigError(f"{path}: {section} must be a table [{section}]")
        for key, value in table.items():
            out[section][key] = check_value(section, key, value, str(path))
    return validate(out, str(path))


def dumps_toml(cfg: dict) -> str:
    """The resolved configuration as TOML (for the run folder); :func:`load_config` reads it back."""
    import tomli_w
    return tomli_w.dumps(cfg)
