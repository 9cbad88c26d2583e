"""Structural description of a planar chain model: what needs regeneration when it changes.

A :class:`ModelSpec` holds only *structure* (number of links, which optional terms exist, names).
Numbers that describe a body (masses, lengths, inertias, g, ankle height) are runtime parameters of
every generated function, laid out by :meth:`ModelSpec.param_names`; changing them needs no
regeneration.  The exception is ``fixed``: parameters a user chooses to bake in as constants.
"""
from __future__ import annotations

import keyword
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib

__all__ = ["ModelSpec", "SpecError", "load_specs", "C_KEYWORDS", "MAX_LINKS", "PARAM_RULES", "param_rule"]

_C_IDENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
C_KEYWORDS = frozenset(
    "auto break case char const continue default do double else enum extern float for goto if inline "
    "int long register restrict return short signed sizeof static struct switch typedef union unsigned "
    "void volatile while _Bool _Complex _Imaginary".split()
)
_SPEC_KEYS = {"name", "n_links", "link_names", "joint_names", "com_offset", "inertia", "fixed", "description"}
#: Keys a ``[[model]]`` table must give (ModelSpec's defaults are the shipped fatip3's: a table without a
#: name would silently become, and overwrite, fatip3).
_REQUIRED_KEYS = ("name", "n_links")

#: Model names the generated code cannot take, compared ignoring case (macros are upper-cased and a
#: file system may ignore case).  Prefixes (the name itself or ``<prefix>_...``): ``sm`` and
#: ``standup`` are the generic header's (``standup_model.h``: SM_*, sm_*, STANDUP_MODEL_H), ``sc`` and
#: ``standup`` the controller's (sc_*, SC_*, standup_controller.h).
_RESERVED_PREFIXES = {"sm": "the generic header standup_model.h's SM_* / sm_* names",
                      "sc": "the controller's sc_* / SC_* names",
                      "standup": "the generic header standup_model.h and the controller's standup_controller.h"}
#: Whole names: CMake's reserved target names (refused by add_library, checked with CMake 3.25: all, clean,
#: help, install, preinstall, test, edit_cache, rebuild_cache, ZERO_CHECK, ALL_BUILD, RUN_TESTS, INSTALL;
#: package and package_source once CPack is included), the controller's and the firmware tutorial's own
#: targets and files, and the C standard headers (``-I generated/<name>`` would put ``<name>.h`` before the system's ``<math.h>``).
_RESERVED_NAMES = {
    **dict.fromkeys("all clean help install preinstall test package package_source edit_cache rebuild_cache "
                    "zero_check all_build run_tests".split(), "a target name CMake reserves"),
    **dict.fromkeys(["firmware", "test_controller", "test_common"],
                    "a target or file of the controller's and the firmware tutorial's CMake projects"),
    **dict.fromkeys("assert complex ctype errno fenv float inttypes iso646 limits locale math setjmp signal "
                    "stdalign stdarg stdatomic stdbool stddef stdint stdio stdlib stdnoreturn string tgmath "
                    "threads time uchar wchar wctype".split(),
                    "a C standard header: -I <generated>/<name> would hide the system's <name>.h"),
}
#: Largest chain generated.  The generated C (Newton-Euler) grows about linearly with N (N = 8 with 2-D
#: offsets and inertias: about 0.2 s and 85 KiB, docs/codegen.md); the SymPy reference derivation
#: steeply (4 s at N = 8), and no humanoid sagittal chain needs more.
MAX_LINKS = 12


#: What a valid value of each kind of parameter is (one place: pack_params, the generated C's
#: check_params and ``fixed`` all apply it).  "positive": finite and > 0 (masses, lengths and g: a
#: zero makes H singular or the model meaningless); "nonnegative": finite and >= 0 (the ankle height
#: and the inertias about the COM; a negative inertia is unphysical and can make H indefinite);
#: "finite": any finite real.  The COM offsets c_i (along the link from its base joint) and d_i
#: (perpendicular, forward positive) are signed: a COM may lie behind the joint-to-joint line
#: (d_i < 0), below the base joint (c_i < 0, e.g. a pelvis segment hanging below the hip axis) or
#: beyond the next joint (c_i > l_i); none of these is unphysical, so they are not refused.
PARAM_RULES = {"g": "positive", "m": "positive", "l": "positive", "h": "nonnegative", "I": "nonnegative",
               "c": "finite", "d": "finite"}


