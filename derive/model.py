"""The model object: one planar chain as the whole tool chain sees it.

A :class:`Model` carries, in one place, everything a stage downstream of ``derive`` needs to know about
a chain: its structure (:class:`~derive.spec.ModelSpec`), the runtime parameter layout and names, its
CasADi functions (the OCP and the Python checks), its generated C (folder, headers, sources, a compiled
library) and its hash.  The OCP, the DE baseline, identification, the SIL, the controller, the export,
MuJoCo and the report take a ``Model``; none of them names a particular model.  ``fatip3`` (the paper's
3-link point-mass pendulum) is only the default (:data:`DEFAULT_MODEL`).

Typical use::

    from derive import Model
    model = Model.load("fatip3")            # generated/fatip3: manifest, C and CasADi functions
    p = model.pack({"g": 9.80665, "h": 0.04, "m": [0.505, 0.5, 3.9], "l": [0.167, 0.26, 0.264]})
    tau, u = model.functions["id"](q, qd, qdd, p)
    lib = model.load_c()                    # the generated C, compiled and loaded through ctypes

A model need not have generated C: ``Model(spec)`` is enough for the OCP (its functions are CasADi's);
what needs the C (the DE rollout, the SIL, the controller) says so by name when it is missing.
"""
from __future__ import annotations

from functools import cached_property
from pathlib import Path

import numpy as np

from .params import pack_params, unpack_params
from .spec import ModelSpec, SpecError

__all__ = ["Model", "DEFAULT_MODEL", "ModelError"]

#: The model the tool uses when none is named (the paper's FATIP, ``derive/models.toml``).
DEFAULT_MODEL = "fatip3"


class ModelError(ValueError):
    """A model that cannot be used as asked (no generated code, stale code, wrong sizes); the message
    names the model and says what to do."""


