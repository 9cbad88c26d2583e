"""HOAP-3's numbers from ``robot.toml``, expressed in the pendulum's conventions."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .userfiles import read_user_text

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover
    import tomli as tomllib

__all__ = ["Robot", "load_robot", "ROBOT_TOML", "ServoMap", "N_SERVO_COLUMNS"]

ROBOT_TOML = Path(__file__).resolve().parent / "robot.toml"
#: columns of a HOAP-3 command / encoder line (the 23-joint sequence layout of the data README)
N_SERVO_COLUMNS = 23
#: theta = THETA_PER_DH x DH for every joint (docs/conventions.md; the manual's DH angles)
THETA_PER_DH = -1


@dataclass(frozen=True)
class ServoMap:
    """Which HOAP-3 servos a model's joints drive, and how (robot.toml [sagittal] and [servos.*]).

    Row 0 of the (2, N) arrays is the right leg (every model joint has a servo there), row 1 the left
    leg (column -1: none).  ``counts = offset + counts_per_deg x theta``
    with theta the model's relative joint angle in degrees (signed per servo: the left leg of a
    mirrored joint has the right leg's factor and offset negated).  ``lo``, ``hi``: each servo's range
    [counts] from the manual's DH ranges (robot.toml [joints], no margin).
    """

    joint_names: tuple
    hoap3_joints: tuple
    columns: np.ndarray          # (2, N) int, -1: no servo
    counts_per_deg: np.ndarray   # (2, N) float, per degree of theta
    offset: np.ndarray           # (2, N) int
    lo: np.ndarray               # (2, N) int
    hi: np.ndarray               # (2, N) int

    @property
    def n(self) -> int:
        return len(self.joint_names)

    def q_to_counts(self, q) -> np.ndarray:
        """Absolute angles q (K, N) [rad] -> counts (K, 2, N) of every slot (rounded; a slot without a
        servo gets 0)."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        theta_deg = np.degrees(np.concatenate([q[:, :1], np.diff(q, axis=1)], axis=1))
        c = self.offset[None] + np.rint(theta_deg[:, None, :] * self.counts_per_deg[None])
        return np.where(self.columns[None] >= 0, c, 0).astype(np.int64)

    def counts_to_q(self, joints) -> np.ndarray:
        """Counts of the 23 columns (..., 23) -> absolute angles (..., N) [rad], from each joint's
        right-leg servo."""
        joints = np.asarray(joints, dtype=float)
        theta = (joints[..., self.columns[0]] - self.offset[0]) / self.counts_per_deg[0]
        return np.cumsum(np.radians(theta), axis=-1)

    def write(self, joints: np.ndarray, q) -> np.ndarray:
        """``joints`` (K, 23) with every mapped servo set from q (K, N); the other columns kept."""
        counts = self.q_to_counts(q)
        for leg in range(2):
            for j in range(self.n):
                col = self.columns[leg, j]
                if col >= 0:
                    joints[:, col] = counts[:, leg, j]
        return joints