def param_rule(name: str) -> str:
    """The rule of :data:`PARAM_RULES` for parameter ``name`` (e.g. ``"c_2"`` -> "finite")."""
    return PARAM_RULES[name.split("_")[0]]


class SpecError(ValueError):
    """A model definition that cannot be derived or generated; the message names the field."""


def _check_identifier(value: object, what: str) -> str:
    if not isinstance(value, str) or not _C_IDENT.match(value):
        raise SpecError(f"{what} = {value!r} is not a valid C identifier "
                        "(letters, digits and '_', not starting with a digit)")
    if value in C_KEYWORDS or keyword.iskeyword(value):
        raise SpecError(f"{what} = {value!r} is a reserved word in C or Python")
    return value


def _check_model_name(value: str) -> None:
    """The model name's own rules beyond a C identifier (see :data:`_RESERVED_NAMES`)."""
    low = value.lower()
    if value.startswith("_") or value.endswith("_") or "__" in value:
        raise SpecError(f"name = {value!r}: a model name must not start or end with '_' nor contain '__' (its "
                        "C names <name>_... and <NAME>_... would be identifiers C or C++ reserves)")
    if low in _RESERVED_NAMES:
        raise SpecError(f"name = {value!r} is reserved: {_RESERVED_NAMES[low]}; choose another model name")
    for prefix, why in _RESERVED_PREFIXES.items():
        if low == prefix or low.startswith(prefix + "_"):
            raise SpecError(f"name = {value!r}: model names {prefix!r} and {prefix}_... are reserved (names "
                            f"compared ignoring case) for {why}; choose another model name")


class _FrozenDict(dict):
    """A dict that cannot change (ModelSpec.fixed: a frozen spec is hashable, and its hash stays)."""

    def _refuse(self, *args, **kwargs):
        raise TypeError("ModelSpec.fixed cannot be changed; make a new spec (dataclasses.replace)")

    __setitem__ = __delitem__ = clear = pop = popitem = setdefault = update = __ior__ = _refuse

    def __reduce__(self):
        return (_FrozenDict, (dict(self),))

    def __hash__(self):
        return hash(tuple(sorted(self.items())))