class Model:
    """One planar N-link chain: structure, parameter layout, CasADi functions, generated C and hash.

    Parameters
    ----------
    spec : ModelSpec
        The chain's structure.
    root : path, optional
        The folder holding its generated C (``<root>/<name>/<name>.json`` ...); default: the
        ``generated/`` package.  If no code for this spec is there, :attr:`has_c` is False.

    Equal models (same spec, same root) share their CasADi functions and compiled libraries.
    """

    def __init__(self, spec: ModelSpec, root: str | Path | None = None):
        if not isinstance(spec, ModelSpec):
            raise TypeError(f"Model needs a derive.ModelSpec, got {type(spec).__name__}")
        self.spec = spec
        if root is None:
            import generated
            root = generated.ROOT
        self.root = Path(root)

    # construction ---------------------------------------------------------------------------------
    @classmethod
    def load(cls, name: str | "Model" | None = None, root: str | Path | None = None) -> "Model":
        """The model ``name`` as generated under ``root`` (default: ``generated/``), from its manifest.

        Refuses (:class:`ModelError`) a model that was never generated, and one whose code is stale:
        generated from another definition or by other tool versions than the ones installed (the
        hash of the manifest differs from the hash of its definition now).  A :class:`Model` passed as
        ``name`` is returned as it is.
        """
        if isinstance(name, Model):
            return name
        name = DEFAULT_MODEL if name is None else name
        if not isinstance(name, str):
            raise ModelError(f"model name {name!r}: a model is named by a string (e.g. {DEFAULT_MODEL!r})")
        import generated
        root = Path(generated.ROOT if root is None else root)
        key = (str(name), str(root.resolve()))
        stamp = _stamp(root / name)
        if key in _LOADED and _LOADED[key][1] == stamp:     # unchanged on disk since it was checked
            return _LOADED[key][0]
        try:
            man = generated.manifest(name, root)
        except FileNotFoundError as exc:
            raise ModelError(str(exc).strip("'\"")) from None
        except (OSError, ValueError) as exc:
            raise ModelError(f"model {name!r}: cannot read its manifest in {root / str(name)}: {exc}") from None
        where = root / str(name) / f"{name}.json"
        if not isinstance(man, dict) or not isinstance(man.get("spec"), dict) or man["spec"].get("name") != name:
            raise ModelError(f"model {name!r}: {where} does not describe model {name!r} (a manifest of derive's with "
                             "a \"spec\" table of that name); regenerate it with `python -m derive`")
        try:
            spec = ModelSpec.from_dict(dict(man["spec"]), str(where))
        except (KeyError, TypeError, SpecError) as exc:
            raise ModelError(f"model {name!r}: its manifest does not describe a model ({exc}); "
                             "regenerate it with `python -m derive`") from None
        model = cls(spec, root)
        if man.get("hash") != model.hash:
            raise ModelError(f"model {name!r}: the generated code in {root / name} is stale (hash "
                             f"{str(man.get('hash'))[:16]} was generated; this definition and these tool versions "
                             f"give {model.hash[:16]}): run `python -m derive`")
        _check_files(name, root / str(name), man)
        _LOADED[key] = (model, stamp)
        return model

    # structure ------------------------------------------------------------------------------------
    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def n(self) -> int:
        """Number of links = number of joints = length of q."""
        return self.spec.n_links

    nq = n

    @property
    def link_names(self) -> tuple[str, ...]:
        return self.spec.link_names

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Joint i is at the base of link i (joint 0 is the ankle, on the ground)."""
        return self.spec.joint_names

    @property
    def hip_joint(self) -> int:
        """Index of the joint a chair carries (the seat contact point): the joint named ``hip``, else the
        base of the last link."""
        names = self.joint_names
        return names.index("hip") if "hip" in names else self.n - 1

    @property
    def param_names(self) -> list[str]:
        """Layout of the runtime parameter vector p of every function (fixed parameters removed)."""
        return self.spec.param_names()

    @property
    def n_params(self) -> int:
        return self.spec.n_params

    @property
    def param_units(self) -> dict[str, str]:
        return self.spec.param_units()

    def index(self, param: str) -> int:
        """Position of parameter ``param`` (e.g. ``"m_2"``) in p; :class:`ModelError` if it is fixed
        or unknown."""
        names = self.param_names
        if param in names:
            return names.index(param)
        if param in self.spec.fixed:
            raise ModelError(f"model {self.name}: parameter {param} is fixed at {self.spec.fixed[param]} "
                             "(not in p)")
        raise ModelError(f"model {self.name}: no parameter {param!r}; p is ({', '.join(names)})")

    def param(self, p, name: str):
        """Value of parameter ``name`` from p (numpy or CasADi), or its fixed constant."""
        if name in self.spec.fixed:
            return float(self.spec.fixed[name])
        return p[self.index(name)]

    def pack(self, values, where: str = "parameters") -> np.ndarray:
        """p from named values (:func:`derive.pack_params`): ``{"m": [...], "l": [...], "g": ..}``."""
        return pack_params(self.spec, values, where)

    def unpack(self, p) -> dict[str, float]:
        return unpack_params(self.spec, p)

    def check_p(self, p, where: str = "params") -> np.ndarray:
        """p as a float vector of the model's length, or :class:`ModelError` naming ``where``."""
        arr = np.asarray(p, dtype=float).reshape(-1)
        if arr.size != self.n_params:
            raise ModelError(f"{where}: {arr.size} values, model {self.name} takes {self.n_params} "
                             f"({', '.join(self.param_names)})")
        return arr

    def scaled(self, p, mass: float = 1.0, length: float = 1.0) -> np.ndarray:
        """A copy of p with the masses (and inertias) times ``mass`` and the lengths (and COM offsets)
        times ``length``: the plant of a model-error study."""
        out = self.check_p(p).copy()
        for k, name in enumerate(self.param_names):
            kind = name.split("_")[0]
            out[k] *= mass if kind in ("m", "I") else length if kind in ("l", "c", "d") else 1.0
        return out

    # physical helpers (numpy or CasADi p) -------------------------------------------------------------
    def gravity(self, p):
        return self.param(p, "g")

    def ankle_height(self, p):
        return self.param(p, "h")

    def masses(self, p) -> list:
        return [self.param(p, f"m_{i + 1}") for i in range(self.n)]

    def lengths(self, p) -> list:
        return [self.param(p, f"l_{i + 1}") for i in range(self.n)]

    def total_mass(self, p):
        m = self.masses(p)
        out = m[0]
        for v in m[1:]:
            out = out + v
        return float(out) if isinstance(out, (float, np.floating)) else out

    def joint_position(self, q, p, joint: int):
        """(x, z) of joint ``joint`` [m] from the ankle (joint 0 is the ankle itself; joint N the tip of
        the last link): sum over the links below it of l_j (sin q_j, cos q_j).  ``q`` may be numpy
        (..., N) or CasADi (N x K); returns arrays of q's batch shape."""
        if not 0 <= joint <= self.n:
            raise ModelError(f"model {self.name}: joint index {joint} not in 0..{self.n}")
        ls = self.lengths(p)
        if isinstance(q, np.ndarray) or isinstance(q, (list, tuple)):
            q = np.asarray(q, dtype=float)
            x = sum((ls[j] * np.sin(q[..., j]) for j in range(joint)), np.zeros(q.shape[:-1]))
            z = sum((ls[j] * np.cos(q[..., j]) for j in range(joint)), np.zeros(q.shape[:-1]))
            return x, z
        import casadi as ca
        x = sum((ls[j] * ca.sin(q[j, :]) for j in range(joint)), ca.DM.zeros(1, q.shape[1]))
        z = sum((ls[j] * ca.cos(q[j, :]) for j in range(joint)), ca.DM.zeros(1, q.shape[1]))
        return x, z

    @staticmethod
    def relative_angles(q):
        """theta = (q1, q2 - q1, ..., qN - qN-1), the joints' own angles, from absolute angles (..., N)."""
        q = np.asarray(q, dtype=float)
        return np.concatenate([q[..., :1], np.diff(q, axis=-1)], axis=-1)

    @staticmethod
    def absolute_angles(theta):
        """q = cumulative sum of theta (inverse of :meth:`relative_angles`)."""
        return np.cumsum(np.asarray(theta, dtype=float), axis=-1)

    def joint_torques(self, tau):
        """u = A^T tau (u_i = sum_{j >= i} tau_j) of generalised forces tau (..., N) (conventions.md)."""
        tau = np.asarray(tau, dtype=float)
        return np.cumsum(tau[..., ::-1], axis=-1)[..., ::-1]

    # CasADi ---------------------------------------------------------------------------------------------
    @property
    def functions(self) -> dict:
        """The CasADi Functions of :data:`derive.FUNCTION_IO` (id, fd, zmp, com, terms, lin), built once per
        process and spec, in the Newton-Euler form the generated C evaluates (no SymPy; equal to the
        Lagrangian reference to 1e-12: ``derive.cached_functions(spec, "lagrange")``)."""
        from .casadi_model import cached_functions
        return cached_functions(self.spec)

    @cached_property
    def hash(self) -> str:
        """sha256 of the definition and the tool versions (what the generated code's manifest names)."""
        from .codegen import model_hash
        return model_hash(self.spec)

    # generated C --------------------------------------------------------------------------------------
    @property
    def has_c(self) -> bool:
        """True if ``root`` holds generated code of exactly this definition."""
        import generated
        try:
            man = generated.manifest(self.name, self.root)
            if man.get("hash") != self.hash:
                return False
            _check_files(self.name, self.root / self.name, man)
            return True
        except (OSError, ValueError, AttributeError):
            return False

    def _need_c(self) -> None:
        import generated
        try:
            man = generated.manifest(self.name, self.root)
        except (OSError, ValueError):
            man = None
        if isinstance(man, dict) and man.get("hash") == self.hash:
            _check_files(self.name, self.root / self.name, man)      # the specific refusal
        if not self.has_c:
            raise ModelError(f"model {self.name}: no up-to-date generated C in {self.root / self.name}; add it to "
                             "a models file and run `python -m derive --models FILE --out DIR` "
                             "(then Model.load(name, root=DIR))")

    @property
    def c_dir(self) -> Path:
        """The folder of the generated C (``-I`` it to include ``<name>.h``)."""
        self._need_c()
        return self.root / self.name

    @property
    def header(self) -> Path:
        return self.c_dir / f"{self.name}.h"

    @property
    def manifest(self) -> dict:
        import generated
        self._need_c()
        return generated.manifest(self.name, self.root)

    def sources(self) -> list[Path]:
        """The C files to compile into firmware (public API and CasADi code)."""
        import generated
        self._need_c()
        return generated.sources(self.name, self.root)

    def build_shared(self, extra_sources=(), cflags=("-O2",), out_dir=None) -> Path:
        """Compile the model's C (plus ``extra_sources``, which may include ``<name>.h``) into a shared
        library in the per-user cache (:func:`generated.build_shared`); returns its path."""
        import generated
        self._need_c()
        return generated.build_shared(self.name, out_dir=out_dir, cflags=cflags, extra_sources=extra_sources,
                                      root=self.root)

    def load_c(self, cflags=("-O2",)):
        """The generated C compiled and loaded (:class:`generated.CModel`)."""
        import generated
        return generated.CModel(self.name, self.build_shared(cflags=cflags), self.root)

    # ---------------------------------------------------------------------------------------------------
    def __eq__(self, other) -> bool:
        return isinstance(other, Model) and other.spec == self.spec and other.root == self.root

    def __hash__(self) -> int:
        return hash((self.spec.name, self.hash, str(self.root)))

    def __repr__(self) -> str:
        return f"Model({self.name!r}, n={self.n}, params={self.n_params}, root={str(self.root)!r})"

    def describe(self) -> dict:
        """What a run folder records about the model (results.json)."""
        return {"name": self.name, "n_links": self.n, "link_names": list(self.link_names),
                "joint_names": list(self.joint_names), "com_offset": self.spec.com_offset,
                "inertia": self.spec.inertia, "params": self.param_names, "hash": self.hash}