@dataclass(frozen=True)
class Robot:
    """HOAP-3 in the sagittal pendulum's terms (SI units, absolute/relative angles of conventions.md).

    theta_limits : (3, 2) rad, limits of the RELATIVE joint angles theta = (q1, q2 - q1, q3 - q2) of
        the default model, already 1 deg inside the manual's ranges (:meth:`joint_limits` of it).
        With the encoder signs of the data README, theta_i = -DH_i for ankle, knee and hip.
    torque_limit_avg, torque_limit_peak : (3,) N m, joint torque limits of the default model (both
        legs; :meth:`torque_limits` of it).
    counts_per_deg : encoder counts per degree (magnitude), common to every servo of [servos.*].
    support : (2,) m, sagittal support interval of the sole about the ankle axis [heel, toe].
    """

    mass: np.ndarray
    length: np.ndarray
    g: float
    ankle_height: float
    support: tuple
    theta_limits: np.ndarray
    torque_limit_avg: np.ndarray
    torque_limit_peak: np.ndarray
    counts_per_deg: float
    raw: dict
    path: Path = ROBOT_TOML

    def identified(self) -> tuple[np.ndarray, np.ndarray]:
        """(mass, length) of the recorded least-squares identification of the default model (robot.toml
        [models.fatip3.identified])."""
        from derive import DEFAULT_MODEL
        ident = self.raw["models"][DEFAULT_MODEL]["identified"]
        return np.array(ident["m"], dtype=float), np.array(ident["l"], dtype=float)

    def params(self, mass=None, length=None) -> dict:
        """Named parameters of the default model (the paper's pendulum) for :func:`derive.pack_params`
        (its first parameter set, Table I, unless given)."""
        return {"g": self.g, "h": self.ankle_height,
                "m": self.mass if mass is None else mass, "l": self.length if length is None else length}

    # any model -------------------------------------------------------------------------------------
    def parameter_sets(self, model) -> dict[str, dict]:
        """Named parameter values of HOAP-3 for ``model`` (a :class:`derive.Model`), by set name.

        ``[models.<name>.<set>]`` tables of robot.toml hold, per set, the per-link lists ``m``, ``l``
        and, as the model has them, ``c``, ``d``, ``I`` (g and the ankle height come from ``[gravity]``
        and ``[foot]``); the first set listed is the default (fatip3: the paper's Table I, ``table1``,
        then this tool's recorded identification, ``identified``).
        """
        sets: dict[str, dict] = {}
        for set_name, table in self.raw.get("models", {}).get(model.name, {}).items():
            if not isinstance(table, dict):
                continue
            values = {"g": self.g, "h": self.ankle_height}
            for k, v in table.items():
                if k in ("m", "l", "c", "d", "I"):
                    vals = v if isinstance(v, list) else [v]
                    bad = next((x for x in vals if isinstance(x, bool) or not isinstance(x, (int, float))), None)
                    if bad is not None or not vals:
                        raise ValueError(f"{self.path} [models.{model.name}.{set_name}] {k} = {v!r}: need a list "
                                         "of numbers, one per link" + (f" ({bad!r} is not a number)" if vals else ""))
                    values[k] = v
            sets[set_name] = values
        return sets

    def model_params(self, model, which: str | None = None) -> np.ndarray:
        """The parameter vector p of ``model`` for HOAP-3: set ``which`` of :meth:`parameter_sets`
        (default: the first).  ValueError naming robot.toml and the model when there is none."""
        sets = self.parameter_sets(model)
        if not sets:
            raise ValueError(f"{self.path}: no HOAP-3 parameters for model {model.name!r}; add a "
                             f"[models.{model.name}.<set>] table with m, l" + (", c, d" if model.spec.com_offset else "")
                             + (", I" if model.spec.inertia else "") + " (one value per link)")
        which = next(iter(sets)) if which is None else which
        if which not in sets:
            raise ValueError(f"{self.path}: model {model.name!r} has no parameter set {which!r} "
                             f"(have: {', '.join(sets)})")
        return model.pack(sets[which], where=f"{self.path} [models.{model.name}.{which}]")

    def joint(self, name: str) -> str:
        """The HOAP-3 joint (robot.toml [joints] key stem, e.g. ``hip_pitch``) that a model joint named
        ``name`` is, from robot.toml [sagittal]; ValueError if HOAP-3 has no such joint."""
        table = self.raw.get("sagittal", {})
        if name not in table or name == "source":
            known = ", ".join(k for k in table if k != "source")
            raise ValueError(f"{self.path} [sagittal]: HOAP-3 has no joint for the model's joint {name!r} "
                             f"(mapped: {known})")
        return _sagittal(table, name, self.path)

    def joint_limits(self, model) -> np.ndarray:
        """(N, 2) rad: limits of the model's relative joint angles, 1 deg (margin) inside the manual's."""
        names = _joint_names(model)
        return _joint_limits(self.raw, names, [self.joint(jn) for jn in names], self.path, model.name)

    def torque_limits(self, model, torque: str = "peak") -> np.ndarray:
        """(N,) N m: the model's joint torque limits (both legs), ``peak`` or ``average``."""
        names = _joint_names(model)
        return _torque_limits(self.raw, [self.joint(jn) for jn in names], torque, self.path, model.name)

    def servo_map(self, model) -> ServoMap:
        """The servos that ``model``'s joints drive (:class:`ServoMap`), from robot.toml [sagittal] and
        [servos.<joint>].  ValueError naming robot.toml, the table and the key: a model joint HOAP-3
        has no joint for, a joint without a servo table, or a table with a bad entry."""
        names = _joint_names(model)
        stems = [self.joint(jn) for jn in names]
        n = len(names)
        cols, k, off = np.full((2, n), -1, dtype=np.int64), np.zeros((2, n)), np.zeros((2, n), dtype=np.int64)
        lo, hi = np.zeros((2, n), dtype=np.int64), np.zeros((2, n), dtype=np.int64)
        for j, stem in enumerate(stems):
            what = f"the joint {names[j]!r} of model {model.name}, [sagittal] {names[j]} = {stem!r}"
            sv = _servo(self.raw, stem, self.path, what)
            dh_lo, dh_hi = _dh_range(self.raw, stem, self.path, what)
            for leg, col in enumerate(sv["columns"]):
                sign = -1 if (leg == 1 and sv["mirrored"]) else 1
                cols[leg, j] = col
                k[leg, j] = sign * sv["counts_per_deg"] * THETA_PER_DH
                off[leg, j] = sign * sv["offset_counts"]
                ends = sorted(sign * (sv["offset_counts"] + sv["counts_per_deg"] * v) for v in (dh_lo, dh_hi))
                lo[leg, j], hi[leg, j] = int(round(ends[0])), int(round(ends[1]))
        used = cols[cols >= 0].tolist()
        dup = sorted({c for c in used if used.count(c) > 1})
        if dup:
            raise ValueError(f"{self.path} [servos]: column {dup[0]} is driven by two joints of model "
                             f"{getattr(model, 'name', model)!r} ({', '.join(stems)})")
        return ServoMap(tuple(names), tuple(stems), cols, k, off, lo, hi)

    def servo_ranges(self) -> dict:
        """Every servo of robot.toml [servos.*], right legs first: column -> (HOAP-3 joint name, e.g.
        ``r_knee``, its DH range [deg], counts per DH degree, count at DH = 0); what the file readers
        check every line against (DH = (counts - offset) / counts_per_deg)."""
        out = {}
        stems = [k for k, v in self.raw.get("servos", {}).items() if isinstance(v, dict)]
        for leg in range(2):
            for stem in stems:
                sv = _servo(self.raw, stem, self.path)
                if leg >= len(sv["columns"]):
                    continue
                sign = -1 if (leg == 1 and sv["mirrored"]) else 1
                prefix = "" if len(sv["columns"]) == 1 else ("r_", "l_")[leg]
                out[sv["columns"][leg]] = (prefix + stem, _dh_range(self.raw, stem, self.path),
                                           sign * sv["counts_per_deg"], sign * sv["offset_counts"])
        return out