@dataclass(frozen=True)
class ModelSpec:
    """A planar N-link chain in absolute angles (see ``docs/conventions.md``).

    ::

             o  m3 (trunk point mass)          q_i: angle of link i from vertical,
            /                                        positive leaning forward (+x)
           o  hip (joint 3)                   link i: joint i -> joint i+1, length l_i
            \\                                 mass m_i at COM_i = joint_i + c_i (sin q_i, cos q_i)
             o  knee (joint 2)                                       + d_i (cos q_i, -sin q_i)
            /                                 (c_i along the link, d_i perpendicular, forward
                                               positive; without com_offset c_i = l_i, d_i = 0:
                                               point mass at the tip, the paper's FATIP)
           o  ankle (joint 1) = origin        I_i: rotational inertia about the COM
        ___|___  sole, h below the ankle

    Parameters
    ----------
    name : str
        Model prefix of every generated C symbol and macro (``fatip3_id``, ``FATIP3_NQ``).
    n_links : int
        Number of links N >= 1 (the paper: 3).
    link_names : tuple of str, optional
        One C identifier per link (used in macro names); default ``link1..linkN``.
    joint_names : tuple of str, optional
        One name per joint; joint i is at the base of link i (joint 1 the ankle, on the ground).
        Default ``joint1..jointN``.  A joint named ``hip`` is where a chair carries the body
        (:attr:`derive.Model.hip_joint`); without one, the base of the last link.
    com_offset : bool
        If True each link's COM is a 2-D offset in the link frame: c_i along the link from its base
        joint and d_i perpendicular to it (positive = forward, +x, when the link is vertical), both
        signed (:data:`PARAM_RULES`); otherwise the mass is at the tip (c_i = l_i, d_i = 0).
    inertia : bool
        If True each link has a rotational inertia I_i about its COM (adds I*alpha to eq. 1).
    fixed : dict
        Parameters baked in as numeric constants (e.g. ``{"g": 9.80665}``); a structural change.
    """

    name: str = "fatip3"
    n_links: int = 3
    link_names: tuple[str, ...] = ()
    joint_names: tuple[str, ...] = ()
    com_offset: bool = False
    inertia: bool = False
    fixed: dict = field(default_factory=dict)
    description: str = ""

    def __post_init__(self) -> None:
        _check_identifier(self.name, "name")
        _check_model_name(self.name)
        if isinstance(self.n_links, bool) or not isinstance(self.n_links, int) or self.n_links < 1:
            raise SpecError(f"n_links = {self.n_links!r}: a chain needs an integer number of links >= 1")
        if self.n_links > MAX_LINKS:
            raise SpecError(f"n_links = {self.n_links}: at most {MAX_LINKS} links are supported (the symbolic "
                            "reference derivation grows steeply with N)")
        if not isinstance(self.description, str):
            raise SpecError(f"description = {self.description!r} must be a string")
        if isinstance(self.link_names, (str, bytes)) or not isinstance(self.link_names, (list, tuple)):
            raise SpecError(f"link_names = {self.link_names!r} must be a list of names, one per link "
                            '(e.g. ["shank", "thigh", "trunk"])')
        names = tuple(self.link_names) or tuple(f"link{i + 1}" for i in range(self.n_links))
        if len(names) != self.n_links:
            raise SpecError(f"link_names has {len(names)} entries but n_links = {self.n_links}")
        for i, n in enumerate(names):
            _check_identifier(n, f"link_names[{i}]")
        folded = [n.upper() for n in names]        # the parameter macros <NAME>_P_M_<LINK> upper-case them
        same = sorted({n for n, f in zip(names, folded) if folded.count(f) > 1})
        if same:
            raise SpecError(f"link_names {names} are not unique ignoring case ({', '.join(same)}): the "
                            "parameter macros <NAME>_P_<KIND>_<LINK> upper-case them")
        object.__setattr__(self, "link_names", names)
        if isinstance(self.joint_names, (str, bytes)) or not isinstance(self.joint_names, (list, tuple)):
            raise SpecError(f"joint_names = {self.joint_names!r} must be a list of names, one per joint "
                            '(e.g. ["ankle", "knee", "hip"])')
        jnames = tuple(self.joint_names) or tuple(f"joint{i + 1}" for i in range(self.n_links))
        if len(jnames) != self.n_links:
            raise SpecError(f"joint_names has {len(jnames)} entries but n_links = {self.n_links} "
                            "(joint i is at the base of link i)")
        for i, n in enumerate(jnames):
            _check_identifier(n, f"joint_names[{i}]")
        if len(set(jnames)) != len(jnames):
            raise SpecError(f"joint_names {jnames} are not unique")
        object.__setattr__(self, "joint_names", jnames)
        for flag in ("com_offset", "inertia"):
            if not isinstance(getattr(self, flag), bool):
                raise SpecError(f"{flag} = {getattr(self, flag)!r} must be true or false")
        if not isinstance(self.fixed, dict):
            raise SpecError(f"fixed = {self.fixed!r} must be a table of parameter = number "
                            "(e.g. fixed = { g = 9.80665 })")
        all_params = self._all_param_names()
        for key, value in dict(self.fixed).items():
            if key not in all_params:
                raise SpecError(f"fixed.{key}: unknown parameter; known: {', '.join(all_params)}")
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise SpecError(f"fixed.{key} = {value!r} must be a number")
            if not math.isfinite(value):
                raise SpecError(f"fixed.{key} = {value!r} must be finite")
            lower = key.split("_")[0]
            if lower in ("m", "l", "g") and not value > 0:
                raise SpecError(f"fixed.{key} = {value!r}: masses, lengths and g must be > 0")
            if lower in ("I", "h") and not value >= 0:
                raise SpecError(f"fixed.{key} = {value!r}: inertias and h must be >= 0")
            # c_i, d_i: signed COM offsets, any finite value (see PARAM_RULES)
        object.__setattr__(self, "fixed", _FrozenDict(sorted(self.fixed.items())))

    def __hash__(self) -> int:                   # frozen: every field is immutable (fixed a _FrozenDict)
        return hash((self.name, self.n_links, self.link_names, self.joint_names, self.com_offset,
                     self.inertia, self.fixed, self.description))

    # parameter layout --------------------------------------------------------------------------
    def _all_param_names(self) -> list[str]:
        n = range(1, self.n_links + 1)
        names = ["g", "h"] + [f"m_{i}" for i in n] + [f"l_{i}" for i in n]
        if self.com_offset:
            names += [f"c_{i}" for i in n] + [f"d_{i}" for i in n]
        if self.inertia:
            names += [f"I_{i}" for i in n]
        return names

    def param_names(self) -> list[str]:
        """Runtime parameter vector p of every generated function, in order (fixed ones removed)."""
        return [p for p in self._all_param_names() if p not in self.fixed]

    @property
    def n_params(self) -> int:
        return len(self.param_names())

    def param_units(self) -> dict[str, str]:
        unit = {"g": "m/s^2", "h": "m", "m": "kg", "l": "m", "c": "m", "d": "m", "I": "kg m^2"}
        return {p: unit[p.split("_")[0]] for p in self._all_param_names()}

    def as_dict(self) -> dict:
        return {"name": self.name, "n_links": self.n_links, "link_names": list(self.link_names),
                "joint_names": list(self.joint_names), "com_offset": self.com_offset, "inertia": self.inertia, "fixed": dict(self.fixed)}

    @classmethod
    def from_dict(cls, data: dict, where: str = "model") -> "ModelSpec":
        if not isinstance(data, dict):
            raise SpecError(f"{where}: {data!r} is not a table; write each model as a [[model]] table")
        if isinstance(data.get("name"), str):
            where = f"{where} ({data['name']})"
        unknown = set(data) - _SPEC_KEYS
        if unknown:
            raise SpecError(f"{where}: unknown key(s) {', '.join(sorted(unknown))}; "
                            f"allowed: {', '.join(sorted(_SPEC_KEYS))}")
        missing = [k for k in _REQUIRED_KEYS if k not in data]
        if missing:
            raise SpecError(f"{where}: missing key(s) {', '.join(missing)}; every [[model]] table needs "
                            'name = "..." (the C prefix) and n_links = N')
        try:
            return cls(**{k: (tuple(v) if k in ("link_names", "joint_names") and isinstance(v, list) else v)
                          for k, v in data.items()})
        except SpecError as exc:
            raise SpecError(f"{where}: {exc}") from None