_LOADED: dict = {}


def _stamp(folder: Path) -> tuple:
    """(name, size, mtime) of every file of a model's folder: a loaded model is re-checked when it changes."""
    try:
        return tuple(sorted((p.name, st.st_size, st.st_mtime_ns) for p in folder.iterdir()
                            if p.is_file() for st in [p.stat()]))
    except OSError:
        return ()


def _check_files(name: str, folder: Path, man: dict) -> None:
    """Every file the manifest lists is there with the content derive wrote (sha256): a hand-edited or
    deleted generated file is refused, not compiled."""
    import hashlib
    files = man.get("files")
    if not isinstance(files, dict) or not files:
        raise ModelError(f"model {name!r}: {folder / (name + '.json')} lists no generated files (made by an older "
                         "derive?): regenerate it with `python -m derive`")
    for fname, digest in files.items():
        path = folder / str(fname)
        try:
            data = path.read_bytes()
        except OSError as exc:
            raise ModelError(f"model {name!r}: generated file {path} cannot be read ({exc.strerror or exc}): "
                             "regenerate it with `python -m derive`") from None
        if hashlib.sha256(data).hexdigest() != digest:
            raise ModelError(f"model {name!r}: {path} differs from what derive generated (edited by hand?): "
                             "regenerate it with `python -m derive` (or `--out` for a folder of your own)")