def _sagittal(table: dict, name: str, path) -> str:
    """robot.toml [sagittal] ``name`` = "<HOAP-3 joint>", checked: a string, and no other model joint of
    the table mapped to the same HOAP-3 joint (which would give both the same range and servo)."""
    stem = table[name]
    if not isinstance(stem, str) or not stem:
        raise ValueError(f"{path} [sagittal] {name} = {stem!r}: need the name of a HOAP-3 joint (a [joints] key "
                         "stem such as \"hip_pitch\")")
    twins = [k for k, v in table.items() if k not in (name, "source") and v == stem]
    if twins:
        raise ValueError(f"{path} [sagittal]: {name} and {twins[0]} are both mapped to HOAP-3's {stem!r}; each "
                         "model joint needs its own HOAP-3 joint")
    return stem


def _number(data: dict, table: str, key: str, path, lo: float, hi: float) -> float:
    """robot.toml [table] key: a real number (not a bool) with lo <= value <= hi, else a ValueError naming
    the file, table and key."""
    t = data.get(table)
    if not isinstance(t, dict) or key not in t:
        raise ValueError(f"{path}: missing [{table}] {key}")
    v = t[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not (lo <= v <= hi):
        raise ValueError(f"{path} [{table}] {key} = {v!r}: need a number in [{lo:g}, {hi:g}]")
    return float(v)


def _joint_names(model) -> tuple:
    names = getattr(model, "joint_names", None)
    if names is None:
        raise TypeError(f"need a derive.Model (with joint_names), not {type(model).__name__}")
    return tuple(names)


def _dh_range(data: dict, stem: str, path, what: str = "") -> tuple[float, float]:
    """robot.toml [joints] <stem>_deg, checked; ``what``: the model joint it is (for the message)."""
    if f"{stem}_deg" not in data.get("joints", {}):
        raise ValueError(f"{path} [joints]: no range {stem}_deg for HOAP-3's {stem}" + (f" ({what})" if what else "")
                         + "; add it from the manual's Table 6.4-1")
    rng = data["joints"][f"{stem}_deg"]
    if not (isinstance(rng, list) and len(rng) == 2 and all(isinstance(v, (int, float)) for v in rng)
            and rng[0] < rng[1]):
        raise ValueError(f"{path} [joints] {stem}_deg = {rng!r}: need the manual's DH range [lo, hi] in degrees")
    return float(rng[0]), float(rng[1])


def _servo(data: dict, stem: str, path, what: str = "") -> dict:
    """robot.toml [servos.<stem>], checked: columns (1 or 2 distinct ints in 0..22), counts_per_deg (a
    number, 1 <= |.| <= 1e4), offset_counts (an int), mirrored (a bool)."""
    where = f"{path} [servos.{stem}]"
    sv = data.get("servos", {}).get(stem)
    if not isinstance(sv, dict):
        raise ValueError(f"{where}: no servo table for HOAP-3 joint {stem!r}" + (f" ({what})" if what else "")
                         + ": add one (columns, counts_per_deg, offset_counts, mirrored) from the manual")
    cols = sv.get("columns")
    if not (isinstance(cols, list) and 1 <= len(cols) <= 2 and all(type(c) is int and 0 <= c < N_SERVO_COLUMNS
                                                                    for c in cols) and len(set(cols)) == len(cols)):
        raise ValueError(f"{where} columns = {cols!r}: need [right, left] (or one column), distinct "
                         f"integers in 0..{N_SERVO_COLUMNS - 1}")
    k = sv.get("counts_per_deg")
    if not (isinstance(k, (int, float)) and not isinstance(k, bool) and 1.0 <= abs(k) <= 1e4):
        raise ValueError(f"{where} counts_per_deg = {k!r}: need a number with 1 <= |counts_per_deg| <= 1e4")
    off = sv.get("offset_counts")
    if not (type(off) is int and abs(off) <= 209 * 200):
        raise ValueError(f"{where} offset_counts = {off!r}: need an integer count within +-41800")
    mir = sv.get("mirrored")
    if not isinstance(mir, bool):
        raise ValueError(f"{where} mirrored = {mir!r}: need true or false")
    return {"columns": cols, "counts_per_deg": float(k), "offset_counts": off, "mirrored": mir}


def _joint_limits(data: dict, names, stems, path, model_name: str) -> np.ndarray:
    """(N, 2) rad: theta limits of the model joints ``names`` (HOAP-3 joints ``stems``), the manual's DH
    ranges less the margin."""
    margin = _number(data, "joints", "margin_deg", path, 0.0, 30.0)
    rows = []
    for jn, stem in zip(names, stems):
        lo, hi = _dh_range(data, stem, path, f"the joint {jn!r} of model {model_name}, [sagittal] {jn} = {stem!r}")
        rows.append(sorted((THETA_PER_DH * hi + margin, THETA_PER_DH * lo - margin)))
    return np.radians(rows)


def _torque_limits(data: dict, stems, torque: str, path, model_name: str) -> np.ndarray:
    key = {"peak": "peak", "average": "avg"}.get(torque)
    if key is None:
        raise ValueError(f"torque = {torque!r}: use 'peak' or 'average'")
    t = data.get("torque", {})
    missing = [f"{s}_{key}_Nm" for s in stems if f"{s}_{key}_Nm" not in t]
    if missing:
        raise ValueError(f"{path} [torque]: no {', '.join(missing)} for model {model_name}; add it from the "
                         "manual's Table 6.5-1")
    legs = _number(data, "torque", "legs", path, 1, 2)
    return np.array([legs * _number(data, "torque", f"{s}_{key}_Nm", path, 1e-6, 1e4) for s in stems], dtype=float)


def load_robot(path: str | Path = ROBOT_TOML) -> Robot:
    """HOAP-3's numbers from ``robot.toml`` in the pendulum's conventions."""
    path = Path(path)
    try:
        data = tomllib.loads(read_user_text(path, "robot file", ValueError))
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path}: not valid TOML: {exc}") from None
    foot = {k: _number(data, "foot", k, path, 0.0, 1.0)
            for k in ("ankle_height_m", "heel_from_ankle_m", "toe_from_ankle_m")}
    g = _number(data, "gravity", "g_m_s2", path, 0.1, 100.0)
    # the default model's joints, by the same per-joint code as Robot.joint_limits / torque_limits
    from derive import DEFAULT_MODEL, Model
    table = data.get("sagittal", {})
    names = Model.load(DEFAULT_MODEL).joint_names
    missing = [jn for jn in names if jn not in table]
    if missing:
        raise ValueError(f"{path} [sagittal]: HOAP-3 has no joint for the model's joint {missing[0]!r}")
    stems = [_sagittal(table, jn, path) for jn in names]
    theta = _joint_limits(data, names, stems, path, DEFAULT_MODEL)
    avg, peak = (_torque_limits(data, stems, which, path, DEFAULT_MODEL) for which in ("average", "peak"))
    k = {abs(_servo(data, s, path)["counts_per_deg"]) for s, v in data.get("servos", {}).items() if isinstance(v, dict)}
    if len(k) != 1:
        raise ValueError(f"{path} [servos]: the servos' counts_per_deg differ in magnitude ({sorted(k)}); "
                         "Robot.counts_per_deg needs one value")
    sets = data.get("models", {}).get(DEFAULT_MODEL, {})
    t1 = next((v for v in sets.values() if isinstance(v, dict)), None)
    if t1 is None or "m" not in t1 or "l" not in t1:
        raise ValueError(f"{path}: no parameter set [models.{DEFAULT_MODEL}.<set>] with m and l for the default model")
    return Robot(mass=np.array(t1["m"], dtype=float), length=np.array(t1["l"], dtype=float), g=g,
                 ankle_height=foot["ankle_height_m"], support=(-foot["heel_from_ankle_m"], foot["toe_from_ankle_m"]),
                 theta_limits=theta, torque_limit_avg=avg, torque_limit_peak=peak,
                 counts_per_deg=k.pop(), raw=data, path=path)