def load_specs(path: str | Path) -> list[ModelSpec]:
    """Read the models to generate from a TOML file with one ``[[model]]`` table each."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise SpecError(f"{path}: no such model file") from None
    except IsADirectoryError:
        raise SpecError(f"{path}: is a folder, not a model file (TOML)") from None
    except OSError as exc:
        raise SpecError(f"{path}: cannot read the model file: {exc.strerror or exc}") from None
    try:
        text = raw.decode("utf-8-sig")      # a UTF-8 byte-order mark (some editors write one) is fine
    except UnicodeDecodeError as exc:
        raise SpecError(f"{path}: not UTF-8 text (byte {exc.start}); a model file is TOML") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SpecError(f"{path}: not valid TOML: {exc}") from None
    if set(data) - {"model"}:
        raise SpecError(f"{path}: unknown top-level key(s) {sorted(set(data) - {'model'})}; "
                        "expected only [[model]] tables")
    models = data.get("model", [])
    if not isinstance(models, list) or not models:
        raise SpecError(f"{path}: needs at least one [[model]] table")
    specs = [ModelSpec.from_dict(m, f"{path}: model[{i}]") for i, m in enumerate(models)]
    names = [s.name for s in specs]
    if len(set(names)) != len(names):
        raise SpecError(f"{path}: model names {names} are not unique")
    from .codegen import check_distinct         # the generated names live with the generator
    check_distinct(specs, where=str(path))
    return specs
